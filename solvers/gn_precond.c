#include "gn_precond.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <omp.h>

#include "splitmix.h"

int ed_precond_parse(const char *s)
{
    if (strcmp(s, "none") == 0)
        return ED_PRECOND_NONE;
    if (strcmp(s, "gn-diag") == 0)
        return ED_PRECOND_GN_DIAG;
    return -1;
}

const char *ed_precond_name(int kind)
{
    return kind == ED_PRECOND_GN_DIAG ? "gn-diag" : "none";
}

/* +1 or -1 for (seed, sample, probe, coordinate), whatever the threads */
static double rademacher(unsigned long seed, int sample, int probe, int c)
{
    unsigned long long h = ed_splitmix64(
        ed_splitmix64(ed_splitmix64((unsigned long long)seed) ^ (unsigned long long)sample) ^
        (unsigned long long)probe);
    return (ed_splitmix64(h ^ (unsigned long long)c) >> 63) ? 1.0 : -1.0;
}

/* diag(J_j^T J_j) of one sample into d (nt, overwritten) */
static int sample_jtj(const ed_system *sys, ed_direct_ctx *ctx, int j, const double *x,
                      const double *k, int probes, unsigned long seed, double *d, int *exact,
                      ed_err *err)
{
    const ed_sample *s = &sys->ds->samples[j];
    int n = sys->n, nt = sys->mesh->nt, nc = 3 * s->nmarker;
    memset(d, 0, sizeof(double) * (size_t)nt);
    if (nc == 0) {
        *exact = 1;
        return 0;
    }
    double *vals = malloc(sizeof(double) * (size_t)sys->pattern.nnz);
    double *rhs = malloc(sizeof(double) * (size_t)n), *lam = malloc(sizeof(double) * (size_t)n);
    double *col = malloc(sizeof(double) * (size_t)nt);
    ed_direct_factor f;
    memset(&f, 0, sizeof f);
    int rc = -1;
    if (!vals || !rhs || !lam || !col) {
        ed_errf(err, "out of memory");
        goto out;
    }
    ed_system_hessian(sys, j, k, x, 0, vals);
    if (ed_direct_factorize(ctx, &f, vals, 1, err) < 0)
        goto out;
    *exact = nc <= probes;
    int np = *exact ? nc : probes;
    for (int p = 0; p < np; p++) {
        memset(rhs, 0, sizeof(double) * (size_t)n);
        if (*exact) {
            rhs[3 * s->marker_v[p / 3] + p % 3] = 1; /* S^T e_p: marker p/3, axis p%3 */
        } else {
            for (int c = 0; c < nc; c++)
                rhs[3 * s->marker_v[c / 3] + c % 3] += rademacher(seed, ED_SAMPLE_ID(sys, j), p, c);
        }
        if (ed_direct_solve(ctx, &f, rhs, lam, err))
            goto out;
        /* J^T z = -E_kx^T lam; its sign does not matter here */
        memset(col, 0, sizeof(double) * (size_t)nt);
        ed_system_dgrad_dk_dot(sys, x, lam, 1, col);
        for (int t = 0; t < nt; t++)
            d[t] += col[t] * col[t];
    }
    if (!*exact)
        for (int t = 0; t < nt; t++)
            d[t] /= np;
    rc = 0;
out:
    ed_direct_factor_free(ctx, &f);
    free(vals);
    free(rhs);
    free(lam);
    free(col);
    return rc;
}

int ed_gn_jtj_diag(const ed_system *sys, ed_direct_ctx *ctx, double *const *x, const double *k,
                   int J, int probes, unsigned long seed, int nthreads, double *jtj, int *exact,
                   ed_err *err)
{
    int nt = sys->mesh->nt;
    if (probes < 1)
        return ed_errf(err, "Gauss-Newton diagonal: %d probes (need >= 1)", probes);
    /* at most one thread per CHOLMOD common object of ctx */
    int chunk = nthreads > 0 ? nthreads : 1;
    if (chunk > ctx->nthreads)
        chunk = ctx->nthreads > 0 ? ctx->nthreads : 1;
    if (chunk > J)
        chunk = J > 0 ? J : 1;
    double *d = malloc(sizeof(double) * (size_t)nt * (size_t)chunk);
    int *ex = calloc((size_t)chunk, sizeof(int));
    ed_err *errs = calloc((size_t)chunk, sizeof(ed_err));
    if (!d || !ex || !errs) {
        free(d);
        free(ex);
        free(errs);
        return ed_errf(err, "out of memory");
    }
    *exact = 1;
    int rc = 0;
    /* chunks of `chunk` samples in parallel, each into its own row, then
     * added in sample order: the sum does not depend on the threads */
    for (int j0 = 0; j0 < J && !rc; j0 += chunk) {
        int nj = J - j0 < chunk ? J - j0 : chunk, bad = 0;
#pragma omp parallel for schedule(dynamic) num_threads(chunk) reduction(+ : bad) if (nj > 1)
        for (int c = 0; c < nj; c++)
            if (sample_jtj(sys, ctx, j0 + c, x[j0 + c], k, probes, seed, d + (size_t)c * nt, &ex[c],
                           &errs[c]))
                bad++;
        for (int c = 0; c < nj; c++) {
            if (bad && errs[c].msg[0]) {
                ed_errf(err, "Gauss-Newton diagonal, sample %d: %s", ED_SAMPLE_ID(sys, j0 + c),
                        errs[c].msg);
                rc = -1;
                break;
            }
            *exact &= ex[c];
            for (int t = 0; t < nt; t++)
                jtj[t] += d[(size_t)c * nt + t];
        }
        if (bad && !rc)
            rc = ed_errf(err, "Gauss-Newton diagonal: a sample's solve failed");
    }
    free(d);
    free(ex);
    free(errs);
    return rc;
}

int ed_gn_precond_init(ed_gn_precond *P, int nt, ed_err *err)
{
    memset(P, 0, sizeof *P);
    P->nt = nt;
    P->tol = 1e-6;
    P->max_iters = 2000;
    size_t b = sizeof(double) * (size_t)nt;
    P->jtj = calloc((size_t)nt, sizeof(double));
    P->dir = malloc(b);
    P->diag = malloc(b);
    P->r = malloc(b);
    P->z = malloc(b);
    P->p = malloc(b);
    P->q = malloc(b);
    if (!P->jtj || !P->dir || !P->diag || !P->r || !P->z || !P->p || !P->q) {
        ed_gn_precond_free(P);
        return ed_errf(err, "out of memory");
    }
    return 0;
}

void ed_gn_precond_free(ed_gn_precond *P)
{
    free(P->jtj);
    free(P->dir);
    free(P->diag);
    free(P->r);
    free(P->z);
    free(P->p);
    free(P->q);
    P->jtj = P->dir = P->diag = P->r = P->z = P->p = P->q = NULL;
}

double ed_gn_precond_diag(const ed_mesh *m, const ed_reg *reg, double kmin, double kmax,
                          const double *k, const double *jtj, double *diag)
{
    ed_regularizer_hess_diag(m, reg, kmin, kmax, k, diag);
    double dmax = 0;
    for (int t = 0; t < m->nt; t++) {
        diag[t] += jtj[t];
        dmax = fmax(dmax, diag[t]);
    }
    double delta = dmax > 0 ? 1e-9 * dmax : 1.0;
    for (int t = 0; t < m->nt; t++)
        diag[t] += delta;
    return delta;
}

/* y = M v */
static void apply_m(const ed_gn_precond *P, const ed_mesh *m, const ed_reg *reg, double kmin,
                    double kmax, const double *k, double delta, const double *v, double *y)
{
    ed_regularizer_hvp(m, reg, kmin, kmax, k, v, y);
    for (int t = 0; t < P->nt; t++)
        y[t] += (P->jtj[t] + delta) * v[t];
}

static double dot(int n, const double *a, const double *b)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += a[i] * b[i];
    return s;
}

void ed_gn_precond_apply(ed_gn_precond *P, const ed_mesh *m, const ed_reg *reg, double kmin,
                         double kmax, const double *k, const double *g, double *out)
{
    int nt = P->nt;
    double *r = P->r, *z = P->z, *p = P->p, *q = P->q, *dg = P->diag;
    double delta = ed_gn_precond_diag(m, reg, kmin, kmax, k, P->jtj, dg);
    memset(out, 0, sizeof(double) * (size_t)nt);
    memcpy(r, g, sizeof(double) * (size_t)nt);
    double bn = sqrt(dot(nt, g, g));
    P->last_iters = 0;
    P->last_rel_res = 0;
    if (!(bn > 0))
        return;
    for (int t = 0; t < nt; t++)
        p[t] = z[t] = r[t] / dg[t];
    double rz = dot(nt, r, z), rn = bn;
    int it = 0;
    while (it < P->max_iters && rn > P->tol * bn) {
        apply_m(P, m, reg, kmin, kmax, k, delta, p, q);
        double a = rz / dot(nt, p, q);
        for (int t = 0; t < nt; t++) {
            out[t] += a * p[t];
            r[t] -= a * q[t];
            z[t] = r[t] / dg[t];
        }
        it++;
        rn = sqrt(dot(nt, r, r));
        double rz_new = dot(nt, r, z);
        for (int t = 0; t < nt; t++)
            p[t] = z[t] + rz_new / rz * p[t];
        rz = rz_new;
    }
    P->last_iters = it;
    P->last_rel_res = rn / bn;
    /* g . out = sum over the CG steps of a_i r_i . z_i > 0 in exact
     * arithmetic; should rounding break it, the Jacobi step D^-1 g is a
     * descent direction whatever happens */
    if (!(dot(nt, g, out) > 0)) {
        for (int t = 0; t < nt; t++)
            out[t] = g[t] / dg[t];
        P->last_iters = -1;
    }
}
