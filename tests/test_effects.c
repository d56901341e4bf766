/* The effect library (problems/effects.h) on a small cube: deep copies,
 * neutral effects, each model-side effect against its definition, the frame
 * map as a rigid motion, and the sag field and capture. */
#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "effects.h"
#include "problems.h"
#include "system.h"

static ed_dataset cube;
static double *k_true;

static void make_cube(int res)
{
    ed_gen_opts o = {.res = res, .seed = 3};
    ed_err e;
    char *info = NULL;
    if (ed_problem_cube(&o, &cube, &k_true, &info, &e)) {
        fprintf(stderr, "cube: %s\n", e.msg);
        exit(1);
    }
    free(info);
}

static int same(const void *a, const void *b, size_t n)
{
    if (!a || !b)
        return a == b;
    return memcmp(a, b, n) == 0;
}

static double norm3(const double *v)
{
    return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

/* Energy and gradient of sample j at x, with a fresh system. */
static double energy(const ed_dataset *ds, int j, const double *k, const double *x, double *g)
{
    ed_system sys;
    ed_err e;
    if (ed_system_init(&sys, ds, 0, &e)) {
        fprintf(stderr, "system: %s\n", e.msg);
        exit(1);
    }
    double E = ed_system_energy(&sys, j, k, x, g);
    ed_system_free(&sys);
    return E;
}

/* A perturbed state x = X + small deterministic displacement. */
static double *test_state(const ed_mesh *m, double amp)
{
    double *x = malloc(sizeof(double) * 3 * (size_t)m->nv);
    for (int i = 0; i < 3 * m->nv; i++)
        x[i] = m->X[i] + amp * sin(0.7 * i + 0.3);
    return x;
}

static void test_clone(void)
{
    ed_dataset c;
    ed_err e;
    CHECK(ed_dataset_clone(&cube, &c, &e) == 0, "clone: %s", e.msg);
    const ed_mesh *a = &cube.mesh, *b = &c.mesh;
    CHECK(a->nv == b->nv && a->nt == b->nt && a->npairs == b->npairs && a->nsurf == b->nsurf &&
              a->nsurf_tri == b->nsurf_tri && a->index_base == b->index_base,
          "mesh counts");
    CHECK(b->X != a->X && b->vol != a->vol && b->surf != a->surf, "clone shares mesh arrays");
    size_t nv = (size_t)a->nv, nt = (size_t)a->nt;
    CHECK(same(a->X, b->X, 24 * nv) && same(a->tet, b->tet, 16 * nt) &&
              same(a->vol, b->vol, 8 * nt) && same(a->Bm, b->Bm, 72 * nt) &&
              same(a->vmass, b->vmass, 8 * nv) && same(a->pairs, b->pairs, 8 * (size_t)a->npairs) &&
              same(a->surf, b->surf, 4 * (size_t)a->nsurf) &&
              same(a->surf_tri, b->surf_tri, 12 * (size_t)a->nsurf_tri),
          "mesh arrays differ");
    CHECK(same(cube.k0, c.k0, 8 * nt) && c.k0 != cube.k0, "k0");
    CHECK(c.nsamples == cube.nsamples && c.samples != cube.samples, "samples");
    int ok = 1;
    for (int j = 0; j < cube.nsamples; j++) {
        const ed_sample *s = &cube.samples[j], *d = &c.samples[j];
        ok &= s->nforce == d->nforce && s->nspring == d->nspring && s->nmarker == d->nmarker &&
              s->index_base == d->index_base;
        ok &= same(s->force_v, d->force_v, 4 * (size_t)s->nforce) &&
              same(s->force, d->force, 24 * (size_t)s->nforce) &&
              same(s->spring_v, d->spring_v, 4 * (size_t)s->nspring) &&
              same(s->anchor, d->anchor, 24 * (size_t)s->nspring) &&
              same(s->stiffness, d->stiffness, 8 * (size_t)s->nspring) &&
              same(s->marker_v, d->marker_v, 4 * (size_t)s->nmarker) &&
              same(s->marker, d->marker, 24 * (size_t)s->nmarker);
        ok &= d->force != s->force || s->nforce == 0;
    }
    CHECK(ok, "sample arrays differ");
    CHECK(same(&cube.mat, &c.mat, sizeof c.mat) && same(cube.gravity, c.gravity, 24) &&
              cube.density == c.density && cube.kmin == c.kmin && cube.kmax == c.kmax &&
              strcmp(cube.name, c.name) == 0 && cube.noise == c.noise,
          "scalars");
    /* the copy is independent: change it, the source keeps its values */
    c.mesh.X[0] += 1;
    c.samples[0].force[0] += 1;
    CHECK(cube.mesh.X[0] != c.mesh.X[0] && cube.samples[0].force[0] != c.samples[0].force[0],
          "not a deep copy");
    ed_dataset_free(&c);
    CHECK(c.samples == NULL && c.mesh.X == NULL, "free");
}

static void test_neutral(void)
{
    ed_err e;
    ed_effect fx[ED_FX_COUNT];
    memset(fx, 0, sizeof fx);
    for (int i = 0; i < ED_FX_COUNT; i++) {
        fx[i].id = i;
        ed_effect_neutral(i, fx[i].theta);
    }
    CHECK(fx[ED_FX_COMPLIANCE].theta[0] == 1 && fx[ED_FX_GRAVITY].theta[0] == 0, "neutral");
    CHECK(ed_effect_prepare_sag(&fx[ED_FX_SAG], &cube, k_true, &e) == 0, "sag: %s", e.msg);
    ed_dataset out;
    CHECK(ed_effects_apply(&cube, fx, ED_FX_COUNT, &out, &e) == 0, "apply: %s", e.msg);
    size_t n = 3 * (size_t)cube.mesh.nv;
    double *x = test_state(&cube.mesh, 0.01);
    double *g0 = malloc(8 * n), *g1 = malloc(8 * n);
    for (int j = 0; j < cube.nsamples; j++) {
        double E0 = energy(&cube, j, k_true, x, g0);
        double E1 = energy(&out, j, k_true, x, g1);
        CHECK(E0 == E1 && memcmp(g0, g1, 8 * n) == 0,
              "sample %d: neutral effects change E (%.17g "
              "vs %.17g)",
              j, E0, E1);
    }
    CHECK(memcmp(out.mesh.X, cube.mesh.X, 8 * n) == 0, "rest shape moved");
    ed_dataset_free(&out);
    /* the identity frame maps points to themselves exactly */
    double c[3];
    ed_mesh_centroid(&cube.mesh, c);
    double *p = malloc(8 * n);
    memcpy(p, cube.mesh.X, 8 * n);
    ed_effects_observe(fx, ED_FX_COUNT, c, p, cube.mesh.nv);
    CHECK(memcmp(p, cube.mesh.X, 8 * n) == 0, "frame 0 is not the identity");
    free(p);
    free(x);
    free(g0);
    free(g1);
    ed_effect_free(&fx[ED_FX_SAG]);
    CHECK(fx[ED_FX_SAG].sag_U == NULL, "free");
}

static void test_gravity(void)
{
    ed_err e;
    ed_effect fx = {.id = ED_FX_GRAVITY};
    CHECK(ed_effect_inject_theta(ED_FX_GRAVITY, &cube, NAN, 5, fx.theta, &e) == 0, "inject: %s",
          e.msg);
    /* the default: density |g| V is a quarter of the mean declared force sum */
    double V = 0, F = 0;
    for (int t = 0; t < cube.mesh.nt; t++)
        V += cube.mesh.vol[t];
    for (int j = 0; j < cube.nsamples; j++)
        for (int q = 0; q < cube.samples[j].nforce; q++)
            F += norm3(cube.samples[j].force + 3 * q);
    F /= cube.nsamples;
    CHECK_CLOSE(cube.density * norm3(fx.theta) * V, 0.25 * F, 1e-12, "default gravity");
    CHECK_CLOSE(ed_effect_value(ED_FX_GRAVITY, fx.theta), norm3(fx.theta), 1e-15, "value");
    double th2[ED_EFFECT_MAXP], th3[ED_EFFECT_MAXP];
    ed_effect_inject_theta(ED_FX_GRAVITY, &cube, 2.0, 5, th2, &e);
    ed_effect_inject_theta(ED_FX_GRAVITY, &cube, 2.0, 6, th3, &e);
    CHECK_CLOSE(norm3(th2), 2.0, 1e-15, "given magnitude");
    CHECK(memcmp(th2, th3, sizeof th2) != 0, "the direction does not depend on the seed");
    CHECK(fabs(th2[0] / norm3(th2) - fx.theta[0] / norm3(fx.theta)) < 1e-15,
          "same seed, same direction");

    ed_dataset out, ref;
    CHECK(ed_effects_apply(&cube, &fx, 1, &out, &e) == 0, "apply: %s", e.msg);
    ed_dataset_clone(&cube, &ref, &e);
    for (int i = 0; i < 3; i++)
        ref.gravity[i] = cube.gravity[i] + fx.theta[i];
    size_t n = 3 * (size_t)cube.mesh.nv;
    double *x = test_state(&cube.mesh, 0.01), *g0 = malloc(8 * n), *g1 = malloc(8 * n);
    double E0 = energy(&ref, 1, k_true, x, g0), E1 = energy(&out, 1, k_true, x, g1);
    CHECK(E0 == E1 && memcmp(g0, g1, 8 * n) == 0, "gravity apply != gravity set");
    double Ed = energy(&cube, 1, k_true, x, g0);
    /* the extra energy is exactly -density g . sum_v vmass_v x_v */
    double w = 0;
    for (int v = 0; v < cube.mesh.nv; v++)
        for (int i = 0; i < 3; i++)
            w += cube.density * fx.theta[i] * cube.mesh.vmass[v] * x[3 * v + i];
    CHECK_CLOSE(E1 - Ed, -w, 1e-9, "gravity work");
    free(x);
    free(g0);
    free(g1);
    ed_dataset_free(&out);
    ed_dataset_free(&ref);
}

static void test_compliance(void)
{
    ed_err e;
    ed_effect fx = {.id = ED_FX_COMPLIANCE, .theta = {3.0}};
    ed_dataset out;
    CHECK(ed_effects_apply(&cube, &fx, 1, &out, &e) == 0, "apply: %s", e.msg);
    int ok = 1;
    for (int j = 0; j < cube.nsamples; j++)
        for (int q = 0; q < cube.samples[j].nspring; q++)
            ok &= out.samples[j].stiffness[q] == cube.samples[j].stiffness[q] / 3.0;
    CHECK(ok, "springs not divided by the factor");
    ed_dataset_free(&out);
    fx.theta[0] = 0;
    CHECK(ed_effects_apply(&cube, &fx, 1, &out, &e) != 0 && strstr(e.msg, "compliance") &&
              !strchr(e.msg, '\n'),
          "compliance 0 accepted: %s", e.msg);
    CHECK(ed_effect_check_value(ED_FX_COMPLIANCE, -1, &e) != 0, "negative factor accepted");
    double th[ED_EFFECT_MAXP];
    CHECK(ed_effect_inject_theta(ED_FX_COMPLIANCE, &cube, NAN, 1, th, &e) == 0 && th[0] == 3,
          "default 3");
}

static void test_patch(void)
{
    ed_err e;
    const ed_mesh *m = &cube.mesh;
    double r0[ED_EFFECT_MAXP];
    CHECK(ed_effect_inject_theta(ED_FX_PATCH, &cube, NAN, 1, r0, &e) == 0, "inject: %s", e.msg);
    CHECK_CLOSE(r0[0], 3 * ed_mesh_mean_surface_edge(m), 1e-15, "default radius");
    /* cube res 4: surface edges 1/4 and sqrt(2)/4 */
    CHECK(r0[0] > 0.75 && r0[0] < 3 * sqrt(2) / 4, "mean surface edge %g", r0[0] / 3);
    char *surf = calloc((size_t)m->nv, 1);
    for (int i = 0; i < m->nsurf; i++)
        surf[m->surf[i]] = 1;
    double radii[2] = {0.3, r0[0]};
    for (int ri = 0; ri < 2; ri++) {
        double r = radii[ri];
        ed_effect fx = {.id = ED_FX_PATCH, .theta = {r}};
        ed_dataset out;
        CHECK(ed_effects_apply(&cube, &fx, 1, &out, &e) == 0, "apply: %s", e.msg);
        for (int j = 0; j < cube.nsamples; j++) {
            const ed_sample *s = &cube.samples[j], *d = &out.samples[j];
            double F0[3] = {0}, F1[3] = {0};
            for (int q = 0; q < s->nforce; q++)
                for (int i = 0; i < 3; i++)
                    F0[i] += s->force[3 * q + i];
            int inside = 1;
            for (int q = 0; q < d->nforce; q++) {
                for (int i = 0; i < 3; i++)
                    F1[i] += d->force[3 * q + i];
                /* every new force sits on the surface within r of a declared one */
                double dmin = INFINITY;
                for (int p = 0; p < s->nforce; p++) {
                    const double *a = m->X + 3 * d->force_v[q], *b = m->X + 3 * s->force_v[p];
                    double dd[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
                    dmin = fmin(dmin, norm3(dd));
                }
                inside &= dmin < r && surf[d->force_v[q]];
            }
            double dF[3] = {F1[0] - F0[0], F1[1] - F0[1], F1[2] - F0[2]};
            CHECK(norm3(dF) <= 1e-13 * norm3(F0), "sample %d r %g: total force %g changed by %g", j,
                  r, norm3(F0), norm3(dF));
            CHECK(inside, "sample %d r %g: a force outside the radius", j, r);
            CHECK(d->nforce > s->nforce, "sample %d r %g: not spread (%d -> %d forces)", j, r,
                  s->nforce, d->nforce);
        }
        ed_dataset_free(&out);
    }
    /* below the nearest neighbour distance (1/4) each force stays put */
    ed_effect fx = {.id = ED_FX_PATCH, .theta = {0.2}};
    ed_dataset out;
    CHECK(ed_effects_apply(&cube, &fx, 1, &out, &e) == 0, "apply: %s", e.msg);
    for (int j = 0; j < cube.nsamples; j++) {
        const ed_sample *s = &cube.samples[j], *d = &out.samples[j];
        CHECK(s->nforce == d->nforce &&
                  memcmp(s->force_v, d->force_v, 4 * (size_t)s->nforce) == 0 &&
                  memcmp(s->force, d->force, 24 * (size_t)s->nforce) == 0,
              "sample %d: a small radius moved the forces", j);
    }
    ed_dataset_free(&out);
    /* the weights of one force, computed here from the definition */
    ed_dataset one;
    ed_dataset_clone(&cube, &one, &e);
    ed_sample *s = &one.samples[0];
    int v = s->force_v[1];
    s->nforce = 1;
    s->force_v[0] = v;
    double f[3] = {0.3, -0.2, 0.5};
    memcpy(s->force, f, sizeof f);
    double r = 0.6, *area = calloc((size_t)m->nv, sizeof(double));
    for (int t = 0; t < m->nsurf_tri; t++) {
        const int *tv = m->surf_tri + 3 * t;
        double a[3], b[3];
        for (int i = 0; i < 3; i++) {
            a[i] = m->X[3 * tv[1] + i] - m->X[3 * tv[0] + i];
            b[i] = m->X[3 * tv[2] + i] - m->X[3 * tv[0] + i];
        }
        double cr[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                        a[0] * b[1] - a[1] * b[0]};
        for (int k = 0; k < 3; k++)
            area[tv[k]] += norm3(cr) / 6;
    }
    double *w = calloc((size_t)m->nv, sizeof(double)), W = 0;
    for (int u = 0; u < m->nv; u++) {
        double dd[3] = {m->X[3 * u] - m->X[3 * v], m->X[3 * u + 1] - m->X[3 * v + 1],
                        m->X[3 * u + 2] - m->X[3 * v + 2]};
        double d = norm3(dd);
        if (surf[u] && d < r)
            W += w[u] = area[u] * pow(1 - d * d / (r * r), 2);
    }
    fx.theta[0] = r;
    CHECK(ed_effects_apply(&one, &fx, 1, &out, &e) == 0, "apply: %s", e.msg);
    const ed_sample *d = &out.samples[0];
    int nexp = 0, ok = 1;
    for (int u = 0; u < m->nv; u++)
        nexp += w[u] > 0;
    for (int q = 0; q < d->nforce; q++)
        for (int i = 0; i < 3; i++)
            ok &= fabs(d->force[3 * q + i] - f[i] * w[d->force_v[q]] / W) <= 1e-15;
    CHECK(ok && d->nforce == nexp, "patch weights (%d forces, expected %d)", d->nforce, nexp);
    ed_dataset_free(&out);
    ed_dataset_free(&one);
    free(area);
    free(w);
    free(surf);
}

static void test_mooney(void)
{
    ed_err e;
    ed_effect fx = {.id = ED_FX_MOONEY, .theta = {0}};
    ed_dataset mr0, mr;
    CHECK(ed_effects_apply(&cube, &fx, 1, &mr0, &e) == 0, "apply: %s", e.msg);
    CHECK(memcmp(mr0.mat.base, cube.mat.base, 24) == 0 &&
              memcmp(mr0.mat.dir, cube.mat.dir, 24) == 0,
          "fraction 0 changes the material");
    ed_dataset_free(&mr0);
    fx.theta[0] = 0.5;
    CHECK(ed_effects_apply(&cube, &fx, 1, &mr, &e) == 0, "apply: %s", e.msg);
    /* small-strain moduli 2 (c0 + c2) and 2 c1 + 4 c2 at a few k */
    for (int t = 0; t < 3; t++) {
        double k = 1.0 + 3.0 * t, a[3], b[3];
        ed_coef(&cube.mat, k, a);
        ed_coef(&mr.mat, k, b);
        CHECK_CLOSE(2 * (a[0] + a[2]), 2 * (b[0] + b[2]), 1e-15, "shear modulus");
        CHECK_CLOSE(2 * a[1] + 4 * a[2], 2 * b[1] + 4 * b[2], 1e-15, "lambda");
        CHECK_CLOSE(b[2], 0.5 * (b[0] + b[2]), 1e-15, "I2 share of the shear modulus");
    }
    /* the linearised stress: central differences of the force at the rest
     * shape agree; the large-strain energy does not */
    const ed_mesh *m = &cube.mesh;
    size_t n = 3 * (size_t)m->nv;
    double *v = malloc(8 * n), *xp = malloc(8 * n), *xm = malloc(8 * n);
    double *gp = malloc(8 * n), *gm = malloc(8 * n), *d0 = malloc(8 * n), *d1 = malloc(8 * n);
    for (size_t i = 0; i < n; i++)
        v[i] = cos(1.3 * (double)i) + 0.5 * sin(0.11 * (double)i * (double)i);
    double h = 1e-6;
    const ed_dataset *dss[2] = {&cube, &mr};
    double *ds[2] = {d0, d1};
    for (int q = 0; q < 2; q++) {
        for (size_t i = 0; i < n; i++) {
            xp[i] = m->X[i] + h * v[i];
            xm[i] = m->X[i] - h * v[i];
        }
        energy(dss[q], 0, k_true, xp, gp);
        energy(dss[q], 0, k_true, xm, gm);
        for (size_t i = 0; i < n; i++)
            ds[q][i] = (gp[i] - gm[i]) / (2 * h);
    }
    double dn = 0, nn = 0;
    for (size_t i = 0; i < n; i++) {
        dn += (d1[i] - d0[i]) * (d1[i] - d0[i]);
        nn += d0[i] * d0[i];
    }
    CHECK(sqrt(dn) <= 1e-6 * sqrt(nn), "linearised force differs: rel %.3g", sqrt(dn / nn));
    /* large strain: a 40% stretch along x */
    for (int i = 0; i < m->nv; i++) {
        xp[3 * i] = 1.4 * m->X[3 * i];
        xp[3 * i + 1] = m->X[3 * i + 1];
        xp[3 * i + 2] = m->X[3 * i + 2];
    }
    double Ea = energy(&cube, 0, k_true, xp, NULL), Eb = energy(&mr, 0, k_true, xp, NULL);
    CHECK(fabs(Ea - Eb) > 1e-3 * fabs(Ea), "large-strain energy: %g vs %g", Ea, Eb);
    fx.theta[0] = 1.0;
    ed_dataset bad;
    CHECK(ed_effects_apply(&cube, &fx, 1, &bad, &e) != 0 && strstr(e.msg, "mooney"),
          "fraction 1 accepted");
    CHECK(ed_effect_check_value(ED_FX_MOONEY, -0.1, &e) != 0, "fraction -0.1 accepted");
    ed_dataset_free(&mr);
    free(v);
    free(xp);
    free(xm);
    free(gp);
    free(gm);
    free(d0);
    free(d1);
}

static void test_frame(void)
{
    ed_err e;
    double c[3];
    ed_mesh_centroid(&cube.mesh, c);
    for (int i = 0; i < 3; i++)
        CHECK_CLOSE(c[i], 0.5, 1e-14, "cube centroid");
    ed_effect fx = {.id = ED_FX_FRAME};
    CHECK(ed_effect_inject_theta(ED_FX_FRAME, &cube, NAN, 9, fx.theta, &e) == 0, "inject: %s",
          e.msg);
    CHECK_CLOSE(ed_effect_value(ED_FX_FRAME, fx.theta), 0.5, 1e-14, "default angle");
    CHECK_CLOSE(norm3(fx.theta + 3), 0.005 * sqrt(3.0), 1e-14, "default shift");
    /* a large rotation too: the map must stay exactly rigid */
    ed_effect big = fx;
    for (int i = 0; i < 3; i++)
        big.theta[i] *= 60;
    const ed_effect *cases[2] = {&fx, &big};
    int nv = cube.mesh.nv;
    double *p = malloc(sizeof(double) * 3 * (size_t)nv);
    for (int q = 0; q < 2; q++) {
        memcpy(p, cube.mesh.X, sizeof(double) * 3 * (size_t)nv);
        ed_effects_observe(cases[q], 1, c, p, nv);
        double worst = 0, moved = 0;
        for (int a = 0; a < nv; a += 3)
            for (int b = a + 1; b < nv; b += 2) {
                double d0[3], d1[3];
                for (int i = 0; i < 3; i++) {
                    d0[i] = cube.mesh.X[3 * a + i] - cube.mesh.X[3 * b + i];
                    d1[i] = p[3 * a + i] - p[3 * b + i];
                }
                worst = fmax(worst, fabs(norm3(d1) - norm3(d0)));
            }
        for (int a = 0; a < nv; a++) {
            double d[3] = {p[3 * a] - cube.mesh.X[3 * a], p[3 * a + 1] - cube.mesh.X[3 * a + 1],
                           p[3 * a + 2] - cube.mesh.X[3 * a + 2]};
            moved = fmax(moved, norm3(d));
        }
        CHECK(worst < 1e-12, "case %d: distances change by %g", q, worst);
        CHECK(moved > 1e-3, "case %d: nothing moved", q);
        /* orientation kept (a rotation, not a reflection) */
        double vol0 = ed_tet_signed_volume(cube.mesh.X, cube.mesh.tet);
        double vol1 = ed_tet_signed_volume(p, cube.mesh.tet);
        CHECK_CLOSE(vol0, vol1, 1e-12, "tet volume");
    }
    /* a quarter turn about z through c, then a shift */
    ed_effect qt = {.id = ED_FX_FRAME, .theta = {0, 0, 3.14159265358979323846 / 2, 0.1, 0.2, 0.3}};
    double pt[3] = {c[0] + 1, c[1], c[2] + 0.25};
    ed_effects_observe(&qt, 1, c, pt, 1);
    CHECK(fabs(pt[0] - (c[0] + 0.1)) < 1e-15 && fabs(pt[1] - (c[1] + 1 + 0.2)) < 1e-15 &&
              fabs(pt[2] - (c[2] + 0.25 + 0.3)) < 1e-15,
          "quarter turn: (%g, %g, %g)", pt[0], pt[1], pt[2]);
    free(p);
}

/* max_v |A_v - B_v| */
static double maxdiff(const double *a, const double *b, int nv)
{
    double w = 0;
    for (int v = 0; v < nv; v++) {
        double d[3] = {a[3 * v] - b[3 * v], a[3 * v + 1] - b[3 * v + 1],
                       a[3 * v + 2] - b[3 * v + 2]};
        w = fmax(w, norm3(d));
    }
    return w;
}

static void test_sag(void)
{
    ed_err e;
    double d[3];
    ed_sag_direction(&cube, d);
    CHECK(d[0] == 0 && d[1] == 0 && d[2] == -1, "sag direction without gravity");
    ed_effect fx = {.id = ED_FX_SAG};
    CHECK(ed_effect_prepare_sag(&fx, &cube, k_true, &e) == 0, "prepare: %s", e.msg);
    /* H U = b with sample 0's springs and the unit body force only */
    ed_dataset body;
    ed_dataset_clone(&cube, &body, &e);
    body.nsamples = 1;
    body.samples[0].nforce = 0;
    body.samples[0].nmarker = 0;
    memcpy(body.gravity, d, sizeof d);
    ed_system sys;
    CHECK(ed_system_init(&sys, &body, 0, &e) == 0, "system: %s", e.msg);
    size_t n = 3 * (size_t)cube.mesh.nv;
    double *HU = malloc(8 * n);
    ed_system_hvp(&sys, 0, k_true, cube.mesh.X, fx.sag_U, HU);
    double rn = 0, bn = 0, down = 0;
    for (size_t i = 0; i < n; i++) {
        rn += (HU[i] - sys.fext[0][i]) * (HU[i] - sys.fext[0][i]);
        bn += sys.fext[0][i] * sys.fext[0][i];
    }
    for (int v = 0; v < cube.mesh.nv; v++)
        down += fx.sag_U[3 * v + 2];
    CHECK(sqrt(rn) <= 1e-10 * sqrt(bn), "H U - b: rel %.3g", sqrt(rn / bn));
    CHECK(down < 0, "the sag does not go down");
    free(HU);
    ed_system_free(&sys);
    body.nsamples = cube.nsamples;
    ed_dataset_free(&body);
    /* default: the farthest vertex moves 2% of the diagonal at k0 */
    double th[ED_EFFECT_MAXP];
    CHECK(ed_effect_inject_theta(ED_FX_SAG, &cube, NAN, 1, th, &e) == 0, "inject: %s", e.msg);
    ed_effect f0 = {.id = ED_FX_SAG};
    ed_effect_prepare_sag(&f0, &cube, cube.k0, &e);
    double *zero = calloc(n, sizeof(double)), *u0 = malloc(8 * n);
    for (size_t i = 0; i < n; i++)
        u0[i] = th[0] * f0.sag_U[i];
    CHECK_CLOSE(maxdiff(u0, zero, cube.mesh.nv), 0.02 * sqrt(3.0), 1e-12, "default sag");
    ed_effect_free(&f0);
    free(u0);
    free(zero);
    /* the capture, undone to first order: the error falls as theta^2 */
    double err[2], disp[2];
    for (int q = 0; q < 2; q++) {
        double theta = th[0] / (1 << q);
        ed_dataset cap, rec;
        ed_dataset_clone(&cube, &cap, &e);
        CHECK(ed_effect_sag_capture(&cap, k_true, theta, &e) == 0, "capture: %s", e.msg);
        ed_effect s = {.id = ED_FX_SAG, .theta = {theta}};
        CHECK(ed_effect_prepare_sag(&s, &cap, k_true, &e) == 0, "prepare: %s", e.msg);
        CHECK(ed_effects_apply(&cap, &s, 1, &rec, &e) == 0, "apply: %s", e.msg);
        disp[q] = maxdiff(cap.mesh.X, cube.mesh.X, cube.mesh.nv);
        err[q] = maxdiff(rec.mesh.X, cube.mesh.X, cube.mesh.nv);
        /* anchors stay; the mesh was re-prepared */
        CHECK(memcmp(cap.samples[0].anchor, cube.samples[0].anchor,
                     24 * (size_t)cube.samples[0].nspring) == 0,
              "anchors moved");
        double V0 = 0, V1 = 0;
        for (int t = 0; t < cube.mesh.nt; t++) {
            V0 += cap.mesh.vol[t];
            V1 += ed_tet_signed_volume(cap.mesh.X, cap.mesh.tet + 4 * t);
        }
        CHECK_CLOSE(V0, V1, 1e-12, "captured mesh not re-prepared");
        ed_effect_free(&s);
        ed_dataset_free(&cap);
        ed_dataset_free(&rec);
    }
    printf("sag: displacement %.4g / %.4g, first-order error %.3g / %.3g (ratio %.3f)\n", disp[0],
           disp[1], err[0], err[1], err[0] / err[1]);
    CHECK(err[0] < 0.1 * disp[0], "not first order: error %g of %g", err[0], disp[0]);
    CHECK(err[0] / err[1] > 3.5 && err[0] / err[1] < 4.5, "error ratio %g (expected ~4)",
          err[0] / err[1]);
    /* the secant field is exact at its theta0: the capture is undone to the
     * accuracy of the exact sag solves, far below the first-order error */
    {
        ed_dataset cap, rec;
        ed_dataset_clone(&cube, &cap, &e);
        CHECK(ed_effect_sag_capture(&cap, k_true, th[0], &e) == 0, "capture: %s", e.msg);
        ed_effect s = {.id = ED_FX_SAG, .theta = {th[0]}};
        CHECK(ed_effect_prepare_sag_secant(&s, &cap, k_true, th[0], &e) == 0, "secant: %s", e.msg);
        CHECK(ed_effects_apply(&cap, &s, 1, &rec, &e) == 0, "apply: %s", e.msg);
        double es = maxdiff(rec.mesh.X, cube.mesh.X, cube.mesh.nv);
        printf("sag: secant field at theta0 undoes the capture to %.3g (first order: %.3g)\n", es,
               err[0]);
        CHECK(es < 1e-5 * disp[0] && es < 1e-2 * err[0], "secant error %g (first order %g)", es,
              err[0]);
        ed_effect_free(&s);
        ed_dataset_free(&cap);
        ed_dataset_free(&rec);
    }
    /* with declared gravity: its direction, and its magnitude as the default */
    ed_dataset gd;
    ed_dataset_clone(&cube, &gd, &e);
    gd.gravity[1] = -2.5;
    ed_sag_direction(&gd, d);
    CHECK(d[0] == 0 && d[1] == -1 && d[2] == 0, "sag direction with gravity");
    CHECK(ed_effect_inject_theta(ED_FX_SAG, &gd, NAN, 1, th, &e) == 0 && th[0] == 2.5,
          "sag default with gravity: %g", th[0]);
    gd.density = 0;
    CHECK(ed_effect_inject_theta(ED_FX_SAG, &gd, NAN, 1, th, &e) != 0 && strstr(e.msg, "density"),
          "sag with density 0 accepted");
    ed_dataset_free(&gd);
    /* errors */
    ed_effect nu = {.id = ED_FX_SAG, .theta = {0.1}};
    ed_dataset out;
    CHECK(ed_effects_apply(&cube, &nu, 1, &out, &e) != 0 && strstr(e.msg, "sag"),
          "sag without U accepted");
    nu.sag_U = calloc(n, sizeof(double));
    for (size_t i = 2; i < n; i += 3)
        nu.sag_U[i] = cube.mesh.X[i]; /* z -> (1 - 2 theta) z: inverted at theta 1 */
    nu.theta[0] = 1.0;
    CHECK(ed_effects_apply(&cube, &nu, 1, &out, &e) != 0 && strstr(e.msg, "sag") &&
              strstr(e.msg, "inverts"),
          "inverting sag accepted: %s", e.msg);
    ed_effect_free(&nu);
    ed_effect_free(&fx);
}

static void test_registry(void)
{
    const char *names[] = {"gravity", "frame", "compliance", "patch", "mooney", "sag"};
    int np[] = {3, 6, 1, 1, 1, 1};
    for (int i = 0; i < ED_FX_COUNT; i++) {
        CHECK(ed_effect_find(names[i]) == i, "%s", names[i]);
        const ed_effect_info *in = ed_effect_get_info(i);
        CHECK(in && in->np == np[i] && in->units && in->summary && in->param_names[np[i] - 1],
              "%s info", names[i]);
    }
    CHECK(ed_effect_find("wind") == -1 && ed_effect_find("") == -1 && !ed_effect_get_info(6),
          "unknown");
}

/* layers (outside the library): the stripes' factor 1 + A sin(2 pi c.d / w)
 * at each tet centroid, a unit seeded direction, the wavelength of four
 * mean surface edges, deterministic for a seed, and stripes of both signs
 * (a mean factor near 1 over the cube's 384 tets). Not in the registry. */
static void test_layers(void)
{
    const ed_mesh *m = &cube.mesh;
    int nt = m->nt;
    double *ka = malloc(sizeof(double) * (size_t)nt), *kb = malloc(sizeof(double) * (size_t)nt);
    double da[3], db[3], wa, wb;
    ed_layers_stiffness(m, k_true, 0.4, 7, ka, da, &wa);
    ed_layers_stiffness(m, k_true, 0.4, 7, kb, db, &wb);
    CHECK(same(ka, kb, sizeof(double) * (size_t)nt) && same(da, db, sizeof da) && wa == wb,
          "layers: deterministic");
    CHECK(fabs(norm3(da) - 1) < 1e-14, "layers: unit direction (%.17g)", norm3(da));
    CHECK(fabs(wa - 4 * ed_mesh_mean_surface_edge(m)) < 1e-15 * wa, "layers: wavelength %g", wa);
    double worst = 0, mean = 0, lo = 2, hi = 0;
    for (int t = 0; t < nt; t++) {
        double c[3] = {0, 0, 0};
        for (int a = 0; a < 4; a++)
            for (int i = 0; i < 3; i++)
                c[i] += 0.25 * m->X[3 * (size_t)m->tet[4 * t + a] + i];
        double f = 1 + 0.4 * sin(2 * 3.14159265358979323846 *
                                 (c[0] * da[0] + c[1] * da[1] + c[2] * da[2]) / wa);
        worst = fmax(worst, fabs(ka[t] - k_true[t] * f) / k_true[t]);
        mean += ka[t] / k_true[t] / nt;
        lo = fmin(lo, ka[t] / k_true[t]);
        hi = fmax(hi, ka[t] / k_true[t]);
    }
    CHECK(worst < 1e-14, "layers: factor as defined (worst %.3g)", worst);
    CHECK(lo >= 0.6 - 1e-12 && hi <= 1.4 + 1e-12 && lo < 0.8 && hi > 1.2,
          "layers: stripes of both signs within 1 +- A (%.3f..%.3f)", lo, hi);
    CHECK(fabs(mean - 1) < 0.1, "layers: mean factor %.4f", mean);
    ed_layers_stiffness(m, k_true, 0.4, 8, kb, db, &wb);
    CHECK(!same(da, db, sizeof da), "layers: another seed, another direction");
    ed_err e;
    CHECK(ed_layers_check_value(1, &e) && ed_layers_check_value(-0.1, &e) &&
              !ed_layers_check_value(0, &e) && !ed_layers_check_value(NAN, &e),
          "layers: value range [0, 1)");
    CHECK(ed_effect_find("layers") == -1, "layers: not a library effect");
    free(ka);
    free(kb);
}

int main(void)
{
    /* bit-identity checks compare whole gradients: one thread */
    omp_set_num_threads(1);
    make_cube(4);
    test_registry();
    test_clone();
    test_neutral();
    test_gravity();
    test_compliance();
    test_patch();
    test_mooney();
    test_frame();
    test_sag();
    test_layers();
    ed_dataset_free(&cube);
    free(k_true);
    return check_done();
}
