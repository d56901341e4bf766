#include "fit_state.h"

#include <math.h>
#include <omp.h>
#include <stdlib.h>
#include <string.h>

#include "adjoint_chebyshev.h"
#include "comm.h"
#include "fault_inject.h"
#include "gn_precond.h"
#include "log.h"
#include "objective.h"
#include "warm_start.h"

static double **alloc_rows(int J, int n, ed_err *err)
{
    double **r = ed_calloc((size_t)J, sizeof(double *), err);
    if (!r)
        return NULL;
    for (int j = 0; j < J; j++)
        if (!(r[j] = ed_calloc((size_t)n, sizeof(double), err))) {
            for (int i = 0; i < j; i++)
                free(r[i]);
            free(r);
            return NULL;
        }
    return r;
}

static void free_rows(double **r, int J)
{
    if (!r)
        return;
    for (int j = 0; j < J; j++)
        free(r[j]);
    free(r);
}

int fs_init(ed_fit_state *fs, const ed_system *sys, const ed_fit_opts *o, const double *k0,
            const double *k_true, ed_err *err)
{
    memset(fs, 0, sizeof *fs);
    fs->sys = sys;
    fs->o = o;
    fs->k_true = k_true;
    fs->J = sys->nsamples;
    fs->n = sys->n;
    fs->nt = sys->mesh->nt;
    fs->nthreads = o->threads > 0 ? o->threads : omp_get_max_threads();
    fs->A = o->A;
    fs->B = o->B;
    fs->reg = sys->ds->reg;
    if (ed_eval_exact_init(&fs->ex, sys, fs->nthreads, err))
        return -1;
    fs->ex.nopt.tol = o->newton_tol;
    int J = fs->J, n = fs->n;
    fs->x = alloc_rows(J, n, err);
    fs->xprev = alloc_rows(J, n, err);
    fs->xt = alloc_rows(J, n, err);
    fs->lam = alloc_rows(J, n, err);
    fs->hv = alloc_rows(J, n, err);
    fs->eta_t = ed_calloc((size_t)J, sizeof(double), err);
    fs->eta = ed_calloc((size_t)J, sizeof(double), err);
    fs->misfit_t = ed_calloc((size_t)J, sizeof(double), err);
    fs->misfit = ed_calloc((size_t)J, sizeof(double), err);
    fs->trial_ok = ed_calloc((size_t)J, sizeof(int), err);
    fs->adj_ok = ed_calloc((size_t)J, 1, err);
    fs->cw = ed_calloc((size_t)J, sizeof(ed_cheb_work), err);
    if (!fs->x || !fs->xprev || !fs->xt || !fs->lam || !fs->hv || !fs->eta_t || !fs->eta ||
        !fs->misfit_t || !fs->misfit || !fs->trial_ok || !fs->adj_ok || !fs->cw)
        goto fail;
    int need_cheb = o->forward == ED_FWD_CHEBYSHEV || o->adjoint == ED_ADJ_CHEBYSHEV;
    if (need_cheb) {
        for (int j = 0; j < J; j++)
            if (ed_cheb_work_init(&fs->cw[j], sys->mesh->nv, err))
                goto fail;
        /* Chebyshev parameters from sample 0 at rest and k0 */
        double t0 = ed_now();
        int est = J > 0 ? ed_cheb_estimate(sys, 0, k0, sys->mesh->X, 200, &fs->cp, err) : 0;
        ed_log(2, "chebyshev: parameters estimated in %.2f s", ed_now() - t0);
        if (sys->distributed)
            est = ed_comm_agree(est, err);
        if (est)
            goto fail;
        if (sys->distributed) {
            /* every rank uses rank 0's estimate (its first sample is sample 0) */
            double v[3] = {fs->cp.alpha, fs->cp.rho, fs->cp.mu_max};
            if (ed_comm_rank() != 0)
                v[0] = v[1] = v[2] = 0;
            ed_comm_sum(v, 3);
            fs->cp.alpha = v[0];
            fs->cp.rho = v[1];
            fs->cp.mu_max = v[2];
        }
        if (o->rho > 0)
            fs->cp.rho = o->rho;
    }
    for (int j = 0; j < J; j++) {
        memcpy(fs->x[j], sys->mesh->X, sizeof(double) * (size_t)n);
        memcpy(fs->xprev[j], sys->mesh->X, sizeof(double) * (size_t)n);
    }
    if (o->device_gpu) {
        if (o->forward != ED_FWD_CHEBYSHEV || o->update == ED_UPD_SQP) {
            ed_errf(err, "--device gpu runs the Chebyshev forward (type2-*, type3-*) with "
                         "gradient descent or --lbfgs");
            goto fail;
        }
        if (o->exact && o->gpu_float) {
            ed_errf(err,
                    "--device gpu with an exact method needs --precision double: float "
                    "states cannot reach the Chebyshev tolerance %g",
                    o->cheb_tol);
            goto fail;
        }
        double t0 = ed_now();
        if (ed_gpu_create(&fs->gpu, sys, o->gpu_float, err) ||
            (o->exact && ed_gpu_set_tolerance(fs->gpu, o->cheb_tol, err)))
            goto fail;
        ed_log(2, "GPU: solver set up in %.2f s", ed_now() - t0);
    }
    if (o->exact_chebyshev) {
        if (o->forward != ED_FWD_CHEBYSHEV) {
            ed_errf(err, "--exact-solver chebyshev needs a Chebyshev forward (type2-*, type3-*)");
            goto fail;
        }
        /* in double whatever the fit's precision: float cannot reach cheb_tol */
        if (o->device_gpu) {
            double t0 = ed_now();
            if (ed_gpu_create(&fs->gpu_ex, sys, 0, err) ||
                ed_gpu_set_tolerance(fs->gpu_ex, o->cheb_tol, err))
                goto fail;
            ed_log(2, "GPU: exact solver (double) set up in %.2f s", ed_now() - t0);
        }
    }
    return 0;
fail:
    fs_free(fs);
    return -1;
}

/* Brings the device's accepted states to fs->x (for the host's exact and
 * direct solves). */
static int fs_sync_x(ed_fit_state *fs, ed_err *err)
{
    if (!fs->gpu || !fs->host_x_stale)
        return 0;
    if (ed_gpu_download_x(fs->gpu, fs->x, err))
        return -1;
    fs->host_x_stale = 0;
    return 0;
}

void fs_free(ed_fit_state *fs)
{
    if (!fs->sys)
        return;
    int J = fs->J;
    free_rows(fs->x, J);
    free_rows(fs->xprev, J);
    free_rows(fs->xt, J);
    free_rows(fs->lam, J);
    free_rows(fs->hv, J);
    free(fs->eta_t);
    free(fs->eta);
    free(fs->misfit_t);
    free(fs->misfit);
    free(fs->trial_ok);
    free(fs->adj_ok);
    if (fs->cw)
        for (int j = 0; j < J; j++)
            ed_cheb_work_free(&fs->cw[j]);
    free(fs->cw);
    ed_eval_exact_free(&fs->ex);
    if (fs->gpu)
        ed_gpu_destroy(fs->gpu);
    if (fs->gpu_ex)
        ed_gpu_destroy(fs->gpu_ex);
    memset(fs, 0, sizeof *fs);
}

/* A tolerance-stopped GPU solve (context g): log the samples that hit the
 * cap, as forward_one and the CPU adjoint do. */
static void log_inner_gpu(const ed_fit_state *fs, const ed_gpu *g, int adjoint)
{
    int *it = malloc(sizeof(int) * (size_t)fs->J);
    double *rr = malloc(sizeof(double) * (size_t)fs->J);
    if (it && rr) {
        ed_gpu_get_inner(g, adjoint, it, NULL, rr);
        for (int j = 0; j < fs->J; j++) {
            ed_log(3, "  sample %d: Chebyshev %s (gpu): %d iterations, residual %.6g",
                   ED_SAMPLE_ID(fs->sys, j), adjoint ? "adjoint" : "forward", it[j], rr[j]);
            if (rr[j] > fs->o->cheb_tol)
                ed_log(2,
                       "sample %d: exact Chebyshev %s (gpu) stopped at residual %.3g after %d "
                       "iterations",
                       ED_SAMPLE_ID(fs->sys, j), adjoint ? "adjoint" : "forward", rr[j], it[j]);
        }
    }
    free(it);
    free(rr);
}

/* The first error message of a parallel loop over samples (errs[j]), or
 * the fallback, into err. */
static void first_error(const ed_err *errs, int J, const char *fallback, ed_err *err)
{
    for (int j = 0; j < J; j++)
        if (errs[j].msg[0]) {
            ed_errf(err, "%s", errs[j].msg);
            return;
        }
    ed_errf(err, "%s", fallback);
}

/* exact_chebyshev on the CPU: every sample's forward from x[j] (in place)
 * to cheb_tol, its misfit; with lam, also its adjoint from lam[j] (in
 * place) to cheb_tol. */
static int cheb_exact_cpu(ed_fit_state *fs, const double *k, double **x, double **lam,
                          double *misfit, ed_err *err)
{
    const ed_fit_opts *o = fs->o;
    int J = fs->J, bad = 0;
    ed_err *errs = calloc((size_t)J, sizeof(ed_err));
    if (!errs)
        return ed_errf(err, "out of memory");
#pragma omp parallel for schedule(dynamic) num_threads(fs->nthreads) reduction(+ : bad) if (J > 1)
    for (int j = 0; j < J; j++) {
        const ed_system *sys = fs->sys;
        ed_forward_stats st;
        int rc = forward_chebyshev(sys, j, k, x[j], o->cheb_max, o->cheb_tol, &fs->cp, &fs->cw[j],
                                   &st, &errs[j]);
        if (rc > 0)
            ed_log(2,
                   "sample %d: exact Chebyshev forward stopped at residual %.3g after %d "
                   "iterations",
                   ED_SAMPLE_ID(sys, j), st.rel_res, st.iters);
        misfit[j] = rc < 0 ? NAN : ed_misfit(&sys->ds->samples[j], sys->mesh->nv, x[j], fs->hv[j]);
        if (rc >= 0 && lam) {
            ed_adjoint_stats ast;
            double *r = malloc(sizeof(double) * (size_t)fs->n);
            if (!r) {
                bad++;
                continue;
            }
            /* hv[j] holds S^T(Sx - y); adjoint_chebyshev needs its own hv */
            rc = adjoint_chebyshev(sys, j, k, x[j], fs->hv[j], lam[j], 0, o->cheb_max, o->cheb_tol,
                                   &fs->cp, &fs->cw[j], r, &ast, &errs[j]);
            free(r);
        }
        if (rc < 0 || !isfinite(misfit[j])) {
            if (!errs[j].msg[0])
                ed_errf(&errs[j], "sample %d: exact Chebyshev solve gave a non-finite misfit",
                        ED_SAMPLE_ID(sys, j));
            bad++;
        }
    }
    int rc = 0;
    if (bad) {
        first_error(errs, J, "exact Chebyshev solve failed", err);
        rc = -1;
    }
    free(errs);
    if (fs->sys->distributed)
        rc = ed_comm_agree(rc, err);
    return rc;
}

/* exact_chebyshev on the GPU (fs->gpu_ex, double, tolerance cheb_tol):
 * every sample's forward from x[j] at k (x[j] not changed unless x_out);
 * with lam_out, then its adjoint at the result (warm start 0 lam_out, so
 * from zero), downloaded with the states. */
static int cheb_exact_gpu(ed_fit_state *fs, const double *k, double *const *x, double *misfit,
                          double **x_out, double **lam_out, ed_err *err)
{
    const ed_fit_opts *o = fs->o;
    int J = fs->J, rc = -1;
    double *eta = calloc((size_t)J + 1, sizeof(double)); /* warm-start factors: 0 */
    double *g = malloc(sizeof(double) * (size_t)fs->nt);
    int *ok = malloc(sizeof(int) * ((size_t)J + 1));
    if (!eta || !g || !ok) {
        ed_errf(err, "out of memory");
        goto out;
    }
    if (ed_gpu_upload_states(fs->gpu_ex, x, x, lam_out, err) ||
        ed_gpu_forward_trial(fs->gpu_ex, k, o->cheb_max, &fs->cp, 0, 0.0, 0.0, misfit, NULL, ok,
                             err))
        goto out;
    log_inner_gpu(fs, fs->gpu_ex, 0);
    for (int j = 0; j < J; j++)
        if (!ok[j] || !isfinite(misfit[j])) {
            ed_errf(err, "sample %d: exact Chebyshev forward (gpu) failed (inverted or non-finite)",
                    ED_SAMPLE_ID(fs->sys, j));
            goto out;
        }
    ed_gpu_accept(fs->gpu_ex);
    if (lam_out) {
        if (ed_gpu_gradient(fs->gpu_ex, k, o->cheb_max, &fs->cp, eta, 0, g, ok, err) ||
            ed_gpu_download_lam(fs->gpu_ex, lam_out, err))
            goto out;
        log_inner_gpu(fs, fs->gpu_ex, 1);
        for (int j = 0; j < J; j++)
            if (!ok[j]) {
                ed_errf(err, "sample %d: exact Chebyshev adjoint (gpu) failed (non-finite)",
                        ED_SAMPLE_ID(fs->sys, j));
                goto out;
            }
    }
    if (x_out && ed_gpu_download_x(fs->gpu_ex, x_out, err))
        goto out;
    rc = 0;
out:
    free(eta);
    free(g);
    free(ok);
    if (fs->sys->distributed)
        rc = ed_comm_agree(rc, err);
    return rc;
}

/* x(0) and a(0) by Chebyshev to cheb_tol from the rest shape and lam = 0. */
static int initial_state_chebyshev(ed_fit_state *fs, const double *k, ed_err *err)
{
    int J = fs->J;
    for (int j = 0; j < J; j++) {
        memcpy(fs->x[j], fs->sys->mesh->X, sizeof(double) * (size_t)fs->n);
        memset(fs->lam[j], 0, sizeof(double) * (size_t)fs->n);
    }
    int rc = fs->gpu_ex ? cheb_exact_gpu(fs, k, fs->x, fs->misfit, fs->x, fs->lam, err)
                        : cheb_exact_cpu(fs, k, fs->x, fs->lam, fs->misfit, err);
    if (rc)
        return -1;
    for (int j = 0; j < J; j++)
        memcpy(fs->xprev[j], fs->x[j], sizeof(double) * (size_t)fs->n);
    if (fs->gpu && ed_gpu_upload_states(fs->gpu, fs->x, fs->xprev, fs->lam, err))
        return -1;
    fs->factor_fresh = 0; /* no factor was made */
    return 0;
}

int fs_initial_state(ed_fit_state *fs, const double *k, ed_err *err)
{
    if (fs->o->exact_chebyshev)
        return initial_state_chebyshev(fs, k, err);
    /* a(0) exact too, solved with the factor that each sample's exact forward
     * leaves at x(0): the iterative adjoint then warm-starts from it (section
     * 5.3). Type II uses no factor after that (the watchdog's exact
     * evaluations make their own), so it frees each one at once: a factor per
     * sample would not fit in memory for the full skull (168 x 300 MB). */
    if (fs->o->forward != ED_FWD_NEWTON && fs->o->adjoint != ED_ADJ_DIRECT)
        fs->ex.keep_factors = 0;
    ed_eval_exact_reset(&fs->ex);
    fs->ex.adjoints = 1;
    double C;
    int rc = ed_eval_exact_run(&fs->ex, k, &C, NULL, err);
    fs->ex.adjoints = 0;
    if (rc)
        return -1;
    for (int j = 0; j < fs->J; j++) {
        memcpy(fs->x[j], fs->ex.x[j], sizeof(double) * (size_t)fs->n);
        memcpy(fs->xprev[j], fs->ex.x[j], sizeof(double) * (size_t)fs->n);
        memcpy(fs->lam[j], fs->ex.lam[j], sizeof(double) * (size_t)fs->n);
        fs->misfit[j] = fs->ex.misfit[j];
    }
    if (fs->gpu && ed_gpu_upload_states(fs->gpu, fs->x, fs->xprev, fs->lam, err))
        return -1;
    /* the forward factor sits at x for Newton forwards */
    fs->factor_fresh = 1;
    return 0;
}

/* --eta opt for the adjoint: a <- eta a with the eta that minimises the
 * adjoint system's own initial residual |r - H (eta a)| (ed_eta_adjoint),
 * clamped to [0, ADJOINT_ETA_MAX], not the forward's eta of eq. 14. The
 * paper sets eta by this criterion and shows it on the forward's
 * linearised system; the forward's eta measures how well x - x_prev
 * extrapolates, which says nothing about lam. Near a minimum it is often 0
 * (x barely moves), and a <- 0 restarts the adjoint from zero: on the
 * small teddy at an objective of 2.6e-5, B = 1024 Chebyshev iterations
 * from zero left a relative residual of 8e-3 and a gradient 85% off the
 * exact one (cosine 0.82), and L-BFGS's line searches failed along it.
 * The clamp keeps eta a decay factor; the least-squares eta itself can
 * never raise the starting residual above that of a = 0. */
#define ADJOINT_ETA_MAX 1.0

/* The adjoint's warm start, for the CPU and the GPU path alike: a <- pre a
 * (the fixed eta, or 1 under --eta opt), then the solve's own scale in
 * [0, adjoint_eta_max] (0: none). */
static double adjoint_eta_pre(const ed_fit_opts *o)
{
    return o->eta_opt ? 1.0 : o->eta;
}

static double adjoint_eta_max(const ed_fit_opts *o)
{
    return o->eta_opt ? ADJOINT_ETA_MAX : 0;
}

/* Optimal eta of eq. 14, clamped to [0, eta0]. */
static double eta_optimal(ed_fit_state *fs, int j, const double *k)
{
    double *grad = fs->cw[j].g, *tmp = NULL;
    if (!grad)
        grad = tmp = malloc(sizeof(double) * (size_t)fs->n);
    double eta =
        ed_eta_linearized(fs->sys, j, k, fs->x[j], fs->xprev[j], fs->xt[j], fs->hv[j], grad);
    free(tmp);
    if (!(eta > 0))
        eta = 0;
    return eta > fs->o->eta0 ? fs->o->eta0 : eta;
}

static int forward_one(ed_fit_state *fs, int j, const double *k, double *x, ed_err *err)
{
    const ed_fit_opts *o = fs->o;
    ed_forward_stats st;
    if (o->forward == ED_FWD_NEWTON) {
        ed_newton_opts no = fs->ex.nopt;
        no.tol = o->newton_tol;
        no.fixed_steps = o->exact ? 0 : fs->A;
        no.factor_at_end = o->adjoint == ED_ADJ_DIRECT;
        int rc =
            forward_newton_cholmod(fs->sys, &fs->ex.dctx, &fs->ex.fac[j], j, k, x, &no, &st, err);
        if (rc > 0)
            return ed_errf(err, "sample %d: Newton did not converge (residual %.3g)",
                           ED_SAMPLE_ID(fs->sys, j), st.rel_res);
        return rc;
    }
    int iters = o->exact ? o->cheb_max : fs->A;
    double tol = o->exact ? o->cheb_tol : 0;
    int rc = forward_chebyshev(fs->sys, j, k, x, iters, tol, &fs->cp, &fs->cw[j], &st, err);
    ed_log(3, "  sample %d: Chebyshev forward: %d iterations, %d safeguard resets, residual %.6g",
           j, st.iters, st.line_search_cuts, st.rel_res);
    if (rc > 0)
        ed_log(2, "sample %d: exact Chebyshev forward stopped at residual %.3g after %d iterations",
               j, st.rel_res, st.iters);
    return rc < 0 ? -1 : 0;
}

/* -vv: the per-sample warm-start factor and misfit of a trial, in full
 * precision, so that the CPU and --device gpu paths compare sample by
 * sample (the CPU's safeguard resets are logged by forward_one, the GPU's
 * here). */
static void log_trial(const ed_fit_state *fs)
{
    if (ed_log_level < 3)
        return;
    int *resets = fs->gpu ? malloc(sizeof(int) * (size_t)fs->J) : NULL;
    if (resets)
        ed_gpu_get_resets(fs->gpu, resets, NULL);
    for (int j = 0; j < fs->J; j++) {
        if (resets)
            ed_log(3, "  sample %d: Chebyshev forward (gpu): %d safeguard resets", j, resets[j]);
        ed_log(3, "  sample %d: trial eta %.17g misfit %.17g", j, fs->eta_t[j], fs->misfit_t[j]);
    }
    free(resets);
}

static int fs_forward_trial_gpu(ed_fit_state *fs, const double *k, double *C, ed_err *err)
{
    double t0 = ed_now();
    int iters = fs->o->exact ? fs->o->cheb_max : fs->A;
    if (ed_gpu_forward_trial(fs->gpu, k, iters, &fs->cp, fs->o->eta_opt, fs->o->eta, fs->o->eta0,
                             fs->misfit_t, fs->eta_t, fs->trial_ok, err))
        return -1;
    fs->fwd_s += ed_now() - t0;
    log_trial(fs);
    if (fs->o->exact)
        log_inner_gpu(fs, fs->gpu, 0);
    double c[2] = {0, 0};
    for (int j = 0; j < fs->J; j++) {
        if (!fs->trial_ok[j] || !isfinite(fs->misfit_t[j]))
            c[1] += 1;
        c[0] += fs->misfit_t[j];
    }
    if (fs->sys->distributed)
        ed_comm_sum(c, 2);
    *C = c[1] > 0 ? NAN
                  : c[0] + ed_regularizer(fs->sys->mesh, &fs->reg, fs->sys->ds->kmin,
                                          fs->sys->ds->kmax, k, NULL);
    return 0;
}

static int fs_forward_trial_cpu(ed_fit_state *fs, const double *k, double *C, ed_err *err)
{
    int J = fs->J, n = fs->n, bad = 0;
    double t0 = ed_now();
    ed_err *errs = calloc((size_t)J, sizeof(ed_err));
    if (!errs)
        return ed_errf(err, "out of memory");
#pragma omp parallel for schedule(dynamic) num_threads(fs->nthreads) reduction(+ : bad) if (J > 1)
    for (int j = 0; j < J; j++) {
        const ed_fit_opts *o = fs->o;
        double eta = o->eta_opt ? eta_optimal(fs, j, k) : o->eta;
        double *xt = fs->xt[j];
        for (int i = 0; i < n; i++)
            xt[i] = fs->x[j][i] + eta * (fs->x[j][i] - fs->xprev[j][i]);
        int rc = forward_one(fs, j, k, xt, &errs[j]);
        if (rc && eta > 0) {
            /* the extrapolated start inverted a tet: start from x itself */
            memcpy(xt, fs->x[j], sizeof(double) * (size_t)n);
            eta = 0;
            rc = forward_one(fs, j, k, xt, &errs[j]);
        }
        fs->eta_t[j] = eta;
        fs->trial_ok[j] = rc == 0;
        if (rc) {
            bad++;
            continue;
        }
        fs->misfit_t[j] = ed_misfit(&fs->sys->ds->samples[j], fs->sys->mesh->nv, xt, NULL);
        if (!isfinite(fs->misfit_t[j]))
            bad++;
    }
    fs->fwd_s += ed_now() - t0;
    fs->factor_fresh = 0;
    log_trial(fs);
    double c[2] = {0, (double)bad};
    for (int j = 0; j < J && !bad; j++)
        c[0] += fs->misfit_t[j];
    if (fs->sys->distributed)
        ed_comm_sum(c, 2);
    if (c[1] > 0) {
        for (int j = 0; j < J; j++)
            if (errs[j].msg[0]) {
                ed_log(2, "trial forward failed: %s", errs[j].msg);
                break;
            }
        free(errs);
        *C = NAN;
        return 0;
    }
    free(errs);
    *C = c[0] +
         ed_regularizer(fs->sys->mesh, &fs->reg, fs->sys->ds->kmin, fs->sys->ds->kmax, k, NULL);
    return 0;
}

int fs_forward_trial(ed_fit_state *fs, const double *k, double *C, ed_err *err)
{
    int rc = fs->gpu ? fs_forward_trial_gpu(fs, k, C, err) : fs_forward_trial_cpu(fs, k, C, err);
    if (rc == 0 && ed_fault_trial_nan())
        *C = NAN;
    return rc;
}

void fs_accept(ed_fit_state *fs)
{
    if (fs->gpu) {
        ed_gpu_accept(fs->gpu);
        fs->host_x_stale = 1;
        for (int j = 0; j < fs->J; j++) {
            fs->misfit[j] = fs->misfit_t[j];
            fs->eta[j] = fs->eta_t[j];
        }
        fs->factor_fresh = 0;
        return;
    }
    for (int j = 0; j < fs->J; j++) {
        double *t = fs->xprev[j];
        fs->xprev[j] = fs->x[j];
        fs->x[j] = fs->xt[j];
        fs->xt[j] = t;
        fs->misfit[j] = fs->misfit_t[j];
        fs->eta[j] = fs->eta_t[j];
    }
    /* a Newton forward left its factor at the trial state, now accepted */
    fs->factor_fresh = fs->o->forward == ED_FWD_NEWTON;
}

double fs_misfit_total(const ed_fit_state *fs)
{
    double c = 0;
    for (int j = 0; j < fs->J; j++)
        c += fs->misfit[j];
    if (fs->sys->distributed)
        ed_comm_sum(&c, 1);
    return c;
}

double fs_objective(ed_fit_state *fs, const double *k)
{
    double c = fs_misfit_total(fs);
    return c +
           ed_regularizer(fs->sys->mesh, &fs->reg, fs->sys->ds->kmin, fs->sys->ds->kmax, k, NULL);
}

double fs_residual_norm(const ed_fit_state *fs)
{
    return sqrt(2 * fs_misfit_total(fs));
}

static int fs_gradient_gpu(ed_fit_state *fs, const double *k, double *g, ed_err *err)
{
    double t0 = ed_now();
    double *eta = malloc(sizeof(double) * (size_t)(fs->J > 0 ? fs->J : 1));
    if (!eta)
        return ed_errf(err, "out of memory");
    for (int j = 0; j < fs->J; j++)
        eta[j] = adjoint_eta_pre(fs->o);
    int iters = fs->o->exact ? fs->o->cheb_max : fs->B;
    int rc = ed_gpu_gradient(fs->gpu, k, iters, &fs->cp, eta, adjoint_eta_max(fs->o), g,
                             fs->trial_ok, err);
    free(eta);
    fs->adj_s += ed_now() - t0;
    if (rc)
        return -1;
    if (fs->o->exact)
        log_inner_gpu(fs, fs->gpu, 1);
    double bad = 0;
    for (int j = 0; j < fs->J; j++)
        bad += !fs->trial_ok[j];
    if (fs->sys->distributed) {
        ed_comm_sum(g, fs->nt);
        ed_comm_sum(&bad, 1);
    }
    ed_regularizer(fs->sys->mesh, &fs->reg, fs->sys->ds->kmin, fs->sys->ds->kmax, k, g);
    if (bad > 0)
        return 1;
    for (int t = 0; t < fs->nt; t++)
        if (!isfinite(g[t]))
            return 1;
    return 0;
}

int fs_gradient(ed_fit_state *fs, const double *k, double *g, ed_err *err)
{
    if (fs->gpu && fs->o->adjoint == ED_ADJ_CHEBYSHEV)
        return fs_gradient_gpu(fs, k, g, err);
    if (fs_sync_x(fs, err))
        return -1;
    int J = fs->J, nt = fs->nt, bad = 0, hard = 0;
    const ed_fit_opts *o = fs->o;
    double t0 = ed_now();
    memset(fs->adj_ok, 0, (size_t)J);
    ed_err *errs = calloc((size_t)J, sizeof(ed_err));
    if (!errs)
        return ed_errf(err, "out of memory");
    int refactor = o->adjoint == ED_ADJ_DIRECT && !fs->factor_fresh;
#pragma omp parallel for schedule(dynamic) num_threads(fs->nthreads) reduction(+ : bad, hard) if (J > 1)
    for (int j = 0; j < J; j++) {
        const ed_system *sys = fs->sys;
        double *x = fs->x[j];
        double *r = fs->hv[j];
        ed_misfit(&sys->ds->samples[j], sys->mesh->nv, x, r);
        if (o->adjoint == ED_ADJ_DIRECT) {
            if (refactor) {
                double *v = malloc(sizeof(double) * (size_t)sys->pattern.nnz);
                if (!v) {
                    hard++;
                    continue;
                }
                ed_system_hessian(sys, j, k, x, 0, v);
                int fr = ed_direct_factorize(&fs->ex.dctx, &fs->ex.fac[j], v, 1, &errs[j]);
                free(v);
                if (fr < 0) {
                    hard++;
                    continue;
                }
            }
            if (ed_direct_solve(&fs->ex.dctx, &fs->ex.fac[j], r, fs->lam[j], &errs[j])) {
                hard++;
                continue;
            }
        } else {
            /* warm start a <- eta a (section 5.3, adjoint_eta_pre) */
            double pre = adjoint_eta_pre(o);
            if (pre != 1)
                for (int i = 0; i < fs->n; i++)
                    fs->lam[j][i] *= pre;
            ed_adjoint_stats ast;
            double *hv = malloc(sizeof(double) * (size_t)fs->n);
            int iters = o->exact ? o->cheb_max : fs->B;
            double tol = o->exact ? o->cheb_tol : 0;
            int rc = adjoint_chebyshev(sys, j, k, x, r, fs->lam[j], adjoint_eta_max(o), iters, tol,
                                       &fs->cp, &fs->cw[j], hv, &ast, &errs[j]);
            free(hv);
            if (rc < 0) {
                bad++;
                continue;
            }
        }
        fs->adj_ok[j] = 1;
    }
    int hrc = 0;
    if (hard) {
        first_error(errs, J, "adjoint solve failed", err);
        hrc = -1;
    }
    free(errs);
    if (fs->sys->distributed)
        hrc = ed_comm_agree(hrc, err);
    if (hrc)
        return -1;
    /* after the parallel solves, so that the sum does not depend on them */
    ed_system_dgrad_dk_sum(fs->sys, J, fs->x, fs->lam, fs->adj_ok, g);
    fs->adj_s += ed_now() - t0;
    if (fs->sys->distributed) {
        double b = bad;
        ed_comm_sum(g, nt);
        ed_comm_sum(&b, 1);
        bad = b > 0;
    }
    ed_regularizer(fs->sys->mesh, &fs->reg, fs->sys->ds->kmin, fs->sys->ds->kmax, k, g);
    if (bad)
        return 1;
    for (int t = 0; t < nt; t++)
        if (!isfinite(g[t]))
            return 1;
    return 0;
}

int fs_gn_jtj_diag(ed_fit_state *fs, const double *k, int probes, double *jtj, int *exact,
                   ed_err *err)
{
    if (fs_sync_x(fs, err))
        return -1;
    memset(jtj, 0, sizeof(double) * (size_t)fs->nt);
    int rc = ed_gn_jtj_diag(fs->sys, &fs->ex.dctx, fs->x, k, fs->J, probes, fs->o->seed,
                            fs->nthreads, jtj, exact, err);
    if (fs->sys->distributed) {
        rc = ed_comm_agree(rc, err);
        if (rc)
            return -1;
        double e = *exact ? 0 : 1;
        ed_comm_sum(jtj, fs->nt);
        ed_comm_sum(&e, 1);
        *exact = e == 0;
    }
    return rc;
}

/* The exact misfit summed over all samples (and ranks), into *m: Newton
 * (ed_eval_exact_run) or, with exact_chebyshev, Chebyshev to cheb_tol,
 * each from the accepted states (copied into fs->ex.x on the host). With
 * Newton and grad non-NULL, also the exact gradient with the dataset's tau. */
static int exact_misfit(ed_fit_state *fs, const double *k, double *m, double *grad, ed_err *err)
{
    if (!fs->gpu_ex)
        for (int j = 0; j < fs->J; j++)
            memcpy(fs->ex.x[j], fs->x[j], sizeof(double) * (size_t)fs->n);
    if (!fs->o->exact_chebyshev) {
        fs->ex.nopt.tol = fs->o->newton_tol;
        double C;
        int rc = ed_eval_exact_run(&fs->ex, k, &C, grad, err);
        fs->factor_fresh = 0;
        *m = fs->ex.misfit_total;
        return rc;
    }
    double *mis = fs->ex.misfit;
    if (fs->gpu_ex ? cheb_exact_gpu(fs, k, fs->x, mis, NULL, NULL, err)
                   : cheb_exact_cpu(fs, k, fs->ex.x, NULL, mis, err))
        return -1;
    *m = 0;
    for (int j = 0; j < fs->J; j++)
        *m += mis[j];
    if (fs->sys->distributed)
        ed_comm_sum(m, 1);
    return 0;
}

int fs_exact_objective_grad(ed_fit_state *fs, const double *k, double *C, double *misfit,
                            double *grad, ed_err *err)
{
    if (fs_sync_x(fs, err))
        return -1;
    int with_grad = grad && !fs->o->exact_chebyshev;
    double t0 = ed_now(), m;
    int rc = exact_misfit(fs, k, &m, with_grad ? grad : NULL, err);
    fs->fwd_s += ed_now() - t0; /* the check's exact adjoint included */
    if (rc)
        return -1;
    /* ed_eval_exact_run uses the dataset's tau; use the current one */
    const ed_dataset *ds = fs->sys->ds;
    *C = m + ed_regularizer(fs->sys->mesh, &fs->reg, ds->kmin, ds->kmax, k, NULL);
    if (misfit)
        *misfit = m;
    if (!with_grad)
        return grad ? 1 : 0;
    /* R is linear in tau: move grad's R part from the dataset's tau to fs->reg */
    ed_reg diff = {fs->reg.tau1 - ds->reg.tau1, fs->reg.tau2 - ds->reg.tau2,
                   fs->reg.tau3 - ds->reg.tau3};
    ed_regularizer(fs->sys->mesh, &diff, ds->kmin, ds->kmax, k, grad);
    return 0;
}

int fs_exact_objective(ed_fit_state *fs, const double *k, double *C, double *misfit, ed_err *err)
{
    return fs_exact_objective_grad(fs, k, C, misfit, NULL, err);
}

double fs_k_rel_err(const ed_fit_state *fs, const double *k)
{
    return fs->k_true ? ed_rel_l2_dist(k, fs->k_true, fs->nt, NULL) : NAN;
}

int fs_checkpoint_alloc(ed_fit_checkpoint *c, ed_fit_state *fs, ed_err *err)
{
    memset(c, 0, sizeof *c);
    c->J = fs->J;
    c->n = fs->n;
    c->gpu_slot = -1;
    if (fs->gpu) {
        int s = 0;
        while (s < ED_GPU_CHECKPOINTS && (fs->gpu_slots >> s & 1u))
            s++;
        if (s == ED_GPU_CHECKPOINTS)
            return ed_errf(err, "GPU: all %d checkpoint slots are in use", ED_GPU_CHECKPOINTS);
        c->misfit = ed_calloc((size_t)fs->J, sizeof(double), err);
        if (!c->misfit)
            return -1;
        fs->gpu_slots |= 1u << s;
        c->gpu_slot = s;
        c->owner = fs;
        return 0;
    }
    c->x = alloc_rows(fs->J, fs->n, err);
    c->xprev = alloc_rows(fs->J, fs->n, err);
    c->lam = alloc_rows(fs->J, fs->n, err);
    c->misfit = ed_calloc((size_t)fs->J, sizeof(double), err);
    if (!c->x || !c->xprev || !c->lam || !c->misfit) {
        fs_checkpoint_free(c);
        return -1;
    }
    return 0;
}

void fs_checkpoint_save(ed_fit_checkpoint *c, const ed_fit_state *fs)
{
    size_t b = sizeof(double) * (size_t)fs->n;
    if (fs->gpu) {
        /* the states stay on the device, in the checkpoint's slot there */
        ed_err e;
        if (ed_gpu_checkpoint_save(fs->gpu, c->gpu_slot, &e))
            ed_log(0, "gpu: checkpoint failed: %s", e.msg);
        for (int j = 0; j < fs->J; j++)
            c->misfit[j] = fs->misfit[j];
        return;
    }
    for (int j = 0; j < fs->J; j++) {
        memcpy(c->x[j], fs->x[j], b);
        memcpy(c->xprev[j], fs->xprev[j], b);
        memcpy(c->lam[j], fs->lam[j], b);
        c->misfit[j] = fs->misfit[j];
    }
}

void fs_checkpoint_restore(const ed_fit_checkpoint *c, ed_fit_state *fs)
{
    size_t b = sizeof(double) * (size_t)fs->n;
    if (fs->gpu) {
        ed_err e;
        if (ed_gpu_checkpoint_restore(fs->gpu, c->gpu_slot, &e))
            ed_log(0, "gpu: checkpoint restore failed: %s", e.msg);
        for (int j = 0; j < fs->J; j++)
            fs->misfit[j] = c->misfit[j];
        fs->host_x_stale = 1;
        fs->factor_fresh = 0;
        return;
    }
    for (int j = 0; j < fs->J; j++) {
        memcpy(fs->x[j], c->x[j], b);
        memcpy(fs->xprev[j], c->xprev[j], b);
        memcpy(fs->lam[j], c->lam[j], b);
        fs->misfit[j] = c->misfit[j];
    }
    fs->factor_fresh = 0;
}

void fs_checkpoint_free(ed_fit_checkpoint *c)
{
    if (c->owner && c->gpu_slot >= 0)
        c->owner->gpu_slots &= ~(1u << c->gpu_slot);
    free_rows(c->x, c->J);
    free_rows(c->xprev, c->J);
    free_rows(c->lam, c->J);
    free(c->misfit);
    memset(c, 0, sizeof *c);
}
