#include "jacobi_precond.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "log.h"

/* Inverts a symmetric 3x3 block in place; returns 0 if positive definite. */
static int invert_spd3(double *A)
{
    double a = A[0], b = A[1], c = A[2], d = A[4], e = A[5], f = A[8];
    double m0 = a, m1 = a * d - b * b;
    double det = a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d);
    if (!(m0 > 0 && m1 > 0 && det > 0))
        return -1;
    double inv[9] = {(d * f - e * e),
                     (c * e - b * f),
                     (b * e - c * d),
                     0,
                     (a * f - c * c),
                     (b * c - a * e),
                     0,
                     0,
                     (a * d - b * b)};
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
    ed_system_diag_blocks(sys, j, k, x, Dinv);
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

/* Cholesky factor L of each 3x3 block D = L L^T and its inverse, so that
 * S = L^-1 H L^-T is symmetric with the spectrum of D^-1 H. Returns
 * Linv (9 per vertex, lower triangular, row-major). */
static int block_chol_inverse(const double *Dinv, int nv, double *Linv)
{
    for (int v = 0; v < nv; v++) {
        /* D from its inverse (3x3) */
        const double *B = Dinv + 9 * v;
        double det = B[0] * (B[4] * B[8] - B[5] * B[7]) - B[1] * (B[3] * B[8] - B[5] * B[6]) +
                     B[2] * (B[3] * B[7] - B[4] * B[6]);
        double D[9] = {(B[4] * B[8] - B[5] * B[7]) / det, (B[2] * B[7] - B[1] * B[8]) / det,
                       (B[1] * B[5] - B[2] * B[4]) / det, (B[5] * B[6] - B[3] * B[8]) / det,
                       (B[0] * B[8] - B[2] * B[6]) / det, (B[2] * B[3] - B[0] * B[5]) / det,
                       (B[3] * B[7] - B[4] * B[6]) / det, (B[1] * B[6] - B[0] * B[7]) / det,
                       (B[0] * B[4] - B[1] * B[3]) / det};
        double l00 = sqrt(D[0]), l10 = D[3] / l00, l20 = D[6] / l00;
        double l11 = sqrt(D[4] - l10 * l10), l21 = (D[7] - l20 * l10) / l11;
        double l22 = sqrt(D[8] - l20 * l20 - l21 * l21);
        if (!(l00 > 0 && l11 > 0 && l22 > 0))
            return -1;
        double *L = Linv + 9 * v;
        L[0] = 1 / l00;
        L[1] = L[2] = L[5] = 0;
        L[4] = 1 / l11;
        L[8] = 1 / l22;
        L[3] = -l10 * L[0] / l11;
        L[7] = -l21 * L[4] / l22;
        L[6] = -(l20 * L[0] + l21 * L[3]) / l22;
    }
    return 0;
}

static void apply_L(int nv, const double *Linv, int transpose, const double *in, double *out)
{
    for (int v = 0; v < nv; v++) {
        const double *L = Linv + 9 * v, *a = in + 3 * v;
        double *b = out + 3 * v;
        double y[3];
        for (int i = 0; i < 3; i++)
            y[i] = transpose ? L[i] * a[0] + L[3 + i] * a[1] + L[6 + i] * a[2]
                             : L[3 * i] * a[0] + L[3 * i + 1] * a[1] + L[3 * i + 2] * a[2];
        b[0] = y[0];
        b[1] = y[1];
        b[2] = y[2];
    }
}

int ed_cheb_estimate(const ed_system *sys, int j, const double *k, const double *x, int iters,
                     ed_cheb_params *p, ed_err *err)
{
    int n = sys->n, nv = sys->mesh->nv, m = iters < 8 ? 8 : iters;
    if (m > n)
        m = n;
    double *Dinv = malloc(sizeof(double) * 9 * (size_t)nv);
    double *Linv = malloc(sizeof(double) * 9 * (size_t)nv);
    double *V = malloc(sizeof(double) * (size_t)n * (size_t)(m + 1));
    double *w = malloc(sizeof(double) * (size_t)n), *u = malloc(sizeof(double) * (size_t)n);
    double *al = calloc((size_t)m, sizeof(double)), *be = calloc((size_t)m + 1, sizeof(double));
    int rc = 0;
    if (!Dinv || !Linv || !V || !w || !u || !al || !be) {
        rc = ed_errf(err, "out of memory estimating the Chebyshev parameters");
        goto out;
    }
    ed_jacobi_blocks(sys, j, k, x, Dinv);
    if (block_chol_inverse(Dinv, nv, Linv)) {
        rc = ed_errf(err, "sample %d: the block-Jacobi preconditioner is not positive definite",
                     ED_SAMPLE_ID(sys, j));
        goto out;
    }
    /* Lanczos with full reorthogonalisation on S = L^-1 H L^-T, whose
     * spectrum is that of D^-1 H: the extreme Ritz values give mu_min and
     * mu_max. */
    unsigned s = 12345u;
    double nn = 0;
    for (int i = 0; i < n; i++) {
        s = s * 1103515245u + 12345u;
        V[i] = ((s >> 8) & 0xffff) / 65536.0 - 0.5;
        nn += V[i] * V[i];
    }
    nn = sqrt(nn);
    for (int i = 0; i < n; i++)
        V[i] /= nn;
    int steps = 0;
    for (int it = 0; it < m; it++) {
        double *v = V + (size_t)n * it;
        apply_L(nv, Linv, 1, v, u);
        ed_system_hvp(sys, j, k, x, u, w);
        apply_L(nv, Linv, 0, w, w);
        double a = 0;
        for (int i = 0; i < n; i++)
            a += w[i] * v[i];
        al[it] = a;
        for (int q = 0; q <= it; q++) {
            const double *vq = V + (size_t)n * q;
            double c = 0;
            for (int i = 0; i < n; i++)
                c += w[i] * vq[i];
            for (int i = 0; i < n; i++)
                w[i] -= c * vq[i];
        }
        double b = 0;
        for (int i = 0; i < n; i++)
            b += w[i] * w[i];
        b = sqrt(b);
        steps = it + 1;
        if (!(b > 1e-14 * fabs(a)) || it + 1 == m)
            break;
        be[it + 1] = b;
        double *vn = V + (size_t)n * (it + 1);
        for (int i = 0; i < n; i++)
            vn[i] = w[i] / b;
    }
    /* eigenvalues of the tridiagonal (al, be) by bisection (Sturm counts) */
    double lo = INFINITY, hi = -INFINITY;
    for (int i = 0; i < steps; i++) {
        double r = (i > 0 ? be[i] : 0) + (i + 1 < steps ? be[i + 1] : 0);
        lo = fmin(lo, al[i] - r);
        hi = fmax(hi, al[i] + r);
    }
    double ext[2];
    for (int which = 0; which < 2; which++) {
        int target = which == 0 ? 1 : steps; /* count of eigenvalues below the bound */
        double a = lo, b = hi;
        for (int bis = 0; bis < 200; bis++) {
            double mid = 0.5 * (a + b), d = 1;
            int cnt = 0;
            for (int i = 0; i < steps; i++) {
                d = al[i] - mid - (i > 0 ? be[i] * be[i] / d : 0);
                if (d == 0)
                    d = 1e-300;
                if (d < 0)
                    cnt++;
            }
            if (cnt >= target)
                b = mid;
            else
                a = mid;
        }
        ext[which] = 0.5 * (a + b);
    }
    double mu_min = ext[0], mu_max = ext[1];
    /* Ritz values lie inside the spectrum, and this one is of sample 0 at
     * rest: widen it. mu_max goes up by 10%: on the res-4 cube the largest
     * eigenvalue at the deformed equilibria is 0.4-1.6% above the rest one;
     * the forward's safeguard does not shrink alpha after a rise of an
     * accelerated step (forward_chebyshev.c), so a mode above mu_max keeps
     * growing: with 2%, the cube's trials grew one (docs/methods.md).
     * mu_min goes down by a factor 4, since the low end converges slowest. */
    mu_max *= 1.1;
    mu_min = fmax(mu_min / 4, 1e-12 * mu_max);
    p->mu_max = mu_max;
    p->alpha = 2.0 / (mu_max + mu_min);
    p->rho = (mu_max - mu_min) / (mu_max + mu_min);
    if (p->rho < 0.5)
        p->rho = 0.5;
    if (p->delay <= 0)
        p->delay = 10;
    ed_log(2, "chebyshev: Lanczos (%d steps) on D^-1 H: mu in [%.4g, %.4g] -> alpha %.4g, rho %.7f",
           steps, ext[0], ext[1], p->alpha, p->rho);
out:
    free(Dinv);
    free(Linv);
    free(V);
    free(w);
    free(u);
    free(al);
    free(be);
    return rc;
}
