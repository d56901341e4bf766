/* Sparse direct solves of the stiffness matrix: CHOLMOD Cholesky with the
 * symbolic analysis done once per mesh (ed_direct_ctx) and a numeric factor
 * per sample (ed_direct_factor), refactorized as x changes. A matrix that is
 * not positive definite is handed to UMFPACK (LU), and the log says so. */
#ifndef ED_DIRECT_SOLVER_H
#define ED_DIRECT_SOLVER_H

#include <cholmod.h>

#include "err.h"
#include "hess_pattern.h"

typedef struct {
    const ed_hess_pattern *pattern;
    int nthreads;
    cholmod_common *cm;   /* one per OpenMP thread */
    cholmod_factor *Lsym; /* symbolic analysis, shared template */
    double analyze_s;
} ed_direct_ctx;

typedef struct {
    cholmod_factor *L; /* numeric Cholesky, or NULL */
    void *umf_symbolic, *umf_numeric;
    int *umf_p, *umf_i; /* full (both triangles) pattern for UMFPACK */
    double *umf_x;
    int mode;        /* 0: none, 1: Cholesky, 2: LU */
    double factor_s; /* time of the last factorization */
} ed_direct_factor;

int ed_direct_init(ed_direct_ctx *ctx, const ed_hess_pattern *p, int nthreads, ed_err *err);
void ed_direct_free(ed_direct_ctx *ctx);
void ed_direct_factor_free(ed_direct_ctx *ctx, ed_direct_factor *f);

/* Factorizes the matrix with upper-triangle values vals. allow_lu: fall back
 * to UMFPACK when not positive definite. Returns 0 (Cholesky), 1 (LU used),
 * 2 (not positive definite and no LU allowed), or -1 on error. */
int ed_direct_factorize(ed_direct_ctx *ctx, ed_direct_factor *f, const double *vals, int allow_lu,
                        ed_err *err);

/* Solves A x = b with the current factor (x and b may alias). */
int ed_direct_solve(ed_direct_ctx *ctx, ed_direct_factor *f, const double *b, double *x,
                    ed_err *err);

/* Nonzeros of the factor (for memory estimates). */
double ed_direct_factor_nnz(const ed_direct_ctx *ctx);

#endif
