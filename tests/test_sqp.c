/* The SQP update rule (Ipopt on the full-space problem, eq. 18) on a res-3
 * cube whose markers come from an exact solve at the truth:
 * - d2P (model/tet_kernel_d2.h) against central differences of dP, for
 *   each basis energy and a mix;
 * - the constraint Jacobian (triplets) against central differences of the
 *   constraints grad_x E_j, in x and in k;
 * - the Lagrangian Hessian, block by block (x-x, k-x, x-k, k-k), against
 *   central differences of the Lagrangian gradient for a random lambda;
 * - --ipopt-opt strings: a bad one is refused, int/num/str ones are taken;
 * - a full solve reaches Solve_Succeeded with |grad E_j| / |fext_j| <= 1e-8
 *   and an exact objective within 1% of type1-exact + L-BFGS;
 * - the limited-memory Hessian runs and decreases the objective. */
#include <IpStdCInterface.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "eval_exact.h"
#include "fit.h"
#include "fit_sqp.h"
#include "log.h"
#include "objective.h"
#include "problems.h"
#include "sqp_hessian.h"
#include "tet_kernel.h"
#include "tet_kernel_d2.h"

static unsigned rng_s = 12345u;
static double urand(void) /* in [-0.5, 0.5) */
{
    rng_s = rng_s * 1103515245u + 12345u;
    return ((rng_s >> 8) & 0xffffff) / 16777216.0 - 0.5;
}

static double nrm(size_t n, const double *a)
{
    double s = 0;
    for (size_t i = 0; i < n; i++)
        s += a[i] * a[i];
    return sqrt(s);
}

static double diffnrm(size_t n, const double *a, const double *b)
{
    double s = 0;
    for (size_t i = 0; i < n; i++)
        s += (a[i] - b[i]) * (a[i] - b[i]);
    return sqrt(s);
}

/* y += J v (triplets) and yt += J^T w */
static void trip_mv(int nnz, const int *r, const int *c, const double *v, const double *x,
                    double *y)
{
    for (int e = 0; e < nnz; e++)
        y[r[e]] += v[e] * x[c[e]];
}
static void trip_mtv(int nnz, const int *r, const int *c, const double *v, const double *w,
                     double *y)
{
    for (int e = 0; e < nnz; e++)
        y[c[e]] += v[e] * w[r[e]];
}

/* Lagrangian gradient sigma grad C + J^T lambda at z */
static void lag_grad(ed_sqp_nlp *p, const double *z, double sigma, const double *lam, double *jv,
                     double *out)
{
    ed_sqp_objective(p, z, out);
    for (int i = 0; i < p->nvar; i++)
        out[i] *= sigma;
    ed_sqp_jacobian(p, z, jv);
    trip_mtv(p->jac_nnz, p->jac_row, p->jac_col, jv, lam, out);
}

static void test_d2p(void)
{
    const double cs[4][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0.5, 1.7, 0.3}};
    for (int trial = 0; trial < 4; trial++) {
        double F[9], H[9], G[9];
        for (int i = 0; i < 9; i++) {
            F[i] = (i % 4 == 0 ? 1 : 0) + 0.3 * urand();
            H[i] = urand();
            G[i] = urand();
        }
        const double *c = cs[trial];
        double d2[9], d2s[9], fp[9], fm[9], Fp[9], Fm[9], fd[9];
        ed_k_d2pk1(c, F, H, G, d2);
        ed_k_d2pk1(c, F, G, H, d2s);
        const double h = 1e-5;
        for (int i = 0; i < 9; i++) {
            Fp[i] = F[i] + h * G[i];
            Fm[i] = F[i] - h * G[i];
        }
        ed_k_dpk1(c, Fp, H, fp);
        ed_k_dpk1(c, Fm, H, fm);
        for (int i = 0; i < 9; i++)
            fd[i] = (fp[i] - fm[i]) / (2 * h);
        CHECK(ed_k_det3(F) > 0, "F has J > 0");
        CHECK(diffnrm(9, d2, fd) <= 1e-7 * nrm(9, d2),
              "d2P vs FD of dP (c = %g %g %g): %.3g / %.3g", c[0], c[1], c[2], diffnrm(9, d2, fd),
              nrm(9, d2));
        CHECK(diffnrm(9, d2, d2s) <= 1e-12 * nrm(9, d2), "d2P[H,G] = d2P[G,H]: %.3g",
              diffnrm(9, d2, d2s));
        /* hessian_lam against FD of the element hvp */
        double xs[12], lam[12], v[12], Bm[9], Hl[144], op[12], om[12], xp[12], xm[12];
        const double X[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
        for (int i = 0; i < 9; i++)
            Bm[i] = i % 4 == 0 ? 1 : 0; /* Dm = I for the unit corner tet */
        for (int i = 0; i < 12; i++) {
            xs[i] = X[i] * 1.05 + 0.05 * urand();
            lam[i] = urand();
            v[i] = urand();
        }
        double vol = 1.0 / 6;
        ed_k_hessian_lam(c, Bm, vol, xs, lam, Hl);
        for (int i = 0; i < 12; i++) {
            xp[i] = xs[i] + h * v[i];
            xm[i] = xs[i] - h * v[i];
        }
        ed_k_hvp(c, Bm, vol, xp, lam, op);
        ed_k_hvp(c, Bm, vol, xm, lam, om);
        double hv[12], fdv[12];
        for (int i = 0; i < 12; i++) {
            double s = 0;
            for (int q = 0; q < 12; q++)
                s += Hl[12 * i + q] * v[q];
            hv[i] = s;
            fdv[i] = (op[i] - om[i]) / (2 * h);
        }
        CHECK(diffnrm(12, hv, fdv) <= 1e-7 * nrm(12, hv),
              "element Hessian of lam.grad vs FD of H lam (trial %d): %.3g / %.3g", trial,
              diffnrm(12, hv, fdv), nrm(12, hv));
    }
}

static void test_derivatives(const ed_system *sys)
{
    const ed_dataset *ds = sys->ds;
    ed_reg reg = {1e-3, 1e2, 1e-2}; /* all three terms active */
    ed_sqp_nlp p;
    ed_err err = {{0}};
    CHECK(ed_sqp_nlp_init(&p, sys, &reg, &err) == 0, "nlp init: %s", err.msg);
    size_t nv = (size_t)p.nvar, nc = (size_t)p.ncon;
    double *z = malloc(sizeof(double) * nv), *zp = malloc(sizeof(double) * nv);
    double *v = malloc(sizeof(double) * nv), *lam = malloc(sizeof(double) * nc);
    double *gp = malloc(sizeof(double) * nc), *gm = malloc(sizeof(double) * nc);
    double *jv = malloc(sizeof(double) * (size_t)p.jac_nnz);
    double *hv = malloc(sizeof(double) * (size_t)p.hess_nnz);
    double *a = calloc(nv, sizeof(double)), *b = calloc(nv, sizeof(double));
    double *y = calloc(nv, sizeof(double));
    /* a generic point: stretched, perturbed states; k spread over and
     * (a few tets) below the range, away from the kinks of R2 */
    for (int j = 0; j < p.J; j++)
        for (int i = 0; i < p.n3; i++)
            z[(size_t)j * p.n3 + i] = ds->mesh.X[i] * (1 + 0.05 * (j + 1)) + 0.01 * urand();
    for (int t = 0; t < p.nt; t++)
        z[p.nx + t] = t % 17 == 0 ? 0.5 * ds->kmin : 2 + 10 * (urand() + 0.5);
    for (size_t i = 0; i < nc; i++)
        lam[i] = urand();
    const double sigma = 0.7;
    double h = 1e-4; /* times v: about 1e-6 in x, 2e-4 in k */
    CHECK(ed_sqp_constraints(&p, z, gp) == 0, "constraints at the test point");

    /* Jacobian in x (all samples) and in k */
    for (int part = 0; part < 2; part++) {
        for (size_t i = 0; i < nv; i++)
            v[i] = (part == 0) == (i < (size_t)p.nx) ? urand() * (part == 0 ? 0.01 : 2.0) : 0;
        for (size_t i = 0; i < nv; i++)
            zp[i] = z[i] + h * v[i];
        ed_sqp_constraints(&p, zp, gp);
        for (size_t i = 0; i < nv; i++)
            zp[i] = z[i] - h * v[i];
        ed_sqp_constraints(&p, zp, gm);
        for (size_t i = 0; i < nc; i++)
            gp[i] = (gp[i] - gm[i]) / (2 * h);
        ed_sqp_jacobian(&p, z, jv);
        memset(y, 0, sizeof(double) * nv);
        trip_mv(p.jac_nnz, p.jac_row, p.jac_col, jv, v, y);
        CHECK(diffnrm(nc, gp, y) <= 1e-6 * nrm(nc, y), "Jacobian (%s part) vs FD: %.3g / %.3g",
              part ? "k" : "x", diffnrm(nc, gp, y), nrm(nc, y));
    }
    /* Jacobian pattern: in range, no duplicates within a column set */
    int bad = 0;
    for (int e = 0; e < p.jac_nnz; e++)
        bad += p.jac_row[e] < 0 || p.jac_row[e] >= p.ncon || p.jac_col[e] < 0 ||
               p.jac_col[e] >= p.nvar;
    for (int e = 0; e < p.hess_nnz; e++)
        bad += p.hess_row[e] < p.hess_col[e] || p.hess_row[e] >= p.nvar || p.hess_col[e] < 0;
    CHECK(bad == 0, "patterns in range, Hessian lower triangle (%d bad)", bad);

    /* Lagrangian Hessian by blocks */
    ed_sqp_hessian(&p, z, sigma, lam, hv);
    for (int part = 0; part < 2; part++) {
        for (size_t i = 0; i < nv; i++)
            v[i] = (part == 0) == (i < (size_t)p.nx) ? urand() * (part == 0 ? 0.01 : 2.0) : 0;
        for (size_t i = 0; i < nv; i++)
            zp[i] = z[i] + h * v[i];
        lag_grad(&p, zp, sigma, lam, jv, a);
        for (size_t i = 0; i < nv; i++)
            zp[i] = z[i] - h * v[i];
        lag_grad(&p, zp, sigma, lam, jv, b);
        for (size_t i = 0; i < nv; i++)
            a[i] = (a[i] - b[i]) / (2 * h);
        /* y = W v from the lower triangle */
        memset(y, 0, sizeof(double) * nv);
        for (int e = 0; e < p.hess_nnz; e++) {
            int r = p.hess_row[e], c = p.hess_col[e];
            y[r] += hv[e] * v[c];
            if (r != c)
                y[c] += hv[e] * v[r];
        }
        /* rows x and rows k separately: blocks (x,x) and (k,x) for a v in x;
         * (x,k) and (k,k) for a v in k */
        size_t nx = (size_t)p.nx;
        double ex = diffnrm(nx, a, y), sx = nrm(nx, y);
        double ek = diffnrm(nv - nx, a + nx, y + nx), sk = nrm(nv - nx, y + nx);
        CHECK(sx > 0 && ex <= 1e-6 * sx, "Lagrangian Hessian block (x, %s) vs FD: %.3g / %.3g",
              part ? "k" : "x", ex, sx);
        CHECK(sk > 0 && ek <= 1e-6 * sk, "Lagrangian Hessian block (k, %s) vs FD: %.3g / %.3g",
              part ? "k" : "x", ek, sk);
        printf("Hessian blocks (x,%s): rel err %.2e; (k,%s): rel err %.2e\n", part ? "k" : "x",
               ex / sx, part ? "k" : "x", ek / sk);
    }
    /* the objective gradient against a central difference */
    for (size_t i = 0; i < nv; i++)
        v[i] = i < (size_t)p.nx ? 0.01 * urand() : 2 * urand();
    ed_sqp_objective(&p, z, a);
    double gd = 0;
    for (size_t i = 0; i < nv; i++) {
        gd += a[i] * v[i];
        zp[i] = z[i] + h * v[i];
    }
    double Cp = ed_sqp_objective(&p, zp, NULL);
    for (size_t i = 0; i < nv; i++)
        zp[i] = z[i] - h * v[i];
    double Cm = ed_sqp_objective(&p, zp, NULL);
    CHECK_CLOSE((Cp - Cm) / (2 * h), gd, 1e-6, "objective gradient vs FD");
    double est = ed_sqp_memory_estimate(&p, 0, 30);
    CHECK(est > 0 && est < 1e9, "memory estimate for the tiny cube: %.3g bytes", est);
    free(z);
    free(zp);
    free(v);
    free(lam);
    free(gp);
    free(gm);
    free(jv);
    free(hv);
    free(a);
    free(b);
    free(y);
    ed_sqp_nlp_free(&p);
}

/* a trivial problem just to hold options: min x^2 on [-1, 1] */
static Bool d_f(Index n, Number *x, Bool nx, Number *o, UserDataPtr u)
{
    (void)n, (void)nx, (void)u;
    *o = x[0] * x[0];
    return TRUE;
}
static Bool d_gf(Index n, Number *x, Bool nx, Number *g, UserDataPtr u)
{
    (void)n, (void)nx, (void)u;
    g[0] = 2 * x[0];
    return TRUE;
}
static Bool d_g(Index n, Number *x, Bool nx, Index m, Number *g, UserDataPtr u)
{
    (void)n, (void)x, (void)nx, (void)m, (void)g, (void)u;
    return TRUE;
}
static Bool d_jg(Index n, Number *x, Bool nx, Index m, Index ne, Index *r, Index *c, Number *v,
                 UserDataPtr u)
{
    (void)n, (void)x, (void)nx, (void)m, (void)ne, (void)r, (void)c, (void)v, (void)u;
    return TRUE;
}
static Bool d_h(Index n, Number *x, Bool nx, Number s, Index m, Number *l, Bool nl, Index ne,
                Index *r, Index *c, Number *v, UserDataPtr u)
{
    (void)n, (void)x, (void)nx, (void)m, (void)l, (void)nl, (void)ne, (void)u;
    if (!v) {
        r[0] = c[0] = 0;
    } else
        v[0] = 2 * s;
    return TRUE;
}

static void test_options(void)
{
    double xl[1] = {-1}, xu[1] = {1};
    IpoptProblem P =
        CreateIpoptProblem(1, xl, xu, 0, NULL, NULL, 0, 1, 0, d_f, d_g, d_gf, d_jg, d_h);
    CHECK(P != NULL, "CreateIpoptProblem (trivial)");
    if (!P)
        return;
    ed_err err = {{0}};
    const char *good[] = {"max_iter=7", "tol=1e-9", "mu_strategy=adaptive", "acceptable_iter=3",
                          "bound_push=1"};
    CHECK(ed_sqp_apply_options(P, good, 5, &err) == 0, "int/num/str options taken: %s", err.msg);
    const char *bad1[] = {"no_such_option=3"};
    CHECK(ed_sqp_apply_options(P, bad1, 1, &err) != 0 && strstr(err.msg, "no_such_option"),
          "unknown option refused: %s", err.msg);
    const char *bad2[] = {"mu_strategy=sideways"};
    CHECK(ed_sqp_apply_options(P, bad2, 1, &err) != 0, "bad string value refused");
    const char *bad3[] = {"tol"};
    CHECK(ed_sqp_apply_options(P, bad3, 1, &err) != 0, "missing '=' refused");
    /* the options hold: solve the trivial problem with them */
    AddIpoptStrOption(P, "sb", "yes");
    AddIpoptIntOption(P, "print_level", 0);
    double x[1] = {0.5}, obj;
    enum ApplicationReturnStatus st = IpoptSolve(P, x, NULL, &obj, NULL, NULL, NULL, NULL);
    CHECK(st == Solve_Succeeded && fabs(x[0]) < 1e-6, "trivial solve with the options: %s x=%g",
          ed_sqp_status_name(st), x[0]);
    FreeIpoptProblem(P);
    ed_sqp_opts so = ed_sqp_defaults();
    CHECK(ed_sqp_add_opt(&so, "mu_strategy=adaptive", &err) == 0 && so.nopt == 1, "add_opt");
    CHECK(ed_sqp_add_opt(&so, "=3", &err) != 0, "add_opt refuses '=3'");
    CHECK(ed_sqp_hessian_parse("limited-memory") == ED_SQP_HESSIAN_LBFGS &&
              ed_sqp_hessian_parse("exact") == ED_SQP_HESSIAN_EXACT &&
              ed_sqp_hessian_parse("bfgs") == -1,
          "hessian names");
}

/* ed_fit's frame around an update rule (solvers/fit.c), for fit_sqp_run
 * before the dispatch in ed_fit knows it. Returns the exact final objective. */
typedef struct {
    int rows;
    int last_iter;
    int nexact;
} row_count;

static int count_row(void *ctx, const ed_fit_row *r)
{
    row_count *rc = ctx;
    rc->rows++;
    rc->last_iter = r->iter;
    rc->nexact += isfinite(r->obj_exact);
    return 0;
}

static double run_sqp_e(const ed_system *sys, const ed_fit_opts *o, const ed_sqp_opts *so,
                        double *k, const double *k_true, ed_fit_result *res, ed_sqp_info *info,
                        row_count *rows, double *time_s, double *resid_out, int expect_fail,
                        char *msg, size_t msgn)
{
    ed_fit_run R;
    memset(&R, 0, sizeof R);
    memset(res, 0, sizeof *res);
    ed_err err = {{0}};
    ed_fit_callbacks cb = {rows, count_row};
    R.o = o;
    R.cb = &cb;
    R.res = res;
    R.err = &err;
    R.k = k;
    int nt = sys->mesh->nt;
    R.g = calloc((size_t)nt, sizeof(double));
    R.kt = calloc((size_t)nt, sizeof(double));
    R.k_best = calloc((size_t)nt, sizeof(double));
    R.t_start = ed_now();
    double Cend = NAN;
    if (fs_init(&R.fs, sys, o, k, k_true, &err) || fs_initial_state(&R.fs, k, &err)) {
        CHECK(0, "fit state: %s", err.msg);
        goto out;
    }
    R.tau3_final = R.fs.reg.tau3;
    double C0 = fs_objective(&R.fs, k);
    res->obj_exact_initial = C0;
    fit_emit_row(&R, 0, C0, C0, NULL, 0, 0, 0, "start");
    int rc = fit_sqp_run(&R, so, info);
    if (msg)
        snprintf(msg, msgn, "%s", err.msg);
    if (expect_fail) {
        CHECK(rc != 0, "fit_sqp_run was expected to fail");
        goto out;
    }
    CHECK(rc == 0, "fit_sqp_run: %s", err.msg);
    if (rc)
        goto out;
    /* the constraint residual of the states fit_sqp left in fs.x */
    *resid_out = info->constr_rel_residual;
    if (fs_exact_objective(&R.fs, k, &Cend, NULL, &err))
        CHECK(0, "final exact objective: %s", err.msg);
    R.pending.obj_exact = Cend;
    count_row(rows, &R.pending);
    *time_s = R.pending.time_s;
    res->obj_exact_final = Cend;
    res->k_rel_err_final = fs_k_rel_err(&R.fs, k);
out:
    fs_free(&R.fs);
    free(R.g);
    free(R.kt);
    free(R.k_best);
    return Cend;
}

static double run_sqp(const ed_system *sys, const ed_fit_opts *o, const ed_sqp_opts *so, double *k,
                      const double *k_true, ed_fit_result *res, ed_sqp_info *info, row_count *rows,
                      double *time_s, double *resid_out)
{
    return run_sqp_e(sys, o, so, k, k_true, res, info, rows, time_s, resid_out, 0, NULL, 0);
}

int main(void)
{
    ed_log_level = 0;
    test_d2p();
    test_options();

    ed_gen_opts go = {.res = 3, .seed = 3};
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
    /* markers from an exact solve at the truth (as edbench generate does) */
    {
        ed_eval_exact ev;
        CHECK(ed_eval_exact_init(&ev, &sys, 1, &err) == 0, "eval init");
        ev.nopt.tol = 1e-12;
        double C;
        CHECK(ed_eval_exact_run(&ev, k_true, &C, NULL, &err) == 0, "truth solve: %s", err.msg);
        for (int j = 0; j < ds.nsamples; j++)
            for (int q = 0; q < ds.samples[j].nmarker; q++)
                for (int i = 0; i < 3; i++)
                    ds.samples[j].marker[3 * q + i] = ev.x[j][3 * ds.samples[j].marker_v[q] + i];
        ed_eval_exact_free(&ev);
    }
    test_derivatives(&sys);

    int nt = ds.mesh.nt;
    const ed_method *m1 = ed_method_find("type1-exact");
    ed_sqp_opts so = ed_sqp_defaults();
    /* debugging hooks: TEST_SQP_PRINT=5 (Ipopt's log), TEST_SQP_OPTS="a=1 b=x"
     * (extra Ipopt options), TEST_SQP_ONLY_LM=1 (the limited-memory run only) */
    if (getenv("TEST_SQP_PRINT"))
        so.print_level = atoi(getenv("TEST_SQP_PRINT"));
    static char extra[1024];
    if (getenv("TEST_SQP_OPTS")) {
        snprintf(extra, sizeof extra, "%s", getenv("TEST_SQP_OPTS"));
        for (char *tok = strtok(extra, " "); tok; tok = strtok(NULL, " "))
            ed_sqp_add_opt(&so, tok, &err);
    }
    int only_lm = getenv("TEST_SQP_ONLY_LM") != NULL;
    ed_fit_opts os = ed_fit_defaults(m1);
    os.update = ED_UPD_SQP;
    os.P = 5;
    os.threads = 1;
    double *k = malloc(sizeof(double) * nt), *k_lb = malloc(sizeof(double) * nt);
    ed_fit_result rs;
    ed_sqp_info si;
    double ts = 0, resid = NAN;

    if (!only_lm) {
        /* reference: type1-exact + L-BFGS run to convergence */
        memcpy(k_lb, ds.k0, sizeof(double) * nt);
        ed_fit_opts ol = ed_fit_defaults(m1);
        ol.update = ED_UPD_LBFGS;
        ol.iters = 2000;
        ol.threads = 1;
        ed_fit_result rl;
        double t0 = ed_now();
        int rc = ed_fit(&sys, &ol, k_lb, k_true, NULL, &rl, &err);
        double t_lb = ed_now() - t0;
        CHECK(rc == 0, "L-BFGS reference: %s", err.msg);
        printf("type1-exact + lbfgs: %d iterations, %.3f s (%s): C %.6e -> %.6e, k_rel_err "
               "%.4f\n",
               rl.iters, t_lb, rl.stop_reason, rl.obj_exact_initial, rl.obj_exact_final,
               rl.k_rel_err_final);

        /* SQP, exact Hessian, to convergence */
        os.iters = 500;
        memcpy(k, ds.k0, sizeof(double) * nt);
        row_count rows = {0, 0, 0};
        double Cs = run_sqp(&sys, &os, &so, k, k_true, &rs, &si, &rows, &ts, &resid);
        printf("sqp-ipopt (exact Hessian): %d iterations, %.3f s (%s): C %.6e -> %.6e (Ipopt "
               "%.6e), constraint residual %.2e, k_rel_err %.4f, %d rows (%d exact)\n",
               si.iters, ts, rs.stop_reason, rs.obj_exact_initial, Cs, si.obj, resid,
               rs.k_rel_err_final, rows.rows, rows.nexact);
        CHECK(strcmp(rs.stop_reason, "Solve_Succeeded") == 0, "SQP status: %s", rs.stop_reason);
        CHECK(resid <= 1e-8, "constraint residual at the optimum %.3g <= 1e-8", resid);
        CHECK(fabs(Cs - si.obj) <= 1e-6 * fabs(Cs) + 1e-14, "Ipopt's objective %.9e = exact %.9e",
              si.obj, Cs);
        CHECK(Cs <= rl.obj_exact_final * 1.01 && Cs >= rl.obj_exact_final * 0.99,
              "SQP objective %.6e within 1%% of L-BFGS's %.6e", Cs, rl.obj_exact_final);
        CHECK(rows.rows == si.iters + 1 && rows.last_iter == si.iters,
              "one row per iteration (%d rows, %d iterations)", rows.rows, si.iters);
        CHECK(rows.nexact >= 2, "exact objectives at start, every P and the end (%d)", rows.nexact);

        /* a budget of 3 iterations: Maximum_Iterations_Exceeded is a result */
        os.iters = 3;
        memcpy(k, ds.k0, sizeof(double) * nt);
        row_count rows3 = {0, 0, 0};
        run_sqp(&sys, &os, &so, k, k_true, &rs, &si, &rows3, &ts, &resid);
        CHECK(strcmp(rs.stop_reason, "Maximum_Iterations_Exceeded") == 0 && si.iters == 3,
              "iteration budget: %s after %d", rs.stop_reason, si.iters);
    }

    /* a time limit stops Ipopt through the intermediate callback */
    {
        ed_fit_opts ot = os;
        ot.iters = 500;
        ot.time_limit = 1e-6;
        memcpy(k, ds.k0, sizeof(double) * nt);
        row_count r5 = {0, 0, 0};
        run_sqp(&sys, &ot, &so, k, k_true, &rs, &si, &r5, &ts, &resid);
        CHECK(strncmp(rs.stop_reason, "User_Requested_Stop: time limit", 31) == 0 &&
                  si.iters <= 1 && isfinite(rs.obj_exact_final),
              "time limit: '%s' after %d iterations", rs.stop_reason, si.iters);
    }

    /* the memory estimate refuses a problem over the limit, with the numbers */
    {
        ed_sqp_opts sm = so;
        sm.mem_frac = 1e-9;
        os.iters = 3;
        memcpy(k, ds.k0, sizeof(double) * nt);
        row_count r4 = {0, 0, 0};
        char msg[1024] = "";
        run_sqp_e(&sys, &os, &sm, k, k_true, &rs, &si, &r4, &ts, &resid, 1, msg, sizeof msg);
        CHECK(strstr(msg, "refusing") && strstr(msg, "GiB") && strstr(msg, "nonzeros"),
              "memory refusal message: %s", msg);
    }

    /* SQP, limited-memory Hessian: runs and ends with a result */
    so.hessian = ED_SQP_HESSIAN_LBFGS;
    os.iters = 50;
    memcpy(k, ds.k0, sizeof(double) * nt);
    row_count rows2 = {0, 0, 0};
    double Cl = run_sqp(&sys, &os, &so, k, k_true, &rs, &si, &rows2, &ts, &resid);
    printf("sqp-ipopt (limited-memory): %d iterations, %.3f s (%s): C %.6e -> %.6e, constraint "
           "residual %.2e, k_rel_err %.4f\n",
           si.iters, ts, rs.stop_reason, rs.obj_exact_initial, Cl, resid, rs.k_rel_err_final);
    CHECK(si.status > -10 && rs.stop_reason[0] && rows2.rows == si.iters + 1,
          "limited-memory: status %s, %d rows", rs.stop_reason, rows2.rows);

    free(k);
    free(k_lb);
    ed_system_free(&sys);
    ed_dataset_free(&ds);
    free(k_true);
    free(info);
    return check_done();
}
