#include "fit_effects.h"

#include <lbfgs.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "effect_model.h"
#include "eval_exact.h"
#include "log.h"
#include "objective.h"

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

/* The model (declared, fx) with its system and exact evaluator (not run). */
static int model_eval_open(model_eval *m, const ed_dataset *declared, const ed_effect *fx, int nfx,
                           int threads, ed_err *err)
{
    memset(m, 0, sizeof *m);
    if (ed_fx_model_dataset(declared, fx, nfx, &m->md, err))
        return -1;
    if (ed_system_init(&m->sys, &m->md, 1, err)) {
        ed_dataset_free(&m->md);
        return -1;
    }
    if (ed_eval_exact_init(&m->ev, &m->sys, threads, err)) {
        ed_system_free(&m->sys);
        ed_dataset_free(&m->md);
        return -1;
    }
    m->live = 1;
    return 0;
}

static int model_eval_run(model_eval *m, const ed_dataset *declared, const ed_effect *fx, int nfx,
                          const double *k, double *misfit, ed_err *err)
{
    if (model_eval_open(m, declared, fx, nfx, 0, err))
        return -1;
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

/* The sag fields at the current k and theta (their secant depends on both). */
static int refresh_sag_fields(const ed_dataset *declared, ed_effect *fx, int nfx, const double *k,
                              ed_err *err)
{
    for (int f = 0; f < nfx; f++)
        if (fx[f].id == ED_FX_SAG) {
            ed_effect_free(&fx[f]);
            if (ed_effect_prepare_sag_secant(&fx[f], declared, k, fx[f].theta[0], err))
                return -1;
        }
    return 0;
}

/* ---- joint L-BFGS over (k, theta) with exact solves --------------------- */

typedef struct {
    const ed_dataset *declared;
    ed_effect *fx;
    int nfx, nt, P;
    double scale[24];
    double **x; /* warm states */
    const ed_fit_opts *o;
    const double *k_true;
    const ed_fit_callbacks *cb;
    double t0, C0, kerr0;
    int it, evals, stop;
    double last_C;
} joint_ctx;

static double k_rel_err(const double *k, const double *kt, int nt)
{
    return kt ? ed_rel_l2_dist(k, kt, nt, NULL) : NAN;
}

static void set_theta(joint_ctx *c, const double *z)
{
    for (int f = 0, o = 0; f < c->nfx; f++)
        for (int i = 0; i < ed_effect_get_info(c->fx[f].id)->np; i++, o++)
            c->fx[f].theta[i] = z[c->nt + o] * c->scale[o];
}

/* C(k, theta) and its gradient: the adjoint for k (eval_exact) and for
 * theta (ed_fx_theta_gradient); INFINITY rejects a trial step. */
static lbfgsfloatval_t joint_evaluate(void *inst, const lbfgsfloatval_t *z, lbfgsfloatval_t *g,
                                      const int n, const lbfgsfloatval_t step)
{
    (void)step;
    joint_ctx *c = inst;
    c->evals++;
    for (int q = 0; q < n; q++)
        g[q] = 0;
    for (int t = 0; t < c->nt; t++)
        if (!(z[t] >= 0.01 * c->declared->kmin))
            return INFINITY;
    set_theta(c, z);
    ed_err e;
    for (int f = 0; f < c->nfx; f++) {
        /* the parameters with a physical range */
        double t = c->fx[f].theta[0];
        int id = c->fx[f].id;
        if ((id == ED_FX_COMPLIANCE && !(t > 0)) || (id == ED_FX_PATCH && !(t >= 0)) ||
            (id == ED_FX_MOONEY && !(t >= 0 && t < 1)))
            return INFINITY;
    }
    model_eval m;
    if (model_eval_open(&m, c->declared, c->fx, c->nfx, c->o->threads, &e))
        return INFINITY;
    m.ev.nopt.tol = c->o->newton_tol;
    int J = m.sys.nsamples, nn = m.sys.n;
    for (int j = 0; j < J; j++)
        memcpy(m.ev.x[j], c->x[j], sizeof(double) * (size_t)nn);
    double C = INFINITY;
    if (ed_eval_exact_run(&m.ev, z, &C, g, &e) == 0 &&
        ed_fx_theta_gradient(c->declared, c->fx, c->nfx, z, &m.ev, g + c->nt, &e) == 0 &&
        isfinite(C)) {
        for (int o = 0; o < c->P; o++)
            g[c->nt + o] *= c->scale[o];
        for (int j = 0; j < J; j++)
            memcpy(c->x[j], m.ev.x[j], sizeof(double) * (size_t)nn);
    } else {
        ed_log(2, "effects: trial point rejected: %s", e.msg);
        C = INFINITY;
        for (int q = 0; q < n; q++)
            g[q] = 0;
    }
    model_eval_free(&m);
    return C;
}

static int joint_progress(void *inst, const lbfgsfloatval_t *z, const lbfgsfloatval_t *g,
                          const lbfgsfloatval_t fx, const lbfgsfloatval_t xnorm,
                          const lbfgsfloatval_t gnorm, const lbfgsfloatval_t step, int n, int k,
                          int ls)
{
    (void)xnorm;
    (void)g;
    (void)n;
    (void)k;
    joint_ctx *c = inst;
    c->it++;
    c->last_C = fx;
    ed_fit_row r;
    memset(&r, 0, sizeof r);
    r.iter = c->it;
    r.time_s = ed_now() - c->t0;
    r.obj_inexact = r.obj_exact = fx;
    r.grad_norm = gnorm;
    r.step = r.step_up = step;
    r.eta = r.grad_err = NAN; /* exact solves: no gradient check */
    r.backtracks = ls > 0 ? ls - 1 : 0;
    r.k_rel_err = k_rel_err(z, c->k_true, c->nt);
    r.forward_s = r.adjoint_s = NAN;
    r.tau3 = c->declared->reg.tau3;
    if (c->it % 10 == 0 || c->it == 1) {
        char th[512];
        set_theta(c, z);
        theta_text(c->fx, c->nfx, th, sizeof th);
        ed_log(1, "  iter %4d  t=%8.2fs  obj=%.6e  |g|=%.3e  k_err=%.4f  %s", c->it, r.time_s, fx,
               gnorm, r.k_rel_err, th);
    }
    if (c->cb && c->cb->row && c->cb->row(c->cb->ctx, &r))
        c->stop = 1;
    if (c->it >= c->o->iters || (c->o->time_limit > 0 && r.time_s >= c->o->time_limit))
        c->stop = 1;
    return c->stop;
}

static int joint_lbfgs(const ed_dataset *declared, ed_effect *fx, int nfx, const ed_fit_opts *o,
                       double *k, const double *k_true, const ed_fit_callbacks *cb,
                       ed_fit_result *res, ed_err *err)
{
    int nt = declared->mesh.nt, J = declared->nsamples, P = 0, rc = -1;
    for (int f = 0; f < nfx; f++)
        P += ed_effect_get_info(fx[f].id)->np;
    joint_ctx c;
    memset(&c, 0, sizeof c);
    c.declared = declared;
    c.fx = fx;
    c.nfx = nfx;
    c.nt = nt;
    c.P = P;
    c.o = o;
    c.k_true = k_true;
    c.cb = cb;
    c.t0 = ed_now();
    /* theta in units of the effect's default size, so that L-BFGS's first
     * steps are balanced between k (order k0) and theta */
    for (int f = 0, q = 0; f < nfx; f++)
        for (int i = 0; i < ed_effect_get_info(fx[f].id)->np; i++, q++)
            c.scale[q] = 1e4 * ed_fx_fd_step(declared, &fx[f], i);
    c.x = calloc((size_t)J, sizeof(double *));
    lbfgsfloatval_t *z = lbfgs_malloc(nt + P);
    if (!c.x || !z) {
        ed_errf(err, "out of memory");
        goto out;
    }
    for (int j = 0; j < J; j++) {
        c.x[j] = malloc(sizeof(double) * 3 * (size_t)declared->mesh.nv);
        if (!c.x[j]) {
            ed_errf(err, "out of memory");
            goto out;
        }
        memcpy(c.x[j], declared->mesh.X, sizeof(double) * 3 * (size_t)declared->mesh.nv);
    }
    memcpy(z, k, sizeof(double) * (size_t)nt);
    for (int f = 0, q = 0; f < nfx; f++)
        for (int i = 0; i < ed_effect_get_info(fx[f].id)->np; i++, q++)
            z[nt + q] = fx[f].theta[i] / c.scale[q];
    double *g0 = malloc(sizeof(double) * (size_t)(nt + P));
    if (!g0) {
        ed_errf(err, "out of memory");
        goto out;
    }
    c.C0 = joint_evaluate(&c, z, g0, nt + P, 0);
    free(g0);
    if (!isfinite(c.C0)) {
        ed_errf(err, "the objective at the start is not finite (the model with the effects "
                     "cannot be solved there)");
        goto out;
    }
    res->obj_exact_initial = c.C0;
    res->k_rel_err_initial = k_rel_err(k, k_true, nt);
    ed_fit_row r0;
    memset(&r0, 0, sizeof r0);
    r0.obj_inexact = r0.obj_exact = c.C0;
    r0.k_rel_err = res->k_rel_err_initial;
    r0.eta = r0.forward_s = r0.adjoint_s = r0.grad_norm = r0.grad_err = NAN;
    r0.tau3 = declared->reg.tau3;
    snprintf(r0.event, sizeof r0.event, "start (joint L-BFGS over k and theta)");
    if (cb && cb->row)
        cb->row(cb->ctx, &r0);
    int stalls = 0;
    snprintf(res->stop_reason, sizeof res->stop_reason, "iteration budget");
    while (!c.stop && stalls < 2) {
        lbfgs_parameter_t p;
        lbfgs_parameter_init(&p);
        p.m = o->lbfgs_m;
        p.epsilon = 1e-10;
        p.linesearch = LBFGS_LINESEARCH_BACKTRACKING_ARMIJO;
        p.max_linesearch = 40;
        int before = c.it;
        lbfgsfloatval_t fxv;
        int st = lbfgs(nt + P, z, &fxv, joint_evaluate, joint_progress, &c, &p);
        if (c.stop)
            break;
        if (st == LBFGS_SUCCESS || st == LBFGS_ALREADY_MINIMIZED) {
            snprintf(res->stop_reason, sizeof res->stop_reason, "L-BFGS converged (|g| small)");
            break;
        }
        stalls = c.it > before ? 0 : stalls + 1;
        res->lbfgs_restarts++;
        ed_log(1, "  L-BFGS stopped with status %d at iteration %d: restarting", st, c.it);
        if (stalls >= 2)
            snprintf(res->stop_reason, sizeof res->stop_reason,
                     "L-BFGS line search found no decrease (status %d)", st);
    }
    /* z holds the last accepted point */
    memcpy(k, z, sizeof(double) * (size_t)nt);
    set_theta(&c, z);
    res->iters = c.it;
    res->time_s = ed_now() - c.t0;
    res->obj_exact_final = c.it ? c.last_C : c.C0;
    res->k_rel_err_final = k_rel_err(k, k_true, nt);
    rc = 0;
out:
    if (c.x)
        for (int j = 0; j < J; j++)
            free(c.x[j]);
    free(c.x);
    lbfgs_free(z);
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
    if (o->update == ED_UPD_LBFGS && o->forward == ED_FWD_NEWTON && o->exact) {
        /* the sag field depends on k and theta: with sag, three passes, each
         * with the field recomputed at the current point and a third of the
         * budget */
        int has_sag = 0;
        for (int f = 0; f < nfx; f++)
            has_sag |= fx[f].id == ED_FX_SAG;
        int passes = has_sag ? 3 : 1;
        ed_fit_opts op = *o;
        if (passes > 1)
            op.iters = o->iters / passes > 50 ? o->iters / passes : 50;
        round_rows jr = {cb, 0, 0, 0, 0, 0};
        ed_fit_callbacks jcb = {&jr, on_round_row};
        ed_fit_result first;
        memset(&first, 0, sizeof first);
        for (int pass = 0; pass < passes; pass++) {
            if (refresh_sag_fields(declared, fx, nfx, k, err))
                return -1;
            ed_log(1, "effects: joint L-BFGS over k and %d effect parameters (exact solves)%s", P,
                   passes > 1 ? ", sag field recomputed" : "");
            jr.round = pass;
            if (joint_lbfgs(declared, fx, nfx, &op, k, k_true, &jcb, res, err))
                return -1;
            jr.iter_offset = jr.last_iter + 1;
            jr.time_offset = jr.last_time;
            if (pass == 0)
                first = *res;
        }
        res->obj_exact_initial = first.obj_exact_initial;
        res->k_rel_err_initial = first.k_rel_err_initial;
        res->iters = jr.last_iter;
        return 0;
    }
    round_rows rr = {cb, 0, 0, 0, 0, 0};
    ed_fit_callbacks rcb = {&rr, on_round_row};
    ed_fit_result first;
    memset(&first, 0, sizeof first);
    double t0 = ed_now();
    for (int round = 0; round < rounds; round++) {
        if (refresh_sag_fields(declared, fx, nfx, k, err))
            return -1;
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
