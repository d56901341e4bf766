/* edbench gradcheck DIR: Taylor test of the adjoint gradient (eqs. 5-7).
 * Along a random direction d, the first-order remainder
 *   r(h) = |C(k + h d) - C(k) - h g.d|
 * must fall as h^2; the directional derivative g.d is compared with the
 * central difference (C(k + h d) - C(k - h d)) / 2h. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "eval_exact.h"
#include "rng.h"

#define NSTEPS 8

/* C at k + h d, each trial warm-started from the same saved base state so
 * that the result does not depend on the order of the trials. */
static int eval_at(ed_eval_exact *ev, double **xbase, const double *k, const double *d, double h,
                   double *kt, double *C, ed_err *err)
{
    int nt = ev->sys->mesh->nt;
    for (int t = 0; t < nt; t++)
        kt[t] = k[t] + h * d[t];
    for (int j = 0; j < ev->sys->nsamples; j++)
        memcpy(ev->x[j], xbase[j], sizeof(double) * (size_t)ev->sys->n);
    return ed_eval_exact_run(ev, kt, C, NULL, err);
}

int cmd_gradcheck(int argc, char **argv)
{
    ed_args a = {argc, argv, 1, "gradcheck"};
    const char *dir = NULL, *kfile = NULL;
    int json = 0, threads = 0;
    unsigned long seed = 1;
    double h0 = 1e-2;
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            puts("usage: edbench gradcheck DIR [--json] [--seed S] [--k FILE] [--h0 H]\n"
                 "                         [--threads T]\n"
                 "  Taylor test of the adjoint gradient along a random direction d (relative\n"
                 "  to k, |d_t| <= k_t) with steps h = H, H/2, ... (8 steps, default H = 1e-2).\n"
                 "  Prints the observed order of the first-order remainder (2 when the\n"
                 "  gradient is right) and the relative error of the directional derivative\n"
                 "  against central differences. Nothing is written.");
            return 0;
        }
        if (ed_arg_common(&a) || ed_arg_ulong(&a, "--seed", &seed) ||
            ed_arg_str(&a, "--k", &kfile) || ed_arg_double(&a, "--h0", &h0, 1e-12, 1) ||
            ed_arg_int(&a, "--threads", &threads, 1, 1024))
            continue;
        if (ed_arg_set(&a, "--json", &json))
            continue;
        if (ed_arg_positional(&a, &dir))
            continue;
        ed_arg_unknown(&a);
    }
    if (!dir)
        ed_die("gradcheck: dataset folder required");
    ed_dataset ds;
    ed_err err = {{0}};
    if (ed_dataset_load(dir, &ds, &err)) {
        fprintf(stderr, "edbench: %s\n", err.msg);
        return 1;
    }
    int nt = ds.mesh.nt, J = ds.nsamples, rc = 1;
    double *k = malloc(sizeof(double) * (size_t)nt), *d = malloc(sizeof(double) * (size_t)nt);
    double *g = malloc(sizeof(double) * (size_t)nt), *kt = malloc(sizeof(double) * (size_t)nt);
    double **xbase = calloc((size_t)J, sizeof(double *));
    memcpy(k, ds.k0, sizeof(double) * (size_t)nt);
    ed_system sys;
    ed_eval_exact ev;
    memset(&ev, 0, sizeof ev);
    memset(&sys, 0, sizeof sys);
    if (kfile && ed_read_k(kfile, nt, k, &err))
        goto out;
    if (ed_system_init(&sys, &ds, 1, &err) || ed_eval_exact_init(&ev, &sys, threads, &err))
        goto out;
    ev.nopt.tol = 1e-12; /* stagnation within 100x of this is the rounding floor */
    ev.nopt.max_iter = 200;
    ed_rng rng;
    ed_rng_seed(&rng, seed, 5);
    for (int t = 0; t < nt; t++)
        d[t] = k[t] * (2 * ed_rng_uniform(&rng) - 1);
    double C0;
    if (ed_eval_exact_run(&ev, k, &C0, g, &err))
        goto out;
    for (int j = 0; j < J; j++) {
        xbase[j] = malloc(sizeof(double) * (size_t)sys.n);
        memcpy(xbase[j], ev.x[j], sizeof(double) * (size_t)sys.n);
    }
    double gd = 0;
    for (int t = 0; t < nt; t++)
        gd += g[t] * d[t];
    double hs[NSTEPS], rem[NSTEPS], Cp[NSTEPS], Cm[NSTEPS];
    for (int s = 0; s < NSTEPS; s++) {
        hs[s] = h0 / (double)(1 << s);
        if (eval_at(&ev, xbase, k, d, hs[s], kt, &Cp[s], &err) ||
            eval_at(&ev, xbase, k, d, -hs[s], kt, &Cm[s], &err))
            goto out;
        rem[s] = fabs(Cp[s] - C0 - hs[s] * gd);
    }
    /* Order: least-squares slope of log r against log h, over the steps whose
     * remainder stands above the solver's noise floor (1e-9 |C|). */
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    int used = 0;
    for (int s = 0; s < NSTEPS; s++)
        if (rem[s] > 1e-9 * fabs(C0)) {
            double lx = log(hs[s]), ly = log(rem[s]);
            sx += lx;
            sy += ly;
            sxx += lx * lx;
            sxy += lx * ly;
            used++;
        }
    double order = used >= 2 ? (used * sxy - sx * sy) / (used * sxx - sx * sx) : NAN;
    /* central differences: error O(h^2) plus solver noise / h; report the
     * smallest over the steps */
    double best = INFINITY;
    int best_s = 0;
    double fd_err[NSTEPS];
    for (int s = 0; s < NSTEPS; s++) {
        double fd = (Cp[s] - Cm[s]) / (2 * hs[s]);
        fd_err[s] = fabs(fd - gd) / fmax(fabs(gd), 1e-300);
        if (fd_err[s] < best) {
            best = fd_err[s];
            best_s = s;
        }
    }
    if (json) {
        printf("{\"objective\":%.17g,\"directional_derivative\":%.17g,\"order\":%.6f,"
               "\"order_points\":%d,\"dd_rel_error\":%.6e,\"dd_h\":%.3e,\"steps\":[",
               C0, gd, order, used, best, hs[best_s]);
        for (int s = 0; s < NSTEPS; s++)
            printf("%s{\"h\":%.6e,\"remainder\":%.6e,\"fd_rel_error\":%.6e}", s ? "," : "", hs[s],
                   rem[s], fd_err[s]);
        printf("]}\n");
    } else {
        printf("objective C(k) = %.10e, g.d = %.10e\n", C0, gd);
        printf("%12s %14s %10s %14s\n", "h", "remainder", "ratio", "fd rel err");
        for (int s = 0; s < NSTEPS; s++)
            printf("%12.4e %14.6e %10.4f %14.4e\n", hs[s], rem[s],
                   s ? log(rem[s - 1] / rem[s]) / log(2.0) : NAN, fd_err[s]);
        printf("observed order %.4f (over %d steps), directional-derivative relative error %.3e\n",
               order, used, best);
    }
    rc = 0;
out:
    if (rc)
        fprintf(stderr, "edbench: gradcheck: %s\n", err.msg);
    if (xbase)
        for (int j = 0; j < J; j++)
            free(xbase[j]);
    free(xbase);
    if (ev.sys)
        ed_eval_exact_free(&ev);
    if (sys.ds)
        ed_system_free(&sys);
    free(k);
    free(d);
    free(g);
    free(kt);
    ed_dataset_free(&ds);
    return rc;
}
