/* The SQP update rule: Ipopt (interior point, filter line search, MUMPS)
 * on the full-space problem of eq. 18 (eq. 3 with samples), the variables
 * being every sample's state and k together; see sqp_hessian.h for the
 * NLP and sqp_opts.h for the options. Internal to solvers/. */
#ifndef ED_FIT_SQP_H
#define ED_FIT_SQP_H

#include "fit_internal.h"
#include "sqp_opts.h"

/* Runs Ipopt from x_j = R->fs.x[j] (= X(k0), exact) and k = R->k with the
 * options so (NULL: ed_sqp_defaults()). Rows go through fit_emit_row, one
 * per Ipopt iteration (iteration 0 is ed_fit's "start" row):
 *   obj_inexact  Ipopt's objective at its (infeasible) iterate
 *   obj_exact    the exact objective C(k) (Newton solves at the iterate's
 *                k) every R->o->P iterations; ed_fit adds it at the end
 *   grad_norm    Ipopt's dual infeasibility inf_du (scaled, max-norm)
 *   step         alpha_pr, step_up alpha_du, backtracks ls_trials - 1
 *   forward_s    seconds in edbench's NLP callbacks during the iteration
 *                (the rest of the iteration is Ipopt and MUMPS)
 *   adjoint_s    empty (no adjoint)
 *   event        "inf_pr=..." (max-norm constraint violation), "resto;"
 *                first in the restoration phase
 * time_s excludes the obj_exact checks (scoring, not part of the method).
 * The k of a row is the last point Ipopt evaluated its objective gradient
 * or constraint Jacobian at (the accepted iterate: Ipopt 3.11's
 * intermediate callback does not pass x); R->k holds it.
 *
 * Stops on the budget: iterations through Ipopt's max_iter (= R->o->iters;
 * an explicit --ipopt-opt max_iter=N overrides it), the time limit and the
 * target through fit_budget_done in the intermediate callback. R->res->stop_reason gets Ipopt's
 * status name
 * ("Solve_Succeeded", "Maximum_Iterations_Exceeded", "Restoration_Failed",
 * ..., with the budget reason after "User_Requested_Stop: "). A failed solve
 * is a result (returns 0, R->k = Ipopt's last point); -1 with R->err only
 * for invalid problem definitions or options, Ipopt internal errors, lack
 * of memory, and a memory estimate over so->mem_frac of physical memory.
 * On return R->k holds the final k and, when Ipopt's final states satisfy
 * the constraints to 1e-6 relative, R->fs.x holds them (the start of
 * ed_fit's final exact solve). info (may be NULL) receives the outcome. */
typedef struct {
    int status; /* Ipopt's ApplicationReturnStatus (-1000: not run) */
    int iters;
    double obj;                 /* Ipopt's final objective (at its final, nearly feasible point) */
    double constr_rel_residual; /* max_j |grad E_j(x_j; k)| / |fext_j| at Ipopt's final point */
    int eval_failures;          /* constraint evaluations refused (inverted tets) */
} ed_sqp_info;

int fit_sqp_run(ed_fit_run *R, const ed_sqp_opts *so, ed_sqp_info *info);

/* fit_sqp_run(R, NULL, NULL). */
int fit_sqp(ed_fit_run *R);

/* Applies "NAME=VALUE" strings to an Ipopt problem (an IpoptProblem, as
 * void * so that this header needs no Ipopt include): a value that parses
 * as an integer is tried as an Int option, then as a Num (tol=1); another
 * number as a Num; anything else as a Str (Ipopt's string options take no
 * numbers). Returns 0, or -1 with err
 * naming the first option Ipopt refused. */
int ed_sqp_apply_options(void *ipopt_problem, const char *const *opts, int nopts, ed_err *err);

/* Checks "NAME=VALUE" strings as ed_sqp_apply_options would apply them,
 * on a throwaway Ipopt problem, before any work: -1 with err naming the
 * first option refused and Ipopt's reason, on one line (Ipopt's own
 * output of the check is kept off standard output). */
int ed_sqp_check_options(const char *const *opts, int nopts, ed_err *err);

/* Ipopt's status as its enum name ("Solve_Succeeded", ...). */
const char *ed_sqp_status_name(int status);

#endif
