/* Shared by fit.c and the update rules in update/. Internal to solvers/. */
#ifndef ED_FIT_INTERNAL_H
#define ED_FIT_INTERNAL_H

#include "fit.h"
#include "fit_state.h"

typedef struct {
    ed_fit_state fs;
    const ed_fit_opts *o;
    const ed_fit_callbacks *cb;
    ed_fit_result *res;
    ed_err *err;
    double *k, *g, *kt;
    double t_start;
    double gamma;
    double misfit_exact0;
    double tau3_final;
    ed_fit_row pending; /* rows go out one behind, so the last gets obj_exact */
    int have_pending;
    int stop_requested;
    double *k_best;     /* last point whose exact objective was verified (inexact runs) */
    double misfit_best; /* its exact misfit */
    double *g_exact;    /* with ed_fit_grad_check: the exact gradient of the last check */
    double grad_err;    /* its error, for the next row (NaN: none) */
} ed_fit_run;

/* The stale-objective test shared by gradient descent's objective refresh
 * (fit_gd.c) and L-BFGS's stale check (fit_lbfgs.c): after this many
 * rejected trials of a line search, a trial at a step of 0 is run, and it
 * counts as failing only when it ends more than ED_FIT_STALE_MARGIN |C|
 * above the bound, so that rounding in an accurate C starts nothing. */
#define ED_FIT_STALE_TRIALS 3
#define ED_FIT_STALE_MARGIN 1e-6

/* The watchdog's exact objective C (and misfit m) at k, as
 * fs_exact_objective; with ed_fit_grad_check also the exact gradient, and
 * the error of the inexact gradient g at k into R->grad_err, which the next
 * row takes. */
int fit_exact_check(ed_fit_run *R, const double *k, const double *g, double *C, double *m,
                    ed_err *err);

/* Records k as the last verified point with exact misfit m. */
void fit_mark_verified(ed_fit_run *R, const double *k, double m);

/* Long-range backtracking's growth of the inner solves: A and B double, up
 * to their caps (A_max, B_max); one already at or above its cap is left
 * alone. Returns 1, changing nothing, when both are. */
int fit_double_inner_iters(ed_fit_run *R);

/* Appends an event to the queued row (';'-separated), if there is one. */
void fit_pending_event(ed_fit_run *R, const char *event);
/* Gives the queued row a watchdog check run after it: its exact objective,
 * the check's grad_err (R->grad_err, which it consumes) and its event. */
void fit_pending_check(ed_fit_run *R, double obj_exact, const char *event);

/* Queues a row (iteration it) and writes the previous one. Returns nonzero
 * when the caller asked to stop. */
int fit_emit_row(ed_fit_run *R, int it, double obj_inexact, double obj_exact, const double *g,
                 double step, double step_up, int backtracks, const char *event);
/* 1 when the time budget or the target is reached (sets stop_reason). */
int fit_budget_done(ed_fit_run *R, double obj_exact);
/* tau3 continuation: updates the current tau3 at iteration it, adds the
 * change of grad R to R->g, and notes it in event. Returns 1 if it changed. */
int fit_tau3_update(ed_fit_run *R, int it, char *event, size_t n);
/* R(k) with the current tau3. */
double fit_reg(const ed_fit_run *R, const double *k);
/* Pre-computation of gamma (section 5.2), from a trial step of length s
 * along -dir (the gradient, or gradient descent's preconditioned one). */
void fit_estimate_gamma(ed_fit_run *R, const double *dir, double s, double ratio, double floor_k);

/* --precond gn-diag: diag(J^T J) at R->k into jtj (nt), from the exact
 * states that the fit starts from (gn_precond.h), with a log line; its
 * time counts in the first iteration's. */
int fit_precond_jtj(ed_fit_run *R, double *jtj);
int fit_gd(ed_fit_run *R);
int fit_lbfgs(ed_fit_run *R);

#endif
