#include "effect_model.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "system.h"

/* R(w) by Rodrigues' formula, row-major. */
static void rotation(const double *w, double *R)
{
    double th = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    double a = th > 1e-300 ? sin(th) / th : 1.0;
    double b = th > 1e-300 ? (1 - cos(th)) / (th * th) : 0.5;
    double K[9] = {0, -w[2], w[1], w[2], 0, -w[0], -w[1], w[0], 0};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double kk = 0;
            for (int l = 0; l < 3; l++)
                kk += K[3 * i + l] * K[3 * l + j];
            R[3 * i + j] = (i == j) + a * K[3 * i + j] + b * kk;
        }
}

void ed_fx_unobserve(const ed_effect *fx, int nfx, const double *c, double *pts, int n)
{
    /* the frames compose as y = F_last(... F_first(x)): undo them backwards */
    for (int f = nfx - 1; f >= 0; f--) {
        if (fx[f].id != ED_FX_FRAME)
            continue;
        double R[9];
        rotation(fx[f].theta, R);
        const double *t = fx[f].theta + 3;
        for (int q = 0; q < n; q++) {
            double d[3], *p = pts + 3 * q;
            for (int i = 0; i < 3; i++)
                d[i] = p[i] - c[i] - t[i];
            for (int i = 0; i < 3; i++)
                p[i] = c[i] + R[i] * d[0] + R[3 + i] * d[1] + R[6 + i] * d[2];
        }
    }
}

int ed_fx_model_dataset(const ed_dataset *declared, const ed_effect *fx, int nfx, ed_dataset *out,
                        ed_err *err)
{
    if (ed_effects_apply(declared, fx, nfx, out, err))
        return -1;
    double c[3];
    ed_mesh_centroid(&declared->mesh, c);
    for (int j = 0; j < out->nsamples; j++)
        ed_fx_unobserve(fx, nfx, c, out->samples[j].marker, out->samples[j].nmarker);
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
        ed_fx_unobserve(fx, nfx, c, y, n);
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

double ed_fx_fd_step(const ed_dataset *ds, int id, int i, const double *theta)
{
    /* relative to the size of the effect's default injection (the group
     * of i: rotation and shift apart for the frame) */
    double def[ED_EFFECT_MAXP] = {0};
    ed_err e;
    const ed_effect_info *in = ed_effect_get_info(id);
    double s = 0, v = 0;
    if (ed_effect_inject_theta(id, ds, NAN, 1, def, &e) == 0) {
        int a = 0, b = in->np;
        if (id == ED_FX_FRAME)
            a = i < 3 ? 0 : 3, b = a + 3;
        for (int l = a; l < b; l++) {
            s += def[l] * def[l];
            v += theta[l] * theta[l];
        }
    }
    s = sqrt(s);
    v = sqrt(v);
    if (!(s > 0))
        s = 1;
    double h = 1e-4 * (v > s ? v : s);
    return h;
}

int ed_fx_sensitivity(const ed_dataset *declared, ed_effect *fx, int nfx, int e, const double *k,
                      ed_eval_exact *ev, const ed_sample *heldout, double **Jfit, double **Jho,
                      int *square, ed_err *err)
{
    if (square)
        *square = 0;
    const ed_system *sys = ev->sys;
    int J = sys->nsamples, n = sys->n, np = ed_effect_get_info(fx[e].id)->np;
    double c[3];
    ed_mesh_centroid(&declared->mesh, c);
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
        double t0 = fx[e].theta[i], h = ed_fx_fd_step(declared, fx[e].id, i, fx[e].theta);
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
        for (int s = 0; s < 2 && !rc; s++) {
            fx[e].theta[i] = s ? tm : tp;
            ed_dataset md;
            memset(&md, 0, sizeof md);
            ed_system ms;
            if (ed_fx_model_dataset(declared, fx, nfx, &md, err)) {
                rc = -1;
                break;
            }
            if (ed_system_init(&ms, &md, 0, err)) {
                ed_dataset_free(&md);
                rc = -1;
                break;
            }
            for (int j = 0; j < J; j++)
                if (!isfinite(ed_system_energy(&ms, j, k, ev->x[j], g[s] + (size_t)n * j)))
                    rc = ed_errf(err, "effect %s: a tet inverts at the step %g of %s",
                                 ed_effect_get_info(fx[e].id)->name, h,
                                 ed_effect_get_info(fx[e].id)->param_names[i]);
            /* the data side: markers mapped back at theta +- h */
            ed_fx_residual(fx, nfx, c, declared->samples, J, ev->x, rf[s]);
            if (heldout)
                ed_fx_residual(fx, nfx, c, heldout, J, ev->x, rh[s]);
            ed_system_free(&ms);
            ed_dataset_free(&md);
        }
        fx[e].theta[i] = t0;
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
    double c[3];
    ed_mesh_centroid(&declared->mesh, c);
    double *gp = malloc(sizeof(double) * (size_t)n * 2), *gm = gp ? gp + n : NULL;
    double *r = malloc(sizeof(double) * 3 * (size_t)(nf + 1) * 3);
    if (!gp || !r) {
        free(gp);
        free(r);
        return ed_errf(err, "out of memory for the effect gradient");
    }
    double *rp = r + 3 * (nf + 1), *rm = rp + 3 * (nf + 1);
    ed_fx_residual(fx, nfx, c, declared->samples, J, ev->x, r);
    int rc = 0;
    for (int e = 0; e < nfx && !rc; e++) {
        int np = ed_effect_get_info(fx[e].id)->np;
        for (int i = 0; i < np && !rc; i++, o++) {
            double t0 = fx[e].theta[i], h = ed_fx_fd_step(declared, fx[e].id, i, fx[e].theta);
            double tp = t0 + h, tm = t0 - h;
            if ((fx[e].id == ED_FX_PATCH || fx[e].id == ED_FX_MOONEY) && tm < 0)
                tm = t0; /* both live in [0, ...): a forward difference */
            double gsum = 0;
            ed_dataset mp, mm;
            ed_system sp, sm;
            fx[e].theta[i] = tp;
            int a = ed_fx_model_dataset(declared, fx, nfx, &mp, err);
            fx[e].theta[i] = tm;
            int b = a ? -1 : ed_fx_model_dataset(declared, fx, nfx, &mm, err);
            fx[e].theta[i] = t0;
            if (a || b) {
                if (!a)
                    ed_dataset_free(&mp);
                rc = -1;
                break;
            }
            if (ed_system_init(&sp, &mp, 0, err) || ed_system_init(&sm, &mm, 0, err)) {
                ed_dataset_free(&mp);
                ed_dataset_free(&mm);
                rc = -1;
                break;
            }
            for (int j = 0; j < J; j++) {
                ed_system_energy(&sp, j, k, ev->x[j], gp);
                ed_system_energy(&sm, j, k, ev->x[j], gm);
                for (int l = 0; l < n; l++)
                    gsum -= ev->lam[j][l] * (gp[l] - gm[l]);
            }
            fx[e].theta[i] = tp;
            ed_fx_residual(fx, nfx, c, declared->samples, J, ev->x, rp);
            fx[e].theta[i] = tm;
            ed_fx_residual(fx, nfx, c, declared->samples, J, ev->x, rm);
            fx[e].theta[i] = t0;
            for (int l = 0; l < 3 * nf; l++)
                gsum += r[l] * (rp[l] - rm[l]);
            g[o] = gsum / (tp - tm);
            ed_system_free(&sp);
            ed_system_free(&sm);
            ed_dataset_free(&mp);
            ed_dataset_free(&mm);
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
