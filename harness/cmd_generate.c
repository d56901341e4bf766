/* edbench generate NAME -o DIR: a synthetic dataset whose markers come from
 * an exact forward solve at the ground truth (plus optional noise). */
#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "atomic_file.h"
#include "cli.h"
#include "eval_exact.h"
#include "fsutil.h"
#include "log.h"
#include "mesh_io.h"
#include "problems.h"
#include "rng.h"

static const char *help =
    "usage: edbench generate teddy|skull|cube -o DIR [options]\n"
    "  --samples J    number of samples (teddy 20, skull 168, cube 3)\n"
    "  --noise SIGMA  Gaussian marker noise, in the mesh's length unit (default 0)\n"
    "  --seed S       seed; the same seed gives the same dataset (default 1)\n"
    "  --tets N       approximate tet count (teddy 49000, skull 130000)\n"
    "  --res N        cube cells per side (default 30: 162,000 tets)\n"
    "  --markers N    use N random surface vertices as markers (default: all)\n"
    "  --cache DIR    where meshes are cached (default: $EDBENCH_CACHE or build/cache)\n"
    "  --force        replace DIR if it exists\n"
    "The dataset holds problem.json, mesh.node/.ele, samples/NNN.txt and truth/\n"
    "(k.txt and generator.json, for scoring only).\n";

/* Exact solve of every sample at k_true; markers = S x + noise. */
static int fill_markers(ed_dataset *ds, const double *k_true, double noise, unsigned long seed,
                        double *worst_res, ed_err *err)
{
    ed_system sys;
    if (ed_system_init(&sys, ds, 1, err))
        return -1;
    ed_eval_exact ev;
    if (ed_eval_exact_init(&ev, &sys, 0, err)) {
        ed_system_free(&sys);
        return -1;
    }
    ev.nopt.tol = 1e-12; /* tighter than simulate's 1e-10, so the data are exact */
    ev.nopt.max_iter = 200;
    double C;
    /* markers are not set yet: the misfit is meaningless, only x matters */
    int rc = ed_eval_exact_run(&ev, k_true, &C, NULL, err);
    *worst_res = 0;
    if (!rc) {
        ed_rng rng;
        ed_rng_seed(&rng, seed, 77);
        for (int j = 0; j < ds->nsamples; j++) {
            ed_sample *s = &ds->samples[j];
            if (ev.fst[j].rel_res > *worst_res)
                *worst_res = ev.fst[j].rel_res;
            for (int q = 0; q < s->nmarker; q++)
                for (int i = 0; i < 3; i++)
                    s->marker[3 * q + i] = ev.x[j][3 * s->marker_v[q] + i] +
                                           (noise > 0 ? noise * ed_rng_normal(&rng) : 0);
            ed_log(1, "generate: sample %d: %d Newton steps, residual %.2e, %.2f s", j,
                   ev.fst[j].iters, ev.fst[j].rel_res, ev.fst[j].time_s);
        }
    }
    ed_eval_exact_free(&ev);
    ed_system_free(&sys);
    return rc;
}

int cmd_generate(int argc, char **argv)
{
    ed_args a = {argc, argv, 1, "generate"};
    const char *name = NULL, *out = NULL, *cache = getenv("EDBENCH_CACHE");
    ed_gen_opts o = {.seed = 1};
    double noise = 0;
    int force = 0;
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            fputs(help, stdout);
            return 0;
        }
        if (ed_arg_common(&a) || ed_arg_str(&a, "-o", &out) ||
            ed_arg_int(&a, "--samples", &o.samples, 1, 100000) ||
            ed_arg_double(&a, "--noise", &noise, 0, 1e300) || ed_arg_ulong(&a, "--seed", &o.seed) ||
            ed_arg_int(&a, "--tets", &o.tets, 6, 100000000) ||
            ed_arg_int(&a, "--res", &o.res, 1, 1000) ||
            ed_arg_int(&a, "--markers", &o.markers, 1, 100000000) ||
            ed_arg_str(&a, "--cache", &cache))
            continue;
        if (ed_arg_set(&a, "--force", &force))
            continue;
        if (ed_arg_positional(&a, &name))
            continue;
        ed_arg_unknown(&a);
    }
    if (!name)
        ed_die("generate: which problem? (teddy, skull or cube; see --help)");
    if (!out)
        ed_die("generate: -o DIR is required");
    o.verbose = ed_log_level >= 2;
    o.cache_dir = cache ? cache : "build/cache";
    ed_err err = {{0}};
    if (strcmp(name, "teddy") && strcmp(name, "skull") && strcmp(name, "cube"))
        ed_die("generate: unknown problem '%s' (teddy, skull or cube)", name);
    if (ed_path_in_use(out) && !force)
        ed_die("generate: %s already exists and is not empty (use --force to replace it)", out);
    if (ed_mkdir_p(o.cache_dir, &err))
        ed_die("generate: %s", err.msg);

    ed_dataset ds;
    memset(&ds, 0, sizeof ds);
    double *k_true = NULL;
    char *info = NULL;
    double t0 = ed_now();
    int rc;
    if (strcmp(name, "teddy") == 0)
        rc = ed_problem_teddy(&o, &ds, &k_true, &info, &err);
    else if (strcmp(name, "skull") == 0)
        rc = ed_problem_skull(&o, &ds, &k_true, &info, &err);
    else if (strcmp(name, "cube") == 0)
        rc = ed_problem_cube(&o, &ds, &k_true, &info, &err);
    else
        ed_die("generate: unknown problem '%s' (teddy, skull or cube)", name);
    if (rc) {
        fprintf(stderr, "edbench: generate %s: %s\n", name, err.msg);
        return 1;
    }
    ed_log(1, "generate: %s: %d vertices, %d tets, %d samples (%.1f s)", name, ds.mesh.nv,
           ds.mesh.nt, ds.nsamples, ed_now() - t0);
    for (int j = 0; j < ds.nsamples; j++)
        ds.samples[j].index_base = 1;
    /* With one sample the tet loops would run on several threads, whose
     * atomic sums vary in the last bit: keep the data bit-reproducible. */
    if (ds.nsamples == 1)
        omp_set_num_threads(1);
    ds.noise = noise > 0 ? noise : 0;
    double worst = 0;
    rc = fill_markers(&ds, k_true, noise, o.seed, &worst, &err);
    char tmp[4200], path[4300];
    snprintf(tmp, sizeof tmp, "%s.tmp.%ld", out, (long)getpid());
    if (!rc)
        rc = ed_dataset_write(tmp, &ds, &err);
    if (!rc) {
        snprintf(path, sizeof path, "%s/truth", tmp);
        rc = ed_mkdir_p(path, &err);
    }
    if (!rc) {
        snprintf(path, sizeof path, "%s/truth/k.txt", tmp);
        rc = ed_write_k(path, ds.mesh.nt, k_true, &err);
    }
    if (!rc) {
        snprintf(path, sizeof path, "%s/truth/generator.json", tmp);
        ed_atomic_file af;
        rc = ed_atomic_open(&af, path, &err);
        if (!rc) {
            fprintf(af.f,
                    "{\n  \"problem\": \"%s\",\n  \"seed\": %lu,\n  \"noise\": %.17g,\n"
                    "  \"truth_rel_residual_max\": %.3g,\n  \"effects\": [],\n  \"info\": %s\n}\n",
                    name, o.seed, noise, worst, info ? info : "{}");
            rc = ed_atomic_commit(&af, &err);
        }
    }
    if (!rc)
        rc = ed_commit_dir(tmp, out, force, &err);
    if (rc) {
        ed_rm_rf(tmp);
        fprintf(stderr, "edbench: generate %s: %s\n", name, err.msg);
    } else {
        ed_log(1, "generate: wrote %s (%.1f s)", out, ed_now() - t0);
    }
    free(k_true);
    free(info);
    ed_dataset_free(&ds);
    return rc ? 1 : 0;
}
