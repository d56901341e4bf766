/* The effect library (effects.h, docs/effects.md): the registry, the
 * injected parameters, the model side (ed_effects_apply), the observation
 * side (ed_effects_observe) and deep copies of datasets. The sag field and
 * the sagged capture are in effects_sag.c. */
#include "effects.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "rng.h"

#define FX_PI 3.14159265358979323846

static const ed_effect_info infos[ED_FX_COUNT] = {
    {"gravity",
     3,
     {"gx", "gy", "gz"},
     "length/s^2",
     "an undeclared body acceleration; VALUE = its magnitude (direction drawn from the seed)"},
    {"frame",
     6,
     {"wx", "wy", "wz", "tx", "ty", "tz"},
     "degrees",
     "markers seen in a rotated and shifted frame; VALUE = the rotation angle"},
    {"compliance",
     1,
     {"factor"},
     "factor",
     "springs softer than declared; VALUE = the factor (stiffness = declared / VALUE)"},
    {"patch",
     1,
     {"radius"},
     "length",
     "each force spread over the surface within a radius; VALUE = the radius"},
    {"mooney",
     1,
     {"fraction"},
     "fraction",
     "a Mooney-Rivlin I2 term; VALUE = its fraction of the shear modulus, in [0, 1)"},
    {"sag",
     1,
     {"accel"},
     "length/s^2",
     "the captured rest shape sagged under a body acceleration; VALUE = the acceleration"},
};

const ed_effect_info *ed_effect_get_info(int id)
{
    return id >= 0 && id < ED_FX_COUNT ? &infos[id] : NULL;
}

int ed_effect_find(const char *name)
{
    if (!name)
        return -1;
    for (int i = 0; i < ED_FX_COUNT; i++)
        if (strcmp(name, infos[i].name) == 0)
            return i;
    return -1;
}

void ed_effect_neutral(int id, double *theta)
{
    for (int i = 0; i < ED_EFFECT_MAXP; i++)
        theta[i] = 0;
    if (id == ED_FX_COMPLIANCE)
        theta[0] = 1;
}

int ed_effect_check_value(int id, double value, ed_err *err)
{
    const ed_effect_info *in = ed_effect_get_info(id);
    if (!in)
        return ed_errf(err, "unknown effect id %d", id);
    if (isnan(value))
        return 0; /* the default */
    if (!isfinite(value))
        return ed_errf(err, "effect %s: VALUE must be finite", in->name);
    switch (id) {
    case ED_FX_GRAVITY:
        if (value < 0)
            return ed_errf(err,
                           "effect gravity: VALUE (the acceleration magnitude) must be >= 0, "
                           "got %g",
                           value);
        break;
    case ED_FX_FRAME:
        if (fabs(value) > 180)
            return ed_errf(err,
                           "effect frame: VALUE (the rotation angle in degrees) must be in "
                           "[-180, 180], got %g",
                           value);
        break;
    case ED_FX_COMPLIANCE:
        if (!(value > 0))
            return ed_errf(err,
                           "effect compliance: VALUE (the softening factor) must be > 0, "
                           "got %g",
                           value);
        break;
    case ED_FX_PATCH:
        if (value < 0)
            return ed_errf(err, "effect patch: VALUE (the radius) must be >= 0, got %g", value);
        break;
    case ED_FX_MOONEY:
        if (!(value >= 0 && value < 1))
            return ed_errf(err, "effect mooney: VALUE (the I2 fraction) must be in [0, 1), got %g",
                           value);
        break;
    case ED_FX_SAG:
        if (value < 0)
            return ed_errf(err, "effect sag: VALUE (the acceleration) must be >= 0, got %g", value);
        break;
    }
    return 0;
}

double ed_effect_value(int id, const double *theta)
{
    switch (id) {
    case ED_FX_GRAVITY:
        return sqrt(theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2]);
    case ED_FX_FRAME:
        return sqrt(theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2]) * 180.0 /
               FX_PI;
    default:
        return theta[0];
    }
}

/* ---- geometry helpers ---------------------------------------------------- */

double ed_mesh_bbox_diagonal(const ed_mesh *m)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t v = 0; v < (size_t)m->nv; v++)
        for (int c = 0; c < 3; c++) {
            double x = m->X[3 * v + c];
            lo[c] = x < lo[c] ? x : lo[c];
            hi[c] = x > hi[c] ? x : hi[c];
        }
    double s = 0;
    for (int c = 0; c < 3; c++)
        s += (hi[c] - lo[c]) * (hi[c] - lo[c]);
    return m->nv > 0 ? sqrt(s) : 0;
}

static double dist3(const double *a, const double *b)
{
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    return sqrt(dx * dx + dy * dy + dz * dz);
}

static double tri_area(const double *a, const double *b, const double *c)
{
    double u[3], w[3];
    for (int i = 0; i < 3; i++) {
        u[i] = b[i] - a[i];
        w[i] = c[i] - a[i];
    }
    double n0 = u[1] * w[2] - u[2] * w[1], n1 = u[2] * w[0] - u[0] * w[2],
           n2 = u[0] * w[1] - u[1] * w[0];
    return 0.5 * sqrt(n0 * n0 + n1 * n1 + n2 * n2);
}

double ed_mesh_mean_surface_edge(const ed_mesh *m)
{
    double s = 0;
    for (int f = 0; f < m->nsurf_tri; f++) {
        const int *t = m->surf_tri + 3 * f;
        for (int e = 0; e < 3; e++)
            s += dist3(m->X + 3 * (size_t)t[e], m->X + 3 * (size_t)t[(e + 1) % 3]);
    }
    return m->nsurf_tri > 0 ? s / (3.0 * m->nsurf_tri) : 0;
}

/* A third of the adjacent boundary triangles' areas per vertex (nv). */
static double *surface_areas(const ed_mesh *m, ed_err *err)
{
    double *a = ed_calloc((size_t)m->nv, sizeof *a, err);
    if (!a)
        return NULL;
    for (int f = 0; f < m->nsurf_tri; f++) {
        const int *t = m->surf_tri + 3 * f;
        double ar =
            tri_area(m->X + 3 * (size_t)t[0], m->X + 3 * (size_t)t[1], m->X + 3 * (size_t)t[2]) /
            3.0;
        for (int e = 0; e < 3; e++)
            a[t[e]] += ar;
    }
    return a;
}

void ed_mesh_centroid(const ed_mesh *m, double *c)
{
    double s[3] = {0, 0, 0}, V = 0;
    for (int t = 0; t < m->nt; t++) {
        const int *tv = m->tet + 4 * t;
        double v = ed_tet_signed_volume(m->X, tv);
        for (int i = 0; i < 3; i++) {
            double ci = 0;
            for (int a = 0; a < 4; a++)
                ci += m->X[3 * (size_t)tv[a] + i];
            s[i] += v * 0.25 * ci;
        }
        V += v;
    }
    for (int i = 0; i < 3; i++)
        c[i] = V != 0 ? s[i] / V : 0;
}

static void random_unit(ed_rng *r, double *u)
{
    for (;;) {
        double n = 0;
        for (int i = 0; i < 3; i++) {
            u[i] = ed_rng_normal(r);
            n += u[i] * u[i];
        }
        n = sqrt(n);
        if (n > 1e-6) {
            for (int i = 0; i < 3; i++)
                u[i] /= n;
            return;
        }
    }
}

/* ---- injected parameters ------------------------------------------------- */

static double total_volume(const ed_mesh *m)
{
    double V = 0;
    for (int t = 0; t < m->nt; t++)
        V += m->vol ? m->vol[t] : ed_tet_signed_volume(m->X, m->tet + 4 * t);
    return V;
}

int ed_effect_inject_theta(int id, const ed_dataset *ds, double value, unsigned long seed,
                           double *theta, ed_err *err)
{
    if (ed_effect_check_value(id, value, err))
        return -1;
    ed_effect_neutral(id, theta);
    ed_rng rng;
    ed_rng_seed(&rng, (uint64_t)seed, 0x4546ull + (uint64_t)id);
    int dflt = isnan(value);
    double diag = ed_mesh_bbox_diagonal(&ds->mesh);
    switch (id) {
    case ED_FX_GRAVITY: {
        if (dflt) {
            if (!(ds->density > 0))
                return ed_errf(err, "effect gravity: the dataset's density is 0, so a body "
                                    "acceleration has no force");
            double mean = 0;
            for (int j = 0; j < ds->nsamples; j++) {
                const ed_sample *s = &ds->samples[j];
                for (int q = 0; q < s->nforce; q++) {
                    const double *f = s->force + 3 * q;
                    mean += sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
                }
            }
            mean /= ds->nsamples > 0 ? ds->nsamples : 1;
            if (!(mean > 0))
                return ed_errf(err, "effect gravity: the samples declare no forces to scale the "
                                    "default from; give gravity=VALUE");
            value = 0.25 * mean / (ds->density * total_volume(&ds->mesh));
        }
        double u[3];
        random_unit(&rng, u);
        for (int i = 0; i < 3; i++)
            theta[i] = value * u[i];
        return 0;
    }
    case ED_FX_FRAME: {
        if (dflt)
            value = 0.5;
        double ax[3], sh[3];
        random_unit(&rng, ax);
        random_unit(&rng, sh);
        double ang = value * FX_PI / 180.0, len = 0.005 * diag;
        for (int i = 0; i < 3; i++) {
            theta[i] = ang * ax[i];
            theta[3 + i] = len * sh[i];
        }
        return 0;
    }
    case ED_FX_COMPLIANCE:
        theta[0] = dflt ? 3.0 : value;
        return 0;
    case ED_FX_PATCH:
        theta[0] = dflt ? 3.0 * ed_mesh_mean_surface_edge(&ds->mesh) : value;
        return 0;
    case ED_FX_MOONEY:
        theta[0] = dflt ? 0.5 : value;
        return 0;
    case ED_FX_SAG: {
        if (!(ds->density > 0))
            return ed_errf(err, "effect sag: the dataset's density is 0, so a body acceleration "
                                "cannot sag it");
        if (!dflt) {
            theta[0] = value;
            return 0;
        }
        double g = sqrt(ds->gravity[0] * ds->gravity[0] + ds->gravity[1] * ds->gravity[1] +
                        ds->gravity[2] * ds->gravity[2]);
        if (g > 0) {
            theta[0] = g;
            return 0;
        }
        /* No declared gravity: the acceleration whose linear sag at k0 moves
         * the farthest vertex by 2% of the bounding-box diagonal. */
        if (!ds->k0)
            return ed_errf(err, "effect sag: the dataset has no initial k for the default");
        ed_effect fx = {.id = ED_FX_SAG};
        if (ed_effect_prepare_sag(&fx, ds, ds->k0, err))
            return -1;
        double umax = 0;
        for (size_t v = 0; v < (size_t)ds->mesh.nv; v++) {
            const double *u = fx.sag_U + 3 * v;
            double n = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
            umax = n > umax ? n : umax;
        }
        ed_effect_free(&fx);
        if (!(umax > 0))
            return ed_errf(err, "effect sag: a unit acceleration does not move the body");
        theta[0] = 0.02 * diag / umax;
        return 0;
    }
    }
    return ed_errf(err, "unknown effect id %d", id);
}

/* ---- deep copy ------------------------------------------------------------ */

static int dup_array(void **dst, const void *src, size_t n, size_t size, ed_err *err)
{
    *dst = NULL;
    if (!src)
        return 0;
    *dst = ed_calloc(n > 0 ? n : 1, size, err);
    if (!*dst)
        return -1;
    if (n > 0)
        memcpy(*dst, src, n * size);
    return 0;
}

#define DUP(dst, src, n, err) dup_array((void **)&(dst), (src), (size_t)(n), sizeof *(src), err)

int ed_dataset_clone(const ed_dataset *src, ed_dataset *dst, ed_err *err)
{
    *dst = *src;
    ed_mesh *m = &dst->mesh;
    const ed_mesh *sm = &src->mesh;
    /* Clear every pointer first, so that a failure part way frees only ours. */
    m->X = m->vol = m->Bm = m->vmass = NULL;
    m->tet = m->pairs = m->surf = m->surf_tri = NULL;
    dst->samples = NULL;
    dst->k0 = NULL;
    int nt = sm->nt, nv = sm->nv;
    if (DUP(m->X, sm->X, 3 * (size_t)nv, err) || DUP(m->tet, sm->tet, 4 * (size_t)nt, err) ||
        DUP(m->vol, sm->vol, nt, err) || DUP(m->Bm, sm->Bm, 9 * (size_t)nt, err) ||
        DUP(m->vmass, sm->vmass, nv, err) ||
        DUP(m->pairs, sm->pairs, 2 * (size_t)sm->npairs, err) ||
        DUP(m->surf, sm->surf, sm->nsurf, err) ||
        DUP(m->surf_tri, sm->surf_tri, 3 * (size_t)sm->nsurf_tri, err) ||
        DUP(dst->k0, src->k0, nt, err))
        goto fail;
    if (src->samples) {
        int J = src->nsamples;
        dst->samples = ed_calloc((size_t)(J > 0 ? J : 1), sizeof *dst->samples, err);
        if (!dst->samples)
            goto fail;
        for (int j = 0; j < J; j++) {
            const ed_sample *s = &src->samples[j];
            ed_sample *d = &dst->samples[j];
            *d = *s;
            d->force_v = d->spring_v = d->marker_v = NULL;
            d->force = d->anchor = d->stiffness = d->marker = NULL;
            if (DUP(d->force_v, s->force_v, s->nforce, err) ||
                DUP(d->force, s->force, 3 * (size_t)s->nforce, err) ||
                DUP(d->spring_v, s->spring_v, s->nspring, err) ||
                DUP(d->anchor, s->anchor, 3 * (size_t)s->nspring, err) ||
                DUP(d->stiffness, s->stiffness, s->nspring, err) ||
                DUP(d->marker_v, s->marker_v, s->nmarker, err) ||
                DUP(d->marker, s->marker, 3 * (size_t)s->nmarker, err)) {
                /* samples past j are zeroed by calloc; sample j is partial */
                goto fail;
            }
        }
    }
    return 0;
fail:
    ed_dataset_free(dst);
    return -1;
}

/* ---- the model side ------------------------------------------------------ */

/* Spreads every force of s over the surface vertices within r of its vertex
 * (weights area_u (1 - (d/r)^2)^2, normalised), merging per vertex. */
static int spread_forces(ed_sample *s, const ed_mesh *m, const double *area, double r, double *acc,
                         char *touched, ed_err *err)
{
    memset(acc, 0, sizeof(double) * 3 * (size_t)m->nv);
    memset(touched, 0, (size_t)m->nv);
    for (int q = 0; q < s->nforce; q++) {
        int v = s->force_v[q];
        const double *xv = m->X + 3 * (size_t)v, *f = s->force + 3 * q;
        double W = 0;
        for (int i = 0; i < m->nsurf; i++) {
            int u = m->surf[i];
            double d = dist3(m->X + 3 * (size_t)u, xv);
            if (d < r) {
                double z = 1 - (d / r) * (d / r);
                W += area[u] * z * z;
            }
        }
        if (!(W > 0)) {
            for (int c = 0; c < 3; c++)
                acc[3 * (size_t)v + c] += f[c];
            touched[v] = 1;
            continue;
        }
        for (int i = 0; i < m->nsurf; i++) {
            int u = m->surf[i];
            double d = dist3(m->X + 3 * (size_t)u, xv);
            if (d < r) {
                double z = 1 - (d / r) * (d / r), w = area[u] * z * z / W;
                if (w > 0) {
                    for (int c = 0; c < 3; c++)
                        acc[3 * (size_t)u + c] += w * f[c];
                    touched[u] = 1;
                }
            }
        }
    }
    int n = 0;
    for (int v = 0; v < m->nv; v++)
        n += touched[v];
    int *fv = ed_calloc((size_t)(n > 0 ? n : 1), sizeof *fv, err);
    double *ff = ed_calloc((size_t)(n > 0 ? n : 1) * 3, sizeof *ff, err);
    if (!fv || !ff) {
        free(fv);
        free(ff);
        return -1;
    }
    n = 0;
    for (int v = 0; v < m->nv; v++)
        if (touched[v]) {
            fv[n] = v;
            for (int c = 0; c < 3; c++)
                ff[3 * n + c] = acc[3 * (size_t)v + c];
            n++;
        }
    free(s->force_v);
    free(s->force);
    s->force_v = fv;
    s->force = ff;
    s->nforce = n;
    return 0;
}

static int apply_patch(ed_dataset *ds, double r, ed_err *err)
{
    if (!(r >= 0) || !isfinite(r))
        return ed_errf(err, "effect patch: the radius must be finite and >= 0, got %g", r);
    if (r == 0)
        return 0;
    const ed_mesh *m = &ds->mesh;
    double *area = surface_areas(m, err);
    double *acc = ed_calloc(3 * (size_t)m->nv, sizeof *acc, err);
    char *touched = ed_calloc((size_t)m->nv, 1, err);
    int rc = area && acc && touched ? 0 : -1;
    for (int j = 0; j < ds->nsamples && !rc; j++)
        rc = spread_forces(&ds->samples[j], m, area, r, acc, touched, err);
    free(area);
    free(acc);
    free(touched);
    return rc;
}

static int apply_sag(ed_dataset *ds, const ed_effect *e, ed_err *err)
{
    double th = e->theta[0];
    if (!isfinite(th))
        return ed_errf(err, "effect sag: theta must be finite, got %g", th);
    if (!e->sag_U)
        return ed_errf(err, "effect sag: the sag field is not prepared (ed_effect_prepare_sag)");
    if (th == 0)
        return 0;
    ed_mesh *m = &ds->mesh;
    for (size_t i = 0; i < 3 * (size_t)m->nv; i++)
        m->X[i] -= th * e->sag_U[i];
    for (int t = 0; t < m->nt; t++)
        if (!(ed_tet_signed_volume(m->X, m->tet + 4 * t) > 0))
            return ed_errf(err, "effect sag: the rest shape X - %g U inverts tet %d", th,
                           t + m->index_base);
    int nflip = 0;
    if (ed_mesh_prepare(m, "effect sag", &nflip, err))
        return -1;
    if (nflip)
        return ed_errf(err, "effect sag: the rest shape X - %g U inverts %d tets", th, nflip);
    return 0;
}

int ed_effects_apply(const ed_dataset *declared, const ed_effect *fx, int nfx, ed_dataset *out,
                     ed_err *err)
{
    if (ed_dataset_clone(declared, out, err))
        return -1;
    for (int e = 0; e < nfx; e++) {
        const double *th = fx[e].theta;
        int rc = 0;
        switch (fx[e].id) {
        case ED_FX_GRAVITY:
            for (int i = 0; i < 3; i++) {
                if (!isfinite(th[i])) {
                    rc = ed_errf(err, "effect gravity: theta must be finite");
                    break;
                }
                out->gravity[i] += th[i];
            }
            break;
        case ED_FX_FRAME:
            break; /* observation side only */
        case ED_FX_COMPLIANCE:
            if (!(th[0] > 0) || !isfinite(th[0])) {
                rc = ed_errf(err, "effect compliance: the factor must be finite and > 0, got %g",
                             th[0]);
                break;
            }
            if (th[0] != 1)
                for (int j = 0; j < out->nsamples; j++) {
                    ed_sample *s = &out->samples[j];
                    for (int q = 0; q < s->nspring; q++)
                        s->stiffness[q] /= th[0];
                }
            break;
        case ED_FX_PATCH:
            rc = apply_patch(out, th[0], err);
            break;
        case ED_FX_MOONEY:
            if (!(th[0] >= 0 && th[0] < 1)) {
                rc =
                    ed_errf(err, "effect mooney: the I2 fraction must be in [0, 1), got %g", th[0]);
                break;
            }
            out->mat.mr_fraction = th[0];
            ed_material_finish(&out->mat);
            break;
        case ED_FX_SAG:
            rc = apply_sag(out, &fx[e], err);
            break;
        default:
            rc = ed_errf(err, "unknown effect id %d", fx[e].id);
        }
        if (rc) {
            ed_dataset_free(out);
            return -1;
        }
    }
    return 0;
}

/* ---- the observation side ------------------------------------------------ */

/* y = x + (R - I)(x - c) + t, with R - I = sin(a) K + (1 - cos a) K^2 for the
 * unit axis's cross-product matrix K (Rodrigues), so that w = 0 maps every
 * point to itself exactly. */
/* M = R(w) - I by Rodrigues' formula (row-major). */
static void frame_matrix(const double *th, double *M)
{
    double a = sqrt(th[0] * th[0] + th[1] * th[1] + th[2] * th[2]);
    for (int i = 0; i < 9; i++)
        M[i] = 0;
    if (!(a > 0))
        return;
    double k[3] = {th[0] / a, th[1] / a, th[2] / a};
    double K[9] = {0, -k[2], k[1], k[2], 0, -k[0], -k[1], k[0], 0};
    /* 1 - cos a loses digits for small a: 2 sin^2(a/2) does not */
    double s = sin(a), sh = sin(0.5 * a), cm = 2 * sh * sh;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double K2 = 0;
            for (int l = 0; l < 3; l++)
                K2 += K[3 * i + l] * K[3 * l + j];
            M[3 * i + j] = s * K[3 * i + j] + cm * K2;
        }
}

/* y = c + R (x - c) + t = x + M (x - c) + t, or (inverse) its undoing
 * x = c + R^T (y - c - t) = (y - t) + M^T (y - c - t). */
static void frame_map(const double *th, const double *c, double *pts, int n, int inverse)
{
    double M[9];
    frame_matrix(th, M);
    for (int p = 0; p < n; p++) {
        double *x = pts + 3 * (size_t)p, r[3], d[3];
        for (int i = 0; i < 3; i++)
            r[i] = x[i] - c[i] - (inverse ? th[3 + i] : 0);
        for (int i = 0; i < 3; i++)
            d[i] = inverse
                       ? M[i] * r[0] + M[3 + i] * r[1] + M[6 + i] * r[2] - th[3 + i]
                       : M[3 * i] * r[0] + M[3 * i + 1] * r[1] + M[3 * i + 2] * r[2] + th[3 + i];
        for (int i = 0; i < 3; i++)
            x[i] += d[i];
    }
}

void ed_effects_observe(const ed_effect *fx, int nfx, const double *centroid, double *pts, int n)
{
    for (int e = 0; e < nfx; e++)
        if (fx[e].id == ED_FX_FRAME)
            frame_map(fx[e].theta, centroid, pts, n, 0);
}

void ed_effects_unobserve(const ed_effect *fx, int nfx, const double *centroid, double *pts, int n)
{
    /* the frames compose as y = F_last(... F_first(x)): undo them backwards */
    for (int e = nfx - 1; e >= 0; e--)
        if (fx[e].id == ED_FX_FRAME)
            frame_map(fx[e].theta, centroid, pts, n, 1);
}

void ed_effect_free(ed_effect *fx)
{
    if (!fx)
        return;
    free(fx->sag_U);
    fx->sag_U = NULL;
}
