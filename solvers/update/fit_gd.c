/* Algorithm 1: gradient descent with backtracking, the loose inexact Armijo
 * condition (eq. 12), the watchdog with long-range backtracking, the dual
 * step length, warm starts and tau3 continuation (paper section 5); and
 * edbench's objective refresh of a stale inexact objective and step-cap
 * regrow after watchdog passes (below). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fit_internal.h"
#include "log.h"

/* Scaled step along -dir (the gradient, or M^-1 g under --precond):
 * D_t = step_up where the update raises k (dir_t < 0), else step. */
static void take_step(int nt, const double *k, const double *dir, double s, double s_up,
                      double floor_k, double *kt)
{
    for (int t = 0; t < nt; t++) {
        double st = dir[t] < 0 ? s_up : s;
        double v = k[t] - st * dir[t];
        kt[t] = v < floor_k ? floor_k : v;
    }
}

/* g . (k - kt) = g . D dir except where the floor clipped the step. */
static double predicted_decrease(int nt, const double *k, const double *kt, const double *g)
{
    double s = 0;
    for (int t = 0; t < nt; t++)
        s += g[t] * (k[t] - kt[t]);
    return s;
}

/* refreshes in a row before a line search may fail (and backtrack) */
#define LS_REFRESH_MAX 3

/* edbench's additions to Algorithm 1 apply to inexact gradient descent only */
static int inexact_gd(const ed_fit_opts *o)
{
    return o->update == ED_UPD_GD && !o->exact;
}

int ed_fit_ls_refresh(const ed_fit_opts *o)
{
    return o->ls_refresh && inexact_gd(o);
}

int ed_fit_cap_regrow(const ed_fit_opts *o)
{
    return o->cap_regrow && inexact_gd(o);
}

/* Under --precond: dir = M^-1 g at k (without it, dir is g itself). */
static void direction(ed_fit_run *R, ed_gn_precond *P, double *dir)
{
    ed_fit_state *fs = &R->fs;
    if (R->o->precond == ED_PRECOND_NONE)
        return;
    const ed_dataset *ds = fs->sys->ds;
    ed_gn_precond_apply(P, fs->sys->mesh, &fs->reg, ds->kmin, ds->kmax, R->k, R->g, dir);
    if (P->last_iters < 0)
        ed_log(1, "  precond: the CG's direction lost descent to rounding; the Jacobi step "
                  "D^-1 g instead");
    else if (P->last_rel_res > P->tol)
        ed_log(2, "  precond: CG stopped at %d iterations, relative residual %.3g", P->last_iters,
               P->last_rel_res);
}

int fit_gd(ed_fit_run *R)
{
    ed_fit_state *fs = &R->fs;
    const ed_fit_opts *o = R->o;
    int nt = fs->nt;
    double *k = R->k, *g = R->g, *kt = R->kt;
    double ratio = o->dual_step ? o->dual_ratio : 1.0;
    double floor_k = 0.01 * fs->sys->ds->kmin;
    ed_err *err = R->err;

    /* everything that `done` frees, so that every failure can go there */
    int rc = 0;
    double *dir = g; /* the descent direction: g, or M^-1 g under --precond */
    double *k_ck = NULL;
    ed_gn_precond P;
    memset(&P, 0, sizeof P);
    ed_fit_checkpoint ck;
    memset(&ck, 0, sizeof ck);
    if (fs_checkpoint_alloc(&ck, fs, err))
        goto fail;
    k_ck = malloc(sizeof(double) * (size_t)nt);
    if (!k_ck) {
        ed_errf(err, "out of memory");
        goto fail;
    }
    if (o->precond != ED_PRECOND_NONE) {
        if (ed_gn_precond_init(&P, nt, err) || fit_precond_jtj(R, P.jtj))
            goto fail;
        dir = P.dir;
    }
    if (fs_gradient(fs, k, g, err) < 0)
        goto fail;
    direction(R, &P, dir);
    /* first step: the largest change of k is 10% of the largest k */
    double s = o->step0;
    if (!(s > 0)) {
        double gm = 0, km = 0;
        for (int t = 0; t < nt; t++) {
            gm = fmax(gm, fabs(dir[t]) * (dir[t] < 0 ? ratio : 1.0));
            km = fmax(km, fabs(k[t]));
        }
        s = gm > 0 ? 0.1 * km / gm : 1.0;
    }
    double s_cap = INFINITY;
    if (!o->exact && o->gamma_auto)
        fit_estimate_gamma(R, dir, 0.1 * s, ratio, floor_k); /* a typical (small) step */
    double gamma = o->exact ? 0 : R->gamma;

    double C = fs_objective(fs, k);
    memcpy(k_ck, k, sizeof(double) * (size_t)nt);
    fs_checkpoint_save(&ck, fs);
    double misfit_ck = R->misfit_exact0, s_ck = s;
    int it_ck = 0;
    int refreshes = 0; /* refreshes since the last accepted step */
    int moved = 0;     /* steps accepted since the checkpoint */

    for (int it = 1; it <= o->iters; it++) {
        fs->fwd_s = fs->adj_s = 0;
        char event[64] = "";
        fit_tau3_update(R, it, event, sizeof event);
        direction(R, &P, dir); /* g may have changed (a step, a redo, a tau3 step) */
        C = fs_objective(fs, k);
        double gn = 0;
        for (int t = 0; t < nt; t++)
            gn += g[t] * g[t];
        gn = sqrt(gn);
        double resid = fs_residual_norm(fs);
        s = fmin(s * o->step_growth, s_cap);
        double s_start = s;
        int bt = 0, accepted = 0, saw_nan = 0, stale = 0;
        int may_refresh = ed_fit_ls_refresh(o) && refreshes < LS_REFRESH_MAX;
        double Ct = NAN;
        /* eq. 12 (gamma = 0 gives eq. 10/11); the loosening never allows a
         * rise of more than 10% of the objective in one step */
        double loose = fmin(gamma * gn * resid, 0.1 * C);
        double r_it = ratio;   /* this iteration's step_up / step */
        const double *d = dir; /* and its direction */
        int pre = o->precond != ED_PRECOND_NONE;
        for (; bt <= o->max_backtracks; bt++) {
            take_step(nt, k, d, s, s * r_it, floor_k, kt);
            double dec = predicted_decrease(nt, k, kt, g);
            if (pre && !(dec > 0) && r_it != 1) {
                /* with M^-1 g, the dual step's scaling D need not keep
                 * g . D M^-1 g > 0: then this iteration steps without it */
                r_it = 1;
                take_step(nt, k, d, s, s, floor_k, kt);
                dec = predicted_decrease(nt, k, kt, g);
            }
            if (pre && !(dec > 0) && d != g) {
                /* nor need the floor's clipping of some tets' steps keep
                 * g . (k - kt) > 0 along M^-1 g; along g it does (every
                 * clipped term is >= 0): this iteration steps along g, so
                 * that the test below never accepts a rise */
                d = g;
                take_step(nt, k, d, s, s, floor_k, kt);
                dec = predicted_decrease(nt, k, kt, g);
            }
            if (fs_forward_trial(fs, kt, &Ct, err))
                goto fail;
            if (isfinite(Ct) && Ct < C - o->armijo * dec + loose) {
                accepted = 1;
                break;
            }
            if (!isfinite(Ct)) {
                R->res->nan_events++;
                saw_nan = 1;
            }
            s *= o->beta;
            if (bt + 1 == ED_FIT_STALE_TRIALS && may_refresh && !saw_nan) {
                /* Is C itself too low? The trials continue the forward from
                 * the accepted state; if that state had not converged after
                 * the last step's A iterations, every trial ends higher than
                 * C, whatever its step. A step of 0 tells: if it fails eq. 12
                 * too, no step can pass, and halving further only costs
                 * trials. Then take its state and objective at this same k
                 * (an "objective refresh"), instead of failing the line
                 * search, whose long-range backtrack would double A and B
                 * for the rest of the run. The watchdog still checks the
                 * exact objective every P iterations. At most LS_REFRESH_MAX
                 * times in a row: a state that far from converged may need
                 * more than one. (edbench's addition to Algorithm 1.) */
                if (fs_forward_trial(fs, k, &Ct, err))
                    goto fail;
                if (!isfinite(Ct)) {
                    /* the accepted state itself fails at k: backtrack */
                    R->res->nan_events++;
                    saw_nan = 1;
                    break;
                }
                if (Ct >= C + loose + ED_FIT_STALE_MARGIN * fabs(C)) {
                    stale = 1;
                    break;
                }
            }
        }
        int backtrack = 0, check_now = 0;
        if (accepted || stale) {
            /* a refresh keeps k and takes the step-0 trial's state */
            fs_accept(fs);
            if (accepted) {
                refreshes = 0;
                moved++;
                memcpy(k, kt, sizeof(double) * (size_t)nt);
            } else {
                refreshes++;
            }
            int gr = fs_gradient(fs, k, g, err);
            if (gr < 0)
                goto fail;
            if (gr > 0) {
                R->res->nan_events++;
                backtrack = 1;
                snprintf(event, sizeof event, "nan-adjoint");
            } else if (stale) {
                R->res->ls_refreshes++;
                size_t l = strlen(event); /* after a tau3 change's tag */
                snprintf(event + l, sizeof event - l, "%sobjective-refresh", l ? ";" : "");
                s = s_start / o->step_growth; /* the next iteration starts from s_start */
                /* above the checkpoint's exact objective: ask the watchdog now
                 * whether the iterations since then have gained anything */
                check_now = moved > 0 && Ct >= misfit_ck + fit_reg(R, k_ck);
            }
        } else {
            backtrack = 1;
            snprintf(event, sizeof event, "%s",
                     o->exact  ? "line-search-failed"
                     : saw_nan ? "nan"
                               : "no-decrease");
        }
        if (backtrack && o->exact) {
            snprintf(R->res->stop_reason, sizeof R->res->stop_reason,
                     "line search found no decrease (step %.3g)", s);
            fit_emit_row(R, it, Ct, NAN, g, s, s * r_it, bt, event);
            R->res->iters = it;
            break;
        }
        double obj_exact = NAN;
        if (!o->exact && !backtrack && moved > 0 && ((it - it_ck) >= o->P || check_now)) {
            /* watchdog: exact objective every P iterations (or now, above) */
            const char *tag = stale ? "objective-refresh;" : "";
            double m;
            if (fit_exact_check(R, k, g, &obj_exact, &m, err))
                goto fail;
            double C_ck = misfit_ck + fit_reg(R, k_ck);
            if (obj_exact < C_ck) {
                R->res->watchdog_passes++;
                snprintf(event, sizeof event, "%swatchdog-pass", tag);
                fs_checkpoint_save(&ck, fs);
                memcpy(k_ck, k, sizeof(double) * (size_t)nt);
                misfit_ck = m;
                fit_mark_verified(R, k, m);
                s_ck = s;
                it_ck = it;
                moved = 0;
                if (ed_fit_cap_regrow(o) && isfinite(s_cap)) {
                    /* the cap that a long-range backtrack left guarded the
                     * redo; once the exact objective has verified progress
                     * (every P iterations, or sooner after a refresh), let
                     * the step grow again, by 1/beta per pass. A step that
                     * proves too long backtracks and is capped again, with
                     * A and B doubled. (edbench's addition: without it the
                     * cap stays where the backtrack put it.) */
                    s_cap /= o->beta;
                }
            } else {
                backtrack = 1;
                snprintf(event, sizeof event, "%swatchdog-backtrack", tag);
            }
        }
        if (backtrack && !o->exact) {
            /* long-range backtracking: redo from the checkpoint with a smaller
             * step and more inner iterations */
            R->res->watchdog_backtracks++;
            fs_checkpoint_restore(&ck, fs);
            memcpy(k, k_ck, sizeof(double) * (size_t)nt);
            fit_double_inner_iters(R); /* at the caps the redo still shrinks the step */
            /* The checkpoint's state is the one that its A left, which may
             * be far from converged; the redo's objective and first
             * direction come from a forward at k_ck with the new A. (Taken
             * straight from the saved state, the direction can be one of
             * ascent: on the res-4 cube from A = B = 4 the redo's steps
             * rose the exact objective at every check, while A doubled to
             * its cap.) */
            double C_redo;
            if (fs_forward_trial(fs, k, &C_redo, err))
                goto fail;
            if (isfinite(C_redo))
                fs_accept(fs);
            else
                R->res->nan_events++; /* the redo starts from the saved state */
            /* the redo's first direction, with the new B */
            if (fs_gradient(fs, k, g, err) < 0)
                goto fail;
            s_ck *= o->beta;
            s = s_ck;
            s_cap = s_ck;
            refreshes = 0;
            moved = 0;
            it_ck = it;
            if (strstr(event, "watchdog") == NULL) {
                const char *why = strcmp(event, "nan-adjoint") == 0 ? "nan-adjoint"
                                  : strcmp(event, "nan") == 0       ? "nan"
                                                                    : "no-decrease";
                snprintf(event, sizeof event, "long-range-backtrack(%s)", why);
            }
            ed_log(1, "  watchdog: long-range backtrack at iteration %d; A=%d B=%d step=%.3g", it,
                   fs->A, fs->B, s);
        }
        if (o->exact)
            obj_exact = backtrack ? NAN : fs_objective(fs, k);
        double C_now = fs_objective(fs, k);
        /* a refresh row gives the step that its line search started from and
         * the 3 halvings before the step of 0; a backtrack row the redo's step */
        double row_s = stale && !backtrack ? s_start : s;
        int row_bt = stale ? bt + 1 : bt;
        double row_ratio = backtrack ? ratio : r_it; /* a redo starts with the dual step */
        if (fit_emit_row(R, it, C_now, obj_exact, g, row_s, row_s * row_ratio, row_bt, event)) {
            R->res->iters = it;
            snprintf(R->res->stop_reason, sizeof R->res->stop_reason, "stopped by the caller");
            break;
        }
        R->res->iters = it;
        if (fit_budget_done(R, obj_exact))
            break;
    }
    goto done;
fail:
    rc = -1;
done:
    fs_checkpoint_free(&ck);
    free(k_ck);
    ed_gn_precond_free(&P);
    return rc;
}
