#include "direct_solver.h"

#include <omp.h>
#include <stdlib.h>
#include <string.h>
#include <umfpack.h>

#include "log.h"

/* OpenBLAS (libopenblas-dev) */
void openblas_set_num_threads(int num_threads);

static cholmod_sparse wrap_upper(const ed_hess_pattern *p, const double *vals)
{
    cholmod_sparse A;
    memset(&A, 0, sizeof A);
    A.nrow = A.ncol = (size_t)p->n;
    A.nzmax = (size_t)p->nnz;
    A.p = p->colptr;
    A.i = p->rowind;
    A.x = (void *)vals;
    A.stype = 1; /* upper triangle stored */
    A.itype = CHOLMOD_INT;
    A.xtype = CHOLMOD_REAL;
    A.dtype = CHOLMOD_DOUBLE;
    A.sorted = 1;
    A.packed = 1;
    return A;
}

static cholmod_common *thread_cm(ed_direct_ctx *ctx)
{
    int t = omp_get_thread_num();
    return &ctx->cm[t < ctx->nthreads ? t : 0];
}

int ed_direct_init(ed_direct_ctx *ctx, const ed_hess_pattern *p, int nthreads, ed_err *err)
{
    memset(ctx, 0, sizeof *ctx);
    ctx->pattern = p;
    /* CHOLMOD's supernodes on these meshes are small: threaded BLAS runs
     * slower than one thread (measured 71 vs 35 ms on the res-10 cube), and
     * the threads are better spent on samples in parallel. */
    openblas_set_num_threads(1);
    ctx->nthreads = nthreads > 0 ? nthreads : 1;
    ctx->cm = ed_calloc((size_t)ctx->nthreads, sizeof(cholmod_common), err);
    if (!ctx->cm)
        return -1;
    for (int t = 0; t < ctx->nthreads; t++) {
        cholmod_start(&ctx->cm[t]);
        ctx->cm[t].print = 0;
        ctx->cm[t].error_handler = NULL;
        ctx->cm[t].quick_return_if_not_posdef = 1;
    }
    double t0 = ed_now();
    /* analysis needs only the pattern; values are ignored */
    double *dummy = ed_calloc((size_t)p->nnz, sizeof(double), err);
    if (!dummy)
        return -1;
    cholmod_sparse A = wrap_upper(p, dummy);
    ctx->Lsym = cholmod_analyze(&A, &ctx->cm[0]);
    free(dummy);
    if (!ctx->Lsym || ctx->cm[0].status < CHOLMOD_OK) {
        int status = ctx->cm[0].status;
        ed_direct_free(ctx);
        return ed_errf(err, "CHOLMOD analysis failed (status %d)", status);
    }
    ctx->analyze_s = ed_now() - t0;
    ed_log(2, "cholmod: analyzed n=%d nnz(A)=%d nnz(L)=%.0f flops %.3g in %.3f s (%s)", p->n,
           p->nnz, ed_direct_factor_nnz(ctx), ctx->cm[0].fl, ctx->analyze_s,
           ctx->Lsym->is_super ? "supernodal" : "simplicial");
    return 0;
}

double ed_direct_factor_nnz(const ed_direct_ctx *ctx)
{
    return ctx->cm ? ctx->cm[0].lnz : 0;
}

static void factor_release(ed_direct_ctx *ctx, ed_direct_factor *f)
{
    cholmod_common *cm = thread_cm(ctx);
    if (f->L)
        cholmod_free_factor(&f->L, cm);
    if (f->umf_numeric)
        umfpack_di_free_numeric(&f->umf_numeric);
    if (f->umf_symbolic)
        umfpack_di_free_symbolic(&f->umf_symbolic);
    free(f->umf_p);
    free(f->umf_i);
    free(f->umf_x);
    f->umf_p = f->umf_i = NULL;
    f->umf_x = NULL;
    f->mode = 0;
}

void ed_direct_factor_free(ed_direct_ctx *ctx, ed_direct_factor *f)
{
    factor_release(ctx, f);
}

void ed_direct_free(ed_direct_ctx *ctx)
{
    if (!ctx->cm)
        return;
    if (ctx->Lsym)
        cholmod_free_factor(&ctx->Lsym, &ctx->cm[0]);
    for (int t = 0; t < ctx->nthreads; t++)
        cholmod_finish(&ctx->cm[t]);
    free(ctx->cm);
    memset(ctx, 0, sizeof *ctx);
}

/* Expands the upper triangle to a full CSC matrix for UMFPACK. */
static int expand_full(const ed_hess_pattern *p, const double *vals, ed_direct_factor *f,
                       ed_err *err)
{
    int n = p->n, nnz2 = 2 * p->nnz - n;
    int *cnt = ed_calloc((size_t)n + 1, sizeof(int), err);
    f->umf_p = ed_calloc((size_t)n + 1, sizeof(int), err);
    f->umf_i = ed_calloc((size_t)nnz2, sizeof(int), err);
    f->umf_x = ed_calloc((size_t)nnz2, sizeof(double), err);
    if (!cnt || !f->umf_p || !f->umf_i || !f->umf_x) {
        free(cnt);
        return -1;
    }
    for (int c = 0; c < n; c++)
        for (int q = p->colptr[c]; q < p->colptr[c + 1]; q++) {
            int r = p->rowind[q];
            cnt[c]++;
            if (r != c)
                cnt[r]++;
        }
    for (int c = 0; c < n; c++)
        f->umf_p[c + 1] = f->umf_p[c] + cnt[c];
    memcpy(cnt, f->umf_p, sizeof(int) * (size_t)n);
    /* column c gets rows r <= c from column c, then rows r > c from the
     * transposed entries; visiting columns in order keeps rows sorted */
    for (int c = 0; c < n; c++)
        for (int q = p->colptr[c]; q < p->colptr[c + 1]; q++) {
            int r = p->rowind[q];
            f->umf_i[cnt[c]] = r;
            f->umf_x[cnt[c]++] = vals[q];
            if (r != c) {
                f->umf_i[cnt[r]] = c;
                f->umf_x[cnt[r]++] = vals[q];
            }
        }
    free(cnt);
    return 0;
}

int ed_direct_factorize(ed_direct_ctx *ctx, ed_direct_factor *f, const double *vals, int allow_lu,
                        ed_err *err)
{
    cholmod_common *cm = thread_cm(ctx);
    double t0 = ed_now();
    if (f->mode == 2)
        factor_release(ctx, f);
    if (!f->L) {
        f->L = cholmod_copy_factor(ctx->Lsym, cm);
        if (!f->L)
            return ed_errf(err, "CHOLMOD: cannot copy the symbolic factor (status %d)", cm->status);
    }
    cholmod_sparse A = wrap_upper(ctx->pattern, vals);
    /* CHOLMOD's own OpenMP loops run slower than one thread on these
     * problems (measured 0.44 vs 0.07 s per teddy factorization on 2
     * cores). They ask for a fixed thread count, so omp_set_num_threads
     * does not hold them, and with OMP_NUM_THREADS=1 libgomp created and
     * ended their team at every call (6x slower fits, a third of the time
     * in the kernel). Inside the samples' parallel loop they are nested
     * and run on one thread (main: one active level); outside, no level
     * may be active while CHOLMOD runs. */
    int outside = omp_get_active_level() == 0, levels = omp_get_max_active_levels();
    if (outside)
        omp_set_max_active_levels(0);
    cholmod_factorize(&A, f->L, cm);
    if (outside)
        omp_set_max_active_levels(levels);
    if (cm->status == CHOLMOD_OK && f->L->minor == f->L->n) {
        f->mode = 1;
        f->factor_s = ed_now() - t0;
        return 0;
    }
    if (cm->status != CHOLMOD_NOT_POSDEF && cm->status != CHOLMOD_OK)
        return ed_errf(err, "CHOLMOD factorization failed (status %d)", cm->status);
    if (!allow_lu) {
        f->mode = 0;
        return 2;
    }
    ed_log(2, "cholmod: matrix not positive definite (pivot %d of %d); using UMFPACK LU",
           (int)f->L->minor, (int)f->L->n);
    factor_release(ctx, f);
    if (expand_full(ctx->pattern, vals, f, err))
        return -1;
    int n = ctx->pattern->n;
    int st = umfpack_di_symbolic(n, n, f->umf_p, f->umf_i, f->umf_x, &f->umf_symbolic, NULL, NULL);
    if (st == UMFPACK_OK)
        st = umfpack_di_numeric(f->umf_p, f->umf_i, f->umf_x, f->umf_symbolic, &f->umf_numeric,
                                NULL, NULL);
    if (st != UMFPACK_OK) {
        factor_release(ctx, f);
        return ed_errf(err,
                       "UMFPACK factorization failed (status %d): the stiffness matrix is "
                       "singular",
                       st);
    }
    f->mode = 2;
    f->factor_s = ed_now() - t0;
    return 1;
}

int ed_direct_solve(ed_direct_ctx *ctx, ed_direct_factor *f, const double *b, double *x,
                    ed_err *err)
{
    int n = ctx->pattern->n;
    if (f->mode == 1) {
        cholmod_common *cm = thread_cm(ctx);
        cholmod_dense B;
        memset(&B, 0, sizeof B);
        B.nrow = (size_t)n;
        B.ncol = 1;
        B.nzmax = (size_t)n;
        B.d = (size_t)n;
        B.x = (void *)b;
        B.xtype = CHOLMOD_REAL;
        B.dtype = CHOLMOD_DOUBLE;
        cholmod_dense *X = cholmod_solve(CHOLMOD_A, f->L, &B, cm);
        if (!X)
            return ed_errf(err, "CHOLMOD solve failed (status %d)", cm->status);
        memcpy(x, X->x, sizeof(double) * (size_t)n);
        cholmod_free_dense(&X, cm);
        return 0;
    }
    if (f->mode == 2) {
        double *tmp = ed_calloc((size_t)n, sizeof(double), err);
        if (!tmp)
            return -1;
        int st = umfpack_di_solve(UMFPACK_A, f->umf_p, f->umf_i, f->umf_x, tmp, b, f->umf_numeric,
                                  NULL, NULL);
        if (st != UMFPACK_OK && st != UMFPACK_WARNING_singular_matrix) {
            free(tmp);
            return ed_errf(err, "UMFPACK solve failed (status %d)", st);
        }
        memcpy(x, tmp, sizeof(double) * (size_t)n);
        free(tmp);
        return 0;
    }
    return ed_errf(err, "internal: solve without a factorization");
}
