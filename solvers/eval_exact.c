#include "eval_exact.h"

#include <math.h>
#include <omp.h>
#include <stdlib.h>
#include <string.h>

#include "comm.h"
#include "log.h"
#include "objective.h"

int ed_eval_exact_init(ed_eval_exact *ev, const ed_system *sys, int nthreads, ed_err *err)
{
    memset(ev, 0, sizeof *ev);
    ev->sys = sys;
    ev->nthreads = nthreads > 0 ? nthreads : omp_get_max_threads();
    ev->nopt = ed_newton_defaults();
    ev->warm = 1;
    ev->keep_factors = 1;
    int J = sys->nsamples;
    if (ed_direct_init(&ev->dctx, &sys->pattern, ev->nthreads, err))
        return -1;
    ev->fac = ed_calloc((size_t)J, sizeof(ed_direct_factor), err);
    ev->x = ed_calloc((size_t)J, sizeof(double *), err);
    ev->lam = ed_calloc((size_t)J, sizeof(double *), err);
    ev->fst = ed_calloc((size_t)J, sizeof(ed_forward_stats), err);
    ev->misfit = ed_calloc((size_t)J, sizeof(double), err);
    if (!ev->fac || !ev->x || !ev->lam || !ev->fst || !ev->misfit)
        goto fail;
    for (int j = 0; j < J; j++) {
        ev->x[j] = ed_calloc((size_t)sys->n, sizeof(double), err);
        ev->lam[j] = ed_calloc((size_t)sys->n, sizeof(double), err);
        if (!ev->x[j] || !ev->lam[j])
            goto fail;
    }
    ed_eval_exact_reset(ev);
    return 0;
fail:
    ed_eval_exact_free(ev);
    return -1;
}

void ed_eval_exact_reset(ed_eval_exact *ev)
{
    for (int j = 0; j < ev->sys->nsamples; j++)
        memcpy(ev->x[j], ev->sys->mesh->X, sizeof(double) * (size_t)ev->sys->n);
}

void ed_eval_exact_free(ed_eval_exact *ev)
{
    int J = ev->sys ? ev->sys->nsamples : 0;
    for (int j = 0; j < J; j++) {
        if (ev->fac)
            ed_direct_factor_free(&ev->dctx, &ev->fac[j]);
        if (ev->x)
            free(ev->x[j]);
        if (ev->lam)
            free(ev->lam[j]);
    }
    free(ev->fac);
    free(ev->x);
    free(ev->lam);
    free(ev->fst);
    free(ev->misfit);
    ed_direct_free(&ev->dctx);
    memset(ev, 0, sizeof *ev);
}

int ed_eval_exact_run(ed_eval_exact *ev, const double *k, double *C, double *grad, ed_err *err)
{
    const ed_system *sys = ev->sys;
    const ed_dataset *ds = sys->ds;
    int J = sys->nsamples, nt = sys->mesh->nt, failed = 0;
    ed_err *errs = calloc((size_t)J, sizeof(ed_err));
    double *fwd_t = calloc((size_t)J, sizeof(double)), *adj_t = calloc((size_t)J, sizeof(double));
    if (!errs || !fwd_t || !adj_t) {
        free(errs);
        free(fwd_t);
        free(adj_t);
        return ed_errf(err, "out of memory evaluating the objective");
    }
#pragma omp parallel for schedule(dynamic) num_threads(ev->nthreads)                               \
    reduction(|                                                                                    \
              : failed) if (J > 1)
    for (int j = 0; j < J; j++) {
        double *x = ev->x[j];
        double *xsave = NULL;
        if (!ev->warm)
            memcpy(x, sys->mesh->X, sizeof(double) * (size_t)sys->n);
        else
            xsave = malloc(sizeof(double) * (size_t)sys->n);
        if (xsave)
            memcpy(xsave, x, sizeof(double) * (size_t)sys->n);
        double ta = ed_now();
        int rc = forward_newton_cholmod(sys, &ev->dctx, &ev->fac[j], j, k, x, &ev->nopt,
                                        &ev->fst[j], &errs[j]);
        if (rc != 0 && xsave) {
            /* the warm start may be too far from the new equilibrium: retry from rest */
            ed_log(2, "sample %d: warm-started Newton failed (%s); retrying from rest", j,
                   rc > 0 ? "no convergence" : errs[j].msg);
            memcpy(x, sys->mesh->X, sizeof(double) * (size_t)sys->n);
            rc = forward_newton_cholmod(sys, &ev->dctx, &ev->fac[j], j, k, x, &ev->nopt,
                                        &ev->fst[j], &errs[j]);
            if (rc != 0)
                memcpy(x, xsave, sizeof(double) * (size_t)sys->n);
        }
        free(xsave);
        if (rc > 0)
            ed_errf(&errs[j],
                    "sample %d: Newton did not reach relative residual %.1e in %d steps "
                    "(at %.3g)",
                    ED_SAMPLE_ID(sys, j), ev->nopt.tol, ev->nopt.max_iter, ev->fst[j].rel_res);
        fwd_t[j] = ed_now() - ta;
        if (rc != 0) {
            failed |= 1;
            continue;
        }
        double *r = ev->lam[j];
        ev->misfit[j] = ed_misfit(&ds->samples[j], sys->mesh->nv, x, r);
        if (!isfinite(ev->misfit[j])) {
            ed_errf(&errs[j], "sample %d: the marker misfit is not finite (markers out of range?)",
                    ED_SAMPLE_ID(sys, j));
            failed |= 1;
            continue;
        }
        if (grad || ev->adjoints) {
            double tb = ed_now();
            /* H lam = S^T(Sx - y): the paper's adjoint a = -lam (J_x = -H) */
            if (ed_direct_solve(&ev->dctx, &ev->fac[j], r, r, &errs[j])) {
                failed |= 1;
                continue;
            }
            adj_t[j] = ed_now() - tb;
        }
        if (!ev->keep_factors)
            ed_direct_factor_free(&ev->dctx, &ev->fac[j]);
    }
    ev->forward_s = ev->adjoint_s = 0;
    for (int j = 0; j < J; j++) {
        ev->forward_s += fwd_t[j];
        ev->adjoint_s += adj_t[j];
    }
    int rc = 0;
    if (failed) {
        for (int j = 0; j < J; j++)
            if (errs[j].msg[0]) {
                ed_errf(err, "%s", errs[j].msg);
                break;
            }
        rc = -1;
    }
    if (sys->distributed)
        rc = ed_comm_agree(rc, err);
    if (!rc) {
        double c = 0;
        for (int j = 0; j < J; j++)
            c += ev->misfit[j];
        if (grad) {
            /* after the parallel solves, so that the sum does not depend on them */
            double tc = ed_now();
            ed_system_dgrad_dk_sum(sys, J, ev->x, ev->lam, NULL, grad);
            ev->adjoint_s += ed_now() - tc;
        }
        if (sys->distributed) {
            ed_comm_sum(&c, 1);
            if (grad)
                ed_comm_sum(grad, nt);
        }
        ev->misfit_total = c;
        c += ed_regularizer(sys->mesh, &ds->reg, ds->kmin, ds->kmax, k, grad);
        *C = c;
        if (!isfinite(c))
            rc = ed_errf(err, "objective is not finite (%g)", c);
    }
    free(errs);
    free(fwd_t);
    free(adj_t);
    return rc;
}
