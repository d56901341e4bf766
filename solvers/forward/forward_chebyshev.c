#include "forward_chebyshev.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "log.h"

int ed_cheb_work_init(ed_cheb_work *w, int nv, ed_err *err)
{
    memset(w, 0, sizeof *w);
    w->nv = nv;
    w->Dinv = ed_calloc(9 * (size_t)nv, sizeof(double), err);
    w->g = ed_calloc(3 * (size_t)nv, sizeof(double), err);
    w->xprev = ed_calloc(3 * (size_t)nv, sizeof(double), err);
    w->xnew = ed_calloc(3 * (size_t)nv, sizeof(double), err);
    if (!w->Dinv || !w->g || !w->xprev || !w->xnew) {
        ed_cheb_work_free(w);
        return -1;
    }
    return 0;
}

void ed_cheb_work_free(ed_cheb_work *w)
{
    free(w->Dinv);
    free(w->g);
    free(w->xprev);
    free(w->xnew);
    memset(w, 0, sizeof *w);
}

int forward_chebyshev(const ed_system *sys, int j, const double *k, double *x, int iters,
                      double tol, const ed_cheb_params *p, ed_cheb_work *w, ed_forward_stats *st,
                      ed_err *err)
{
    double t0 = ed_now();
    int n = sys->n, nv = sys->mesh->nv;
    memset(st, 0, sizeof *st);
    double E = ed_system_energy(sys, j, k, x, w->g);
    if (!isfinite(E))
        return ed_errf(err, "sample %d: Chebyshev forward started from an inverted state",
                       ED_SAMPLE_ID(sys, j));
    ed_jacobi_blocks(sys, j, k, x, w->Dinv);
    memcpy(w->xprev, x, sizeof(double) * (size_t)n);
    double alpha = p->alpha, omega = 1;
    int accel = 0; /* steps since the acceleration (re)started */
    int rc = 0;
    st->rel_res = ed_system_rel_residual(sys, j, w->g);
    for (int it = 0; it < iters; it++) {
        if (tol > 0 && st->rel_res <= tol)
            break;
        ed_jacobi_apply(nv, w->Dinv, w->g, w->xnew);
        accel++;
        omega = accel > p->delay ? ed_cheb_omega(accel - p->delay, p->rho, omega) : 1.0;
        for (int i = 0; i < n; i++) {
            double xh = x[i] - alpha * w->xnew[i];
            w->xnew[i] = omega * (xh - w->xprev[i]) + w->xprev[i];
        }
        double En = ed_system_energy(sys, j, k, w->xnew, w->g);
        st->iters++;
        if (!(En <= E + ED_CHEB_RISE_TOL * fabs(E))) {
            /* energy rose (or a tet inverted): undo, restart the acceleration */
            st->line_search_cuts++;
            /* Only a rise of a plain Jacobi step (omega exactly 1: the
             * first delay + 1 steps after a restart) says that alpha is too
             * long for this state. A rise of an accelerated step is the
             * acceleration's own overshoot: the restart handles it, and a
             * shrink there would compound over the resets of a long trial
             * (0.7^resets) and stall it. */
            if (omega == 1.0)
                alpha *= 0.7;
            accel = 0;
            omega = 1;
            memcpy(w->xprev, x, sizeof(double) * (size_t)n);
            E = ed_system_energy(sys, j, k, x, w->g);
            if (st->line_search_cuts > 50 + iters / 4) {
                ed_log(2, "sample %d: Chebyshev forward stalled after %d resets",
                       ED_SAMPLE_ID(sys, j), st->line_search_cuts);
                break;
            }
            continue;
        }
        memcpy(w->xprev, x, sizeof(double) * (size_t)n);
        memcpy(x, w->xnew, sizeof(double) * (size_t)n);
        E = En;
        st->rel_res = ed_system_rel_residual(sys, j, w->g);
    }
    if (!isfinite(st->rel_res))
        rc = ed_errf(err, "sample %d: Chebyshev forward produced a non-finite state",
                     ED_SAMPLE_ID(sys, j));
    else if (tol > 0 && st->rel_res > tol)
        rc = 1;
    st->energy = E;
    st->time_s = ed_now() - t0;
    return rc;
}
