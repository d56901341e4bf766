#include "effect_model.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "system.h"

int ed_fx_model_dataset(const ed_dataset *declared, const ed_effect *fx, int nfx, ed_dataset *out,
                        ed_err *err)
{
    if (ed_effects_apply(declared, fx, nfx, out, err))
        return -1;
    double c[3];
    ed_mesh_centroid(&declared->mesh, c);
    for (int j = 0; j < out->nsamples; j++)
        ed_effects_unobserve(fx, nfx, c, out->samples[j].marker, out->samples[j].nmarker);
    return 0;
}

int ed_fx_residual(const ed_effect *fx, int nfx, const double *c, const ed_sample *mk, int J,
                   double *const *x, double *out)
{
    int o = 0;
    for (int j = 0; j < J; j++) {
        int n = mk[j].nmarker;
        double *y = out + 3 * o;
        memcpy(y, mk[j].marker, sizeof(double) * 3 * (size_t)n);
        ed_effects_unobserve(fx, nfx, c, y, n);
        for (int q = 0; q < n; q++)
            for (int i = 0; i < 3; i++)
                y[3 * q + i] = x[j][3 * mk[j].marker_v[q] + i] - y[3 * q + i];
        o += n;
    }
    return o;
}

int ed_effect_parse_spec(const char *spec, ed_effect *fx, ed_err *err)
{
    memset(fx, 0, sizeof *fx);
    char name[64];
    const char *eq = strchr(spec, '=');
    size_t l = eq ? (size_t)(eq - spec) : strlen(spec);
    if (l == 0 || l >= sizeof name)
        return ed_errf(err, "bad effect '%s' (NAME or NAME=V1,V2,...)", spec);
    memcpy(name, spec, l);
    name[l] = 0;
    fx->id = ed_effect_find(name);
    if (fx->id < 0)
        return ed_errf(err, "unknown effect '%s' (gravity, frame, compliance, patch, mooney, sag)",
                       name);
    const ed_effect_info *in = ed_effect_get_info(fx->id);
    ed_effect_neutral(fx->id, fx->theta);
    if (!eq)
        return 0;
    const char *p = eq + 1;
    for (int i = 0; i < in->np; i++) {
        char *end;
        double v = strtod(p, &end);
        if (end == p || !isfinite(v))
            return ed_errf(err, "effect %s: expected %d numbers after '=', got '%s'", in->name,
                           in->np, eq + 1);
        fx->theta[i] = v;
        p = end;
        if (i + 1 < in->np) {
            if (*p != ',')
                return ed_errf(err, "effect %s: expected %d comma-separated numbers, got '%s'",
                               in->name, in->np, eq + 1);
            p++;
        }
    }
    if (*p)
        return ed_errf(err, "effect %s: unexpected text '%s'", in->name, p);
    return 0;
}

double ed_fx_fd_step(const ed_dataset *ds, ed_effect *fx, int i)
{
    /* relative to the size of the effect's default injection (the group
     * of i: rotation and shift apart for the frame), which is computed
     * once per effect: for sag without declared gravity it takes a solve */
    const ed_effect_info *in = ed_effect_get_info(fx->id);
    int a = 0, b = in->np;
    if (fx->id == ED_FX_FRAME)
        a = i < 3 ? 0 : 3, b = a + 3;
    if (fx->fd_scale[i] == 0) {
        double def[ED_EFFECT_MAXP] = {0};
        ed_err e;
        double s = 0;
        if (ed_effect_inject_theta(fx->id, ds, NAN, 1, def, &e) == 0) {
            for (int l = a; l < b; l++)
                s += def[l] * def[l];
            s = sqrt(s);
            fx->fd_scale[i] = s > 0 ? s : 1;
        } else {
            fx->fd_scale[i] = -1; /* no default: a plain step */
        }
    }
    if (fx->fd_scale[i] < 0)
        return 1e-4;
    double v = 0;
    for (int l = a; l < b; l++)
        v += fx->theta[l] * fx->theta[l];
    v = sqrt(v);
    return 1e-4 * (v > fx->fd_scale[i] ? v : fx->fd_scale[i]);
}

/* The model at theta_i = t of fx[e], states x fixed: grad_x E of every
 * sample into g (n per sample), the fitting residuals into rf and, if ho is
 * non-NULL, the held-out ones into rh. */
static int model_at(const ed_dataset *declared, ed_effect *fx, int nfx, int e, int i, double t,
                    const double *k, double *const *x, double *g, double *rf, const ed_sample *ho,
                    double *rh, ed_err *err)
{
    double t0 = fx[e].theta[i];
    fx[e].theta[i] = t;
    ed_dataset md;
    ed_system ms;
    int rc = 0;
    if (ed_fx_model_dataset(declared, fx, nfx, &md, err)) {
        rc = -1;
    } else if (ed_system_init(&ms, &md, 0, err)) {
        ed_dataset_free(&md);
        rc = -1;
    } else {
        for (int j = 0; j < ms.nsamples && !rc; j++)
            if (!isfinite(ed_system_energy(&ms, j, k, x[j], g + (size_t)ms.n * j)))
                rc = ed_errf(err, "effect %s: a tet inverts at %s = %g",
                             ed_effect_get_info(fx[e].id)->name,
                             ed_effect_get_info(fx[e].id)->param_names[i], t);
        double c[3];
        ed_mesh_centroid(&declared->mesh, c);
        ed_fx_residual(fx, nfx, c, declared->samples, ms.nsamples, x, rf);
        if (ho)
            ed_fx_residual(fx, nfx, c, ho, ms.nsamples, x, rh);
        ed_system_free(&ms);
        ed_dataset_free(&md);
    }
    fx[e].theta[i] = t0;
    return rc;
}

int ed_fx_sensitivity(const ed_dataset *declared, ed_effect *fx, int nfx, int e, const double *k,
                      ed_eval_exact *ev, const ed_sample *heldout, double **Jfit, double **Jho,
                      int *square, ed_err *err)
{
    if (square)
        *square = 0;
    const ed_system *sys = ev->sys;
    int J = sys->nsamples, n = sys->n, np = ed_effect_get_info(fx[e].id)->np;
    int nfit = 0, nho = 0;
    for (int j = 0; j < J; j++) {
        nfit += declared->samples[j].nmarker;
        nho += heldout ? heldout[j].nmarker : 0;
    }
    double *g[2], *rf[2], *rh[2];
    for (int s = 0; s < 2; s++) {
        g[s] = malloc(sizeof(double) * (size_t)n * (size_t)J);
        rf[s] = malloc(sizeof(double) * 3 * (size_t)(nfit + 1));
        rh[s] = malloc(sizeof(double) * 3 * (size_t)(nho + 1));
    }
    double *z = malloc(sizeof(double) * (size_t)n * (size_t)J);
    int rc = 0;
    for (int s = 0; s < 2; s++)
        if (!g[s] || !rf[s] || !rh[s] || !z)
            rc = ed_errf(err, "out of memory for the effect sensitivities");
    for (int i = 0; i < np && !rc; i++) {
        double t0 = fx[e].theta[i], h = ed_fx_fd_step(declared, &fx[e], i);
        double tp = t0 + h, tm = t0 - h, den = 2 * h;
        if (fx[e].id == ED_FX_PATCH && t0 < h) {
            /* a point force spread over radius r changes the response by
             * O(r^2): at r = 0 the derivative in s = r^2 is the one that
             * exists, taken as the secant to the default radius */
            double def[ED_EFFECT_MAXP];
            ed_err e2;
            if (ed_effect_inject_theta(ED_FX_PATCH, declared, NAN, 1, def, &e2))
                def[0] = 10 * h;
            tp = def[0];
            tm = 0;
            den = def[0] * def[0];
            if (square)
                *square = 1;
        } else if (fx[e].id == ED_FX_MOONEY && tm < 0) {
            /* the fraction lives in [0, 1): a forward difference at 0 */
            tm = t0;
            den = h;
        }
        for (int s = 0; s < 2 && !rc; s++)
            rc = model_at(declared, fx, nfx, e, i, s ? tm : tp, k, ev->x, g[s], rf[s], heldout,
                          rh[s], err);
        if (rc)
            break;
        /* dx = -H^-1 dg */
        for (size_t l = 0; l < (size_t)n * J; l++)
            z[l] = (g[0][l] - g[1][l]) / den;
        for (int j = 0; j < J && !rc; j++)
            if (ed_direct_solve(&ev->dctx, &ev->fac[j], z + (size_t)n * j, z + (size_t)n * j, err))
                rc = -1;
        if (rc)
            break;
        /* dr = S dx - dy' ; the residual difference holds -dy' (at fixed x) */
        for (int pass = 0; pass < (heldout && Jho ? 2 : 1); pass++) {
            const ed_sample *mk = pass ? heldout : declared->samples;
            double *out = pass ? Jho[i] : Jfit[i], *r0 = pass ? rh[0] : rf[0],
                   *r1 = pass ? rh[1] : rf[1];
            int o = 0;
            for (int j = 0; j < J; j++)
                for (int q = 0; q < mk[j].nmarker; q++, o++)
                    for (int a = 0; a < 3; a++)
                        out[3 * o + a] = -z[(size_t)n * j + 3 * mk[j].marker_v[q] + a] +
                                         (r0[3 * o + a] - r1[3 * o + a]) / den;
        }
    }
    for (int s = 0; s < 2; s++) {
        free(g[s]);
        free(rf[s]);
        free(rh[s]);
    }
    free(z);
    return rc;
}

int ed_fx_theta_gradient(const ed_dataset *declared, ed_effect *fx, int nfx, const double *k,
                         const ed_eval_exact *ev, double *g, ed_err *err)
{
    const ed_system *sys = ev->sys;
    int J = sys->nsamples, n = sys->n, nf = 0, o = 0;
    for (int j = 0; j < J; j++)
        nf += declared->samples[j].nmarker;
    size_t nn = (size_t)n * (size_t)J, nr = 3 * (size_t)(nf + 1);
    double *gp = malloc(sizeof(double) * nn * 2), *gm = gp ? gp + nn : NULL;
    double *r = malloc(sizeof(double) * nr * 3);
    if (!gp || !r) {
        free(gp);
        free(r);
        return ed_errf(err, "out of memory for the effect gradient");
    }
    double *rp = r + nr, *rm = rp + nr, c[3];
    ed_mesh_centroid(&declared->mesh, c);
    ed_fx_residual(fx, nfx, c, declared->samples, J, ev->x, r);
    int rc = 0;
    for (int e = 0; e < nfx && !rc; e++) {
        int np = ed_effect_get_info(fx[e].id)->np;
        for (int i = 0; i < np && !rc; i++, o++) {
            double t0 = fx[e].theta[i], h = ed_fx_fd_step(declared, &fx[e], i);
            double tp = t0 + h, tm = t0 - h;
            if ((fx[e].id == ED_FX_PATCH || fx[e].id == ED_FX_MOONEY) && tm < 0)
                tm = t0; /* both live in [0, ...): a forward difference */
            if (model_at(declared, fx, nfx, e, i, tp, k, ev->x, gp, rp, NULL, NULL, err) ||
                model_at(declared, fx, nfx, e, i, tm, k, ev->x, gm, rm, NULL, NULL, err)) {
                rc = -1;
                break;
            }
            double gsum = 0;
            for (int j = 0; j < J; j++)
                for (int l = 0; l < n; l++)
                    gsum -= ev->lam[j][l] * (gp[(size_t)n * j + l] - gm[(size_t)n * j + l]);
            for (int l = 0; l < 3 * nf; l++)
                gsum += r[l] * (rp[l] - rm[l]);
            g[o] = gsum / (tp - tm);
        }
    }
    free(gp);
    free(r);
    return rc;
}

double ed_fx_lsq(double *const *J, int p, const double *r, int n, double *d)
{
    /* normal equations with a tiny relative ridge, by Cholesky (p is small) */
    double A[24 * 24], b[24], L[24 * 24];
    if (p > 24)
        p = 24;
    for (int i = 0; i < p; i++) {
        b[i] = 0;
        for (int l = 0; l < n; l++)
            b[i] -= J[i][l] * r[l];
        for (int m = 0; m <= i; m++) {
            double s = 0;
            for (int l = 0; l < n; l++)
                s += J[i][l] * J[m][l];
            A[i * p + m] = A[m * p + i] = s;
        }
    }
    for (int i = 0; i < p; i++)
        A[i * p + i] *= 1 + 1e-12;
    for (int i = 0; i < p; i++) {
        for (int m = 0; m <= i; m++) {
            double s = A[i * p + m];
            for (int l = 0; l < m; l++)
                s -= L[i * p + l] * L[m * p + l];
            if (i == m)
                L[i * p + i] = s > 0 ? sqrt(s) : 1e-300;
            else
                L[i * p + m] = s / L[m * p + m];
        }
    }
    double y[24];
    for (int i = 0; i < p; i++) {
        double s = b[i];
        for (int l = 0; l < i; l++)
            s -= L[i * p + l] * y[l];
        y[i] = s / L[i * p + i];
    }
    for (int i = p - 1; i >= 0; i--) {
        double s = y[i];
        for (int l = i + 1; l < p; l++)
            s -= L[l * p + i] * d[l];
        d[i] = s / L[i * p + i];
    }
    /* |r|^2 - |r + J d|^2 = -2 d.J^T r - |J d|^2 = 2 d.b - d.A d */
    double red = 0;
    for (int i = 0; i < p; i++) {
        red += 2 * d[i] * b[i];
        for (int m = 0; m < p; m++)
            red -= d[i] * A[i * p + m] * d[m];
    }
    return red;
}
