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
    double rel_res; /* |r - H lam| / |r| */
    double time_s;
} ed_adjoint_stats;

/* lam holds the warm start on entry. Runs `iters` iterations (tol = 0) or
 * until the relative residual is <= tol. Uses w->Dinv, w->g, w->xprev,
 * w->xnew as workspace, plus hv (3nv). */
int adjoint_chebyshev(const ed_system *sys, int j, const double *k, const double *x,
                      const double *r, double *lam, int iters, double tol, const ed_cheb_params *p,
                      ed_cheb_work *w, double *hv, ed_adjoint_stats *st, ed_err *err);

#endif
