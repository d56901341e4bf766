/* Warm starts of the forward step (paper section 5.3):
 *   x <- x + eta (x - x_prev),  a <- eta a.
 * The optimal eta (eq. 14) minimises the linearised residual
 *   | eta J_x (x - x_prev) + f(x) |^2,  J_x = -H, f = -grad E,
 * so eta = -(H d . grad E) / (H d . H d) with d = x - x_prev. */
#ifndef ED_WARM_START_H
#define ED_WARM_START_H

#include "system.h"

/* Unclamped eta of eq. 14 for sample j at parameters k; d, hd, grad are
 * 3nv scratch arrays. Returns 0 when d = 0 or x is inverted. */
double ed_eta_linearized(const ed_system *sys, int j, const double *k, const double *x,
                         const double *xprev, double *d, double *hd, double *grad);

/* The adjoint's warm start a <- eta a by the same criterion: the eta that
 * minimises the initial residual | r - H (eta lam) |^2 of H lam = r, given
 * hl = H lam. Unclamped; 0 when H lam = 0 or a product is not finite. */
double ed_eta_adjoint(const double *r, const double *hl, int n);

#endif
