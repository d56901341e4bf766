/* Per-sample state shared by the update rules (fit_gd.c, fit_lbfgs.c):
 * the accepted forward states x and their predecessors (for the eta warm
 * start, section 5.3), adjoint states, trial states, and the exact
 * machinery used for the watchdog (section 5.2). Internal to solvers/. */
#ifndef ED_FIT_STATE_H
#define ED_FIT_STATE_H

#include "fit.h"
#include "gpu.h"

typedef struct {
    const ed_system *sys;
    const ed_fit_opts *o;
    const double *k_true;
    int J, n, nt, nthreads;
    ed_eval_exact ex;    /* CHOLMOD context, factors, exact states */
    double **x, **xprev; /* accepted states */
    double **xt;         /* trial states */
    double **lam;        /* adjoint states (H lam = S^T(Sx-y); a = -lam) */
    double *eta_t, *eta; /* per sample eta of the trial / of the accepted state */
    double *misfit_t, *misfit;
    int *trial_ok;
    ed_cheb_work *cw; /* per sample */
    double **hv;
    ed_cheb_params cp;
    int A, B;
    ed_reg reg;            /* with the current tau3 */
    int factor_fresh;      /* ex.fac holds the Hessian at the accepted x */
    double fwd_s, adj_s;   /* time spent since the last reset */
    unsigned char *adj_ok; /* per sample: its adjoint went into the gradient */
    ed_gpu *gpu;           /* --device gpu: states live on the device */
    ed_gpu *gpu_ex;        /* exact_chebyshev on the GPU: a double context solving to
                              cheb_tol (its own states; the fit's stay as they are) */
    int host_x_stale;      /* the device's accepted x is newer than fs->x */
    unsigned gpu_slots;    /* device checkpoint slots in use (bit s: slot s) */
} ed_fit_state;

int fs_init(ed_fit_state *fs, const ed_system *sys, const ed_fit_opts *o, const double *k0,
            const double *k_true, ed_err *err);
void fs_free(ed_fit_state *fs);

/* Exact forward of all samples at k from rest into x (Algorithm 1, line 1). */
int fs_initial_state(ed_fit_state *fs, const double *k, ed_err *err);

/* Forward of every sample at k, warm-started from the accepted state.
 * *C = inexact objective at the trial (NaN when a sample diverged). */
int fs_forward_trial(ed_fit_state *fs, const double *k, double *C, ed_err *err);
void fs_accept(ed_fit_state *fs);

/* 1/2 sum |S x - y|^2 of the accepted states over all samples (and ranks). */
double fs_misfit_total(const ed_fit_state *fs);

/* Inexact objective of the accepted state at k. */
double fs_objective(ed_fit_state *fs, const double *k);

/* Gradient at the accepted state (adjoint of the method); returns -1 on
 * error, 1 if the adjoint diverged (non-finite). */
int fs_gradient(ed_fit_state *fs, const double *k, double *g, ed_err *err);

/* Exact objective at k (exact Newton from the accepted states, or with
 * exact_chebyshev Chebyshev to cheb_tol; the accepted states are not
 * changed). Returns the misfit part in *misfit when non-NULL. */
int fs_exact_objective(ed_fit_state *fs, const double *k, double *C, double *misfit, ed_err *err);
/* The same, and with Newton as the exact solver also the exact gradient
 * (eqs. 4-7: one more solve per sample with Newton's last factor), with the
 * current tau3, into grad (nt). Returns 1 (C and misfit set, grad not) when
 * the exact solver is Chebyshev. */
int fs_exact_objective_grad(ed_fit_state *fs, const double *k, double *C, double *misfit,
                            double *grad, ed_err *err);

/* diag(J^T J) of the misfit over all samples (and ranks) at the accepted
 * states, exact at k at the start of a fit; at an inexact method's
 * --precond-refresh or --precond-refresh-stall its own (gn_precond.h). */
int fs_gn_jtj_diag(ed_fit_state *fs, const double *k, int probes, double *jtj, int *exact,
                   ed_err *err);

double fs_k_rel_err(const ed_fit_state *fs, const double *k);
double fs_residual_norm(const ed_fit_state *fs); /* sqrt(sum |Sx - y|^2) of the accepted state */

/* Copies of the accepted state, for the watchdog's checkpoint (and
 * L-BFGS's last accepted point). With --device gpu the copies stay on the
 * device, in one of its ED_GPU_CHECKPOINTS slots. */
typedef struct {
    double **x, **xprev, **lam; /* host copies (CPU runs only) */
    double *misfit;
    int J, n;
    ed_fit_state *owner; /* GPU runs: whose slot this is */
    int gpu_slot;        /* -1: none */
} ed_fit_checkpoint;

int fs_checkpoint_alloc(ed_fit_checkpoint *c, ed_fit_state *fs, ed_err *err);
void fs_checkpoint_save(ed_fit_checkpoint *c, const ed_fit_state *fs);
void fs_checkpoint_restore(const ed_fit_checkpoint *c, ed_fit_state *fs);
void fs_checkpoint_free(ed_fit_checkpoint *c);

#endif
