/* Deterministic assembly (model/system.c): the energy, force (gradient),
 * Hessian-vector product and Hessian values of a deformed cube are bitwise
 * the same with 1, 2 and 3 OpenMP threads, also when several samples are
 * assembled concurrently, and bitwise equal to a serial loop over the tets
 * written here from the per-tet kernels. The product from cached stress
 * Jacobians (the Chebyshev adjoint's) is bitwise the same on 1, 2 and 3
 * threads and equals the matrix-free one to rounding. */
#include <omp.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "problems.h"
#include "system.h"
#include "tet_kernel.h"

typedef struct {
    double E;
    double *g, *hv, *h; /* n, n, nnz */
} result;

static void result_alloc(result *r, int n, int nnz)
{
    r->g = malloc(sizeof(double) * (size_t)n);
    r->hv = malloc(sizeof(double) * (size_t)n);
    r->h = malloc(sizeof(double) * (size_t)nnz);
}

static void result_free(result *r)
{
    free(r->g);
    free(r->hv);
    free(r->h);
}

static void assemble(const ed_system *sys, int j, const double *k, const double *x, const double *v,
                     result *r)
{
    r->E = ed_system_energy(sys, j, k, x, r->g);
    ed_system_hvp(sys, j, k, x, v, r->hv);
    ed_system_hessian(sys, j, k, x, 0, r->h);
}

/* The serial reference: tets in order, then springs, then the external force. */
static void reference(const ed_system *sys, int j, const double *k, const double *x,
                      const double *v, result *r)
{
    const ed_mesh *m = sys->mesh;
    const ed_sample *s = &sys->ds->samples[j];
    const ed_hess_pattern *p = &sys->pattern;
    memset(r->g, 0, sizeof(double) * (size_t)sys->n);
    memset(r->hv, 0, sizeof(double) * (size_t)sys->n);
    memset(r->h, 0, sizeof(double) * (size_t)p->nnz);
    double E = 0;
    for (int t = 0; t < m->nt; t++) {
        double xs[12], vs[12], g[12], o[12], H[144], c[3];
        for (int a = 0; a < 4; a++)
            for (int i = 0; i < 3; i++) {
                xs[3 * a + i] = x[3 * m->tet[4 * t + a] + i];
                vs[3 * a + i] = v[3 * m->tet[4 * t + a] + i];
            }
        ed_coef(&sys->ds->mat, k[t], c);
        E += ed_k_energy_grad(c, m->Bm + 9 * t, m->vol[t], xs, g);
        ed_k_hvp(c, m->Bm + 9 * t, m->vol[t], xs, vs, o);
        ed_k_hessian(c, m->Bm + 9 * t, m->vol[t], xs, 0, H);
        for (int a = 0; a < 4; a++)
            for (int i = 0; i < 3; i++) {
                r->g[3 * m->tet[4 * t + a] + i] += g[3 * a + i];
                r->hv[3 * m->tet[4 * t + a] + i] += o[3 * a + i];
            }
        for (int e = 0; e < 144; e++)
            if (p->tetmap[144 * t + e] >= 0)
                r->h[p->tetmap[144 * t + e]] += H[e];
    }
    for (int q = 0; q < s->nspring; q++) {
        int w = s->spring_v[q];
        for (int i = 0; i < 3; i++) {
            double d = x[3 * w + i] - s->anchor[3 * q + i];
            E += 0.5 * s->stiffness[q] * d * d;
            r->g[3 * w + i] += s->stiffness[q] * d;
            r->hv[3 * w + i] += s->stiffness[q] * v[3 * w + i];
            r->h[p->diag[3 * w + i]] += s->stiffness[q];
        }
    }
    double work = 0;
    for (int i = 0; i < sys->n; i++)
        work += sys->fext[j][i] * x[i];
    r->E = E - work;
    for (int i = 0; i < sys->n; i++)
        r->g[i] -= sys->fext[j][i];
}

static int same(const result *a, const result *b, int n, int nnz)
{
    return memcmp(&a->E, &b->E, sizeof(double)) == 0 &&
           memcmp(a->g, b->g, sizeof(double) * (size_t)n) == 0 &&
           memcmp(a->hv, b->hv, sizeof(double) * (size_t)n) == 0 &&
           memcmp(a->h, b->h, sizeof(double) * (size_t)nnz) == 0;
}

/* Largest |a - b| / max|b| over the three vectors, for the failure message. */
static double worst_rel(const result *a, const result *b, int n, int nnz)
{
    double w = fabs(a->E - b->E) / fmax(fabs(b->E), 1e-300);
    const double *pa[3] = {a->g, a->hv, a->h}, *pb[3] = {b->g, b->hv, b->h};
    int len[3] = {n, n, nnz};
    for (int q = 0; q < 3; q++) {
        double d = 0, s = 0;
        for (int i = 0; i < len[q]; i++) {
            d = fmax(d, fabs(pa[q][i] - pb[q][i]));
            s = fmax(s, fabs(pb[q][i]));
        }
        w = fmax(w, d / fmax(s, 1e-300));
    }
    return w;
}

int main(void)
{
    ed_gen_opts go = {.res = 8, .seed = 5};
    ed_dataset ds;
    memset(&ds, 0, sizeof ds);
    double *k_true = NULL;
    char *info = NULL;
    ed_err err = {{0}};
    if (ed_problem_cube(&go, &ds, &k_true, &info, &err)) {
        fprintf(stderr, "cube: %s\n", err.msg);
        return 1;
    }
    ed_system sys;
    if (ed_system_init(&sys, &ds, 1, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        return 1;
    }
    int n = sys.n, nnz = sys.pattern.nnz, J = sys.nsamples;
    printf("cube: %d vertices, %d tets, %d samples, %d Hessian entries\n", ds.mesh.nv, ds.mesh.nt,
           J, nnz);
    CHECK(J >= 2, "the cube has %d samples; the concurrent check needs 2", J);

    /* a deformed state per sample and a direction, from a fixed LCG */
    double *x = malloc(sizeof(double) * (size_t)n * J), *v = malloc(sizeof(double) * (size_t)n);
    double *k = malloc(sizeof(double) * (size_t)ds.mesh.nt);
    unsigned s = 11;
    for (int j = 0; j < J; j++)
        for (int i = 0; i < n; i++) {
            s = s * 1103515245u + 12345u;
            x[(size_t)j * n + i] =
                ds.mesh.X[i] * (1.02 + 0.01 * j) + 0.003 * (((s >> 8) & 0xffff) / 65536.0 - 0.5);
        }
    for (int i = 0; i < n; i++) {
        s = s * 1103515245u + 12345u;
        v[i] = ((s >> 4) & 0xfff) / 4096.0 - 0.5;
    }
    for (int t = 0; t < ds.mesh.nt; t++) {
        s = s * 1103515245u + 12345u;
        k[t] = k_true[t] * (0.5 + ((s >> 8) & 0xffff) / 65536.0);
    }

    result *ref = calloc((size_t)J, sizeof(result));
    result one, par;
    result_alloc(&one, n, nnz);
    result_alloc(&par, n, nnz);
    for (int j = 0; j < J; j++) {
        result_alloc(&ref[j], n, nnz);
        reference(&sys, j, k, x + (size_t)j * n, v, &ref[j]);
        CHECK(isfinite(ref[j].E), "sample %d: reference energy %g", j, ref[j].E);
    }

    /* one sample at a time, the tet loops on 1, 2 and 3 threads */
    for (int j = 0; j < J; j++) {
        omp_set_num_threads(1);
        assemble(&sys, j, k, x + (size_t)j * n, v, &one);
        CHECK(same(&one, &ref[j], n, nnz),
              "sample %d, 1 thread: differs from the serial reference (worst rel %.3g)", j,
              worst_rel(&one, &ref[j], n, nnz));
        for (int T = 2; T <= 3; T++) {
            omp_set_num_threads(T);
            assemble(&sys, j, k, x + (size_t)j * n, v, &par);
            CHECK(same(&par, &one, n, nnz),
                  "sample %d: %d threads differ from 1 thread (worst rel %.3g)", j, T,
                  worst_rel(&par, &one, n, nnz));
        }
    }

    /* the adjoint's product from cached stress Jacobians: bitwise the same on
     * 1, 2 and 3 threads, and the matrix-free product's to rounding */
    {
        double *A = malloc(sizeof(double) * 81 * (size_t)ds.mesh.nt);
        double *hc1 = malloc(sizeof(double) * (size_t)n), *hc = malloc(sizeof(double) * (size_t)n);
        for (int j = 0; j < J; j++) {
            const double *xj = x + (size_t)j * n;
            omp_set_num_threads(1);
            ed_system_stress_jacobians(&sys, k, xj, A);
            ed_system_hvp_cached(&sys, j, A, NULL, NULL, v, hc1);
            double d = 0, m = 0;
            for (int i = 0; i < n; i++) {
                d = fmax(d, fabs(hc1[i] - ref[j].hv[i]));
                m = fmax(m, fabs(ref[j].hv[i]));
            }
            CHECK(d <= 1e-12 * m, "sample %d: cached hvp vs matrix-free: %.3g of %.3g", j, d, m);
            for (int T = 2; T <= 3; T++) {
                omp_set_num_threads(T);
                ed_system_stress_jacobians(&sys, k, xj, A);
                ed_system_hvp_cached(&sys, j, A, NULL, NULL, v, hc);
                CHECK(memcmp(hc, hc1, sizeof(double) * (size_t)n) == 0,
                      "sample %d: cached hvp on %d threads differs from 1 thread", j, T);
            }
        }
        free(A);
        free(hc1);
        free(hc);
    }

    /* the samples concurrently (one per thread, as the fits run them), repeated */
    for (int rep = 0; rep < 3; rep++) {
        result *cur = calloc((size_t)J, sizeof(result));
        for (int j = 0; j < J; j++)
            result_alloc(&cur[j], n, nnz);
        omp_set_num_threads(2);
#pragma omp parallel for schedule(dynamic)
        for (int j = 0; j < J; j++)
            assemble(&sys, j, k, x + (size_t)j * n, v, &cur[j]);
        for (int j = 0; j < J; j++) {
            CHECK(same(&cur[j], &ref[j], n, nnz),
                  "round %d, sample %d: concurrent samples differ from the reference (worst rel "
                  "%.3g)",
                  rep, j, worst_rel(&cur[j], &ref[j], n, nnz));
            result_free(&cur[j]);
        }
        free(cur);
    }

    /* an inverted tet: +inf energy on any thread count */
    {
        double *xi = malloc(sizeof(double) * (size_t)n);
        memcpy(xi, x, sizeof(double) * (size_t)n);
        int a = ds.mesh.tet[0], b = ds.mesh.tet[1];
        for (int i = 0; i < 3; i++) {
            double tmp = xi[3 * a + i];
            xi[3 * a + i] = xi[3 * b + i];
            xi[3 * b + i] = tmp;
        }
        for (int T = 1; T <= 2; T++) {
            omp_set_num_threads(T);
            double E = ed_system_energy(&sys, 0, k, xi, one.g);
            CHECK(isinf(E) && E > 0, "inverted tet, %d threads: energy %g, expected +inf", T, E);
        }
        free(xi);
    }

    for (int j = 0; j < J; j++)
        result_free(&ref[j]);
    free(ref);
    result_free(&one);
    result_free(&par);
    free(x);
    free(v);
    free(k);
    ed_system_free(&sys);
    ed_dataset_free(&ds);
    free(k_true);
    free(info);
    return check_done();
}
