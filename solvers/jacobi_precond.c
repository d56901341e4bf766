#include "jacobi_precond.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "log.h"
#include "tet_kernel.h"

/* Inverts a symmetric 3x3 block in place; returns 0 if positive definite. */
static int invert_spd3(double *A)
{
    double a = A[0], b = A[1], c = A[2], d = A[4], e = A[5], f = A[8];
    double m0 = a, m1 = a * d - b * b;
    double det = a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d);
    if (!(m0 > 0 && m1 > 0 && det > 0))
        return -1;
    double inv[9] = {(d * f - e * e), (c * e - b * f), (b * e - c * d), 0, (a * f - c * c),
                     (b * c - a * e), 0, 0, (a * d - b * b)};
    inv[3] = inv[1];
    inv[6] = inv[2];
    inv[7] = inv[5];
    for (int i = 0; i < 9; i++)
        A[i] = inv[i] / det;
    return 0;
}

int ed_jacobi_blocks(const ed_system *sys, int j, const double *k, const double *x, double *Dinv)
{
    const ed_mesh *m = sys->mesh;
    const ed_material *mat = &sys->ds->mat;
    const ed_sample *s = &sys->ds->samples[j];
    memset(Dinv, 0, sizeof(double) * 9 * (size_t)m->nv);
#pragma omp parallel for schedule(static)
    for (int t = 0; t < m->nt; t++) {
        double xs[12], D[36], c[3];
        for (int a = 0; a < 4; a++)
            for (int i = 0; i < 3; i++)
                xs[3 * a + i] = x[3 * m->tet[4 * t + a] + i];
        ed_coef(mat, k[t], c);
        ed_k_hessian_diag_blocks(c, m->Bm + 9 * t, m->vol[t], xs, 0, D);
        for (int a = 0; a < 4; a++) {
            double *B = Dinv + 9 * m->tet[4 * t + a];
            for (int e = 0; e < 9; e++) {
#pragma omp atomic
                B[e] += D[9 * a + e];
            }
        }
    }
    for (int q = 0; q < s->nspring; q++)
        for (int i = 0; i < 3; i++)
            Dinv[9 * s->spring_v[q] + 4 * i] += s->stiffness[q];
    int bad = 0;
    for (int v = 0; v < m->nv; v++) {
        double *B = Dinv + 9 * v, save[9];
        memcpy(save, B, sizeof save);
        if (invert_spd3(B)) {
            bad++;
            memset(B, 0, sizeof save);
            for (int i = 0; i < 3; i++) {
                double dii = fabs(save[4 * i]);
                B[4 * i] = dii > 0 ? 1.0 / dii : 0.0;
            }
        }
    }
    return bad;
}

void ed_jacobi_apply(int nv, const double *Dinv, const double *r, double *y)
{
#pragma omp parallel for schedule(static)
    for (int v = 0; v < nv; v++) {
        const double *B = Dinv + 9 * v;
        const double *rv = r + 3 * v;
        double y0 = B[0] * rv[0] + B[1] * rv[1] + B[2] * rv[2];
        double y1 = B[3] * rv[0] + B[4] * rv[1] + B[5] * rv[2];
        double y2 = B[6] * rv[0] + B[7] * rv[1] + B[8] * rv[2];
        y[3 * v] = y0;
        y[3 * v + 1] = y1;
        y[3 * v + 2] = y2;
    }
}

static double norm2(int n, const double *a)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += a[i] * a[i];
    return sqrt(s);
}

int ed_cheb_estimate(const ed_system *sys, int j, const double *k, const double *x, int iters,
                     ed_cheb_params *p, ed_err *err)
{
    int n = sys->n, nv = sys->mesh->nv;
    double *Dinv = malloc(sizeof(double) * 9 * (size_t)nv);
    double *z = malloc(sizeof(double) * (size_t)n), *w = malloc(sizeof(double) * (size_t)n);
    double *r = malloc(sizeof(double) * (size_t)n), *b = malloc(sizeof(double) * (size_t)n);
    if (!Dinv || !z || !w || !r || !b) {
        free(Dinv);
        free(z);
        free(w);
        free(r);
        free(b);
        return ed_errf(err, "out of memory estimating the Chebyshev parameters");
    }
    ed_jacobi_blocks(sys, j, k, x, Dinv);
    /* power iteration on D^-1 H (similar to the symmetric D^-1/2 H D^-1/2) */
    unsigned s = 12345u;
    for (int i = 0; i < n; i++) {
        s = s * 1103515245u + 12345u;
        z[i] = ((s >> 8) & 0xffff) / 65536.0 - 0.5;
    }
    double mu = 1;
    for (int it = 0; it < 40; it++) {
        ed_system_hvp(sys, j, k, x, z, w);
        ed_jacobi_apply(nv, Dinv, w, w);
        double nz = norm2(n, z), nw = norm2(n, w);
        mu = nw / nz;
        for (int i = 0; i < n; i++)
            z[i] = w[i] / nw;
    }
    p->mu_max = mu;
    /* the power estimate approaches mu_max from below: keep a margin */
    p->alpha = 1.9 / (1.05 * mu);
    /* decay rate of damped Jacobi on H z = b */
    for (int i = 0; i < n; i++) {
        s = s * 1103515245u + 12345u;
        b[i] = ((s >> 8) & 0xffff) / 65536.0 - 0.5;
        z[i] = 0;
    }
    double r_half = 0, r_end = 0;
    for (int it = 1; it <= iters; it++) {
        ed_system_hvp(sys, j, k, x, z, w);
        for (int i = 0; i < n; i++)
            r[i] = b[i] - w[i];
        ed_jacobi_apply(nv, Dinv, r, w);
        for (int i = 0; i < n; i++)
            z[i] += p->alpha * w[i];
        if (it == iters / 2)
            r_half = norm2(n, r);
        if (it == iters)
            r_end = norm2(n, r);
    }
    double rate = pow(r_end / r_half, 1.0 / (iters - iters / 2));
    if (!(rate > 0) || !isfinite(rate))
        rate = 0.99;
    /* the short run sees the slow modes only partly: lean towards 1 */
    double rho = 1.0 - 0.5 * (1.0 - fmin(rate, 0.99999));
    if (rho < 0.5)
        rho = 0.5;
    p->rho = rho;
    if (p->delay <= 0)
        p->delay = 10;
    ed_log(2, "chebyshev: mu_max(D^-1 H) = %.4g, alpha = %.4g, damped-Jacobi rate %.6f -> rho %.6f",
           mu, p->alpha, rate, p->rho);
    free(Dinv);
    free(z);
    free(w);
    free(r);
    free(b);
    return 0;
}
