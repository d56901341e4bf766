/* fit --with-effect: the parameters k and the effects' parameters theta
 * together, by rounds of block-coordinate descent (docs/effects.md). Each
 * round fits k with the chosen method at fixed theta, then takes a damped
 * Gauss-Newton step in theta on the exact marker residual: the step solves
 * min |r + J d|^2 with J = dr/dtheta from the forward sensitivities, and
 * J^T r is the adjoint gradient of the misfit in theta. The step is halved
 * until the exact objective decreases. */
#ifndef ED_FIT_EFFECTS_H
#define ED_FIT_EFFECTS_H

#include "effects.h"
#include "fit.h"

/* declared: the dataset (fitting markers only); fx[nfx]: the effects with
 * their starting theta (updated on return). */
int ed_fit_with_effects(const ed_dataset *declared, ed_effect *fx, int nfx, const ed_fit_opts *o,
                        int rounds, double *k, const double *k_true, const ed_fit_callbacks *cb,
                        ed_fit_result *res, ed_err *err);

#endif
