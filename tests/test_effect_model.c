/* The model with effects (solvers/effect_model.h, effect_joint.h) on a
 * small cube: the residual sensitivities to each effect's parameters
 * against central differences of exact forward solves. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "effect_model.h"
#include "problems.h"

static ed_dataset cube;
static double *k_true;
static int nm3;

/* Exact residual of the model (cube, fx) at k. */
static void exact_residual(const ed_effect *fx, int nfx, const double *k, double *r)
{
    ed_dataset md;
    ed_system sys;
    ed_eval_exact ev;
    ed_err e;
    if (ed_fx_model_dataset(&cube, fx, nfx, &md, &e) || ed_system_init(&sys, &md, 1, &e) ||
        ed_eval_exact_init(&ev, &sys, 1, &e)) {
        fprintf(stderr, "model: %s\n", e.msg);
        exit(1);
    }
    ev.nopt.tol = 1e-13;
    ev.nopt.max_iter = 100;
    double C;
    if (ed_eval_exact_run(&ev, k, &C, NULL, &e)) {
        fprintf(stderr, "exact: %s\n", e.msg);
        exit(1);
    }
    double c[3];
    ed_mesh_centroid(&cube.mesh, c);
    ed_fx_residual(fx, nfx, c, cube.samples, cube.nsamples, ev.x, r);
    ed_eval_exact_free(&ev);
    ed_system_free(&sys);
    ed_dataset_free(&md);
}

static double rel_diff(const double *a, const double *b, int n)
{
    double d = 0, s = 0;
    for (int i = 0; i < n; i++) {
        d += (a[i] - b[i]) * (a[i] - b[i]);
        s += b[i] * b[i];
    }
    return sqrt(d / (s > 0 ? s : 1));
}

int main(void)
{
    ed_gen_opts o = {.res = 3, .seed = 5};
    ed_err e;
    char *info = NULL;
    if (ed_problem_cube(&o, &cube, &k_true, &info, &e)) {
        fprintf(stderr, "cube: %s\n", e.msg);
        return 1;
    }
    free(info);
    cube.density = 1;
    /* markers: rest positions shifted, so that the residual is not zero */
    for (int j = 0; j < cube.nsamples; j++) {
        nm3 += 3 * cube.samples[j].nmarker;
        for (int q = 0; q < cube.samples[j].nmarker; q++)
            for (int i = 0; i < 3; i++)
                cube.samples[j].marker[3 * q + i] =
                    cube.mesh.X[3 * cube.samples[j].marker_v[q] + i] + 0.003 * (i + 1);
    }
    int nt = cube.mesh.nt;
    double *k = malloc(sizeof(double) * (size_t)nt);
    for (int t = 0; t < nt; t++)
        k[t] = k_true[t] * (1 + 0.1 * sin(1.3 * t));
    double *rp = malloc(sizeof(double) * (size_t)nm3), *rm = malloc(sizeof(double) * (size_t)nm3);
    double *fd = malloc(sizeof(double) * (size_t)nm3);
    double *cols[ED_EFFECT_MAXP];
    for (int i = 0; i < ED_EFFECT_MAXP; i++)
        cols[i] = malloc(sizeof(double) * (size_t)nm3);

    /* each effect at a non-neutral point (sag and patch at small values) */
    for (int id = 0; id < ED_FX_COUNT; id++) {
        ed_effect fx = {.id = id};
        const ed_effect_info *in = ed_effect_get_info(id);
        CHECK(ed_effect_inject_theta(id, &cube, NAN, 7, fx.theta, &e) == 0, "%s: %s", in->name,
              e.msg);
        for (int i = 0; i < in->np; i++)
            fx.theta[i] *= 0.5;
        if (id == ED_FX_COMPLIANCE)
            fx.theta[0] = 1.7;
        if (id == ED_FX_SAG)
            CHECK(ed_effect_prepare_sag(&fx, &cube, k, &e) == 0, "sag: %s", e.msg);
        ed_dataset md;
        ed_system sys;
        ed_eval_exact ev;
        if (ed_fx_model_dataset(&cube, &fx, 1, &md, &e) || ed_system_init(&sys, &md, 1, &e) ||
            ed_eval_exact_init(&ev, &sys, 1, &e)) {
            fprintf(stderr, "%s: %s\n", in->name, e.msg);
            return 1;
        }
        ev.nopt.tol = 1e-13;
        double C;
        CHECK(ed_eval_exact_run(&ev, k, &C, NULL, &e) == 0, "%s: %s", in->name, e.msg);
        CHECK(ed_fx_sensitivity(&cube, &fx, 1, 0, k, &ev, NULL, cols, NULL, NULL, &e) == 0,
              "%s: %s", in->name, e.msg);
        for (int i = 0; i < in->np; i++) {
            double t0 = fx.theta[i], h = 1e-3 * (fabs(t0) > 0 ? fabs(t0) : 1);
            fx.theta[i] = t0 + h;
            exact_residual(&fx, 1, k, rp);
            fx.theta[i] = t0 - h;
            exact_residual(&fx, 1, k, rm);
            fx.theta[i] = t0;
            for (int l = 0; l < nm3; l++)
                fd[l] = (rp[l] - rm[l]) / (2 * h);
            double d = rel_diff(cols[i], fd, nm3);
            printf("%-10s d r / d %-6s: relative difference to central differences %.2e\n",
                   in->name, in->param_names[i], d);
            CHECK(d < 1e-4, "%s %s: %.3g", in->name, in->param_names[i], d);
        }
        ed_eval_exact_free(&ev);
        ed_system_free(&sys);
        ed_dataset_free(&md);
        ed_effect_free(&fx);
    }

    for (int i = 0; i < ED_EFFECT_MAXP; i++)
        free(cols[i]);
    free(rp);
    free(rm);
    free(fd);
    free(k);
    free(k_true);
    ed_dataset_free(&cube);
    return check_done();
}
