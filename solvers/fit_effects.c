#include "fit_effects.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "effect_model.h"
#include "eval_exact.h"
#include "log.h"

typedef struct {
    const ed_fit_callbacks *cb;
    int iter_offset, last_iter, round;
    double time_offset, last_time;
} round_rows;

static int on_round_row(void *ctx, const ed_fit_row *row)
{
    round_rows *rr = ctx;
    ed_fit_row r = *row;
    r.iter += rr->iter_offset;
    r.time_s += rr->time_offset;
    if (row->iter == 0 && rr->round > 0 && !r.event[0])
        snprintf(r.event, sizeof r.event, "effects round %d", rr->round);
    rr->last_iter = r.iter;
    rr->last_time = r.time_s;
    return rr->cb && rr->cb->row ? rr->cb->row(rr->cb->ctx, &r) : 0;
}

/* The exact misfit of the model (declared, fx) at k; keeps the evaluator
 * (states and factors) in *ev when ev_keep. */
typedef struct {
    ed_dataset md;
    ed_system sys;
    ed_eval_exact ev;
    int live;
} model_eval;

static void model_eval_free(model_eval *m)
{
    if (!m->live)
        return;
    ed_eval_exact_free(&m->ev);
    ed_system_free(&m->sys);
    ed_dataset_free(&m->md);
    m->live = 0;
}

static int model_eval_run(model_eval *m, const ed_dataset *declared, const ed_effect *fx, int nfx,
                          const double *k, double *misfit, ed_err *err)
{
    memset(m, 0, sizeof *m);
    if (ed_fx_model_dataset(declared, fx, nfx, &m->md, err))
        return -1;
    if (ed_system_init(&m->sys, &m->md, 1, err)) {
        ed_dataset_free(&m->md);
        return -1;
    }
    if (ed_eval_exact_init(&m->ev, &m->sys, 0, err)) {
        ed_system_free(&m->sys);
        ed_dataset_free(&m->md);
        return -1;
    }
    m->live = 1;
    double C;
    if (ed_eval_exact_run(&m->ev, k, &C, NULL, err)) {
        model_eval_free(m);
        return -1;
    }
    *misfit = m->ev.misfit_total;
    return 0;
}

static void theta_text(const ed_effect *fx, int nfx, char *buf, size_t n)
{
    size_t l = 0;
    buf[0] = 0;
    for (int f = 0; f < nfx && l + 32 < n; f++) {
        const ed_effect_info *in = ed_effect_get_info(fx[f].id);
        l += (size_t)snprintf(buf + l, n - l, "%s%s (", f ? ", " : "", in->name);
        for (int i = 0; i < in->np && l + 24 < n; i++)
            l += (size_t)snprintf(buf + l, n - l, "%s%.5g", i ? " " : "", fx[f].theta[i]);
        l += (size_t)snprintf(buf + l, n - l, ")");
    }
}

/* One damped Gauss-Newton step in all effects' parameters at fixed k. */
static int theta_step(const ed_dataset *declared, ed_effect *fx, int nfx, const double *k,
                      double *misfit, ed_err *err)
{
    model_eval m;
    double C0;
    if (model_eval_run(&m, declared, fx, nfx, k, &C0, err))
        return -1;
    int J = declared->nsamples, nf = 0, P = 0;
    for (int j = 0; j < J; j++)
        nf += declared->samples[j].nmarker;
    for (int f = 0; f < nfx; f++)
        P += ed_effect_get_info(fx[f].id)->np;
    int n3 = 3 * nf, rc = -1;
    double *cols[24] = {0}, *r = malloc(sizeof(double) * (size_t)(n3 + 1));
    for (int i = 0; i < P; i++)
        if (!(cols[i] = malloc(sizeof(double) * (size_t)(n3 + 1))))
            goto out;
    if (!r)
        goto out;
    double c[3];
    ed_mesh_centroid(&declared->mesh, c);
    ed_fx_residual(fx, nfx, c, declared->samples, J, m.ev.x, r);
    for (int f = 0, o = 0; f < nfx; f++) {
        if (ed_fx_sensitivity(declared, fx, nfx, f, k, &m.ev, NULL, cols + o, NULL, NULL, err))
            goto out;
        o += ed_effect_get_info(fx[f].id)->np;
    }
    double d[24];
    ed_fx_lsq(cols, P, r, n3, d);
    model_eval_free(&m);
    ed_effect save[ED_FX_COUNT];
    memcpy(save, fx, sizeof(ed_effect) * (size_t)nfx);
    double s = 1;
    for (int tries = 0; tries < 6; tries++, s *= 0.5) {
        for (int f = 0, o = 0; f < nfx; f++)
            for (int i = 0; i < ed_effect_get_info(fx[f].id)->np; i++, o++)
                fx[f].theta[i] = save[f].theta[i] + s * d[o];
        double C1;
        ed_err e2 = {{0}};
        if (model_eval_run(&m, declared, fx, nfx, k, &C1, &e2) == 0) {
            model_eval_free(&m);
            if (C1 < C0) {
                *misfit = C1;
                rc = 0;
                goto out;
            }
        } else {
            ed_log(2, "effects: trial step %.3g rejected: %s", s, e2.msg);
        }
    }
    /* no decrease: keep theta */
    for (int f = 0; f < nfx; f++)
        memcpy(fx[f].theta, save[f].theta, sizeof save[f].theta);
    *misfit = C0;
    rc = 1;
out:
    model_eval_free(&m);
    for (int i = 0; i < P; i++)
        free(cols[i]);
    free(r);
    return rc;
}

int ed_fit_with_effects(const ed_dataset *declared, ed_effect *fx, int nfx, const ed_fit_opts *o,
                        int rounds, double *k, const double *k_true, const ed_fit_callbacks *cb,
                        ed_fit_result *res, ed_err *err)
{
    int P = 0;
    for (int f = 0; f < nfx; f++)
        P += ed_effect_get_info(fx[f].id)->np;
    if (P > 24)
        return ed_errf(err, "too many effect parameters (%d; at most 24)", P);
    round_rows rr = {cb, 0, 0, 0, 0, 0};
    ed_fit_callbacks rcb = {&rr, on_round_row};
    ed_fit_result first;
    memset(&first, 0, sizeof first);
    double t0 = ed_now();
    for (int round = 0; round < rounds; round++) {
        for (int f = 0; f < nfx; f++)
            if (fx[f].id == ED_FX_SAG) {
                ed_effect_free(&fx[f]);
                if (ed_effect_prepare_sag(&fx[f], declared, k, err))
                    return -1;
            }
        char th[512];
        theta_text(fx, nfx, th, sizeof th);
        ed_log(1, "effects: round %d of %d: fitting k with %s", round + 1, rounds, th);
        ed_dataset md;
        ed_system sys;
        if (ed_fx_model_dataset(declared, fx, nfx, &md, err))
            return -1;
        if (ed_system_init(&sys, &md, 1, err)) {
            ed_dataset_free(&md);
            return -1;
        }
        rr.round = round;
        int frc = ed_fit(&sys, o, k, k_true, &rcb, res, err);
        ed_system_free(&sys);
        ed_dataset_free(&md);
        if (frc)
            return -1;
        rr.iter_offset = rr.last_iter + 1;
        rr.time_offset = rr.last_time;
        if (round == 0)
            first = *res;
        if (round == rounds - 1)
            break;
        double misfit;
        int src = theta_step(declared, fx, nfx, k, &misfit, err);
        if (src < 0)
            return -1;
        theta_text(fx, nfx, th, sizeof th);
        ed_log(1, "effects: %s: %s, exact misfit %.6e", src ? "no decrease, theta kept" : "step",
               th, misfit);
    }
    res->obj_exact_initial = first.obj_exact_initial;
    res->k_rel_err_initial = first.k_rel_err_initial;
    res->iters = rr.last_iter;
    res->time_s = ed_now() - t0;
    return 0;
}
