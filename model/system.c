#include "system.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "tet_kernel.h"

int ed_system_init(ed_system *sys, const ed_dataset *ds, int build_pattern, ed_err *err)
{
    memset(sys, 0, sizeof *sys);
    sys->ds = ds;
    sys->mesh = &ds->mesh;
    sys->nsamples = ds->nsamples;
    sys->n = 3 * ds->mesh.nv;
    sys->sample_stride = 1;
    sys->fext = ed_calloc((size_t)ds->nsamples, sizeof(double *), err);
    sys->fext_norm = ed_calloc((size_t)ds->nsamples, sizeof(double), err);
    if (!sys->fext || !sys->fext_norm)
        goto fail;
    for (int j = 0; j < ds->nsamples; j++) {
        double *f = sys->fext[j] = ed_calloc((size_t)sys->n, sizeof(double), err);
        if (!f)
            goto fail;
        const ed_sample *s = &ds->samples[j];
        for (int v = 0; v < ds->mesh.nv; v++)
            for (int i = 0; i < 3; i++)
                f[3 * v + i] = ds->density * ds->gravity[i] * ds->mesh.vmass[v];
        for (int q = 0; q < s->nforce; q++)
            for (int i = 0; i < 3; i++)
                f[3 * s->force_v[q] + i] += s->force[3 * q + i];
        double nn = 0;
        for (int i = 0; i < sys->n; i++)
            nn += f[i] * f[i];
        sys->fext_norm[j] = sqrt(nn);
        if (!(sys->fext_norm[j] > 0)) {
            ed_errf(err, "%s: sample %d has no external force (nothing deforms it)", ds->dir, j);
            goto fail;
        }
    }
    if (build_pattern) {
        if (ed_hess_pattern_build(&ds->mesh, &sys->pattern, err))
            goto fail;
        sys->have_pattern = 1;
    }
    return 0;
fail:
    ed_system_free(sys);
    return -1;
}

void ed_system_free(ed_system *sys)
{
    if (sys->fext)
        for (int j = 0; j < sys->nsamples; j++)
            free(sys->fext[j]);
    free(sys->fext);
    free(sys->fext_norm);
    if (sys->have_pattern)
        ed_hess_pattern_free(&sys->pattern);
    memset(sys, 0, sizeof *sys);
}

static inline void gather(const ed_mesh *m, int t, const double *x, double *xs)
{
    for (int a = 0; a < 4; a++) {
        const double *p = x + 3 * m->tet[4 * t + a];
        xs[3 * a] = p[0];
        xs[3 * a + 1] = p[1];
        xs[3 * a + 2] = p[2];
    }
}

double ed_system_energy(const ed_system *sys, int j, const double *k, const double *x, double *grad)
{
    const ed_mesh *m = sys->mesh;
    const ed_material *mat = &sys->ds->mat;
    const ed_sample *s = &sys->ds->samples[j];
    const double *fe = sys->fext[j];
    double E = 0;
    int bad = 0;
    if (grad)
        memset(grad, 0, sizeof(double) * (size_t)sys->n);
#pragma omp parallel for reduction(+ : E) reduction(| : bad) schedule(static)
    for (int t = 0; t < m->nt; t++) {
        double xs[12], g[12], c[3];
        gather(m, t, x, xs);
        ed_coef(mat, k[t], c);
        double e = ed_k_energy_grad(c, m->Bm + 9 * t, m->vol[t], xs, g);
        if (!isfinite(e)) {
            bad |= 1;
            continue;
        }
        E += e;
        if (grad)
            for (int a = 0; a < 4; a++)
                for (int i = 0; i < 3; i++) {
#pragma omp atomic
                    grad[3 * m->tet[4 * t + a] + i] += g[3 * a + i];
                }
    }
    if (bad)
        return INFINITY;
    for (int q = 0; q < s->nspring; q++) {
        int v = s->spring_v[q];
        for (int i = 0; i < 3; i++) {
            double d = x[3 * v + i] - s->anchor[3 * q + i];
            E += 0.5 * s->stiffness[q] * d * d;
            if (grad)
                grad[3 * v + i] += s->stiffness[q] * d;
        }
    }
    double w = 0;
    for (int i = 0; i < sys->n; i++)
        w += fe[i] * x[i];
    E -= w;
    if (grad)
        for (int i = 0; i < sys->n; i++)
            grad[i] -= fe[i];
    return E;
}

void ed_system_hessian(const ed_system *sys, int j, const double *k, const double *x, int project,
                       double *vals)
{
    const ed_mesh *m = sys->mesh;
    const ed_material *mat = &sys->ds->mat;
    const ed_sample *s = &sys->ds->samples[j];
    const ed_hess_pattern *p = &sys->pattern;
    memset(vals, 0, sizeof(double) * (size_t)p->nnz);
#pragma omp parallel for schedule(static)
    for (int t = 0; t < m->nt; t++) {
        double xs[12], H[144], c[3];
        gather(m, t, x, xs);
        ed_coef(mat, k[t], c);
        ed_k_hessian(c, m->Bm + 9 * t, m->vol[t], xs, project, H);
        const int *map = p->tetmap + 144 * t;
        for (int e = 0; e < 144; e++)
            if (map[e] >= 0) {
#pragma omp atomic
                vals[map[e]] += H[e];
            }
    }
    for (int q = 0; q < s->nspring; q++)
        for (int i = 0; i < 3; i++)
            vals[p->diag[3 * s->spring_v[q] + i]] += s->stiffness[q];
}

void ed_system_hvp(const ed_system *sys, int j, const double *k, const double *x, const double *v,
                   double *out)
{
    const ed_mesh *m = sys->mesh;
    const ed_material *mat = &sys->ds->mat;
    const ed_sample *s = &sys->ds->samples[j];
    memset(out, 0, sizeof(double) * (size_t)sys->n);
#pragma omp parallel for schedule(static)
    for (int t = 0; t < m->nt; t++) {
        double xs[12], vs[12], o[12], c[3];
        gather(m, t, x, xs);
        gather(m, t, v, vs);
        ed_coef(mat, k[t], c);
        ed_k_hvp(c, m->Bm + 9 * t, m->vol[t], xs, vs, o);
        for (int a = 0; a < 4; a++)
            for (int i = 0; i < 3; i++) {
#pragma omp atomic
                out[3 * m->tet[4 * t + a] + i] += o[3 * a + i];
            }
    }
    for (int q = 0; q < s->nspring; q++)
        for (int i = 0; i < 3; i++)
            out[3 * s->spring_v[q] + i] += s->stiffness[q] * v[3 * s->spring_v[q] + i];
}

void ed_system_dgrad_dk_dot(const ed_system *sys, const double *x, const double *lam, double w,
                            double *gk)
{
    const ed_mesh *m = sys->mesh;
    const ed_material *mat = &sys->ds->mat;
#pragma omp parallel for schedule(static)
    for (int t = 0; t < m->nt; t++) {
        double xs[12], g[12];
        gather(m, t, x, xs);
        /* d grad / dk_t is the gradient of vol * sum_i dir_i phi_i */
        ed_k_energy_grad(mat->dir, m->Bm + 9 * t, m->vol[t], xs, g);
        double s = 0;
        for (int a = 0; a < 4; a++)
            for (int i = 0; i < 3; i++)
                s += g[3 * a + i] * lam[3 * m->tet[4 * t + a] + i];
        gk[t] += w * s;
    }
}

double ed_system_rel_residual(const ed_system *sys, int j, const double *grad)
{
    double s = 0;
    for (int i = 0; i < sys->n; i++)
        s += grad[i] * grad[i];
    return sqrt(s) / sys->fext_norm[j];
}
