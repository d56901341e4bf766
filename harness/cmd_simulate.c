/* edbench simulate DIR [--k FILE] [--json]: exact forward solve per sample. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "eval_exact.h"
#include "objective.h"

int cmd_simulate(int argc, char **argv)
{
    ed_args a = {argc, argv, 1, "simulate"};
    const char *dir = NULL, *kfile = NULL;
    int json = 0, threads = 0;
    double tol = 1e-10;
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            puts("usage: edbench simulate DIR [--k FILE] [--json] [--tol T] [--threads N]\n"
                 "  Newton + CHOLMOD to relative residual |f|/|f_ext| <= T (default 1e-10) for\n"
                 "  every sample at k (default: the dataset's initial k), and the relative\n"
                 "  marker mismatch |Sx - y| / |y|.");
            return 0;
        }
        if (ed_arg_common(&a) || ed_arg_str(&a, "--k", &kfile) ||
            ed_arg_double(&a, "--tol", &tol, 1e-16, 1) ||
            ed_arg_int(&a, "--threads", &threads, 1, 1024))
            continue;
        if (ed_arg_set(&a, "--json", &json))
            continue;
        if (ed_arg_positional(&a, &dir))
            continue;
        ed_arg_unknown(&a);
    }
    if (!dir)
        ed_die("simulate: dataset folder required");
    ed_dataset ds;
    ed_err err = {{0}};
    if (ed_dataset_load(dir, &ds, &err)) {
        fprintf(stderr, "edbench: %s\n", err.msg);
        return 1;
    }
    int nt = ds.mesh.nt, rc = 0;
    double *k = malloc(sizeof(double) * (size_t)nt);
    memcpy(k, ds.k0, sizeof(double) * (size_t)nt);
    if (kfile && ed_read_k(kfile, nt, k, &err)) {
        fprintf(stderr, "edbench: %s\n", err.msg);
        free(k);
        ed_dataset_free(&ds);
        return 1;
    }
    ed_system sys;
    ed_eval_exact ev;
    if (ed_system_init(&sys, &ds, 1, &err) || ed_eval_exact_init(&ev, &sys, threads, &err)) {
        fprintf(stderr, "edbench: %s\n", err.msg);
        free(k);
        ed_dataset_free(&ds);
        return 1;
    }
    ev.nopt.tol = tol;
    ev.keep_factors = 0; /* forward solves only */
    double C;
    if (ed_eval_exact_run(&ev, k, &C, NULL, &err)) {
        fprintf(stderr, "edbench: simulate: %s\n", err.msg);
        rc = 1;
    } else {
        if (json)
            printf("{\"samples\":[");
        for (int j = 0; j < ds.nsamples; j++) {
            double mm = ed_marker_rel_mismatch(&ds.samples[j], ev.x[j]);
            const ed_forward_stats *st = &ev.fst[j];
            if (json)
                printf("%s{\"sample\":%d,\"iterations\":%d,\"rel_residual\":%.6e,\"time_s\":%.6f,"
                       "\"factor_s\":%.6f,\"factorizations\":%d,\"lu_fallbacks\":%d,"
                       "\"marker_rel_mismatch\":%.6e}",
                       j ? "," : "", j, st->iters, st->rel_res, st->time_s, st->factor_s,
                       st->nfactor, st->lu_fallbacks, mm);
            else
                printf("sample %3d: %2d Newton steps, relative residual %.2e, %.3f s (%d "
                       "factorizations, %.3f s), marker mismatch %.3e%s\n",
                       j, st->iters, st->rel_res, st->time_s, st->nfactor, st->factor_s, mm,
                       st->lu_fallbacks ? " [UMFPACK used]" : "");
        }
        if (json)
            printf("],\"objective\":%.17g,\"cholmod_analyze_s\":%.6f,\"factor_nnz\":%.0f}\n", C,
                   ev.dctx.analyze_s, ed_direct_factor_nnz(&ev.dctx));
        else
            printf("objective %.6e (CHOLMOD analysis %.3f s, nnz(L) %.0f)\n", C, ev.dctx.analyze_s,
                   ed_direct_factor_nnz(&ev.dctx));
    }
    ed_eval_exact_free(&ev);
    ed_system_free(&sys);
    free(k);
    ed_dataset_free(&ds);
    return rc;
}
