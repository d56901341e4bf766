#include "adjoint_chebyshev.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "log.h"
#include "warm_start.h"

int adjoint_chebyshev(const ed_system *sys, int j, const double *k, const double *x,
                      const double *r, double *lam, double eta_max, int iters, double tol,
                      const ed_cheb_params *p, ed_cheb_work *w, double *hv, ed_adjoint_stats *st,
                      ed_err *err)
{
    double t0 = ed_now();
    int n = sys->n, nv = sys->mesh->nv;
    memset(st, 0, sizeof *st);
    st->eta = 1;
    double rn = 0;
    for (int i = 0; i < n; i++)
        rn += r[i] * r[i];
    rn = sqrt(rn);
    if (rn == 0) {
        memset(lam, 0, sizeof(double) * (size_t)n);
        return 0;
    }
    ed_jacobi_blocks(sys, j, k, x, w->Dinv);
    /* x is fixed for the whole solve: each tet's vol dP/dF is computed once
     * (81 doubles per tet, freed on return) instead of at every product,
     * which made the adjoint cost 1.5x the forward per iteration; without
     * the memory (A NULL) the products recompute it */
    double *A = iters > 1 ? malloc(sizeof(double) * 81 * (size_t)sys->mesh->nt) : NULL;
    if (A)
        ed_system_stress_jacobians(sys, k, x, A);
    double *res = w->g, *prev = w->xprev, *nw = w->xnew;
    /* residual and quadratic at the warm start */
    ed_system_hvp_cached(sys, j, A, k, x, lam, hv);
    if (eta_max > 0) {
        /* H is linear: H (eta lam) = eta H lam, no second product */
        double eta = fmin(fmax(ed_eta_adjoint(r, hv, n), 0), eta_max);
        for (int i = 0; i < n; i++) {
            lam[i] *= eta;
            hv[i] *= eta;
        }
        st->eta = eta;
    }
    double Q = 0, rr = 0;
    for (int i = 0; i < n; i++) {
        res[i] = r[i] - hv[i];
        Q += -0.5 * lam[i] * (r[i] + res[i]);
        rr += res[i] * res[i];
    }
    st->rel_res = sqrt(rr) / rn;
    memcpy(prev, lam, sizeof(double) * (size_t)n);
    double alpha = p->alpha, omega = 1;
    int accel = 0;
    for (int it = 0; it < iters; it++) {
        if (tol > 0 && st->rel_res <= tol)
            break;
        ed_jacobi_apply(nv, w->Dinv, res, nw);
        accel++;
        omega = accel > p->delay ? ed_cheb_omega(accel - p->delay, p->rho, omega) : 1.0;
        for (int i = 0; i < n; i++) {
            double lh = lam[i] + alpha * nw[i];
            nw[i] = omega * (lh - prev[i]) + prev[i];
        }
        ed_system_hvp_cached(sys, j, A, k, x, nw, hv);
        double Qn = 0;
        rr = 0;
        for (int i = 0; i < n; i++) {
            double ri = r[i] - hv[i];
            Qn += -0.5 * nw[i] * (r[i] + ri);
            rr += ri * ri;
        }
        st->iters++;
        if (!(Qn <= Q + ED_CHEB_RISE_TOL * fabs(Q))) {
            st->resets++;
            alpha *= 0.7;
            accel = 0;
            omega = 1;
            memcpy(prev, lam, sizeof(double) * (size_t)n);
            if (st->resets > 50 + iters / 4)
                break;
            continue;
        }
        for (int i = 0; i < n; i++)
            res[i] = r[i] - hv[i];
        memcpy(prev, lam, sizeof(double) * (size_t)n);
        memcpy(lam, nw, sizeof(double) * (size_t)n);
        Q = Qn;
        st->rel_res = sqrt(rr) / rn;
    }
    free(A);
    st->time_s = ed_now() - t0;
    if (!isfinite(st->rel_res))
        return ed_errf(err, "sample %d: Chebyshev adjoint produced a non-finite state",
                       ED_SAMPLE_ID(sys, j));
    return tol > 0 && st->rel_res > tol ? 1 : 0;
}
