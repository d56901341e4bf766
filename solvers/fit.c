#include "fit.h"

#include <math.h>
#include <omp.h>
#include <stdlib.h>
#include <string.h>

#include "comm.h"
#include "fit_internal.h"
#include "fit_sqp.h"
#include "log.h"
#include "objective.h"

ed_fit_opts ed_fit_defaults(const ed_method *m)
{
    ed_fit_opts o;
    memset(&o, 0, sizeof o);
    if (m) {
        o.forward = m->forward;
        o.adjoint = m->adjoint;
        o.update = m->update;
        o.exact = m->exact;
    }
    o.A = o.forward == ED_FWD_NEWTON ? 1 : 256;
    o.B = 256;
    o.A_max = 1 << 14;
    o.B_max = 1 << 14;
    o.P = 32;
    o.eta = 0.9;
    o.eta_opt = 1;
    o.eta0 = 0.9;
    o.dual_step = 1;
    o.dual_ratio = 1.5;
    o.gamma = 0;
    o.gamma_auto = 1;
    o.armijo = 1e-4;
    o.beta = 0.5;
    o.step_growth = 1.25;
    o.max_backtracks = 20;
    o.ls_refresh = 1;
    o.cap_regrow = 1;
    o.precond = ED_PRECOND_NONE;
    o.precond_probes = 256;
    o.iters = 200;
    o.newton_tol = 1e-10;
    o.cheb_tol = 1e-7;
    o.cheb_max = 50000;
    o.tau3_start = 1;
    o.tau3_every = 50;
    o.lbfgs_m = 8;
    o.lbfgs_max_dk = -1;
    o.lbfgs_lazy_gradient = 1;
    o.lbfgs_stale_check = 1;
    o.grad_check = 1;
    o.seed = 1;
    o.sqp = ed_sqp_defaults();
    return o;
}

double fit_reg(const ed_fit_run *R, const double *k)
{
    const ed_dataset *ds = R->fs.sys->ds;
    return ed_regularizer(&ds->mesh, &R->fs.reg, ds->kmin, ds->kmax, k, NULL);
}

static void write_row(ed_fit_run *R, const ed_fit_row *row)
{
    if (R->cb && R->cb->row && R->cb->row(R->cb->ctx, row))
        R->stop_requested = 1;
}

int fit_emit_row(ed_fit_run *R, int it, double obj_inexact, double obj_exact, const double *g,
                 double step, double step_up, int backtracks, const char *event)
{
    ed_fit_state *fs = &R->fs;
    ed_fit_row row;
    memset(&row, 0, sizeof row);
    row.iter = it;
    row.time_s = ed_now() - R->t_start;
    row.obj_inexact = obj_inexact;
    row.obj_exact = obj_exact;
    double gn = 0;
    if (g)
        for (int t = 0; t < fs->nt; t++)
            gn += g[t] * g[t];
    row.grad_norm = sqrt(gn);
    row.step = step;
    row.step_up = step_up;
    row.A = fs->o->forward == ED_FWD_NEWTON && fs->o->exact ? 0 : fs->A;
    row.B = fs->o->adjoint == ED_ADJ_DIRECT ? 0 : fs->B;
    if (fs->o->exact) {
        row.A = row.B = 0;
    }
    double eta[2] = {0, fs->J};
    for (int j = 0; j < fs->J; j++)
        eta[0] += fs->o->eta_opt ? fs->eta[j] : fs->o->eta;
    if (fs->sys->distributed)
        ed_comm_sum(eta, 2);
    row.eta = eta[1] > 0 ? eta[0] / eta[1] : 0;
    row.backtracks = backtracks;
    row.k_rel_err = fs_k_rel_err(fs, R->k);
    row.forward_s = fs->fwd_s;
    row.adjoint_s = fs->adj_s;
    row.tau3 = fs->reg.tau3;
    row.grad_err = R->grad_err;
    R->grad_err = NAN;
    snprintf(row.event, sizeof row.event, "%s", event ? event : "");
    if (R->have_pending)
        write_row(R, &R->pending);
    R->pending = row;
    R->have_pending = 1;
    if (ed_log_level >= 1 && (it <= 5 || it % 10 == 0 || (event && event[0]))) {
        char ex[48] = "";
        if (!isnan(obj_exact))
            snprintf(ex, sizeof ex, " exact=%.6e", obj_exact);
        ed_log(1, "  iter %4d  t=%8.2fs  obj=%.6e%s  |g|=%.3e  step=%.3g  A=%d B=%d  k_err=%.4f %s",
               it, row.time_s, obj_inexact, ex, row.grad_norm, step, row.A, row.B, row.k_rel_err,
               row.event);
    }
    return R->stop_requested;
}

int fit_budget_done(ed_fit_run *R, double obj_exact)
{
    const ed_fit_opts *o = R->o;
    if (o->time_limit > 0 && ed_now() - R->t_start >= o->time_limit) {
        snprintf(R->res->stop_reason, sizeof R->res->stop_reason, "time limit (%.0f s)",
                 o->time_limit);
        return 1;
    }
    if (o->target > 0 && isfinite(obj_exact) && obj_exact <= o->target) {
        snprintf(R->res->stop_reason, sizeof R->res->stop_reason, "target %.3e reached", o->target);
        return 1;
    }
    return 0;
}

int fit_tau3_update(ed_fit_run *R, int it, char *event, size_t n)
{
    const ed_fit_opts *o = R->o;
    if (!(o->tau3_start > 1) || o->tau3_every <= 0)
        return 0;
    double f = o->tau3_start * pow(0.1, (double)(it / o->tau3_every));
    double tau = R->tau3_final * (f > 1 + 1e-9 ? f : 1);
    if (tau == R->fs.reg.tau3)
        return 0;
    /* replace the R3 part of the gradient */
    ed_fit_state *fs = &R->fs;
    const ed_dataset *ds = fs->sys->ds;
    ed_reg only3 = {0, 0, 1.0};
    double *d = calloc((size_t)fs->nt, sizeof(double));
    if (d) {
        ed_regularizer(&ds->mesh, &only3, ds->kmin, ds->kmax, R->k, d);
        for (int t = 0; t < fs->nt; t++)
            R->g[t] += (tau - fs->reg.tau3) * d[t];
        free(d);
    }
    fs->reg.tau3 = tau;
    snprintf(event, n, "tau3=%.3g", tau);
    return 1;
}

void fit_estimate_gamma(ed_fit_run *R, const double *dir, double s, double ratio, double floor_k)
{
    ed_fit_state *fs = &R->fs;
    int nt = fs->nt;
    double gn = 0;
    for (int t = 0; t < nt; t++) {
        double st = dir[t] < 0 ? s * ratio : s;
        double v = R->k[t] - st * dir[t];
        R->kt[t] = v < floor_k ? floor_k : v;
        gn += R->g[t] * R->g[t];
    }
    gn = sqrt(gn);
    double Ci, Ce, resid = fs_residual_norm(fs);
    ed_err e2;
    R->gamma = 0;
    if (fs_forward_trial(fs, R->kt, &Ci, &e2) || !isfinite(Ci) ||
        fs_exact_objective(fs, R->kt, &Ce, NULL, &e2)) {
        ed_log(1, "  gamma: pre-computation failed; using gamma = 0");
        return;
    }
    R->gamma = gn > 0 && resid > 0 ? fabs(Ci - Ce) / (gn * resid) : 0;
    ed_log(1, "  gamma = %.3e (inexact %.6e vs exact %.6e objective after a trial step)", R->gamma,
           Ci, Ce);
    fs->fwd_s = fs->adj_s = 0;
}

int fit_precond_jtj(ed_fit_run *R, double *jtj)
{
    ed_fit_state *fs = &R->fs;
    double t0 = ed_now();
    int exact;
    if (fs_gn_jtj_diag(fs, R->k, R->o->precond_probes, jtj, &exact, R->err))
        return -1;
    double lo = INFINITY, hi = 0;
    for (int t = 0; t < fs->nt; t++) {
        lo = fmin(lo, jtj[t]);
        hi = fmax(hi, jtj[t]);
    }
    char how[64];
    if (exact)
        snprintf(how, sizeof how, "exact, one solve per marker coordinate");
    else
        snprintf(how, sizeof how, "%d Rademacher probes per sample", R->o->precond_probes);
    ed_log(1, "  precond: Gauss-Newton diagonal (%s) in %.3g s; diag(J^T J) in [%.3e, %.3e]", how,
           ed_now() - t0, lo, hi);
    return 0;
}

int fit_double_inner_iters(ed_fit_run *R)
{
    ed_fit_state *fs = &R->fs;
    const ed_fit_opts *o = R->o;
    if (fs->A >= o->A_max && fs->B >= o->B_max)
        return 1;
    /* a start above its cap (--A, --B accept more) stays where it is */
    if (fs->A < o->A_max)
        fs->A = fs->A * 2 > o->A_max ? o->A_max : fs->A * 2;
    if (fs->B < o->B_max)
        fs->B = fs->B * 2 > o->B_max ? o->B_max : fs->B * 2;
    return 0;
}

void fit_pending_event(ed_fit_run *R, const char *event)
{
    if (!R->have_pending)
        return;
    size_t l = strlen(R->pending.event);
    snprintf(R->pending.event + l, sizeof R->pending.event - l, "%s%s", l ? ";" : "", event);
}

void fit_pending_check(ed_fit_run *R, double obj_exact, const char *event)
{
    if (!R->have_pending)
        return;
    R->pending.obj_exact = obj_exact;
    R->pending.grad_err = R->grad_err; /* as fit_emit_row takes it for a new row */
    R->grad_err = NAN;
    fit_pending_event(R, event);
}

int ed_fit_grad_check(const ed_fit_opts *o)
{
    return o->grad_check && !o->exact && !o->exact_chebyshev && o->update != ED_UPD_SQP;
}

int fit_exact_check(ed_fit_run *R, const double *k, const double *g, double *C, double *m,
                    ed_err *err)
{
    ed_fit_state *fs = &R->fs;
    if (!R->g_exact)
        return fs_exact_objective(fs, k, C, m, err);
    int rc = fs_exact_objective_grad(fs, k, C, m, R->g_exact, err);
    if (rc < 0) {
        /* the check must not fail where the watchdog alone would not */
        ed_log(1, "  watchdog: no exact gradient (%s); objective only", err->msg);
        return fs_exact_objective(fs, k, C, m, err);
    }
    if (rc)
        return 0;
    double gn;
    R->grad_err = ed_rel_l2_dist(g, R->g_exact, fs->nt, &gn);
    /* ex.forward_s, ex.adjoint_s: summed over the samples' solves */
    ed_log(1,
           "  watchdog: inexact gradient error %.3g (|g_exact| %.3e; solves: Newton %.3g s, exact "
           "adjoint %.3g s)",
           R->grad_err, gn, fs->ex.forward_s, fs->ex.adjoint_s);
    return 0;
}

void fit_mark_verified(ed_fit_run *R, const double *k, double m)
{
    memcpy(R->k_best, k, sizeof(double) * (size_t)R->fs.nt);
    R->misfit_best = m;
}

int ed_fit(const ed_system *sys, const ed_fit_opts *o, double *k, const double *k_true,
           const ed_fit_callbacks *cb, ed_fit_result *res, ed_err *err)
{
    ed_fit_run R;
    memset(&R, 0, sizeof R);
    memset(res, 0, sizeof *res);
    R.o = o;
    R.cb = cb;
    R.res = res;
    R.err = err;
    R.k = k;
    R.gamma = o->gamma;
    R.grad_err = NAN;
    int nt = sys->mesh->nt;
    if (o->iters <= 0 && !(o->time_limit > 0))
        return ed_errf(err, "fit: the budget is zero (give --iters N > 0 or --time-limit S > 0)");
    if (o->precond != ED_PRECOND_NONE && o->precond_probes < 1)
        return ed_errf(err, "fit: --precond-probes must be >= 1 (got %d)", o->precond_probes);
    if (o->precond != ED_PRECOND_NONE && o->update == ED_UPD_SQP)
        return ed_errf(err, "fit: --precond %s applies to gradient descent and L-BFGS (not sqp)",
                       ed_precond_name(o->precond));
    if (o->precond_refresh > 0 && (o->precond != ED_PRECOND_GN_DIAG || o->update != ED_UPD_LBFGS))
        return ed_errf(err,
                       "fit: --precond-refresh applies to --precond gn-diag with --lbfgs only");
    if (o->precond_refresh < 0)
        return ed_errf(err, "fit: --precond-refresh must be >= 0 (got %d)", o->precond_refresh);
    if (o->precond_stall > 0 && (o->precond != ED_PRECOND_GN_DIAG || o->update != ED_UPD_LBFGS))
        return ed_errf(
            err, "fit: --precond-refresh-stall applies to --precond gn-diag with --lbfgs only");
    if (o->precond_stall < 0)
        return ed_errf(err, "fit: --precond-refresh-stall must be >= 0 (got %d)", o->precond_stall);
    if (o->threads > 0)
        omp_set_num_threads(o->threads);
    R.g = calloc((size_t)nt, sizeof(double));
    R.kt = calloc((size_t)nt, sizeof(double));
    R.k_best = calloc((size_t)nt, sizeof(double));
    int grad_check = ed_fit_grad_check(o);
    if (grad_check)
        R.g_exact = calloc((size_t)nt, sizeof(double));
    if (!R.g || !R.kt || !R.k_best || (grad_check && !R.g_exact)) {
        free(R.g);
        free(R.kt);
        free(R.k_best);
        free(R.g_exact);
        return ed_errf(err, "out of memory");
    }
    R.t_start = ed_now();
    int rc = -1;
    if (fs_init(&R.fs, sys, o, k, k_true, err))
        goto out;
    double t_init = ed_now() - R.t_start;
    res->rho = R.fs.cp.rho;
    res->alpha_jacobi = R.fs.cp.alpha;
    R.tau3_final = R.fs.reg.tau3;
    if (o->tau3_start > 1)
        R.fs.reg.tau3 = R.tau3_final * o->tau3_start;
    /* x(0) = X(k(0)) (Algorithm 1, line 1) */
    if (fs_initial_state(&R.fs, k, err))
        goto out;
    /* both count in the run's time (row 0's time_s) */
    ed_log(2, "fit: set-up in %.2f s, x(0) in %.2f s", t_init, ed_now() - R.t_start - t_init);
    double m0 = fs_misfit_total(&R.fs);
    R.misfit_exact0 = m0;
    fit_mark_verified(&R, k, m0);
    double C0 = fs_objective(&R.fs, k);
    res->obj_exact_initial = C0;
    res->k_rel_err_initial = fs_k_rel_err(&R.fs, k);
    fit_emit_row(&R, 0, C0, C0, NULL, 0, 0, 0, "start");
    R.fs.fwd_s = R.fs.adj_s = 0;
    snprintf(res->stop_reason, sizeof res->stop_reason, "iteration budget (%d)", o->iters);
    int ur = o->update == ED_UPD_SQP     ? fit_sqp_run(&R, &o->sqp, NULL)
             : o->update == ED_UPD_LBFGS ? fit_lbfgs(&R)
                                         : fit_gd(&R);
    if (ur)
        goto out;
    /* exact objective at the end (not timed: scoring only) */
    double Cend;
    ed_err e2;
    int ok = fs_exact_objective(&R.fs, k, &Cend, NULL, &e2) == 0;
    if (!o->exact && (!ok || Cend > (R.misfit_best + fit_reg(&R, R.k_best)) * (1 + 1e-9))) {
        /* an inexact run that the budget stopped between watchdog checks may
         * end worse than its last verified point: return that point */
        memcpy(k, R.k_best, sizeof(double) * (size_t)nt);
        ok = fs_exact_objective(&R.fs, k, &Cend, NULL, &e2) == 0;
        fit_pending_event(&R, "restored-checkpoint");
        if (R.have_pending) {
            R.pending.k_rel_err = fs_k_rel_err(&R.fs, k);
            R.pending.obj_inexact = NAN;
        }
        ed_log(1, "fit: the last point was not better than the last verified one: returning "
                  "that");
    }
    if (ok) {
        res->obj_exact_final = Cend;
        if (R.have_pending)
            R.pending.obj_exact = Cend;
        fit_pending_event(&R, "end");
    } else {
        res->obj_exact_final = NAN;
        ed_log(1, "fit: the final exact solve failed: %s", e2.msg);
    }
    if (R.have_pending)
        write_row(&R, &R.pending);
    res->time_s = R.pending.time_s;
    res->k_rel_err_final = fs_k_rel_err(&R.fs, k);
    res->A_final = R.fs.A;
    res->B_final = R.fs.B;
    res->gamma = R.gamma;
    rc = 0;
out:
    fs_free(&R.fs);
    free(R.g);
    free(R.kt);
    free(R.k_best);
    free(R.g_exact);
    return rc;
}
