#include "system.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "tet_kernel.h"

/* Buffers for the per-tet contributions, one per call in progress: calls
 * may run concurrently (samples on different threads), so each takes a free
 * buffer from this list and gives it back when done. */
typedef struct scratch_buf {
    struct scratch_buf *next;
    double *buf;
    size_t cap; /* doubles */
    int busy;
} scratch_buf;

struct ed_system_scratch {
    scratch_buf *head;
};

static void scratch_give(const ed_system *sys, scratch_buf *b)
{
    (void)sys;
    if (!b)
        return;
#pragma omp critical(ed_system_scratch)
    b->busy = 0;
}

/* A buffer of at least n doubles, or NULL (out of memory: the caller then
 * runs its tet loop serially, with the same result). */
static scratch_buf *scratch_take(const ed_system *sys, size_t n)
{
    ed_system_scratch *sc = sys->scratch;
    scratch_buf *b = NULL;
    if (!sc)
        return NULL;
#pragma omp critical(ed_system_scratch)
    {
        for (b = sc->head; b && b->busy; b = b->next)
            ;
        if (!b) {
            b = calloc(1, sizeof *b);
            if (b) {
                b->next = sc->head;
                sc->head = b;
            }
        }
        if (b)
            b->busy = 1;
    }
    if (b && b->cap < n) {
        free(b->buf);
        b->buf = malloc(sizeof(double) * n);
        b->cap = b->buf ? n : 0;
    }
    if (b && !b->buf) {
        scratch_give(sys, b);
        b = NULL;
    }
    return b;
}

static void scratch_free(ed_system_scratch *sc)
{
    if (!sc)
        return;
    for (scratch_buf *b = sc->head, *nx; b; b = nx) {
        nx = b->next;
        free(b->buf);
        free(b);
    }
    free(sc);
}

/* vertex -> (tet, corner) CSR, each vertex's entries by increasing tet */
static int build_vertex_map(ed_system *sys, ed_err *err)
{
    const ed_mesh *m = sys->mesh;
    sys->vt_ptr = ed_calloc((size_t)m->nv + 1, sizeof(int), err);
    sys->vt_idx = ed_calloc((size_t)4 * (size_t)m->nt + 1, sizeof(int), err);
    if (!sys->vt_ptr || !sys->vt_idx)
        return -1;
    int *ptr = sys->vt_ptr;
    for (int i = 0; i < 4 * m->nt; i++)
        ptr[m->tet[i] + 1]++;
    for (int v = 0; v < m->nv; v++)
        ptr[v + 1] += ptr[v];
    int *fill = ed_calloc((size_t)m->nv + 1, sizeof(int), err);
    if (!fill)
        return -1;
    memcpy(fill, ptr, sizeof(int) * (size_t)m->nv);
    for (int i = 0; i < 4 * m->nt; i++)
        sys->vt_idx[fill[m->tet[i]]++] = i;
    free(fill);
    return 0;
}

/* Hessian entry -> packed per-tet values CSR, each entry's by increasing tet */
static int build_entry_map(ed_system *sys, ed_err *err)
{
    const ed_mesh *m = sys->mesh;
    const ed_hess_pattern *p = &sys->pattern;
    sys->hz_off = ed_calloc((size_t)m->nt + 1, sizeof(int), err);
    sys->hz_ptr = ed_calloc((size_t)p->nnz + 1, sizeof(int), err);
    if (!sys->hz_off || !sys->hz_ptr)
        return -1;
    for (int t = 0; t < m->nt; t++) {
        const int *map = p->tetmap + 144 * (size_t)t;
        int c = 0;
        for (int e = 0; e < 144; e++)
            if (map[e] >= 0) {
                c++;
                sys->hz_ptr[map[e] + 1]++;
            }
        sys->hz_off[t + 1] = sys->hz_off[t] + c;
    }
    for (int q = 0; q < p->nnz; q++)
        sys->hz_ptr[q + 1] += sys->hz_ptr[q];
    sys->hz_idx = ed_calloc((size_t)sys->hz_off[m->nt] + 1, sizeof(int), err);
    int *fill = ed_calloc((size_t)p->nnz + 1, sizeof(int), err);
    if (!sys->hz_idx || !fill) {
        free(fill);
        return -1;
    }
    memcpy(fill, sys->hz_ptr, sizeof(int) * (size_t)p->nnz);
    for (int t = 0; t < m->nt; t++) {
        const int *map = p->tetmap + 144 * (size_t)t;
        int c = sys->hz_off[t];
        for (int e = 0; e < 144; e++)
            if (map[e] >= 0)
                sys->hz_idx[fill[map[e]]++] = c++;
    }
    free(fill);
    return 0;
}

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
    if (build_vertex_map(sys, err))
        goto fail;
    if (build_pattern) {
        if (ed_hess_pattern_build(&ds->mesh, &sys->pattern, err))
            goto fail;
        sys->have_pattern = 1;
        if (build_entry_map(sys, err))
            goto fail;
    }
    sys->scratch = ed_calloc(1, sizeof *sys->scratch, err);
    if (!sys->scratch)
        goto fail;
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
    free(sys->vt_ptr);
    free(sys->vt_idx);
    free(sys->hz_off);
    free(sys->hz_ptr);
    free(sys->hz_idx);
    scratch_free(sys->scratch);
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

static inline void scatter_add(const ed_mesh *m, int t, const double *o, double *out)
{
    for (int a = 0; a < 4; a++)
        for (int i = 0; i < 3; i++)
            out[3 * m->tet[4 * t + a] + i] += o[3 * a + i];
}

/* out[v] = sum of contrib[4 t + a] (3 each) over v's (t, a), by increasing t:
 * the same additions in the same order as scatter_add over t = 0, 1, ... */
static void gather_sum(const ed_system *sys, const double *contrib, double *out)
{
    const int nv = sys->mesh->nv;
    const int *ptr = sys->vt_ptr, *idx = sys->vt_idx;
#pragma omp parallel for schedule(static)
    for (int v = 0; v < nv; v++) {
        double s0 = 0, s1 = 0, s2 = 0;
        for (int p = ptr[v]; p < ptr[v + 1]; p++) {
            const double *c = contrib + 3 * (size_t)idx[p];
            s0 += c[0];
            s1 += c[1];
            s2 += c[2];
        }
        out[3 * v] = s0;
        out[3 * v + 1] = s1;
        out[3 * v + 2] = s2;
    }
}

double ed_system_energy(const ed_system *sys, int j, const double *k, const double *x, double *grad)
{
    const ed_mesh *m = sys->mesh;
    const ed_material *mat = &sys->ds->mat;
    const ed_sample *s = &sys->ds->samples[j];
    const double *fe = sys->fext[j];
    const size_t nt = (size_t)m->nt;
    /* per tet: 12 gradient entries (if grad), then the energies */
    scratch_buf *sb = scratch_take(sys, grad ? 13 * nt : nt);
    double *contrib = sb ? sb->buf : NULL, *etet = sb ? sb->buf + (grad ? 12 * nt : 0) : NULL;
    double E = 0;
    int bad = 0;
    if (grad && !sb)
        memset(grad, 0, sizeof(double) * (size_t)sys->n);
    if (sb) {
#pragma omp parallel for schedule(static)
        for (int t = 0; t < m->nt; t++) {
            double xs[12], g[12], c[3];
            gather(m, t, x, xs);
            ed_coef(mat, k[t], c);
            etet[t] = ed_k_energy_grad(c, m->Bm + 9 * t, m->vol[t], xs,
                                       grad ? contrib + 12 * (size_t)t : g);
        }
        for (int t = 0; t < m->nt; t++) {
            if (!isfinite(etet[t])) {
                bad = 1;
                break;
            }
            E += etet[t];
        }
        if (grad && !bad)
            gather_sum(sys, contrib, grad);
        else if (grad)
            memset(grad, 0, sizeof(double) * (size_t)sys->n);
        scratch_give(sys, sb);
    } else {
        for (int t = 0; t < m->nt && !bad; t++) {
            double xs[12], g[12], c[3];
            gather(m, t, x, xs);
            ed_coef(mat, k[t], c);
            double e = ed_k_energy_grad(c, m->Bm + 9 * t, m->vol[t], xs, g);
            if (!isfinite(e))
                bad = 1;
            E += e;
            if (grad)
                scatter_add(m, t, g, grad);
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
    scratch_buf *sb = scratch_take(sys, (size_t)sys->hz_off[m->nt]);
    double *hz = sb ? sb->buf : NULL;
    if (!hz)
        memset(vals, 0, sizeof(double) * (size_t)p->nnz);
#pragma omp parallel for schedule(static) if (hz)
    for (int t = 0; t < m->nt; t++) {
        double xs[12], H[144], c[3];
        gather(m, t, x, xs);
        ed_coef(mat, k[t], c);
        ed_k_hessian(c, m->Bm + 9 * t, m->vol[t], xs, project, H);
        const int *map = p->tetmap + 144 * (size_t)t;
        if (hz) {
            double *o = hz + sys->hz_off[t];
            for (int e = 0; e < 144; e++)
                if (map[e] >= 0)
                    *o++ = H[e];
        } else {
            for (int e = 0; e < 144; e++)
                if (map[e] >= 0)
                    vals[map[e]] += H[e];
        }
    }
    if (hz) {
        const int *ptr = sys->hz_ptr, *idx = sys->hz_idx;
#pragma omp parallel for schedule(static)
        for (int q = 0; q < p->nnz; q++) {
            double sum = 0;
            for (int r = ptr[q]; r < ptr[q + 1]; r++)
                sum += hz[idx[r]];
            vals[q] = sum;
        }
        scratch_give(sys, sb);
    }
    for (int q = 0; q < s->nspring; q++)
        for (int i = 0; i < 3; i++)
            vals[p->diag[3 * s->spring_v[q] + i]] += s->stiffness[q];
}

/* One tet's H_t v from its cached vol dP/dF: dF = dDs Bm, dP = A dF, and
 * the stress scatter with unit volume (A carries it). */
static void tet_hvp_cached(const double *At, const double *Bm, const double *vs, double *o)
{
    double dF[9], dP[9];
    ed_k_ddeformation(vs, Bm, dF);
    for (int r = 0; r < 9; r++) {
        const double *a = At + 9 * r;
        dP[r] = a[0] * dF[0] + a[1] * dF[1] + a[2] * dF[2] + a[3] * dF[3] + a[4] * dF[4] +
                a[5] * dF[5] + a[6] * dF[6] + a[7] * dF[7] + a[8] * dF[8];
    }
    ed_k_scatter_stress(dP, Bm, 1.0, o);
}

void ed_system_hvp_cached(const ed_system *sys, int j, const double *A, const double *k,
                          const double *x, const double *v, double *out)
{
    const ed_mesh *m = sys->mesh;
    const ed_material *mat = &sys->ds->mat;
    const ed_sample *s = &sys->ds->samples[j];
    scratch_buf *sb = scratch_take(sys, 12 * (size_t)m->nt);
    double *contrib = sb ? sb->buf : NULL;
    if (!contrib)
        memset(out, 0, sizeof(double) * (size_t)sys->n);
#pragma omp parallel for schedule(static) if (contrib)
    for (int t = 0; t < m->nt; t++) {
        double xs[12], vs[12], o[12], c[3];
        double *ot = contrib ? contrib + 12 * (size_t)t : o;
        gather(m, t, v, vs);
        if (A) {
            tet_hvp_cached(A + 81 * (size_t)t, m->Bm + 9 * t, vs, ot);
        } else {
            gather(m, t, x, xs);
            ed_coef(mat, k[t], c);
            ed_k_hvp(c, m->Bm + 9 * t, m->vol[t], xs, vs, ot);
        }
        if (!contrib)
            scatter_add(m, t, o, out);
    }
    if (contrib) {
        gather_sum(sys, contrib, out);
        scratch_give(sys, sb);
    }
    for (int q = 0; q < s->nspring; q++)
        for (int i = 0; i < 3; i++)
            out[3 * s->spring_v[q] + i] += s->stiffness[q] * v[3 * s->spring_v[q] + i];
}

void ed_system_hvp(const ed_system *sys, int j, const double *k, const double *x, const double *v,
                   double *out)
{
    ed_system_hvp_cached(sys, j, NULL, k, x, v, out);
}

void ed_system_stress_jacobians(const ed_system *sys, const double *k, const double *x, double *A)
{
    const ed_mesh *m = sys->mesh;
    const ed_material *mat = &sys->ds->mat;
#pragma omp parallel for schedule(static)
    for (int t = 0; t < m->nt; t++) {
        double xs[12], F[9], c[3], *At = A + 81 * (size_t)t;
        gather(m, t, x, xs);
        ed_coef(mat, k[t], c);
        ed_k_deformation(xs, m->Bm + 9 * t, F);
        ed_k_stress_jacobian(c, F, At);
        for (int e = 0; e < 81; e++)
            At[e] *= m->vol[t];
    }
}

void ed_system_diag_blocks(const ed_system *sys, int j, const double *k, const double *x, double *D)
{
    const ed_mesh *m = sys->mesh;
    const ed_material *mat = &sys->ds->mat;
    const ed_sample *s = &sys->ds->samples[j];
    /* per tet the four corner blocks, then each vertex's sum by increasing
     * t (as the serial loop adds them), so that D does not depend on the
     * thread count */
    scratch_buf *sb = scratch_take(sys, 36 * (size_t)m->nt);
    double *contrib = sb ? sb->buf : NULL;
    memset(D, 0, sizeof(double) * 9 * (size_t)m->nv);
#pragma omp parallel for schedule(static) if (contrib)
    for (int t = 0; t < m->nt; t++) {
        double xs[12], Dt[36], c[3];
        gather(m, t, x, xs);
        ed_coef(mat, k[t], c);
        ed_k_hessian_diag_blocks(c, m->Bm + 9 * t, m->vol[t], xs, 0,
                                 contrib ? contrib + 36 * (size_t)t : Dt);
        if (!contrib)
            for (int a = 0; a < 4; a++)
                for (int e = 0; e < 9; e++)
                    D[9 * m->tet[4 * t + a] + e] += Dt[9 * a + e];
    }
    if (contrib) {
        const int *ptr = sys->vt_ptr, *idx = sys->vt_idx;
#pragma omp parallel for schedule(static)
        for (int v = 0; v < m->nv; v++) {
            double *B = D + 9 * (size_t)v;
            for (int p = ptr[v]; p < ptr[v + 1]; p++) {
                const double *c = contrib + 9 * (size_t)idx[p];
                for (int e = 0; e < 9; e++)
                    B[e] += c[e];
            }
        }
        scratch_give(sys, sb);
    }
    for (int q = 0; q < s->nspring; q++)
        for (int i = 0; i < 3; i++)
            D[9 * s->spring_v[q] + 4 * i] += s->stiffness[q];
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

void ed_system_dgrad_dk_sum(const ed_system *sys, int J, double *const *x, double *const *lam,
                            const unsigned char *use, double *g)
{
    memset(g, 0, sizeof(double) * (size_t)sys->mesh->nt);
    for (int j = 0; j < J; j++)
        if (!use || use[j])
            ed_system_dgrad_dk_dot(sys, x[j], lam[j], -1.0, g);
}

double ed_system_rel_residual(const ed_system *sys, int j, const double *grad)
{
    double s = 0;
    for (int i = 0; i < sys->n; i++)
        s += grad[i] * grad[i];
    return sqrt(s) / sys->fext_norm[j];
}
