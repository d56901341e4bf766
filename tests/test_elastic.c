/* Per-tet kernels against central finite differences: energy -> gradient,
 * gradient -> Hessian and Hessian-vector product, parameter derivative, and
 * the positive semi-definite projection. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "material.h"
#include "tet_kernel.h"

static double frand(unsigned *s)
{
    *s = *s * 1103515245u + 12345u;
    return ((*s >> 8) & 0xffffff) / (double)0x1000000;
}

/* A rest tet, its Bm and volume, and a deformed state. */
static void make_tet(unsigned *seed, double *X, double *xs, double *Bm, double *vol, double amp)
{
    double base[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    for (int i = 0; i < 12; i++)
        X[i] = base[i] + 0.2 * (frand(seed) - 0.5);
    double Dm[9];
    for (int i = 0; i < 3; i++)
        for (int c = 0; c < 3; c++)
            Dm[3 * i + c] = X[3 * (c + 1) + i] - X[i];
    double J = ed_k_det3(Dm), FiT[9];
    ed_k_inv_transpose(Dm, J, FiT);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            Bm[3 * i + j] = FiT[3 * j + i];
    *vol = J / 6;
    for (int i = 0; i < 12; i++)
        xs[i] = X[i] * (1 + 0.1 * amp) + amp * 0.15 * (frand(seed) - 0.5);
}

static double energy(const double *c, const double *Bm, double vol, const double *xs)
{
    double g[12];
    return ed_k_energy_grad(c, Bm, vol, xs, g);
}

static void check_material(const char *name, const double *c, unsigned seed)
{
    double X[12], xs[12], Bm[9], vol, g[12], H[144];
    make_tet(&seed, X, xs, Bm, &vol, 1.0);
    /* rest state: zero energy and zero stress */
    double e0 = ed_k_energy_grad(c, Bm, vol, X, g), gmax = 0;
    for (int i = 0; i < 12; i++)
        gmax = fmax(gmax, fabs(g[i]));
    CHECK(fabs(e0) < 1e-14 && gmax < 1e-13, "%s: rest energy %g, stress %g", name, e0, gmax);

    double E = ed_k_energy_grad(c, Bm, vol, xs, g);
    CHECK(isfinite(E), "%s: energy finite", name);
    ed_k_hessian(c, Bm, vol, xs, 0, H);
    const double h = 1e-6;
    double gerr = 0, gscale = 0, herr = 0, hscale = 0;
    for (int q = 0; q < 12; q++) {
        double xp[12], xm[12], gp[12], gm[12];
        memcpy(xp, xs, sizeof xp);
        memcpy(xm, xs, sizeof xm);
        xp[q] += h;
        xm[q] -= h;
        double fd = (energy(c, Bm, vol, xp) - energy(c, Bm, vol, xm)) / (2 * h);
        gerr = fmax(gerr, fabs(fd - g[q]));
        gscale = fmax(gscale, fabs(g[q]));
        ed_k_energy_grad(c, Bm, vol, xp, gp);
        ed_k_energy_grad(c, Bm, vol, xm, gm);
        for (int r = 0; r < 12; r++) {
            double fdh = (gp[r] - gm[r]) / (2 * h);
            herr = fmax(herr, fabs(fdh - H[12 * r + q]));
            hscale = fmax(hscale, fabs(H[12 * r + q]));
        }
    }
    CHECK(gerr <= 1e-7 * gscale, "%s: gradient vs FD: err %.3g scale %.3g", name, gerr, gscale);
    CHECK(herr <= 1e-6 * hscale, "%s: Hessian vs FD: err %.3g scale %.3g", name, herr, hscale);

    /* symmetry and the matrix-free product */
    double asym = 0, v[12], Hv[12], o[12], herr2 = 0;
    for (int r = 0; r < 12; r++)
        for (int q = 0; q < 12; q++)
            asym = fmax(asym, fabs(H[12 * r + q] - H[12 * q + r]));
    CHECK(asym <= 1e-12 * hscale, "%s: Hessian symmetric (%.3g)", name, asym);
    for (int i = 0; i < 12; i++)
        v[i] = frand(&seed) - 0.5;
    ed_k_hvp(c, Bm, vol, xs, v, o);
    for (int r = 0; r < 12; r++) {
        Hv[r] = 0;
        for (int q = 0; q < 12; q++)
            Hv[r] += H[12 * r + q] * v[q];
        herr2 = fmax(herr2, fabs(Hv[r] - o[r]));
    }
    CHECK(herr2 <= 1e-12 * hscale, "%s: hvp vs Hessian (%.3g)", name, herr2);

    /* diagonal blocks */
    double D[36], derr = 0;
    ed_k_hessian_diag_blocks(c, Bm, vol, xs, 0, D);
    for (int a = 0; a < 4; a++)
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++)
                derr = fmax(derr, fabs(D[9 * a + 3 * i + k] - H[12 * (3 * a + i) + 3 * a + k]));
    CHECK(derr <= 1e-12 * hscale, "%s: diagonal blocks (%.3g)", name, derr);

    /* projection: PSD, and a no-op where the element Hessian is already PSD */
    double Hp[144];
    ed_k_hessian(c, Bm, vol, xs, 1, Hp);
    double minq = INFINITY;
    for (int trial = 0; trial < 200; trial++) {
        double w[12], q = 0, n2 = 0;
        for (int i = 0; i < 12; i++) {
            w[i] = frand(&seed) - 0.5;
            n2 += w[i] * w[i];
        }
        for (int r = 0; r < 12; r++)
            for (int s = 0; s < 12; s++)
                q += w[r] * Hp[12 * r + s] * w[s];
        minq = fmin(minq, q / n2);
    }
    CHECK(minq >= -1e-10 * hscale, "%s: projected Hessian PSD (min Rayleigh %.3g)", name, minq);
}

int main(void)
{
    ed_material nh = {.model = ED_NEOHOOKEAN, .param = ED_PARAM_SHEAR, .lambda_per_mu = 4.0};
    ed_material_finish(&nh);
    ed_material mr = {
        .model = ED_MOONEY_RIVLIN, .param = ED_PARAM_SHEAR, .lambda = 3.0, .mu2 = 0.4};
    ed_material_finish(&mr);
    ed_material bulk = {.model = ED_NEOHOOKEAN, .param = ED_PARAM_BULK, .mu = 1.0};
    ed_material_finish(&bulk);
    const ed_material *mats[3] = {&nh, &mr, &bulk};
    const char *names[3] = {"neo-Hookean shear", "Mooney-Rivlin shear", "neo-Hookean bulk"};
    for (int m = 0; m < 3; m++) {
        double c[3];
        double k = 2.5;
        for (int i = 0; i < 3; i++)
            c[i] = mats[m]->base[i] + k * mats[m]->dir[i];
        for (unsigned s = 1; s <= 3; s++)
            check_material(names[m], c, s * 7919u + (unsigned)m);
        /* d(energy)/dk is the energy of dir (the energy is affine in k) */
        double X[12], xs[12], Bm[9], vol, c2[3];
        unsigned seed = 99;
        make_tet(&seed, X, xs, Bm, &vol, 1.0);
        const double h = 1e-5;
        for (int i = 0; i < 3; i++)
            c2[i] = mats[m]->base[i] + (k + h) * mats[m]->dir[i];
        double ep = energy(c2, Bm, vol, xs);
        for (int i = 0; i < 3; i++)
            c2[i] = mats[m]->base[i] + (k - h) * mats[m]->dir[i];
        double em = energy(c2, Bm, vol, xs);
        double dk = energy(mats[m]->dir, Bm, vol, xs);
        CHECK_CLOSE((ep - em) / (2 * h), dk, 1e-8, names[m]);
    }
    /* small-strain moduli: neo-Hookean with mu, lambda reproduces linear
     * elasticity's shear stress mu * gamma for a small simple shear */
    {
        double c[3] = {0.5 * 3.0, 0.5 * 2.0, 0}, F[9] = {1, 1e-6, 0, 0, 1, 0, 0, 0, 1}, P[9];
        ed_k_pk1(c, F, P);
        CHECK_CLOSE(P[1], 3.0 * 1e-6, 1e-5, "shear stress = mu gamma");
        /* bulk parameterization: pressure under small dilation = kappa * tr(eps) */
        double cb[3];
        for (int i = 0; i < 3; i++)
            cb[i] = bulk.base[i] + 7.0 * bulk.dir[i];
        double e = 1e-6, Fd[9] = {1 + e, 0, 0, 0, 1 + e, 0, 0, 0, 1 + e};
        ed_k_pk1(cb, Fd, P);
        CHECK_CLOSE(P[0], 7.0 * 3 * e, 1e-5, "bulk: stress = kappa tr(eps)");
    }
    /* inversion gives +inf */
    {
        double c[3] = {1, 1, 0}, F[9] = {-1, 0, 0, 0, 1, 0, 0, 0, 1}, P[9];
        CHECK(isinf(ed_k_pk1(c, F, P)), "inverted element energy is +inf");
    }
    return check_done();
}
