/* L-BFGS update through libLBFGS's own API. The evaluate callback runs the
 * method's forward and adjoint from the last accepted state; the progress
 * callback logs the row and runs the watchdog. Inexact gradients can make
 * libLBFGS stop (rounding error, line-search failure): the run then
 * restarts from the current point until the budget ends. */
#include <lbfgs.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fit_internal.h"
#include "log.h"

typedef struct {
    ed_fit_run *R;
    ed_fit_checkpoint acc; /* last accepted state (evaluations start here) */
    ed_fit_checkpoint wd;  /* watchdog checkpoint */
    double *k_wd, *g_wd;   /* k and the gradient at the watchdog checkpoint */
    double misfit_wd;
    int it_wd;
    int it; /* global iteration count */
    int watchdog_failed;
    int budget_done;
    int tau3_changed;
    int refresh_due; /* --precond-refresh: diag(M) again at this iteration's k */
    int it_w;        /* the iteration whose k gave the last diag(M) */
    double floor_k;
    /* trial points may move k by at most max_dk_frac max|k| of the
     * accepted point (0: no cap), see step_too_long */
    double max_dk_frac;
    /* libLBFGS works on u = k / (scale w) (see lbfgs_scale); kbuf holds k */
    double scale;
    /* --precond gn-diag: w_t = sqrt(max diag(M) / diag(M)_t) at k0, or at
     * the last --precond-refresh or --precond-refresh-stall (gn_precond.h),
     * L-BFGS's diagonal preconditioning as a change of variables; NULL: w = 1 */
    double *w;
    double *kbuf;
    /* the point that libLBFGS's line search starts from (see
     * armijo_rejects): its objective, k and gradient in k; have_acc is 0
     * until the first evaluation of each lbfgs() call */
    int have_acc;
    int acc_from_start; /* f_acc came from the first evaluation of this lbfgs() call */
    /* the first evaluation of this lbfgs() call (at the accepted point) got
     * no finite objective or gradient: libLBFGS then sees a zero gradient
     * and returns LBFGS_ALREADY_MINIMIZED, which is no convergence */
    int first_failed;
    double f_acc;
    double *k_acc, *g_acc;
    /* the stale-objective check (see stale_objective): trials rejected
     * after a forward since the last accepted point, and whether the rest
     * of this line search is to be refused without a forward */
    int ls_rejects;
    int ls_hopeless;
    /* evaluations of the current line search, whether the last gradient
     * check found the gradient accurate, and the two caps (see ls_cap) */
    int ls_trials;
    int grad_accurate;
    int cap_short, cap_long;
} lbfgs_ctx;

/* The largest change of k in a step of an inexact Chebyshev forward, as a
 * fraction of max|k|: the first step of each (re)start (lbfgs_scale) and
 * the default cap of every trial point (step_too_long). */
#define LBFGS_STEP_FRAC 0.1

/* The gradient error (grad_err, ||g - g_exact|| / ||g_exact||) at or below
 * which a gradient check lets the line searches that follow run to the long
 * cap. At 0.1 the inexact direction is within 6 degrees of the exact one,
 * so a search that finds no decrease in 10 halvings is no longer the
 * gradient's error but the objective's curvature, which the exact method's
 * searches meet too (up to 23 halvings from the small teddy's 63x point). */
#define LBFGS_ACCURATE_GRAD 0.1

/* The methods whose forward is A Chebyshev iterations (type2-inexact,
 * type3-inexact): the first-step scale and the short line search below
 * apply to them only. */
static int inexact_chebyshev(const ed_fit_opts *o)
{
    return !o->exact && o->forward != ED_FWD_NEWTON;
}

static double max_abs(const double *v, int n)
{
    double m = 0;
    for (int t = 0; t < n; t++)
        m = fmax(m, fabs(v[t]));
    return m;
}

/* libLBFGS's first trial step of a (re)start has unit length in its
 * variables, whatever the units of k. Under an inexact method a step that
 * changes some tets' k several times over is one that the warm-started
 * inner solves cannot follow: the trial's inexact objective is then far
 * from the exact one. With u = k / scale and
 *   scale = frac max|k| |g| / max|g|
 * that first step changes k by at most frac max|k|. frac starts at
 * LBFGS_STEP_FRAC (0.1), as gradient descent's first step. A restart that makes no progress
 * divides it by 10 for the next one (down to 1e-6), and one with progress
 * multiplies it by 10 (up to 0.1): near a minimum the line search's 10
 * halvings from a 10 % step do not reach an acceptable one, and every
 * restart from the same point would fail the same way (type3-inexact
 * --lbfgs on the small teddy stayed at iteration 161 from 1,135 s until it
 * was stopped at 2,190 s, while the watchdog's backtracks doubled A up to
 * 8192). The later steps do not depend on the scale, since L-BFGS rescales
 * its initial Hessian by s.y / y.y (their length is bounded by
 * step_too_long instead). Exact methods and Newton forwards keep
 * scale 1: A Newton steps from a warm start do follow a large step (and on
 * the small teddy type1-inexact --lbfgs did worse with the scale). */
static double lbfgs_scale(const ed_fit_opts *o, const double *k, const double *g, const double *w,
                          int n, double frac)
{
    /* With scaled variables (--precond, w) the first step changes k_t by
     * scale w_t^2 g_t / |w g|; it is capped for every method, since w's own
     * size is arbitrary. Without, w = 1. */
    if (!w && !inexact_chebyshev(o))
        return 1.0;
    double wgm = 0, wg2 = 0;
    for (int t = 0; t < n; t++) {
        double w2 = w ? w[t] * w[t] : 1.0;
        wgm = fmax(wgm, fabs(w2 * g[t]));
        wg2 += w2 * g[t] * g[t];
    }
    double s = frac * max_abs(k, n) * sqrt(wg2) / wgm;
    return wgm > 0 && isfinite(s) && s > 0 ? s : 1.0;
}

/* k_t / u_t */
static double var_scale(const lbfgs_ctx *c, int t)
{
    return c->w ? c->scale * c->w[t] : c->scale;
}

/* Under an inexact Chebyshev forward, a trial point whose k differs from
 * the accepted one by more than max_dk in some tet is rejected, and the
 * line search halves its step. The reason is the first step's (see
 * lbfgs_scale), for every later step: L-BFGS's direction after a few
 * inexact gradients can change some tets' k several times over, and A
 * warm-started Chebyshev iterations then report an objective that has
 * little to do with the exact one. On the full teddy (type2-inexact
 * --lbfgs, A = B = 256) the second step was accepted at an inexact
 * objective of 1.18e-2 when its exact objective was 0.485, 24x the
 * starting one; the watchdog's backtrack then doubled A and B. With the
 * cap (0.1 max|k|, the first step's bound) type2-inexact --lbfgs on the
 * small teddy reached in 2,187 s the exact objective (3.2e-5) that took
 * 3,174 s without it, and type3-inexact --lbfgs in 2,291 s the one
 * (2.5e-5) of 3,906 s. */
static int step_too_long(const lbfgs_ctx *c, const double *k, int n)
{
    if (!(c->max_dk_frac > 0))
        return 0;
    const double *k_acc = c->R->k;
    double max_dk = c->max_dk_frac * max_abs(k_acc, n);
    for (int t = 0; t < n; t++)
        if (fabs(k[t] - k_acc[t]) > max_dk)
            return 1;
    return 0;
}

/* What evaluate returns without a gradient: f with a zero g (which
 * libLBFGS reads only at a trial that it accepts). */
static lbfgsfloatval_t without_gradient(lbfgsfloatval_t *g, int n, lbfgsfloatval_t f)
{
    memset(g, 0, sizeof *g * (size_t)n);
    return f;
}

/* What evaluate returns for a point that must not be accepted: +inf, so
 * that libLBFGS's line search halves its step. */
static lbfgsfloatval_t rejected(lbfgsfloatval_t *g, int n)
{
    return without_gradient(g, n, INFINITY);
}

/* Whether libLBFGS's backtracking line search will reject a trial whose
 * objective is C: its Armijo test f > f0 + ftol stp g0.d, with stp d = u - u0,
 * that is g0 . (k - k0) in k. A rejected trial's gradient is never read
 * (libLBFGS halves the step, or reverts to the start point when it gives
 * up), so it is not computed: an adjoint solve saved per rejected trial.
 * The test is decided with a margin, so that a trial that libLBFGS might
 * accept after its own rounding always gets its gradient. */
static int armijo_rejects(const lbfgs_ctx *c, const double *k, int n, double C, double *dg_out)
{
    if (!c->have_acc)
        return 0; /* the start point of lbfgs(): its gradient is needed */
    double dg = 0;
    for (int t = 0; t < n; t++)
        dg += c->g_acc[t] * (k[t] - c->k_acc[t]);
    *dg_out = dg;
    double bound = c->f_acc + c->R->o->armijo * dg;
    return C > bound + 1e-9 * (fabs(c->f_acc) + fabs(bound));
}

/* Under an inexact method each trial continues the forward from the
 * accepted state. If that state had not converged, its objective f0 may be
 * too low, and then no trial passes the Armijo test, whatever its step:
 * libLBFGS halves the step until its evaluation cap and gives up, each
 * halving a forward. After ED_FIT_STALE_TRIALS rejected trials, a trial at the
 * accepted k itself (a step of 0) gives C0. Along the line, C(s) ~ C0 + s dg
 * with dg = g0.d < 0, and the test passes where C(s) <= f0 + ftol s dg, that
 * is C0 - f0 <= (1 - ftol) s |dg|. The later trials have at most half the
 * last rejected step s_r, so if C0 - f0 exceeds (1 - ftol) s_r |dg| / 2,
 * none of them can pass under that linear model: the rest of the search is
 * refused without a forward. It is a prediction, not a proof (curvature
 * can bend C(s) either way). The restart that follows starts with a forward
 * at that k from the same state, the refreshed objective (as gradient
 * descent's objective refresh, fit_gd.c). dg_last is g0 . (k_r - k0) of the
 * last rejected trial, s_r dg. Returns 1 when the objective is stale. */
static int stale_objective(lbfgs_ctx *c, double dg_last)
{
    ed_fit_run *R = c->R;
    ed_fit_state *fs = &R->fs;
    double C0;
    ed_err e;
    R->res->lbfgs_stale_checks++;
    fs_checkpoint_restore(&c->acc, fs);
    if (fs_forward_trial(fs, c->k_acc, &C0, &e) || !isfinite(C0))
        return 0; /* left to the line search and the watchdog */
    double above =
        fmax(0.5 * (1 - R->o->armijo) * fabs(dg_last), ED_FIT_STALE_MARGIN * fabs(c->f_acc));
    ed_log(2,
           "  L-BFGS line search: %d trials rejected; a step of 0 gives %.6e against %.6e "
           "(stale above %.6e)",
           c->ls_rejects, C0, c->f_acc, c->f_acc + above);
    return C0 - c->f_acc > above;
}

/* Whether the stale-objective check runs after this rejected trial: under an
 * inexact method, at the ED_FIT_STALE_TRIALS-th rejection, if the search has
 * evaluations left, and not in the first search of an lbfgs() call, whose
 * f0 comes from a forward at the same k from the same state (C0 = f0). */
static int stale_check_due(lbfgs_ctx *c)
{
    const ed_fit_opts *o = c->R->o;
    return ed_fit_lbfgs_stale_check(o) && !c->acc_from_start &&
           ++c->ls_rejects == ED_FIT_STALE_TRIALS && c->cap_short > ED_FIT_STALE_TRIALS;
}

/* The evaluations that the current line search may run forwards for: the
 * long cap (ed_fit_lbfgs_linesearch_long, the one libLBFGS is given) after
 * a gradient check that measured grad_err <= LBFGS_ACCURATE_GRAD, else the
 * short one (ed_fit_lbfgs_linesearch). Past it a trial is refused without
 * a forward, so that libLBFGS gives up at no cost. */
static int ls_cap(const lbfgs_ctx *c)
{
    return c->grad_accurate ? c->cap_long : c->cap_short;
}

static void remember_accepted(lbfgs_ctx *c, double f, const double *k, const double *g, int n,
                              int from_start)
{
    c->have_acc = 1;
    c->acc_from_start = from_start;
    c->ls_rejects = 0;
    c->ls_hopeless = 0;
    c->ls_trials = 0;
    c->f_acc = f;
    memcpy(c->k_acc, k, sizeof(double) * (size_t)n);
    memcpy(c->g_acc, g, sizeof(double) * (size_t)n);
}

/* A trial whose forward or gradient is not finite: counted, and rejected.
 * At the first evaluation of an lbfgs() call it marks the call first_failed. */
static lbfgsfloatval_t non_finite(lbfgs_ctx *c, lbfgsfloatval_t *g, int n)
{
    c->R->res->nan_events++;
    c->first_failed |= !c->have_acc;
    return rejected(g, n);
}

static lbfgsfloatval_t evaluate(void *inst, const lbfgsfloatval_t *u, lbfgsfloatval_t *g,
                                const int n, const lbfgsfloatval_t step)
{
    (void)step;
    lbfgs_ctx *c = inst;
    ed_fit_run *R = c->R;
    ed_fit_state *fs = &R->fs;
    double *k = c->kbuf;
    if (c->budget_done || fit_budget_done(R, NAN)) {
        /* the time limit passed inside a line search (whose evaluations
         * do not reach the progress callback): end it; libLBFGS returns
         * and the restart loop stops */
        c->budget_done = 1;
        return rejected(g, n);
    }
    if (c->ls_hopeless)
        return rejected(g, n); /* stale_objective predicted that no step passes */
    if (c->have_acc && ++c->ls_trials > ls_cap(c))
        return rejected(g, n); /* the short search is over: libLBFGS gives up */
    R->res->lbfgs_evaluations++;
    for (int t = 0; t < n; t++)
        k[t] = var_scale(c, t) * u[t];
    int reject = step_too_long(c, k, n);
    for (int t = 0; t < n && !reject; t++)
        reject = !(k[t] >= c->floor_k); /* outside the physical range */
    if (reject)
        return rejected(g, n);
    fs_checkpoint_restore(&c->acc, fs);
    double C;
    ed_err e;
    if (fs_forward_trial(fs, k, &C, &e) || !isfinite(C))
        return non_finite(c, g, n);
    double dg = 0;
    if (armijo_rejects(c, k, n, C, &dg)) {
        if (stale_check_due(c)) {
            if (stale_objective(c, dg)) {
                R->res->lbfgs_stale_searches++;
                c->ls_hopeless = 1;
            }
            /* fs now holds the step-0 trial, not this one: no gradient here */
            return without_gradient(g, n, C);
        }
        if (R->o->lbfgs_lazy_gradient) {
            R->res->lbfgs_gradients_skipped++;
            return without_gradient(g, n, C);
        }
    }
    fs_accept(fs);
    int gr = fs_gradient(fs, k, g, &e);
    if (gr != 0)
        return non_finite(c, g, n);
    if (!c->have_acc)
        remember_accepted(c, C, k, g, n, 1);
    for (int t = 0; t < n; t++)
        g[t] *= var_scale(c, t); /* dC/du */
    return C;
}

/* The watchdog (section 5.2) at the accepted point R->k: its exact
 * objective against the last verified one. On a decrease the point becomes
 * the new checkpoint; otherwise watchdog_failed asks the restart loop for a
 * long-range backtrack. Returns the exact objective (NaN if it failed). */
static double watchdog_check(lbfgs_ctx *c, char *event, size_t len)
{
    ed_fit_run *R = c->R;
    ed_fit_state *fs = &R->fs;
    double m, Ce;
    ed_err e;
    int ok = fit_exact_check(R, R->k, R->g, &Ce, &m, &e) == 0;
    /* NaN (no check, or no exact gradient) counts as inaccurate */
    c->grad_accurate = ok && R->grad_err <= LBFGS_ACCURATE_GRAD;
    if (ok && Ce < c->misfit_wd + fit_reg(R, c->k_wd)) {
        R->res->watchdog_passes++;
        snprintf(event, len, "watchdog-pass");
        fs_checkpoint_save(&c->wd, fs);
        memcpy(c->k_wd, R->k, sizeof(double) * (size_t)fs->nt);
        memcpy(c->g_wd, R->g, sizeof(double) * (size_t)fs->nt);
        c->misfit_wd = m;
        fit_mark_verified(R, R->k, m);
        c->it_wd = c->it;
        return Ce;
    }
    snprintf(event, len, "watchdog-backtrack");
    c->watchdog_failed = 1;
    return ok ? Ce : NAN;
}

static int progress(void *inst, const lbfgsfloatval_t *u, const lbfgsfloatval_t *gu,
                    const lbfgsfloatval_t fx, const lbfgsfloatval_t xnorm,
                    const lbfgsfloatval_t gnorm, const lbfgsfloatval_t step, int n, int kk, int ls)
{
    (void)xnorm;
    (void)gnorm;
    (void)kk;
    lbfgs_ctx *c = inst;
    ed_fit_run *R = c->R;
    ed_fit_state *fs = &R->fs;
    const ed_fit_opts *o = R->o;
    /* the last evaluation was at the accepted point */
    fs_checkpoint_save(&c->acc, fs);
    for (int t = 0; t < n; t++) {
        R->k[t] = var_scale(c, t) * u[t];
        R->g[t] = gu[t] / var_scale(c, t);
    }
    remember_accepted(c, fx, R->k, R->g, n, 0);
    c->it++;
    char event[64] = "";
    /* tau3 continuation changes the objective: restart L-BFGS afterwards */
    if (fit_tau3_update(R, c->it, event, sizeof event))
        c->tau3_changed = 1;
    double obj_exact = o->exact ? fx : NAN;
    if (!o->exact && c->it - c->it_wd >= o->P)
        obj_exact = watchdog_check(c, event, sizeof event);
    /* step: libLBFGS's, along its direction in u */
    int stop = fit_emit_row(R, c->it, fx, obj_exact, R->g, step, step, ls > 0 ? ls - 1 : 0, event);
    fs->fwd_s = fs->adj_s = 0; /* per-iteration times, as under gradient descent */
    R->res->iters = c->it;
    if (stop || c->watchdog_failed)
        return 1;
    if (c->it >= o->iters || fit_budget_done(R, obj_exact)) {
        c->budget_done = 1;
        return 1;
    }
    /* within the budget only: a diagonal costs several iterations' time */
    c->refresh_due = c->w && o->precond_refresh > 0 && c->it % o->precond_refresh == 0;
    return c->tau3_changed || c->refresh_due;
}

/* Under an inexact Chebyshev forward a line search that finds no decrease
 * in a few halvings is mostly the inner solves' error (the trial's
 * objective moves by more than t g.d): it stops after half the backtracks
 * and L-BFGS restarts, instead of paying 40 evaluations. Newton forwards
 * (type1-inexact) keep 40, as exact methods do. This is the short cap; see
 * ed_fit_lbfgs_linesearch_long for when the long one applies. */
static int full_linesearch(const ed_fit_opts *o)
{
    return o->max_backtracks + 20;
}

int ed_fit_lbfgs_linesearch(const ed_fit_opts *o)
{
    if (o->lbfgs_linesearch > 0)
        return o->lbfgs_linesearch;
    return inexact_chebyshev(o) ? o->max_backtracks / 2 : full_linesearch(o);
}

/* The cap after a gradient check that found the gradient accurate: the
 * short cap of the start of a fit is for inexact gradients; where the
 * gradient is accurate, a short search only restarts L-BFGS and throws its
 * memory away (on the small teddy from the 63x point, type2-inexact
 * --lbfgs restarted 8 times in 66 iterations at gradient errors of 5e-6 to
 * 1e-2, while type1-exact --lbfgs needed up to 23 halvings). Adaptive only
 * for the default cap of an inexact Chebyshev forward with the gradient
 * check on; otherwise the same as ed_fit_lbfgs_linesearch. */
int ed_fit_lbfgs_linesearch_long(const ed_fit_opts *o)
{
    if (o->lbfgs_linesearch > 0 || !inexact_chebyshev(o) || !ed_fit_grad_check(o))
        return ed_fit_lbfgs_linesearch(o);
    return full_linesearch(o);
}

int ed_fit_lbfgs_stale_check(const ed_fit_opts *o)
{
    return o->lbfgs_stale_check && o->update == ED_UPD_LBFGS && !o->exact;
}

double ed_fit_lbfgs_max_dk(const ed_fit_opts *o)
{
    if (o->lbfgs_max_dk >= 0)
        return o->lbfgs_max_dk;
    return inexact_chebyshev(o) ? LBFGS_STEP_FRAC : 0;
}

/* --precond gn-diag under L-BFGS: the variables' scale w from diag(M) at
 * R->k and the current tau3, from the states in fs: at k0 at the start,
 * and at the accepted point at each --precond-refresh and
 * --precond-refresh-stall (otherwise a later tau3 step keeps w). */
static int precond_weights(lbfgs_ctx *c)
{
    ed_fit_run *R = c->R;
    ed_fit_state *fs = &R->fs;
    const ed_dataset *ds = fs->sys->ds;
    int nt = fs->nt;
    double *jtj = calloc((size_t)nt, sizeof(double));
    if (!c->w)
        c->w = malloc(sizeof(double) * (size_t)nt);
    if (!jtj || !c->w) {
        free(jtj);
        return ed_errf(R->err, "out of memory");
    }
    if (fit_precond_jtj(R, jtj)) {
        free(jtj);
        return -1;
    }
    ed_gn_precond_diag(fs->sys->mesh, &fs->reg, ds->kmin, ds->kmax, R->k, jtj, c->w);
    double dmax = max_abs(c->w, nt);
    for (int t = 0; t < nt; t++)
        c->w[t] = sqrt(dmax / c->w[t]);
    free(jtj);
    c->it_w = c->it;
    return 0;
}

/* A diagonal after the first (--precond-refresh, --precond-refresh-stall):
 * w at the accepted point, counted, and its event on the pending row. */
static int refresh_precond(lbfgs_ctx *c, const char *event)
{
    if (precond_weights(c))
        return -1;
    c->R->res->precond_refreshes++;
    fit_pending_event(c->R, event);
    return 0;
}

/* --precond-refresh-stall N: whether the restart after a failed line search
 * (libLBFGS's status st: no decrease within the cap, or a direction that is
 * no descent one) computes diag(M) again at the accepted point. The
 * full teddy's type1-exact --lbfgs, with the diagonal of k0, needed 7 to 10
 * halvings per search from C = 3.5e-5 on, where the diagonal of its current
 * k took it on (--precond-refresh 25, docs/methods.md); the GPU's
 * type2-inexact runs stopped near the same objective, their searches
 * failing at 10 evaluations. A diagonal at most every N iterations: at the
 * same point a second one would repeat the first. */
static int stall_refresh_due(const lbfgs_ctx *c, int st)
{
    const ed_fit_opts *o = c->R->o;
    return c->w && o->precond_stall > 0 && !c->first_failed &&
           (st == LBFGSERR_MAXIMUMLINESEARCH || st == LBFGSERR_INCREASEGRADIENT) &&
           c->it - c->it_w >= o->precond_stall;
}

int fit_lbfgs(ed_fit_run *R)
{
    ed_fit_state *fs = &R->fs;
    const ed_fit_opts *o = R->o;
    int nt = fs->nt, rc = 0;
    lbfgs_ctx c;
    memset(&c, 0, sizeof c);
    c.R = R;
    c.floor_k = 0.01 * fs->sys->ds->kmin;
    c.max_dk_frac = ed_fit_lbfgs_max_dk(o);
    c.cap_short = ed_fit_lbfgs_linesearch(o);
    c.cap_long = ed_fit_lbfgs_linesearch_long(o);
    c.misfit_wd = R->misfit_exact0;
    if (fs_checkpoint_alloc(&c.acc, fs, R->err) || fs_checkpoint_alloc(&c.wd, fs, R->err))
        return -1;
    fs_checkpoint_save(&c.acc, fs);
    fs_checkpoint_save(&c.wd, fs);
    c.k_wd = malloc(sizeof(double) * (size_t)nt);
    c.g_wd = calloc((size_t)nt, sizeof(double));
    c.kbuf = malloc(sizeof(double) * (size_t)nt);
    c.k_acc = malloc(sizeof(double) * (size_t)nt);
    c.g_acc = malloc(sizeof(double) * (size_t)nt);
    c.scale = 1.0;
    lbfgsfloatval_t *kv = lbfgs_malloc(nt);
    if (!c.k_wd || !c.g_wd || !c.kbuf || !c.k_acc || !c.g_acc || !kv) {
        rc = ed_errf(R->err, "out of memory");
        goto done;
    }
    memcpy(c.k_wd, R->k, sizeof(double) * (size_t)nt);
    if (o->precond != ED_PRECOND_NONE && precond_weights(&c)) {
        rc = -1;
        goto done;
    }
    if (!o->exact || c.w) {
        /* the gradient at the start, for lbfgs_scale; L-BFGS's line search
         * uses the plain inexact objective, gamma is estimated for the record */
        if (fs_gradient(fs, R->k, R->g, R->err) < 0) {
            rc = -1;
            goto done;
        }
        memcpy(c.g_wd, R->g, sizeof(double) * (size_t)nt);
        if (!o->exact && o->gamma_auto)
            fit_estimate_gamma(R, R->g, 1e-3, 1.0, c.floor_k);
        fs_checkpoint_restore(&c.acc, fs);
    }
    int stalls = 0;
    int nan_starts = 0;            /* lbfgs() calls in a row whose first evaluation failed */
    double frac = LBFGS_STEP_FRAC; /* lbfgs_scale's first step, as a fraction of max|k| */
    while (!c.budget_done && !R->stop_requested && c.it < o->iters) {
        lbfgs_parameter_t p;
        lbfgs_parameter_init(&p);
        p.m = o->lbfgs_m;
        p.linesearch = LBFGS_LINESEARCH_BACKTRACKING_ARMIJO;
        p.max_linesearch = c.cap_long;
        p.ftol = o->armijo;
        /* R->g: the gradient at R->k (the last accepted point, or the
         * watchdog checkpoint after a long-range backtrack) */
        c.scale = lbfgs_scale(o, R->k, R->g, c.w, nt, frac);
        /* libLBFGS stops at |g_u| / max(1, |u|) < epsilon, which is
         * scale^2 |g| / |k| in k: the same test on k (for |k| >= 1). With
         * --precond it is scale^2 |w g| / |k / w|, stricter (w >= 1): such
         * a run ends by its budget or target rather than by this test */
        p.epsilon = 1e-10 * c.scale * c.scale;
        for (int t = 0; t < nt; t++)
            kv[t] = R->k[t] / var_scale(&c, t);
        fs_checkpoint_restore(&c.acc, fs);
        int it_before = c.it;
        lbfgsfloatval_t fx;
        c.watchdog_failed = 0;
        c.tau3_changed = 0;
        c.have_acc = 0;    /* remember_accepted resets ls_rejects at the first evaluation */
        c.ls_hopeless = 0; /* read before it */
        c.first_failed = 0;
        int st = lbfgs(nt, kv, &fx, evaluate, progress, &c, &p);
        /* continue from the last accepted point */
        fs_checkpoint_restore(&c.acc, fs);
        if (c.budget_done || R->stop_requested)
            break;
        int refresh = c.refresh_due; /* progress() sets it only past the watchdog */
        c.refresh_due = 0;
        if (refresh) {
            /* diag(M) at the accepted point, from the states that fs now
             * holds (an inexact method's own: w is only a scaling); the
             * restart steps in the new variables, and frac moves as after
             * any restart with progress */
            if (refresh_precond(&c, "precond-refresh")) {
                rc = -1;
                break;
            }
            frac = fmin(frac * 10, LBFGS_STEP_FRAC);
        }
        if ((c.tau3_changed || refresh) && !c.watchdog_failed) {
            /* a restart from the accepted point; after a tau3 step the
             * checkpoint's objective uses the new tau3 through fit_reg */
            stalls = 0;
            continue;
        }
        nan_starts = c.first_failed ? nan_starts + 1 : 0;
        if (c.first_failed) {
            /* not converged: the forward at the accepted point failed */
            ed_log(1,
                   "  L-BFGS: the forward or gradient at the accepted point is not finite "
                   "(iteration %d)",
                   c.it);
        } else if (st == LBFGS_SUCCESS || st == LBFGS_ALREADY_MINIMIZED) {
            snprintf(R->res->stop_reason, sizeof R->res->stop_reason,
                     "L-BFGS converged (|g| small)");
            break;
        }
        int progress_made = c.it > it_before;
        frac = progress_made ? fmin(frac * 10, LBFGS_STEP_FRAC) : fmax(frac * 0.1, 1e-6);
        if (!o->exact && !c.watchdog_failed && c.it > c.it_wd && R->have_pending) {
            /* A line search that found no decrease under an inexact method
             * mostly means that the inexact objective has drifted from the
             * exact one (each trial's forward continues from the accepted
             * state, so it keeps converging as k moves): check now instead
             * of waiting for the period P, whose iterations can each cost
             * a whole failed line search. */
            char ev[32];
            double Ce = watchdog_check(&c, ev, sizeof ev);
            fit_pending_check(R, Ce, ev);
            if (fit_budget_done(R, Ce))
                break; /* the target, met at this check (or the time limit) */
        }
        int nan_backtrack = c.first_failed && !o->exact; /* inexact: back to the checkpoint */
        if (nan_backtrack || c.watchdog_failed || (!o->exact && !progress_made && ++stalls >= 2)) {
            if (o->exact)
                break;
            /* the watchdog's check names its own backtrack */
            if (!c.watchdog_failed)
                fit_pending_event(R, nan_backtrack ? "long-range-backtrack(nan)"
                                                   : "long-range-backtrack(no-decrease)");
            /* long-range backtracking to the watchdog checkpoint */
            R->res->watchdog_backtracks++;
            fs_checkpoint_restore(&c.wd, fs);
            fs_checkpoint_save(&c.acc, fs);
            memcpy(R->k, c.k_wd, sizeof(double) * (size_t)nt);
            memcpy(R->g, c.g_wd, sizeof(double) * (size_t)nt);
            if (fit_double_inner_iters(R)) {
                snprintf(R->res->stop_reason, sizeof R->res->stop_reason, "%s",
                         nan_backtrack ? "watchdog: A and B at their caps, and the forward or "
                                         "gradient at the checkpoint is not finite"
                                       : "watchdog: A and B at their caps without decrease");
                break;
            }
            c.it_wd = c.it;
            stalls = 0;
            c.grad_accurate = 0; /* the checkpoint's gradient came from smaller A and B */
            ed_log(1, "  watchdog: long-range backtrack at iteration %d; A=%d B=%d", c.it, fs->A,
                   fs->B);
            continue;
        }
        if (progress_made) {
            stalls = 0;
        } else if (o->exact && c.first_failed) {
            /* an exact forward is deterministic: a second failure in a row
             * at the same point will not mend */
            if (nan_starts >= 2) {
                snprintf(R->res->stop_reason, sizeof R->res->stop_reason,
                         "L-BFGS: the forward or gradient at the accepted point is not finite, "
                         "twice in a row");
                break;
            }
        } else if (o->exact && ++stalls >= 2) {
            snprintf(R->res->stop_reason, sizeof R->res->stop_reason,
                     "L-BFGS line search found no decrease (status %d)", st);
            break;
        }
        if (stall_refresh_due(&c, st)) {
            /* frac was cut above as after any restart without progress: the
             * new variables do not bring the minimum any farther away */
            if (fit_budget_done(R, NAN))
                break; /* the time limit: no diagonal (several iterations' time) after it */
            /* the restart's direction in variables scaled at this k */
            if (refresh_precond(&c, "precond-refresh(stall)")) {
                rc = -1;
                break;
            }
        }
        R->res->lbfgs_restarts++;
        char ev[32];
        if (c.first_failed)
            snprintf(ev, sizeof ev, "lbfgs-restart(nan)");
        else
            snprintf(ev, sizeof ev, "lbfgs-restart(%d)", st);
        ed_log(1, "  L-BFGS stopped at iteration %d (%s): restarting from the current point", c.it,
               ev);
        fit_pending_event(R, ev);
    }
done:
    lbfgs_free(kv);
    free(c.w);
    free(c.k_wd);
    free(c.g_wd);
    free(c.kbuf);
    free(c.k_acc);
    free(c.g_acc);
    fs_checkpoint_free(&c.acc);
    fs_checkpoint_free(&c.wd);
    return rc;
}
