/* Forward step by nonlinear block-Jacobi descent with Chebyshev acceleration
 * (Wang and Yang 2016; the paper's Type-II/III forward solver):
 *   xhat = x_i - alpha D^-1 grad E(x_i)
 *   x_{i+1} = omega_{i+1} (xhat - x_{i-1}) + x_{i-1}
 * with the 3x3 block diagonal D of the Hessian at the starting state. The
 * energy is checked every step: when it rises, the step is undone, the
 * acceleration restarts, and alpha shrinks. */
#ifndef ED_FORWARD_CHEBYSHEV_H
#define ED_FORWARD_CHEBYSHEV_H

#include "forward_newton.h"
#include "jacobi_precond.h"
#include "system.h"

typedef struct {
    double *Dinv, *g, *xprev, *xnew; /* workspace: 9nv, 3nv, 3nv, 3nv */
    int nv;
} ed_cheb_work;

int ed_cheb_work_init(ed_cheb_work *w, int nv, ed_err *err);
void ed_cheb_work_free(ed_cheb_work *w);

/* Runs `iters` iterations (tol = 0), or until |f|/|f_ext| <= tol (at most
 * iters). Stats: iters used, resets in line_search_cuts, final residual.
 * Returns 0, 1 if tol was set and not reached, -1 on error (non-finite state). */
int forward_chebyshev(const ed_system *sys, int j, const double *k, double *x, int iters,
                      double tol, const ed_cheb_params *p, ed_cheb_work *w, ed_forward_stats *st,
                      ed_err *err);

#endif
