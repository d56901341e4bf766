#include "forward_newton.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "log.h"

ed_newton_opts ed_newton_defaults(void)
{
    ed_newton_opts o = {.tol = 1e-10, .max_iter = 100, .fixed_steps = 0, .factor_at_end = 1};
    return o;
}

static double dot(int n, const double *a, const double *b)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += a[i] * b[i];
    return s;
}

int forward_newton_cholmod(const ed_system *sys, ed_direct_ctx *ctx, ed_direct_factor *fac, int j,
                           const double *k, double *x, const ed_newton_opts *o,
                           ed_forward_stats *st, ed_err *err)
{
    int n = sys->n, rc = 0;
    double t0 = ed_now();
    memset(st, 0, sizeof *st);
    double *g = malloc(sizeof(double) * (size_t)n), *gt = malloc(sizeof(double) * (size_t)n);
    double *dx = malloc(sizeof(double) * (size_t)n), *xt = malloc(sizeof(double) * (size_t)n);
    double *vals = malloc(sizeof(double) * (size_t)sys->pattern.nnz);
    if (!g || !gt || !dx || !xt || !vals) {
        rc = ed_errf(err, "out of memory in the Newton solver");
        goto done;
    }
    double E = ed_system_energy(sys, j, k, x, g);
    if (!isfinite(E)) {
        rc = ed_errf(err, "sample %d: the initial state has an inverted tet", ED_SAMPLE_ID(sys, j));
        goto done;
    }
    double best = INFINITY;
    int best_it = 0;
    for (int it = 0;; it++) {
        double gnorm = sqrt(dot(n, g, g));
        st->rel_res = gnorm / sys->fext_norm[j];
        if (st->rel_res < 0.5 * best) {
            best = st->rel_res;
            best_it = it;
        }
        int finished = o->fixed_steps > 0 ? it >= o->fixed_steps : st->rel_res <= o->tol;
        /* Stagnation within a factor 100 of the tolerance is the rounding
         * floor of the force sum (stiff springs): accept it. */
        if (!finished && o->fixed_steps <= 0 && st->rel_res <= 100 * o->tol && it - best_it >= 4)
            finished = 1;
        if (!finished && o->fixed_steps <= 0 && it >= o->max_iter) {
            rc = 1;
            break;
        }
        if (finished && !o->factor_at_end)
            break;
        ed_system_hessian(sys, j, k, x, 0, vals);
        int fr = ed_direct_factorize(ctx, fac, vals, 1, err);
        st->nfactor++;
        st->factor_s += fac->factor_s;
        if (fr < 0) {
            rc = -1;
            break;
        }
        if (fr == 1)
            st->lu_fallbacks++;
        if (finished)
            break;
        for (int i = 0; i < n; i++)
            gt[i] = -g[i];
        if (ed_direct_solve(ctx, fac, gt, dx, err)) {
            rc = -1;
            break;
        }
        double slope = dot(n, g, dx);
        if (!(slope < 0)) {
            /* Indefinite Hessian gave an ascent direction: use the
             * per-element positive semi-definite projection instead. */
            st->projected_steps++;
            ed_system_hessian(sys, j, k, x, 1, vals);
            fr = ed_direct_factorize(ctx, fac, vals, 1, err);
            st->nfactor++;
            if (fr < 0 || ed_direct_solve(ctx, fac, gt, dx, err)) {
                rc = -1;
                break;
            }
            slope = dot(n, g, dx);
            if (!(slope < 0)) {
                for (int i = 0; i < n; i++)
                    dx[i] = -g[i];
                slope = -gnorm * gnorm;
            }
        }
        double alpha = 1;
        int accepted = 0;
        for (int cut = 0; cut < 60; cut++) {
            for (int i = 0; i < n; i++)
                xt[i] = x[i] + alpha * dx[i];
            double Et = ed_system_energy(sys, j, k, xt, gt);
            if (isfinite(Et)) {
                double gtn = sqrt(dot(n, gt, gt));
                /* Armijo, or (near convergence, where energy differences are
                 * rounding noise) a decrease of the residual. */
                if (Et <= E + 1e-4 * alpha * slope || (Et - E <= 1e-11 * fabs(E) && gtn < gnorm)) {
                    accepted = 1;
                    E = Et;
                    break;
                }
            }
            alpha *= 0.5;
            st->line_search_cuts++;
        }
        if (!accepted) {
            if (o->fixed_steps > 0 || st->rel_res <= 1e3 * o->tol) {
                /* no further progress possible at this precision; leave the
                 * true Hessian factorized at x for the adjoint */
                if (o->factor_at_end && st->projected_steps) {
                    ed_system_hessian(sys, j, k, x, 0, vals);
                    if (ed_direct_factorize(ctx, fac, vals, 1, err) < 0)
                        rc = -1;
                    st->nfactor++;
                }
                break;
            }
            rc = ed_errf(err,
                         "sample %d: Newton line search failed at step %d (relative residual "
                         "%.3g)",
                         ED_SAMPLE_ID(sys, j), it, st->rel_res);
            break;
        }
        memcpy(x, xt, sizeof(double) * (size_t)n);
        double *tmp = g;
        g = gt;
        gt = tmp;
        st->iters++;
    }
    st->energy = E;
done:
    free(g);
    free(gt);
    free(dx);
    free(xt);
    free(vals);
    st->time_s = ed_now() - t0;
    return rc;
}
