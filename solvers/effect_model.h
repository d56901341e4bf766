/* The model with effects, as the fit and the diagnosis see it
 * (docs/effects.md): the model-side effects change the dataset
 * (ed_effects_apply), and the frame effect is moved to the data side, where
 * the markers are mapped back by the inverse rigid motion. A rigid motion
 * keeps distances, so |S x - y'| equals |observe(S x) - y| exactly and every
 * fit method can run on the model dataset unchanged.
 *
 * Sensitivities of the marker residual r = S x - y' to an effect's
 * parameters: dr/dtheta = S dx/dtheta - dy'/dtheta, with
 * dx/dtheta = -H^-1 d(grad_x E)/dtheta (the forward sensitivity, from the
 * exact forward factor), d(grad_x E)/dtheta by central differences of the
 * model at fixed x. */
#ifndef ED_EFFECT_MODEL_H
#define ED_EFFECT_MODEL_H

#include "effects.h"
#include "eval_exact.h"

/* The model dataset: effects applied to declared (a deep copy in *out),
 * markers mapped back through the frame. */
int ed_fx_model_dataset(const ed_dataset *declared, const ed_effect *fx, int nfx, ed_dataset *out,
                        ed_err *err);

/* Residuals r = S x - y' of the samples (markers of `markers`, one sample
 * each, mapped back through the frame of fx) at the states x (per sample).
 * out: 3 * total markers, sample after sample. Returns the count. */
int ed_fx_residual(const ed_effect *fx, int nfx, const double *centroid, const ed_sample *markers,
                   int nsamples, double *const *x, double *out);

/* Residual sensitivities to the parameters of fx[e] at the exact states of
 * ev (model dataset of (declared, fx), system sys, factors current).
 * Jfit[i] (3 * fit markers) and, if heldout is non-NULL, Jho[i] (3 * held-out
 * markers) receive dr/dtheta_i for i < np. For patch at radius 0, where
 * the response is O(r^2), J is the secant derivative in r^2 and *square is
 * set (may be NULL). */
int ed_fx_sensitivity(const ed_dataset *declared, ed_effect *fx, int nfx, int e, const double *k,
                      ed_eval_exact *ev, const ed_sample *heldout, double **Jfit, double **Jho,
                      int *square, ed_err *err);

/* The adjoint gradient of the misfit 1/2 |r|^2 in the parameters of all
 * effects (g: sum of np values, effect after effect), at the states and
 * adjoints of ev (ed_eval_exact_run with a gradient; lam = H^-1 S^T r):
 * dC/dtheta = -lam . d(grad_x E)/dtheta + r . dr/dtheta|_x. */
int ed_fx_theta_gradient(const ed_dataset *declared, ed_effect *fx, int nfx, const double *k,
                         const ed_eval_exact *ev, double *g, ed_err *err);

/* Least squares for the parameter change: min |r + J d|^2 over d (p <= 24
 * columns of length n, J[i]); returns the reduction |r|^2 - |r + J d|^2. */
double ed_fx_lsq(double *const *J, int p, const double *r, int n, double *d);

/* Parses "NAME" or "NAME=V1,V2,..." (the starting parameters; missing:
 * neutral) into fx (sag_U NULL). */
int ed_effect_parse_spec(const char *spec, ed_effect *fx, ed_err *err);

/* Central-difference step of parameter i of the effect on ds (its scale
 * is cached in fx->fd_scale). */
double ed_fx_fd_step(const ed_dataset *ds, ed_effect *fx, int i);

#endif
