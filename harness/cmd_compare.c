/* edbench compare REF RUN...: how close each fit's final k is to a
 * reference fit's (the paper's Fig. 4: methods run to convergence reach
 * nearly the same k), beside the objective that tells a different local
 * minimum from an unconverged run. */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "dataset.h"
#include "run_files.h"

static const char *help =
    "usage: edbench compare REF RUN... [--tol F] [--json]\n"
    "Compares the final k of each fit RUN with that of the reference fit REF\n"
    "(e.g. a long type1-exact run), as the paper's Fig. 4 does: one row per\n"
    "run with its method, iterations, time, final exact objective (and its\n"
    "ratio to REF's), k_rel_err against the truth, and\n"
    "  dist = ||k - k_REF|| / ||k_REF||   (relative L2, over the tets)\n"
    "with 'yes' in the last column where dist <= F (default 0.1). The runs\n"
    "must be fits of the same mesh. Reads RUN/k.txt, RUN/summary.json and\n"
    "RUN/meta.json; writes nothing. Exit status 0, or 1 on a missing or\n"
    "malformed run file.\n";

typedef struct {
    const char *dir;
    char method[96];
    long iters;
    double time_s, obj, k_err;
} run_info;

static double num_or_nan(json_t *o, const char *key)
{
    json_t *v = json_object_get(o, key);
    return json_is_number(v) ? json_number_value(v) : NAN;
}

/* the run's label (ed_run_label: method with any overridden part, such as
 * "+lbfgs") and the summary's figures */
static int load_info(const char *dir, run_info *ri, ed_err *err)
{
    char path[4200];
    json_t *s = NULL, *m = NULL;
    memset(ri, 0, sizeof *ri);
    ri->dir = dir;
    snprintf(path, sizeof path, "%s/summary.json", dir);
    int rc = ed_json_load_object(path, &s, err);
    if (rc == 0)
        ed_errf(err, "%s: missing (not a finished fit?)", path);
    if (rc <= 0)
        return -1;
    snprintf(path, sizeof path, "%s/meta.json", dir);
    if (ed_json_load_object(path, &m, err) < 0) {
        json_decref(s);
        return -1;
    }
    if (ed_run_label(s, m, ri->method, sizeof ri->method))
        snprintf(ri->method, sizeof ri->method, "?");
    json_t *it = json_object_get(s, "iterations");
    ri->iters = json_is_integer(it) ? (long)json_integer_value(it) : -1;
    ri->time_s = num_or_nan(s, "time_s");
    ri->obj = num_or_nan(s, "obj_exact_final");
    ri->k_err = num_or_nan(s, "k_rel_err_final");
    json_decref(s);
    json_decref(m);
    return 0;
}

static const char *k_path(const char *dir, char *path, size_t n)
{
    snprintf(path, n, "%s/k.txt", dir);
    return path;
}

int cmd_compare(int argc, char **argv)
{
    ed_args a = {argc, argv, 1, "compare"};
    const char **runs = calloc((size_t)argc, sizeof(char *));
    int nrun = 0, json = 0;
    double tol = 0.1;
    if (!runs)
        ed_die("compare: out of memory");
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            fputs(help, stdout);
            free(runs);
            return 0;
        }
        if (ed_arg_common(&a) || ed_arg_double(&a, "--tol", &tol, 0, 1e300) ||
            ed_arg_set(&a, "--json", &json))
            continue;
        if (argv[a.i][0] == '-' && argv[a.i][1])
            ed_arg_unknown(&a);
        runs[nrun++] = argv[a.i++];
    }
    if (nrun < 2)
        ed_die("compare: a reference run and at least one run to compare are required "
               "(edbench compare REF RUN...)");
    ed_err err = {{0}};
    char path[4200];
    int nt = 0;
    double *kref = ed_read_k_any(k_path(runs[0], path, sizeof path), &nt, &err), *k = NULL,
           *dist = NULL;
    run_info ref, *ri = NULL;
    int rc = 1;
    if (!kref || load_info(runs[0], &ref, &err))
        goto out;
    k = malloc(sizeof(double) * (size_t)nt);
    /* every run is read before anything is printed: an error prints nothing */
    ri = calloc((size_t)nrun, sizeof(run_info));
    dist = calloc((size_t)nrun, sizeof(double));
    if (!k || !ri || !dist) {
        ed_errf(&err, "out of memory");
        goto out;
    }
    double nref = 0;
    for (int t = 0; t < nt; t++)
        nref += kref[t] * kref[t];
    nref = sqrt(nref);
    if (!(nref > 0)) {
        ed_errf(&err, "%s: the reference k is zero", path);
        goto out;
    }
    for (int r = 1; r < nrun; r++) {
        if (ed_read_k(k_path(runs[r], path, sizeof path), nt, k, &err) ||
            load_info(runs[r], &ri[r], &err))
            goto out;
        double d = 0;
        for (int t = 0; t < nt; t++)
            d += (k[t] - kref[t]) * (k[t] - kref[t]);
        dist[r] = sqrt(d) / nref;
    }
    if (json) {
        json_t *root = json_object(), *rows = json_array();
        json_object_set_new(root, "reference", json_string(runs[0]));
        json_object_set_new(root, "tets", json_integer(nt));
        json_object_set_new(root, "tol", json_real(tol));
        json_object_set_new(root, "obj_exact_final", ed_json_num(ref.obj));
        for (int r = 1; r < nrun; r++) {
            json_t *o = json_object();
            json_object_set_new(o, "run", json_string(ri[r].dir));
            json_object_set_new(o, "method", json_string(ri[r].method));
            json_object_set_new(o, "iterations", json_integer(ri[r].iters));
            json_object_set_new(o, "time_s", ed_json_num(ri[r].time_s));
            json_object_set_new(o, "obj_exact_final", ed_json_num(ri[r].obj));
            json_object_set_new(o, "obj_ratio", ed_json_num(ri[r].obj / ref.obj));
            json_object_set_new(o, "k_rel_err_final", ed_json_num(ri[r].k_err));
            json_object_set_new(o, "dist", ed_json_num(dist[r]));
            json_object_set_new(o, "within_tol", json_boolean(dist[r] <= tol));
            json_array_append_new(rows, o);
        }
        json_object_set_new(root, "runs", rows);
        char *txt = json_dumps(root, JSON_INDENT(1) | JSON_REAL_PRECISION(12));
        if (txt)
            puts(txt);
        free(txt);
        json_decref(root);
    } else {
        printf("reference %s: %s, %ld iterations, %.1f s, exact objective %.6e, k_rel_err "
               "%.5f (%d tets)\n"
               "%-32s %-22s %7s %9s %13s %9s %9s %9s %s\n",
               runs[0], ref.method, ref.iters, ref.time_s, ref.obj, ref.k_err, nt, "run", "method",
               "iters", "time_s", "obj_exact", "obj/ref", "k_rel_err", "dist", "<=tol");
        for (int r = 1; r < nrun; r++)
            printf("%-32s %-22s %7ld %9.1f %13.6e %9.4g %9.5f %9.5f %s\n", ri[r].dir, ri[r].method,
                   ri[r].iters, ri[r].time_s, ri[r].obj, ri[r].obj / ref.obj, ri[r].k_err, dist[r],
                   dist[r] <= tol ? "yes" : "no");
    }
    rc = 0;
out:
    if (rc)
        fprintf(stderr, "edbench: %s\n", err.msg);
    free(kref);
    free(k);
    free(ri);
    free(dist);
    free(runs);
    return rc;
}
