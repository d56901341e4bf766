/* The Gauss-Newton diagonal preconditioner (gn_precond.h) by its
 * mathematics, on a small stretched cube:
 * - diag(J^T J) from unit vectors matches central differences of the
 *   markers' positions in k (Newton solves at k +- h e_t);
 * - it does not depend on the thread count;
 * - Hutchinson's estimate from Rademacher probes lies within the bound that
 *   its variance gives;
 * - the regularizer's Hessian-vector product matches a difference of its
 *   gradient, and its diagonal matches the product with unit vectors;
 * - the CG's direction solves M p = g to its tolerance and is one of
 *   descent, also when the CG is cut short;
 * - ed_fit steps along M^-1 g (gradient descent) and along diag(M)^-1 g
 *   (L-BFGS's first step in its scaled variables). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "eval_exact.h"
#include "fit.h"
#include "gn_precond.h"
#include "objective.h"
#include "problems.h"

static double nrm(int n, const double *a)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += a[i] * a[i];
    return sqrt(s);
}

static double dot(int n, const double *a, const double *b)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += a[i] * b[i];
    return s;
}

/* the markers' positions S x_j of every sample, stacked, into sx */
static int marker_positions(ed_eval_exact *ev, const ed_dataset *ds, const double *k, double *sx,
                            ed_err *err)
{
    double C;
    if (ed_eval_exact_run(ev, k, &C, NULL, err))
        return -1;
    int o = 0;
    for (int j = 0; j < ds->nsamples; j++)
        for (int q = 0; q < ds->samples[j].nmarker; q++)
            for (int i = 0; i < 3; i++)
                sx[o++] = ev->x[j][3 * ds->samples[j].marker_v[q] + i];
    return 0;
}

int main(void)
{
    ed_gen_opts go = {.res = 4, .seed = 3};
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
    if (ed_system_init(&sys, &ds, 2, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        return 1;
    }
    int nt = ds.mesh.nt, J = ds.nsamples, m = 0;
    for (int j = 0; j < J; j++)
        m += 3 * ds.samples[j].nmarker;
    /* a heterogeneous k, away from the truth */
    double *k = malloc(sizeof(double) * nt);
    for (int t = 0; t < nt; t++)
        k[t] = ds.k0[t] * (1 + 0.3 * sin(0.7 * t));

    ed_eval_exact ev;
    if (ed_eval_exact_init(&ev, &sys, 2, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        return 1;
    }
    ev.nopt.tol = 1e-13;
    double *sx0 = malloc(sizeof(double) * m), *sp = malloc(sizeof(double) * m);
    double *sm = malloc(sizeof(double) * m);
    CHECK(marker_positions(&ev, &ds, k, sx0, &err) == 0, "Newton at k: %s", err.msg);
    double **x = malloc(sizeof(double *) * J);
    for (int j = 0; j < J; j++) {
        x[j] = malloc(sizeof(double) * sys.n);
        memcpy(x[j], ev.x[j], sizeof(double) * sys.n);
    }

    /* exact diag(J^T J) (probes >= marker coordinates: unit vectors) */
    double *jtj = calloc(nt, sizeof(double)), *jtj1 = calloc(nt, sizeof(double));
    int exact = 0;
    CHECK(ed_gn_jtj_diag(&sys, &ev.dctx, x, k, J, 1 << 20, 1, 2, jtj, &exact, &err) == 0 && exact,
          "exact diag: %s", err.msg);
    int exact1 = 0;
    CHECK(ed_gn_jtj_diag(&sys, &ev.dctx, x, k, J, 1 << 20, 1, 1, jtj1, &exact1, &err) == 0,
          "exact diag, 1 thread: %s", err.msg);
    CHECK(exact1 && memcmp(jtj, jtj1, sizeof(double) * nt) == 0,
          "diag(J^T J) depends on the threads");

    /* against central differences of S x in k_t, for tets spread over the mesh */
    double worst = 0;
    for (int c = 0; c < 6; c++) {
        int t = (int)((long)c * (nt - 1) / 5);
        double h = 1e-4 * k[t], kt = k[t];
        k[t] = kt + h;
        ev.warm = 1;
        int r1 = marker_positions(&ev, &ds, k, sp, &err);
        k[t] = kt - h;
        int r2 = marker_positions(&ev, &ds, k, sm, &err);
        k[t] = kt;
        CHECK(r1 == 0 && r2 == 0, "Newton at k +- h e_%d: %s", t, err.msg);
        double s = 0;
        for (int i = 0; i < m; i++) {
            double d = (sp[i] - sm[i]) / (2 * h);
            s += d * d;
        }
        double rel = fabs(s - jtj[t]) / s;
        worst = fmax(worst, rel);
        CHECK(rel <= 1e-5, "diag(J^T J)_%d = %.9e vs central difference %.9e (rel %.3g)", t, jtj[t],
              s, rel);
    }
    printf("diag(J^T J): %d tets against central differences, worst relative error %.2e\n", 6,
           worst);

    /* Hutchinson: E[(J^T z)_t^2] = diag_t and Var <= 2 diag_t^2 per probe,
     * so E|est - diag|^2 <= (2/N) |diag|^2; by Markov's inequality the
     * error exceeds 4 sqrt(2/N) |diag| with probability <= 1/16 for any
     * seed. With N probes fewer than the coordinates, estimation is used. */
    int N = 3 * ds.samples[0].nmarker - 1;
    for (int j = 1; j < J; j++)
        if (3 * ds.samples[j].nmarker - 1 < N)
            N = 3 * ds.samples[j].nmarker - 1;
    double *est = calloc(nt, sizeof(double)), *diff = malloc(sizeof(double) * nt);
    int ex2 = 1;
    CHECK(ed_gn_jtj_diag(&sys, &ev.dctx, x, k, J, N, 7, 2, est, &ex2, &err) == 0 && !ex2,
          "probed diag: %s", err.msg);
    for (int t = 0; t < nt; t++)
        diff[t] = est[t] - jtj[t];
    double *est1 = calloc(nt, sizeof(double));
    CHECK(ed_gn_jtj_diag(&sys, &ev.dctx, x, k, J, N, 7, 1, est1, &ex2, &err) == 0 &&
              memcmp(est, est1, sizeof(double) * nt) == 0,
          "probed diag(J^T J) depends on the threads");
    free(est1);
    double herr = nrm(nt, diff) / nrm(nt, jtj), bound = 4 * sqrt(2.0 / N);
    CHECK(herr <= bound, "Hutchinson with %d probes: relative error %.3g > %.3g", N, herr, bound);
    printf("Hutchinson, %d probes per sample: relative error %.3f (bound %.3f)\n", N, herr, bound);

    /* the regularizer's Hessian: a difference of its gradient (R is
     * quadratic between kinks, so the difference is exact up to rounding) */
    ed_reg reg = {.tau1 = 1e-3, .tau2 = 5.0, .tau3 = 2e-2};
    double kmin = ds.kmin, kmax = ds.kmax;
    double *kr = malloc(sizeof(double) * nt), *v = malloc(sizeof(double) * nt);
    double *gp = calloc(nt, sizeof(double)), *gm = calloc(nt, sizeof(double));
    double *hv = malloc(sizeof(double) * nt), *hd = malloc(sizeof(double) * nt);
    for (int t = 0; t < nt; t++) {
        /* some tets below kmin and above kmax, none near a kink */
        kr[t] = t % 7 == 0 ? 0.5 * kmin : t % 11 == 0 ? 2 * kmax : 0.5 * (kmin + kmax);
        v[t] = sin(1.3 * t + 0.2);
    }
    double hh = 1e-6 * kmin;
    for (int t = 0; t < nt; t++)
        kr[t] += hh * v[t];
    ed_regularizer(&ds.mesh, &reg, kmin, kmax, kr, gp);
    for (int t = 0; t < nt; t++)
        kr[t] -= 2 * hh * v[t];
    ed_regularizer(&ds.mesh, &reg, kmin, kmax, kr, gm);
    for (int t = 0; t < nt; t++) {
        kr[t] += hh * v[t];
        diff[t] = (gp[t] - gm[t]) / (2 * hh);
    }
    ed_regularizer_hvp(&ds.mesh, &reg, kmin, kmax, kr, v, hv);
    for (int t = 0; t < nt; t++)
        diff[t] -= hv[t];
    CHECK(nrm(nt, diff) <= 1e-6 * nrm(nt, hv), "hess R v vs difference of grad R: %.3g of %.3g",
          nrm(nt, diff), nrm(nt, hv));
    ed_regularizer_hess_diag(&ds.mesh, &reg, kmin, kmax, kr, hd);
    double dworst = 0;
    for (int t = 0; t < nt; t += 13) {
        memset(v, 0, sizeof(double) * nt);
        v[t] = 1;
        ed_regularizer_hvp(&ds.mesh, &reg, kmin, kmax, kr, v, hv);
        dworst = fmax(dworst, fabs(hv[t] - hd[t]) / hd[t]);
    }
    CHECK(dworst <= 1e-14, "hess R diagonal vs unit products: %.3g", dworst);

    /* the direction: M p = g to the CG's tolerance, and g . p > 0 */
    ed_gn_precond P;
    CHECK(ed_gn_precond_init(&P, nt, &err) == 0, "precond init");
    memcpy(P.jtj, jtj, sizeof(double) * nt);
    double *g = malloc(sizeof(double) * nt), *p = malloc(sizeof(double) * nt);
    for (int t = 0; t < nt; t++)
        g[t] = cos(0.9 * t) * (jtj[t] + 1e-9);
    ed_gn_precond_apply(&P, &ds.mesh, &ds.reg, kmin, kmax, k, g, p);
    double dmax = 0;
    ed_regularizer_hess_diag(&ds.mesh, &ds.reg, kmin, kmax, k, hd);
    for (int t = 0; t < nt; t++)
        dmax = fmax(dmax, hd[t] + jtj[t]);
    ed_regularizer_hvp(&ds.mesh, &ds.reg, kmin, kmax, k, p, hv);
    for (int t = 0; t < nt; t++)
        diff[t] = hv[t] + (jtj[t] + 1e-9 * dmax) * p[t] - g[t];
    double res = nrm(nt, diff) / nrm(nt, g);
    CHECK(res <= P.tol * 1.0000001 && P.last_iters > 0, "|M p - g| / |g| = %.3g (tol %.3g), %d CG",
          res, P.tol, P.last_iters);
    CHECK(dot(nt, g, p) > 0, "g . M^-1 g = %.3g", dot(nt, g, p));
    printf("CG: %d iterations, |M p - g| / |g| = %.2e\n", P.last_iters, res);
    P.max_iters = 2;
    ed_gn_precond_apply(&P, &ds.mesh, &ds.reg, kmin, kmax, k, g, p);
    CHECK(P.last_iters == 2 && P.last_rel_res > P.tol && dot(nt, g, p) > 0,
          "a CG cut at 2 iterations: residual %.3g, g . p = %.3g", P.last_rel_res, dot(nt, g, p));
    ed_gn_precond_free(&P);

    /* ed_fit takes these directions: one iteration of exact gradient
     * descent from k (dual step off, a small step0 that the Armijo test
     * accepts at once and no floor clips) moves k by -1.25 step0 M^-1 g
     * (1.25: step_growth), with g the exact gradient at k; L-BFGS's first
     * step moves it along -w^2 g, w = diag(M)^-1/2 up to a constant (its
     * variables are k / (scale w)) */
    {
        double Cg, *ge = calloc(nt, sizeof(double)), *pe = malloc(sizeof(double) * nt);
        ev.warm = 0;
        CHECK(ed_eval_exact_run(&ev, k, &Cg, ge, &err) == 0, "exact gradient: %s", err.msg);
        CHECK(ed_gn_precond_init(&P, nt, &err) == 0, "precond init");
        memcpy(P.jtj, jtj, sizeof(double) * nt);
        ed_gn_precond_apply(&P, &ds.mesh, &ds.reg, kmin, kmax, k, ge, pe);
        double pm = 0, km = 0;
        for (int t = 0; t < nt; t++) {
            pm = fmax(pm, fabs(pe[t]));
            km = fmax(km, k[t]);
        }
        ed_fit_opts o = ed_fit_defaults(ed_method_find("type1-exact"));
        o.precond = ED_PRECOND_GN_DIAG;
        o.precond_probes = 1 << 20; /* unit vectors: the jtj above */
        o.iters = 1;
        o.dual_step = 0;
        o.step0 = 1e-3 * km / pm / 1.25;
        o.threads = 2;
        double *k1 = malloc(sizeof(double) * nt);
        memcpy(k1, k, sizeof(double) * nt);
        ed_fit_result fr;
        CHECK(ed_fit(&sys, &o, k1, NULL, NULL, &fr, &err) == 0 && fr.iters == 1, "fit: %s",
              err.msg);
        for (int t = 0; t < nt; t++)
            diff[t] = (k1[t] - k[t]) + 1.25 * o.step0 * pe[t];
        double rel = nrm(nt, diff) / (1.25 * o.step0 * nrm(nt, pe));
        CHECK(rel <= 1e-6, "gradient descent's step vs -1.25 step0 M^-1 g: %.3g", rel);
        printf("gradient descent, first step against -s M^-1 g: relative difference %.2e\n", rel);

        o.update = ED_UPD_LBFGS;
        memcpy(k1, k, sizeof(double) * nt);
        CHECK(ed_fit(&sys, &o, k1, NULL, NULL, &fr, &err) == 0 && fr.iters >= 1, "lbfgs: %s",
              err.msg);
        ed_gn_precond_diag(&ds.mesh, &ds.reg, kmin, kmax, k, jtj, hd);
        double qq = 0, dq = 0;
        for (int t = 0; t < nt; t++) {
            pe[t] = ge[t] / hd[t]; /* w^2 g up to a constant */
            qq += pe[t] * pe[t];
            dq += (k1[t] - k[t]) * pe[t];
        }
        double a = -dq / qq;
        for (int t = 0; t < nt; t++)
            diff[t] = (k1[t] - k[t]) + a * pe[t];
        /* iters = 1 ends after the first accepted step */
        double rl = nrm(nt, diff) / (a * sqrt(qq));
        CHECK(a > 0 && rl <= 1e-6, "L-BFGS's first step along -w^2 g: residual %.3g (a %.3g)", rl,
              a);
        printf("L-BFGS, first step against -w^2 g: relative residual %.2e\n", rl);
        ed_gn_precond_free(&P);
        free(ge);
        free(pe);
        free(k1);
    }

    CHECK(ed_precond_parse("gn-diag") == ED_PRECOND_GN_DIAG && ed_precond_parse("none") == 0 &&
              ed_precond_parse("jacobi") < 0,
          "names");

    for (int j = 0; j < J; j++)
        free(x[j]);
    free(x);
    free(k);
    free(sx0);
    free(sp);
    free(sm);
    free(jtj);
    free(jtj1);
    free(est);
    free(diff);
    free(kr);
    free(v);
    free(gp);
    free(gm);
    free(hv);
    free(hd);
    free(g);
    free(p);
    ed_eval_exact_free(&ev);
    ed_system_free(&sys);
    ed_dataset_free(&ds);
    free(k_true);
    free(info);
    return check_done();
}
