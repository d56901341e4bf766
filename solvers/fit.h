/* Parameter fitting: Algorithm 1 of the paper with its safeguards (section 5),
 * or L-BFGS, over any composition of forward and adjoint solvers.
 *
 * Single-call API in the style of libLBFGS: fill an ed_fit_opts (start from
 * ed_fit_defaults), pass callbacks for rows and progress, call ed_fit(). */
#ifndef ED_FIT_H
#define ED_FIT_H

#include "eval_exact.h"
#include "forward_chebyshev.h"
#include "gn_precond.h"
#include "jacobi_precond.h"
#include "methods.h"
#include "sqp_opts.h"
#include "system.h"

typedef struct {
    int forward, adjoint, update, exact; /* composition (methods.h) */
    int A, B;                            /* inexact inner iterations (0: the solver's default) */
    int A_max, B_max;                    /* cap when the watchdog grows them */
    int P;                               /* watchdog period (inexact) */
    double eta;                          /* warm-start decay factor, used when !eta_opt */
    int eta_opt; /* x: eq. 14, clamped to [0, eta0]; a: the adjoint's own (fit_state.c) */
    double eta0;
    int dual_step;      /* larger step where k increases */
    double dual_ratio;  /* step_up / step */
    double gamma;       /* looseness of eq. 12 (inexact) */
    int gamma_auto;     /* estimate gamma in a pre-computation (section 5.2) */
    double armijo;      /* alpha of eqs. 10-12 */
    double beta;        /* backtracking factor */
    double step_growth; /* next iteration starts from step * growth */
    double step0;       /* 0: auto (largest first change 10% of k) */
    int max_backtracks;
    int ls_refresh;      /* inexact gradient descent: when a step of 0 also fails eq. 12
                            after 3 failed trials, take that forward at k as the new
                            state (the objective refresh of fit_gd.c) */
    int cap_regrow;      /* inexact gradient descent: each watchdog pass doubles the step
                            cap that a long-range backtrack left (fit_gd.c) */
    int precond;         /* ED_PRECOND_NONE (Algorithm 1's g) or ED_PRECOND_GN_DIAG:
                            gradient descent along M^-1 g, L-BFGS in variables scaled
                            by diag(M)^-1/2 (gn_precond.h); not sqp */
    int precond_probes;  /* gn-diag: marker coordinates per sample up to which diag(J^T J)
                            is exact; above, this many Rademacher probes */
    int precond_refresh; /* gn-diag with L-BFGS: every this many iterations, diag(M) again
                            at the current k and a restart in the new variables (0: never) */
    int precond_stall;   /* gn-diag with L-BFGS (--precond-refresh-stall): at a restart after
                            a failed line search, diag(M) again if the last one is at least
                            this many iterations old (0: never) */
    int grad_check;      /* inexact methods: at each watchdog check, also the exact
                            gradient, and the inexact one's relative error (grad_err) */
    int iters;           /* outer iteration budget */
    double time_limit;   /* seconds, 0: none */
    double target;       /* stop when the exact objective is <= target (0: off) */
    int threads;
    double newton_tol;   /* exact Newton, also the watchdog's exact solve */
    double cheb_tol;     /* exact Chebyshev forward/adjoint tolerance */
    int cheb_max;        /* iteration cap of an exact Chebyshev solve */
    int exact_chebyshev; /* the exact evaluations (x(0), a(0), the watchdog's, gamma's and
                            the final objective) by Chebyshev to cheb_tol, on the fit's
                            device, instead of Newton to newton_tol on the CPU */
    double rho;          /* Chebyshev spectral radius, 0: estimate */
    double tau3_start;   /* tau3 continuation: start at tau3 * tau3_start ... */
    int tau3_every;      /* ... and divide by 10 every tau3_every iterations */
    int lbfgs_m;
    int lbfgs_linesearch;    /* evaluations per L-BFGS line search; 0: by method
                                (ed_fit_lbfgs_linesearch and, after an accurate
                                gradient check, ed_fit_lbfgs_linesearch_long) */
    double lbfgs_max_dk;     /* L-BFGS trial points change no k by more than this
                                times max|k|; 0: no cap, < 0: by method
                                (ed_fit_lbfgs_max_dk) */
    int lbfgs_lazy_gradient; /* L-BFGS: no adjoint at a trial that its line search's
                                Armijo test rejects (fit_lbfgs.c, armijo_rejects) */
    int lbfgs_stale_check;   /* inexact L-BFGS: end a line search whose step-0 trial
                                fails too (fit_lbfgs.c, stale_objective) */
    unsigned long seed;
    int device_gpu;  /* Chebyshev inner solves on the GPU (solvers/cuda/gpu.h) */
    int gpu_float;   /* GPU states and kernels in float */
    ed_sqp_opts sqp; /* update = sqp: Ipopt options (sqp_opts.h) */
} ed_fit_opts;

ed_fit_opts ed_fit_defaults(const ed_method *m);
/* Whether these options run the objective refresh (fit_gd.c): gradient
 * descent of an inexact method with ls_refresh on. */
int ed_fit_ls_refresh(const ed_fit_opts *o);
/* Whether the step-cap regrow (fit_gd.c) is in effect: gradient descent of an
 * inexact method with cap_regrow on. */
int ed_fit_cap_regrow(const ed_fit_opts *o);
/* Whether the watchdog also measures the inexact gradient's error: an
 * inexact method with grad_check on whose exact solver is Newton (the
 * exact adjoint reuses its factor). */
int ed_fit_grad_check(const ed_fit_opts *o);
/* The L-BFGS line search's evaluation cap that these options give (the
 * short one of the adaptive cap, see ed_fit_lbfgs_linesearch_long). */
int ed_fit_lbfgs_linesearch(const ed_fit_opts *o);
/* The cap once a gradient check measured grad_err <= 0.1 (fit_lbfgs.c). */
int ed_fit_lbfgs_linesearch_long(const ed_fit_opts *o);
/* The L-BFGS trial step cap (a fraction of max|k|, 0: none) they give. */
double ed_fit_lbfgs_max_dk(const ed_fit_opts *o);
/* Whether the stale-objective check is in effect: L-BFGS under an inexact
 * method with lbfgs_stale_check on. */
int ed_fit_lbfgs_stale_check(const ed_fit_opts *o);

/* One row of iterations.csv. obj_exact is NaN when not computed. */
typedef struct {
    int iter;
    double time_s, obj_inexact, obj_exact, grad_norm, step, step_up;
    int A, B;
    double eta;
    int backtracks;
    double k_rel_err, forward_s, adjoint_s;
    char event[512]; /* ';'-joined tags; repeated backtracks at one row can be many */
    double tau3;
    double grad_err; /* |g - g_exact| / |g_exact| at a watchdog check, else NaN */
} ed_fit_row;

typedef struct {
    void *ctx;
    /* called for every row; return nonzero to stop the fit */
    int (*row)(void *ctx, const ed_fit_row *row);
} ed_fit_callbacks;

typedef struct {
    int iters;
    double time_s;
    double obj_exact_initial, obj_exact_final;
    double k_rel_err_initial, k_rel_err_final;
    int watchdog_passes, watchdog_backtracks, lbfgs_restarts, nan_events;
    int ls_refreshes;             /* objective refreshes of gradient descent (fit_gd.c) */
    long lbfgs_evaluations;       /* L-BFGS: objective evaluations (trial points) */
    long lbfgs_gradients_skipped; /* ... of which rejected without a gradient */
    int lbfgs_stale_checks;       /* step-0 trials of the stale-objective check */
    int lbfgs_stale_searches;     /* ... that ended their line search */
    int precond_refreshes;        /* diag(M) computed again (precond_refresh, precond_stall) */
    int A_final, B_final;
    double gamma;
    double rho, alpha_jacobi;
    char stop_reason[128];
} ed_fit_result;

/* Fits k (nt values: the start on entry, the result on return). k_true may
 * be NULL (then k_rel_err is NaN). Returns 0, or -1 with err set. */
int ed_fit(const ed_system *sys, const ed_fit_opts *o, double *k, const double *k_true,
           const ed_fit_callbacks *cb, ed_fit_result *res, ed_err *err);

#endif
