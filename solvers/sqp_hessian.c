#include "sqp_hessian.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "objective.h"
#include "tet_kernel.h"
#include "tet_kernel_d2.h"

static inline void gather(const ed_mesh *m, int t, const double *x, double *xs)
{
    for (int a = 0; a < 4; a++) {
        const double *q = x + 3 * m->tet[4 * t + a];
        xs[3 * a] = q[0];
        xs[3 * a + 1] = q[1];
        xs[3 * a + 2] = q[2];
    }
}

void ed_sqp_nlp_free(ed_sqp_nlp *p)
{
    free(p->full_src);
    free(p->jac_row);
    free(p->jac_col);
    free(p->hess_row);
    free(p->hess_col);
    free(p->kx_pos);
    free(p->hu);
    memset(p, 0, sizeof *p);
}

int ed_sqp_nlp_init(ed_sqp_nlp *p, const ed_system *sys, const ed_reg *reg, ed_err *err)
{
    memset(p, 0, sizeof *p);
    if (!sys->have_pattern)
        return ed_errf(err, "sqp: the system has no Hessian pattern");
    const ed_mesh *m = sys->mesh;
    const ed_hess_pattern *hp = &sys->pattern;
    p->sys = sys;
    p->reg = *reg;
    p->kmin = sys->ds->kmin;
    p->kmax = sys->ds->kmax;
    p->J = sys->nsamples;
    p->nv = m->nv;
    p->n3 = sys->n;
    p->nt = m->nt;
    double nx = (double)p->J * p->n3;
    double jn = (double)p->J * ((2.0 * hp->nnz - p->n3) + 12.0 * p->nt);
    double hn = (double)p->J * (hp->nnz + 12.0 * p->nt) + p->nt + m->npairs;
    if (nx + p->nt > 2e9 || jn > 2e9 || hn > 2e9)
        return ed_errf(err,
                       "sqp: the problem is too large for Ipopt's 32-bit indices (%.3g "
                       "Jacobian and %.3g Hessian nonzeros)",
                       jn, hn);
    p->nx = p->J * p->n3;
    p->nvar = p->nx + p->nt;
    p->ncon = p->nx;
    p->nnz_u = hp->nnz;
    p->nnz_full = 2 * hp->nnz - p->n3;
    p->jac_nnz = (int)jn;
    p->hess_nnz = (int)hn;
    p->full_src = ed_calloc((size_t)p->nnz_full, sizeof(int), err);
    p->jac_row = ed_calloc((size_t)p->jac_nnz, sizeof(int), err);
    p->jac_col = ed_calloc((size_t)p->jac_nnz, sizeof(int), err);
    p->hess_row = ed_calloc((size_t)p->hess_nnz, sizeof(int), err);
    p->hess_col = ed_calloc((size_t)p->hess_nnz, sizeof(int), err);
    p->kx_pos = ed_calloc(12 * (size_t)p->nt, sizeof(int), err);
    p->hu = ed_calloc((size_t)p->nnz_u, sizeof(double), err);
    if (!p->full_src || !p->jac_row || !p->jac_col || !p->hess_row || !p->hess_col || !p->kx_pos ||
        !p->hu) {
        ed_sqp_nlp_free(p);
        return -1;
    }
    /* the full symmetric stiffness pattern (local rows/cols) */
    int *fr = malloc(sizeof(int) * (size_t)p->nnz_full),
        *fc = malloc(sizeof(int) * (size_t)p->nnz_full);
    if (!fr || !fc) {
        free(fr);
        free(fc);
        ed_sqp_nlp_free(p);
        return ed_errf(err, "out of memory");
    }
    int e = 0;
    for (int c = 0; c < p->n3; c++)
        for (int q = hp->colptr[c]; q < hp->colptr[c + 1]; q++) {
            int r = hp->rowind[q];
            fr[e] = r;
            fc[e] = c;
            p->full_src[e++] = q;
            if (r != c) {
                fr[e] = c;
                fc[e] = r;
                p->full_src[e++] = q;
            }
        }
    for (int t = 0; t < p->nt; t++)
        for (int a = 0; a < 4; a++)
            for (int i = 0; i < 3; i++)
                p->kx_pos[12 * t + 3 * a + i] = 3 * m->tet[4 * t + a] + i;
    /* Jacobian: per sample, stiffness then the k columns */
    size_t q = 0;
    for (int j = 0; j < p->J; j++) {
        int off = j * p->n3;
        for (int f = 0; f < p->nnz_full; f++, q++) {
            p->jac_row[q] = off + fr[f];
            p->jac_col[q] = off + fc[f];
        }
        for (int t = 0; t < p->nt; t++)
            for (int l = 0; l < 12; l++, q++) {
                p->jac_row[q] = off + p->kx_pos[12 * t + l];
                p->jac_col[q] = p->nx + t;
            }
    }
    /* Hessian (lower): per sample, the upper pattern transposed, then k-x */
    q = 0;
    for (int j = 0; j < p->J; j++) {
        int off = j * p->n3;
        for (int c = 0; c < p->n3; c++)
            for (int u = hp->colptr[c]; u < hp->colptr[c + 1]; u++, q++) {
                p->hess_row[q] = off + c;
                p->hess_col[q] = off + hp->rowind[u];
            }
        for (int t = 0; t < p->nt; t++)
            for (int l = 0; l < 12; l++, q++) {
                p->hess_row[q] = p->nx + t;
                p->hess_col[q] = off + p->kx_pos[12 * t + l];
            }
    }
    for (int t = 0; t < p->nt; t++, q++) {
        p->hess_row[q] = p->nx + t;
        p->hess_col[q] = p->nx + t;
    }
    for (int r = 0; r < m->npairs; r++, q++) {
        int a = m->pairs[2 * r], b = m->pairs[2 * r + 1];
        p->hess_row[q] = p->nx + (a > b ? a : b);
        p->hess_col[q] = p->nx + (a > b ? b : a);
    }
    free(fr);
    free(fc);
    return 0;
}

double ed_sqp_objective(const ed_sqp_nlp *p, const double *z, double *grad)
{
    const ed_system *sys = p->sys;
    const double *k = z + p->nx;
    double C = 0;
    for (int j = 0; j < p->J; j++)
        C += ed_misfit(&sys->ds->samples[j], p->nv, z + (size_t)j * p->n3,
                       grad ? grad + (size_t)j * p->n3 : NULL);
    if (grad)
        memset(grad + p->nx, 0, sizeof(double) * (size_t)p->nt);
    C += ed_regularizer(sys->mesh, &p->reg, p->kmin, p->kmax, k, grad ? grad + p->nx : NULL);
    return C;
}

int ed_sqp_constraints(const ed_sqp_nlp *p, const double *z, double *g)
{
    const double *k = z + p->nx;
    for (int j = 0; j < p->J; j++) {
        double E = ed_system_energy(p->sys, j, k, z + (size_t)j * p->n3, g + (size_t)j * p->n3);
        if (!isfinite(E))
            return -1;
    }
    return 0;
}

void ed_sqp_jacobian(ed_sqp_nlp *p, const double *z, double *vals)
{
    const ed_system *sys = p->sys;
    const ed_mesh *m = sys->mesh;
    const ed_material *mat = &sys->ds->mat;
    const double *k = z + p->nx;
    size_t per = (size_t)p->nnz_full + 12 * (size_t)p->nt;
    for (int j = 0; j < p->J; j++) {
        const double *x = z + (size_t)j * p->n3;
        double *v = vals + per * (size_t)j;
        ed_system_hessian(sys, j, k, x, 0, p->hu);
        for (int f = 0; f < p->nnz_full; f++)
            v[f] = p->hu[p->full_src[f]];
        double *vk = v + p->nnz_full;
#pragma omp parallel for schedule(static)
        for (int t = 0; t < p->nt; t++) {
            double xs[12];
            gather(m, t, x, xs);
            /* d(grad E)/dk_t: the gradient of vol_t sum_i dir_i phi_i */
            ed_k_energy_grad(mat->dir, m->Bm + 9 * t, m->vol[t], xs, vk + 12 * (size_t)t);
        }
    }
}

void ed_sqp_hessian(ed_sqp_nlp *p, const double *z, double sigma, const double *lambda,
                    double *vals)
{
    const ed_system *sys = p->sys;
    const ed_mesh *m = sys->mesh;
    const ed_material *mat = &sys->ds->mat;
    const ed_hess_pattern *hp = &sys->pattern;
    const double *k = z + p->nx;
    size_t per = (size_t)p->nnz_u + 12 * (size_t)p->nt;
    for (int j = 0; j < p->J; j++) {
        const double *x = z + (size_t)j * p->n3, *lam = lambda + (size_t)j * p->n3;
        double *v = vals + per * (size_t)j, *vk = v + p->nnz_u;
        memset(v, 0, sizeof(double) * (size_t)p->nnz_u);
#pragma omp parallel for schedule(static)
        for (int t = 0; t < p->nt; t++) {
            double xs[12], ls[12], H[144], c[3];
            gather(m, t, x, xs);
            gather(m, t, lam, ls);
            ed_coef(mat, k[t], c);
            /* x-x: D^3 (vol Psi_t)[., ., lambda] */
            ed_k_hessian_lam(c, m->Bm + 9 * t, m->vol[t], xs, ls, H);
            const int *map = hp->tetmap + 144 * (size_t)t;
            for (int e = 0; e < 144; e++)
                if (map[e] >= 0) {
#pragma omp atomic
                    v[map[e]] += H[e];
                }
            /* k-x: d/dx (lambda . d(grad E)/dk_t) = H_dir,t(x) lambda */
            ed_k_hvp(mat->dir, m->Bm + 9 * t, m->vol[t], xs, ls, vk + 12 * (size_t)t);
        }
        /* sigma S^T S: one per marker coordinate */
        const ed_sample *s = &sys->ds->samples[j];
        for (int qm = 0; qm < s->nmarker; qm++)
            for (int i = 0; i < 3; i++)
                v[hp->diag[3 * s->marker_v[qm] + i]] += sigma;
    }
    /* k-k: sigma * Hessian of R */
    double *kd = vals + per * (size_t)p->J, *kp = kd + p->nt;
    for (int t = 0; t < p->nt; t++) {
        double h = 2 * p->reg.tau1;
        if (k[t] < p->kmin || k[t] > p->kmax)
            h += 2 * p->reg.tau2;
        kd[t] = sigma * h;
    }
    for (int r = 0; r < m->npairs; r++) {
        int a = m->pairs[2 * r], b = m->pairs[2 * r + 1];
        double w = 0.5 * (m->vol[a] + m->vol[b]), h = 2 * p->reg.tau3 * w;
        kd[a] += sigma * h;
        kd[b] += sigma * h;
        kp[r] = -sigma * h;
    }
}

double ed_sqp_fill_guess(const ed_sqp_nlp *p)
{
    double N = (double)p->nvar + p->ncon, f = 2 * cbrt(N);
    return f > 30 ? f : 30;
}

double ed_sqp_memory_estimate(const ed_sqp_nlp *p, int limited_memory, double fill)
{
    double N = (double)p->nvar + p->ncon;
    if (!(fill > 0))
        fill = ed_sqp_fill_guess(p);
    double hn = limited_memory ? (double)p->nvar : (double)p->hess_nnz;
    double jn = (double)p->jac_nnz;
    double trip = 3.0 * (jn + hn) * (8 + 4 + 4);
    double kkt_nnz = jn + hn + N;
    double kkt = kkt_nnz * (8 + 4 + 4);
    double lu = fill * kkt_nnz * (8 + 4);
    double vec = 40.0 * N * 8;
    return trip + kkt + lu + vec;
}
