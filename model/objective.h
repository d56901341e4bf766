/* Objective pieces: the marker misfit of one sample and the regularizer
 *   C(k) = 1/2 sum_j |S x_j - y_j|^2 + R(k),  R = R1 + R2 + R3 (eqs. 15-17). */
#ifndef ED_OBJECTIVE_H
#define ED_OBJECTIVE_H

#include "dataset.h"

/* 1/2 |S x - y|^2; if r (3*nv) is non-NULL it receives S^T (S x - y). */
double ed_misfit(const ed_sample *s, int nv, const double *x, double *r);

/* |S x - y| / |y|. */
double ed_marker_rel_mismatch(const ed_sample *s, const double *x);

/* |a - ref| / |ref| over n values (k_rel_err, grad_err); NaN if ref is 0.
 * ref_norm, when non-NULL, receives |ref|. */
double ed_rel_l2_dist(const double *a, const double *ref, int n, double *ref_norm);

/* R(k); grad (nt) gets dR/dk added when non-NULL. */
double ed_regularizer(const ed_mesh *m, const ed_reg *reg, double kmin, double kmax,
                      const double *k, double *grad);

/* out (nt) = the Hessian of R at k times v. R is quadratic but for R2's
 * bounds, whose curvature is 2 tau2 where k lies outside [kmin, kmax]. */
void ed_regularizer_hvp(const ed_mesh *m, const ed_reg *reg, double kmin, double kmax,
                        const double *k, const double *v, double *out);

/* diag (nt) = the diagonal of that Hessian. */
void ed_regularizer_hess_diag(const ed_mesh *m, const ed_reg *reg, double kmin, double kmax,
                              const double *k, double *diag);

#endif
