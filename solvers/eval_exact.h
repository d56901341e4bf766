/* The exact objective C(k) and its adjoint gradient (eqs. 4-7) over all
 * samples: exact Newton forward solves, then J_x^T a = S^T (S x - y) with
 * the forward factor, g = -J_k^T a + grad R. Samples run in parallel. */
#ifndef ED_EVAL_EXACT_H
#define ED_EVAL_EXACT_H

#include "direct_solver.h"
#include "forward_newton.h"
#include "system.h"

typedef struct {
    const ed_system *sys;
    ed_direct_ctx dctx;
    ed_direct_factor *fac; /* per sample */
    double **x;            /* per sample state, warm start for the next call */
    double **lam;          /* per sample H^-1 S^T(Sx-y) (the paper's adjoint a = -lam) */
    ed_newton_opts nopt;
    ed_forward_stats *fst;       /* per sample, from the last call */
    double *misfit;              /* per sample 1/2|Sx-y|^2 */
    double misfit_total;         /* summed over all samples (and ranks) */
    double forward_s, adjoint_s; /* wall time of the last call's parts */
    int warm;                    /* start from the stored x (1) or from rest (0) */
    int keep_factors;            /* keep each sample's factor after a call (1, default:
                                    later adjoint solves reuse it) or free it (0: one
                                    factor per thread in memory, e.g. 168 skull samples) */
    int adjoints;                /* also solve lam without a gradient (default 0) */
    int nthreads;
} ed_eval_exact;

int ed_eval_exact_init(ed_eval_exact *ev, const ed_system *sys, int nthreads, ed_err *err);
void ed_eval_exact_free(ed_eval_exact *ev);

/* Resets every sample state to the rest shape. */
void ed_eval_exact_reset(ed_eval_exact *ev);

/* C(k) and, when grad is non-NULL, its gradient (nt). */
int ed_eval_exact_run(ed_eval_exact *ev, const double *k, double *C, double *grad, ed_err *err);

#endif
