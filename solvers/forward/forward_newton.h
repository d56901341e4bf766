/* Forward step by Newton's method with a backtracking line search on the
 * total energy, CHOLMOD for each linear system (direct_solver.h). */
#ifndef ED_FORWARD_NEWTON_H
#define ED_FORWARD_NEWTON_H

#include "direct_solver.h"
#include "system.h"

typedef struct {
    double tol;        /* exact: stop at |f| / |f_ext| <= tol */
    int max_iter;      /* exact: give up after this many steps */
    int fixed_steps;   /* > 0: inexact, exactly this many Newton steps */
    int factor_at_end; /* leave the true Hessian at the returned x factorized (for the adjoint) */
} ed_newton_opts;

typedef struct {
    int iters;
    int lu_fallbacks;    /* Hessian not positive definite: UMFPACK used */
    int projected_steps; /* direction not descending: projected Hessian used */
    int line_search_cuts;
    double rel_res; /* final |f| / |f_ext| */
    double energy;
    double time_s;
    double factor_s; /* total factorization time */
    int nfactor;
} ed_forward_stats;

ed_newton_opts ed_newton_defaults(void);

/* Solves sample j at parameters k, starting from x (updated in place).
 * Returns 0 on success, 1 when the exact tolerance was not reached within
 * max_iter (x holds the last iterate), -1 on error. */
int forward_newton_cholmod(const ed_system *sys, ed_direct_ctx *ctx, ed_direct_factor *fac, int j,
                           const double *k, double *x, const ed_newton_opts *o,
                           ed_forward_stats *st, ed_err *err);

#endif
