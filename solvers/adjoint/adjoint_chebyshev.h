/* Adjoint step by linear block-Jacobi with Chebyshev acceleration: solves
 * H lam = r (H = -J_x, r = S^T(Sx - y)) with matrix-free Hessian-vector
 * products. The quadratic 1/2 lam.H lam - r.lam is monitored: a rise undoes
 * the step and restarts the acceleration. */
#ifndef ED_ADJOINT_CHEBYSHEV_H
#define ED_ADJOINT_CHEBYSHEV_H

#include "forward_chebyshev.h"
#include "jacobi_precond.h"
#include "system.h"

typedef struct {
    int iters;
    int resets;
    double eta;     /* the warm start's scale (1 when eta_max = 0) */
    double rel_res; /* |r - H lam| / |r| */
    double time_s;
} ed_adjoint_stats;

/* lam holds the warm start on entry. With eta_max > 0 it is first scaled
 * by eta = ed_eta_adjoint clamped to [0, eta_max] (the optimal decay
 * factor of section 5.3 for the adjoint's own system), with eta_max = 0 it
 * is used as it is. Runs `iters` iterations (tol = 0) or until the
 * relative residual is <= tol. Uses w->Dinv, w->g, w->xprev, w->xnew as
 * workspace, plus hv (3nv). */
int adjoint_chebyshev(const ed_system *sys, int j, const double *k, const double *x,
                      const double *r, double *lam, double eta_max, int iters, double tol,
                      const ed_cheb_params *p, ed_cheb_work *w, double *hv, ed_adjoint_stats *st,
                      ed_err *err);

#endif
