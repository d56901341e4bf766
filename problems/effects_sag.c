/* The sag effect (effects.h): the linear sag field U at a shape and the
 * exact sagged capture of a rest shape, both under a body acceleration
 * along the sag direction, held by the springs of sample 0 only. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "direct_solver.h"
#include "effects.h"
#include "forward_newton.h"
#include "system.h"

void ed_sag_direction(const ed_dataset *ds, double *d)
{
    double n = sqrt(ds->gravity[0] * ds->gravity[0] + ds->gravity[1] * ds->gravity[1] +
                    ds->gravity[2] * ds->gravity[2]);
    if (n > 0) {
        for (int i = 0; i < 3; i++)
            d[i] = ds->gravity[i] / n;
    } else {
        d[0] = d[1] = 0;
        d[2] = -1;
    }
}

/* A shallow one-sample view of ds: its mesh and material, sample 0's
 * springs, no forces or markers, body acceleration accel. Owns nothing. */
static int body_view(const ed_dataset *ds, const double *accel, ed_dataset *v, ed_sample *s,
                     const char *what, ed_err *err)
{
    if (ds->nsamples < 1 || !ds->samples)
        return ed_errf(err, "%s: the dataset has no samples (the springs of sample 0 hold it)",
                       what);
    if (!(ds->density > 0))
        return ed_errf(err, "%s: the dataset's density is 0, so a body acceleration has no force",
                       what);
    if (ds->samples[0].nspring < 1)
        return ed_errf(err, "%s: sample 0 has no springs to hold the body", what);
    memset(s, 0, sizeof *s);
    const ed_sample *s0 = &ds->samples[0];
    s->nspring = s0->nspring;
    s->spring_v = s0->spring_v;
    s->anchor = s0->anchor;
    s->stiffness = s0->stiffness;
    s->index_base = s0->index_base;
    *v = *ds;
    v->nsamples = 1;
    v->samples = s;
    for (int i = 0; i < 3; i++)
        v->gravity[i] = accel[i];
    return 0;
}

int ed_effect_prepare_sag(ed_effect *fx, const ed_dataset *declared, const double *k, ed_err *err)
{
    ed_effect_free(fx);
    double d[3];
    ed_sag_direction(declared, d);
    ed_dataset v;
    ed_sample s;
    if (body_view(declared, d, &v, &s, "effect sag", err))
        return -1;
    ed_system sys;
    if (ed_system_init(&sys, &v, 1, err))
        return -1;
    int rc = -1;
    double *vals = ed_calloc((size_t)sys.pattern.nnz, sizeof *vals, err);
    double *U = ed_calloc((size_t)sys.n, sizeof *U, err);
    ed_direct_ctx ctx;
    ed_direct_factor fac;
    memset(&fac, 0, sizeof fac);
    int have_ctx = 0;
    if (!vals || !U)
        goto done;
    ed_system_hessian(&sys, 0, k, declared->mesh.X, 0, vals);
    if (ed_direct_init(&ctx, &sys.pattern, 1, err))
        goto done;
    have_ctx = 1;
    int f = ed_direct_factorize(&ctx, &fac, vals, 1, err);
    if (f < 0)
        goto done;
    if (f == 2) {
        ed_errf(err, "effect sag: the stiffness matrix at the rest shape is singular");
        goto done;
    }
    if (ed_direct_solve(&ctx, &fac, sys.fext[0], U, err))
        goto done;
    for (int i = 0; i < sys.n; i++)
        if (!isfinite(U[i])) {
            ed_errf(err, "effect sag: the sag field is not finite (are the springs holding "
                         "the body?)");
            goto done;
        }
    fx->sag_U = U;
    U = NULL;
    rc = 0;
done:
    if (have_ctx) {
        ed_direct_factor_free(&ctx, &fac);
        ed_direct_free(&ctx);
    }
    free(vals);
    free(U);
    ed_system_free(&sys);
    return rc;
}

int ed_effect_sag_capture(ed_dataset *ds, const double *k_true, double theta, ed_err *err)
{
    if (!isfinite(theta) || theta < 0)
        return ed_errf(err, "effect sag: the acceleration must be finite and >= 0, got %g", theta);
    if (theta == 0)
        return 0;
    double d[3], a[3];
    ed_sag_direction(ds, d);
    for (int i = 0; i < 3; i++)
        a[i] = theta * d[i];
    ed_dataset v;
    ed_sample s;
    if (body_view(ds, a, &v, &s, "effect sag", err))
        return -1;
    ed_system sys;
    if (ed_system_init(&sys, &v, 1, err))
        return -1;
    int rc = -1;
    double *x = ed_calloc((size_t)sys.n, sizeof *x, err);
    ed_direct_ctx ctx;
    ed_direct_factor fac;
    memset(&fac, 0, sizeof fac);
    int have_ctx = 0;
    if (!x)
        goto done;
    memcpy(x, ds->mesh.X, sizeof(double) * (size_t)sys.n);
    if (ed_direct_init(&ctx, &sys.pattern, 1, err))
        goto done;
    have_ctx = 1;
    ed_newton_opts o = ed_newton_defaults();
    o.tol = 1e-12;
    o.max_iter = 200;
    o.factor_at_end = 0;
    ed_forward_stats st;
    memset(&st, 0, sizeof st);
    int r = forward_newton_cholmod(&sys, &ctx, &fac, 0, k_true, x, &o, &st, err);
    if (r < 0)
        goto done;
    if (r > 0) {
        ed_errf(err,
                "effect sag: the sagged shape did not converge (relative residual %.3g after %d "
                "Newton steps)",
                st.rel_res, st.iters);
        goto done;
    }
    rc = 0;
done:
    if (have_ctx) {
        ed_direct_factor_free(&ctx, &fac);
        ed_direct_free(&ctx);
    }
    ed_system_free(&sys);
    if (!rc) {
        memcpy(ds->mesh.X, x, sizeof(double) * 3 * (size_t)ds->mesh.nv);
        int nflip = 0;
        rc = ed_mesh_prepare(&ds->mesh, "effect sag (captured shape)", &nflip, err);
        if (!rc && nflip)
            rc = ed_errf(err, "effect sag: the captured shape inverts %d tets", nflip);
    }
    free(x);
    return rc;
}

int ed_effect_prepare_sag_secant(ed_effect *fx, const ed_dataset *declared, const double *k,
                                 double theta0, ed_err *err)
{
    if (ed_effect_prepare_sag(fx, declared, k, err))
        return -1;
    if (!(theta0 > 0))
        return 0;
    size_t n = 3 * (size_t)declared->mesh.nv;
    const double *Xc = declared->mesh.X;
    double *Xr = malloc(sizeof(double) * n);
    if (!Xr)
        return ed_errf(err, "out of memory for the sag field");
    double un = 0;
    for (size_t i = 0; i < n; i++) {
        Xr[i] = Xc[i] - theta0 * fx->sag_U[i];
        un += theta0 * theta0 * fx->sag_U[i] * fx->sag_U[i];
    }
    /* the rest shape whose exact sag at theta0 is the captured shape:
     * X_r <- X_r + (X_c - capture(X_r)), from the linear guess */
    int rc = 0;
    for (int it = 0; it < 40; it++) {
        ed_dataset c;
        if (ed_dataset_clone(declared, &c, err)) {
            rc = -1;
            break;
        }
        memcpy(c.mesh.X, Xr, sizeof(double) * n);
        int nflip = 0;
        rc = ed_mesh_prepare(&c.mesh, "effect sag (rest shape)", &nflip, err);
        if (!rc && nflip)
            rc = ed_errf(err, "effect sag: the rest shape at %g inverts %d tets", theta0, nflip);
        if (!rc)
            rc = ed_effect_sag_capture(&c, k, theta0, err);
        double dn = 0;
        if (!rc)
            for (size_t i = 0; i < n; i++) {
                double d = Xc[i] - c.mesh.X[i];
                Xr[i] += d;
                dn += d * d;
            }
        ed_dataset_free(&c);
        if (rc || dn <= 1e-22 * un)
            break;
    }
    if (!rc)
        for (size_t i = 0; i < n; i++)
            fx->sag_U[i] = (Xc[i] - Xr[i]) / theta0;
    free(Xr);
    return rc;
}
