/* The solver parts by their mathematics, on a small stretched cube:
 * - Newton reaches the tolerance and the Hessian assembly matches a finite
 *   difference of the assembled gradient;
 * - the Chebyshev forward converges to the Newton solution;
 * - the Chebyshev adjoint matches the direct (CHOLMOD) adjoint;
 * - the optimal eta (eq. 14) minimises the linearised residual;
 * - the exact adjoint gradient matches a central difference of C(k). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "adjoint_chebyshev.h"
#include "check.h"
#include "eval_exact.h"
#include "forward_chebyshev.h"
#include "objective.h"
#include "problems.h"
#include "warm_start.h"

static double nrm(int n, const double *a)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += a[i] * a[i];
    return sqrt(s);
}

static double diffnrm(int n, const double *a, const double *b)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += (a[i] - b[i]) * (a[i] - b[i]);
    return sqrt(s);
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
    /* markers at rest positions + 1 cm offset, for a nonzero adjoint source */
    for (int j = 0; j < ds.nsamples; j++)
        for (int q = 0; q < ds.samples[j].nmarker; q++)
            for (int i = 0; i < 3; i++)
                ds.samples[j].marker[3 * q + i] =
                    ds.mesh.X[3 * ds.samples[j].marker_v[q] + i] + 0.01;
    ed_system sys;
    if (ed_system_init(&sys, &ds, 1, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        return 1;
    }
    int n = sys.n, nv = ds.mesh.nv, nt = ds.mesh.nt;
    double *k = k_true;

    /* Hessian assembly against a finite difference of the assembled gradient */
    {
        double *x = malloc(sizeof(double) * n), *v = malloc(sizeof(double) * n);
        double *gp = malloc(sizeof(double) * n), *gm = malloc(sizeof(double) * n);
        double *hv = malloc(sizeof(double) * n), *xp = malloc(sizeof(double) * n);
        double *vals = malloc(sizeof(double) * sys.pattern.nnz);
        unsigned s = 7;
        for (int i = 0; i < n; i++) {
            s = s * 1103515245u + 12345u;
            x[i] = ds.mesh.X[i] * 1.03 + 0.002 * (((s >> 8) & 0xffff) / 65536.0 - 0.5);
            v[i] = ((s >> 4) & 0xff) / 256.0 - 0.5;
        }
        const double h = 1e-6;
        for (int i = 0; i < n; i++)
            xp[i] = x[i] + h * v[i];
        ed_system_energy(&sys, 0, k, xp, gp);
        for (int i = 0; i < n; i++)
            xp[i] = x[i] - h * v[i];
        ed_system_energy(&sys, 0, k, xp, gm);
        ed_system_hessian(&sys, 0, k, x, 0, vals);
        /* y = A v from the upper-triangle CSC */
        memset(hv, 0, sizeof(double) * n);
        const ed_hess_pattern *p = &sys.pattern;
        for (int c = 0; c < n; c++)
            for (int q = p->colptr[c]; q < p->colptr[c + 1]; q++) {
                int r = p->rowind[q];
                hv[r] += vals[q] * v[c];
                if (r != c)
                    hv[c] += vals[q] * v[r];
            }
        for (int i = 0; i < n; i++)
            gp[i] = (gp[i] - gm[i]) / (2 * h);
        CHECK(diffnrm(n, gp, hv) <= 1e-6 * nrm(n, hv), "assembled Hessian vs FD: %.3g / %.3g",
              diffnrm(n, gp, hv), nrm(n, hv));
        ed_system_hvp(&sys, 0, k, x, v, gm);
        CHECK(diffnrm(n, gm, hv) <= 1e-12 * nrm(n, hv), "matrix-free hvp vs assembled: %.3g",
              diffnrm(n, gm, hv));
        /* the adjoint's product from cached stress Jacobians */
        double *A = malloc(sizeof(double) * 81 * (size_t)nt);
        ed_system_stress_jacobians(&sys, k, x, A);
        ed_system_hvp_cached(&sys, 0, A, NULL, NULL, v, gm);
        CHECK(diffnrm(n, gm, hv) <= 1e-12 * nrm(n, hv), "cached hvp vs assembled: %.3g",
              diffnrm(n, gm, hv));
        free(A);
        free(x);
        free(v);
        free(gp);
        free(gm);
        free(hv);
        free(xp);
        free(vals);
    }

    ed_eval_exact ev;
    if (ed_eval_exact_init(&ev, &sys, 1, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        return 1;
    }
    ev.nopt.tol = 1e-12;
    double C, *g = malloc(sizeof(double) * nt);
    int rc = ed_eval_exact_run(&ev, k, &C, g, &err);
    CHECK(rc == 0, "exact evaluation: %s", err.msg);
    for (int j = 0; j < ds.nsamples; j++)
        CHECK(ev.fst[j].rel_res <= 1e-12 * 100, "Newton residual sample %d: %.3g", j,
              ev.fst[j].rel_res);

    /* Chebyshev forward from rest converges to the Newton solution */
    ed_cheb_params cp = {0};
    CHECK(ed_cheb_estimate(&sys, 0, k, ds.mesh.X, 200, &cp, &err) == 0, "estimate");
    CHECK(cp.rho > 0.5 && cp.rho < 1 && cp.alpha > 0, "cheb params rho %.4f alpha %.4f", cp.rho,
          cp.alpha);
    ed_cheb_work cw;
    ed_cheb_work_init(&cw, nv, &err);
    double *x = malloc(sizeof(double) * n);
    memcpy(x, ds.mesh.X, sizeof(double) * n);
    ed_forward_stats fst;
    rc = forward_chebyshev(&sys, 0, k, x, 200000, 1e-10, &cp, &cw, &fst, &err);
    CHECK(rc == 0, "Chebyshev forward converged (rc %d, residual %.3g after %d iterations)", rc,
          fst.rel_res, fst.iters);
    double dx = diffnrm(n, x, ev.x[0]), disp = diffnrm(n, ev.x[0], ds.mesh.X);
    CHECK(dx <= 1e-6 * disp, "Chebyshev vs Newton state: %.3g of displacement %.3g", dx, disp);
    printf("chebyshev forward: %d iterations, %d resets, residual %.2e, |x - x_newton| / |u| = "
           "%.2e\n",
           fst.iters, fst.line_search_cuts, fst.rel_res, dx / disp);
    /* a fixed, small count leaves a larger error: the iteration is inexact */
    memcpy(x, ds.mesh.X, sizeof(double) * n);
    forward_chebyshev(&sys, 0, k, x, 20, 0, &cp, &cw, &fst, &err);
    CHECK(fst.iters == 20 && diffnrm(n, x, ev.x[0]) > 1e3 * dx, "A=20 is inexact");

    /* Chebyshev adjoint matches the direct adjoint (ev.lam holds H^-1 r) */
    double *r = malloc(sizeof(double) * n), *lam = calloc(n, sizeof(double));
    double *hv = malloc(sizeof(double) * n);
    ed_misfit(&ds.samples[0], nv, ev.x[0], r);
    ed_adjoint_stats ast;
    rc = adjoint_chebyshev(&sys, 0, k, ev.x[0], r, lam, 0, 200000, 1e-11, &cp, &cw, hv, &ast, &err);
    CHECK(rc == 0, "Chebyshev adjoint converged (rc %d, residual %.3g, %d iterations)", rc,
          ast.rel_res, ast.iters);
    double dl = diffnrm(n, lam, ev.lam[0]);
    CHECK(dl <= 1e-7 * nrm(n, ev.lam[0]), "Chebyshev vs direct adjoint: %.3g of %.3g", dl,
          nrm(n, ev.lam[0]));
    printf("chebyshev adjoint: %d iterations, residual %.2e, relative difference %.2e\n", ast.iters,
           ast.rel_res, dl / nrm(n, ev.lam[0]));

    /* the adjoint's own optimal eta (--eta opt): a warm start 1.7 lam* is
     * scaled back to lam* (eta = 1/1.7, residual ~0 with no iteration);
     * -lam* gets eta = 0 (the lower clamp: a = 0); for a perturbed start
     * eta minimises |r - eta H lam0| (against eta (1 -+ 1e-3)) and the
     * upper clamp holds */
    {
        double *l0 = malloc(sizeof(double) * n), *hl = malloc(sizeof(double) * n);
        for (int i = 0; i < n; i++)
            l0[i] = 1.7 * ev.lam[0][i];
        rc = adjoint_chebyshev(&sys, 0, k, ev.x[0], r, l0, 10.0, 0, 0, &cp, &cw, hv, &ast, &err);
        CHECK(rc == 0 && fabs(ast.eta - 1 / 1.7) <= 1e-9 && ast.rel_res <= 1e-9 && ast.iters == 0,
              "adjoint eta of 1.7 lam*: %.12f (1/1.7 = %.12f), residual %.3g", ast.eta, 1 / 1.7,
              ast.rel_res);
        double eta_back = ast.eta;
        for (int i = 0; i < n; i++)
            l0[i] = -ev.lam[0][i];
        rc = adjoint_chebyshev(&sys, 0, k, ev.x[0], r, l0, 10.0, 0, 0, &cp, &cw, hv, &ast, &err);
        CHECK(rc == 0 && ast.eta == 0 && nrm(n, l0) == 0 && fabs(ast.rel_res - 1) <= 1e-12,
              "adjoint eta of -lam*: %.3g (0), |a| %.3g, residual %.6f (1)", ast.eta, nrm(n, l0),
              ast.rel_res);
        for (int i = 0; i < n; i++)
            l0[i] = ev.lam[0][i] * (1.3 + 0.5 * sin(0.37 * i));
        ed_system_hvp(&sys, 0, k, ev.x[0], l0, hl);
        double e = ed_eta_adjoint(r, hl, n), val[3], cand[3] = {e, e * (1 - 1e-3), e * (1 + 1e-3)};
        for (int c = 0; c < 3; c++) {
            val[c] = 0;
            for (int i = 0; i < n; i++)
                val[c] += (r[i] - cand[c] * hl[i]) * (r[i] - cand[c] * hl[i]);
        }
        CHECK(e > 0 && val[0] < val[1] && val[0] < val[2],
              "adjoint eta %.6f minimises |r - eta H lam0| (%.6e, %.6e, %.6e)", e, val[0], val[1],
              val[2]);
        double clamp = 0.5 * e;
        rc = adjoint_chebyshev(&sys, 0, k, ev.x[0], r, l0, clamp, 0, 0, &cp, &cw, hv, &ast, &err);
        CHECK(rc == 0 && ast.eta == clamp, "adjoint eta clamped to %.6f: %.6f", clamp, ast.eta);
        printf("adjoint eta: 1.7 lam* scaled by %.9f; perturbed start %.6f\n", eta_back, e);
        free(l0);
        free(hl);
    }

    /* eta of eq. 14 minimises the linearised residual |eta J d + f|:
     * compare with nearby values and with 0, 0.9 and 1 */
    {
        double *kn = malloc(sizeof(double) * nt), *xprev = malloc(sizeof(double) * n);
        double *d = malloc(sizeof(double) * n), *hd = malloc(sizeof(double) * n);
        double *gr = malloc(sizeof(double) * n);
        for (int i = 0; i < n; i++)
            xprev[i] = ds.mesh.X[i] + 0.8 * (ev.x[0][i] - ds.mesh.X[i]);
        for (int t = 0; t < nt; t++)
            kn[t] = k[t] * 0.9;
        double eta = ed_eta_linearized(&sys, 0, kn, ev.x[0], xprev, d, hd, gr);
        /* residual function of eta */
        double best = INFINITY;
        double cand[7] = {eta, eta - 0.01, eta + 0.01, 0, 0.9, 1.0, eta * 1.1};
        double val[7];
        for (int c = 0; c < 7; c++) {
            double s = 0;
            for (int i = 0; i < n; i++) {
                double e = -cand[c] * hd[i] - gr[i]; /* eta J_x d + f, J_x = -H, f = -grad */
                s += e * e;
            }
            val[c] = s;
            best = fmin(best, s);
        }
        CHECK(val[0] <= best * (1 + 1e-12), "eta* = %.4f minimises the linearised residual", eta);
        for (int c = 1; c < 7; c++)
            CHECK(val[0] <= val[c], "eta* beats eta = %.4f (%.6e vs %.6e)", cand[c], val[0],
                  val[c]);
        free(kn);
        free(xprev);
        free(d);
        free(hd);
        free(gr);
    }

    /* exact gradient against a central difference along a random direction */
    {
        double *kp = malloc(sizeof(double) * nt), *dir = malloc(sizeof(double) * nt);
        unsigned s = 11;
        double gd = 0;
        for (int t = 0; t < nt; t++) {
            s = s * 1103515245u + 12345u;
            dir[t] = k[t] * (((s >> 8) & 0xffff) / 65536.0 - 0.5);
            gd += g[t] * dir[t];
        }
        const double h = 1e-4;
        double Cp, Cm;
        for (int t = 0; t < nt; t++)
            kp[t] = k[t] + h * dir[t];
        ed_eval_exact_run(&ev, kp, &Cp, NULL, &err);
        for (int t = 0; t < nt; t++)
            kp[t] = k[t] - h * dir[t];
        ed_eval_exact_run(&ev, kp, &Cm, NULL, &err);
        CHECK_CLOSE((Cp - Cm) / (2 * h), gd, 1e-6, "adjoint gradient vs central difference");
        free(kp);
        free(dir);
    }

    free(r);
    free(lam);
    free(hv);
    free(x);
    free(g);
    ed_cheb_work_free(&cw);
    ed_eval_exact_free(&ev);
    ed_system_free(&sys);
    ed_dataset_free(&ds);
    free(k_true);
    free(info);
    return check_done();
}
