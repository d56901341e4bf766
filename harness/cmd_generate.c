/* edbench generate NAME -o DIR: a synthetic dataset whose markers come from
 * an exact forward solve at the ground truth (plus optional noise). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "atomic_file.h"
#include "cli.h"
#include "effects.h"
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
    "  --load-scale F multiply every declared contact force by F (default 1)\n"
    "  --spring-scale F  multiply every declared spring stiffness by F (default 1)\n"
    "  --load-levels F1,F2,...  repeat every sample with its forces times each\n"
    "                 factor (a load ramp: J samples become J x levels, sample\n"
    "                 j*levels + l at level l); default: one level, 1\n"
    "  --cache DIR    where meshes are cached (default: $EDBENCH_CACHE or build/cache)\n"
    "  --force        replace DIR if it exists\n"
    "  --effect NAME[=VALUE]  inject an undeclared effect into the markers only\n"
    "                 (repeatable; docs/effects.md). The dataset files keep the\n"
    "                 declared forces, springs and material; truth/generator.json\n"
    "                 records each effect and its parameters.\n"
    "The dataset holds problem.json, mesh.node/.ele, samples/NNN.txt and truth/\n"
    "(k.txt and generator.json, for scoring only).\n";

static void print_effects(void)
{
    printf("Effects (VALUE in the given unit; without VALUE, the default of docs/effects.md):\n");
    for (int i = 0; i < ED_FX_COUNT; i++) {
        const ed_effect_info *in = ed_effect_get_info(i);
        printf("  %-11s [%s] %s\n", in->name, in->units, in->summary);
    }
    printf("Outside the model library (no candidate of diagnose; for testing it):\n"
           "  layers      [fraction] striped stiffness k (1 + A sin(2 pi x.d / w)), w = 4 surface\n"
           "              edges; VALUE = the amplitude A in [0, 1) (default %g)\n",
           ED_LAYERS_DEFAULT);
}

/* Exact solve of every sample of ds at k_true; the markers of out (the same
 * samples and marker vertices) = observe(S x) + noise, with the frame
 * effects among fx about centroid. */
static int fill_markers(const ed_dataset *ds, ed_dataset *out, const ed_effect *fx, int nfx,
                        const double *centroid, const double *k_true, double noise,
                        unsigned long seed, double *worst_res, ed_err *err)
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
    ev.keep_factors = 0; /* no adjoint solves follow: hold one factor per thread, not per sample */
    double C;
    /* markers are not set yet: the misfit is meaningless, only x matters */
    int rc = ed_eval_exact_run(&ev, k_true, &C, NULL, err);
    *worst_res = 0;
    if (!rc) {
        ed_rng rng;
        ed_rng_seed(&rng, seed, 77);
        for (int j = 0; j < ds->nsamples; j++) {
            ed_sample *s = &out->samples[j];
            if (ev.fst[j].rel_res > *worst_res)
                *worst_res = ev.fst[j].rel_res;
            for (int q = 0; q < s->nmarker; q++)
                for (int i = 0; i < 3; i++)
                    s->marker[3 * q + i] = ev.x[j][3 * s->marker_v[q] + i];
            ed_effects_observe(fx, nfx, centroid, s->marker, s->nmarker);
            for (int q = 0; q < s->nmarker; q++)
                for (int i = 0; i < 3; i++)
                    s->marker[3 * q + i] += noise > 0 ? noise * ed_rng_normal(&rng) : 0;
            ed_log(1, "generate: sample %d: %d Newton steps, residual %.2e, %.2f s", j,
                   ev.fst[j].iters, ev.fst[j].rel_res, ev.fst[j].time_s);
        }
    }
    ed_eval_exact_free(&ev);
    ed_system_free(&sys);
    return rc;
}

/* --effect NAME[=VALUE]; layers (outside the library) goes to *layers */
static void parse_effect(const char *spec, ed_effect *fx, double *value, int *nfx, double *layers)
{
    char name[64];
    const char *eq = strchr(spec, '=');
    size_t nl = eq ? (size_t)(eq - spec) : strlen(spec);
    snprintf(name, sizeof name, "%.*s", (int)(nl < sizeof name ? nl : sizeof name - 1), spec);
    int id = ed_effect_find(name);
    if (id < 0 && strcmp(name, "layers") == 0) {
        if (!isnan(*layers))
            ed_die("generate: --effect layers is given twice");
        *layers = ED_LAYERS_DEFAULT;
        if (eq) {
            char *end;
            *layers = strtod(eq + 1, &end);
            ed_err err;
            if (end == eq + 1 || *end || isnan(*layers))
                ed_die("generate: --effect layers: VALUE must be a number, got '%s'", eq + 1);
            if (ed_layers_check_value(*layers, &err))
                ed_die("generate: %s", err.msg);
        }
        return;
    }
    if (id < 0) {
        char list[256] = "";
        for (int i = 0; i < ED_FX_COUNT; i++) {
            strcat(list, i ? ", " : "");
            strcat(list, ed_effect_get_info(i)->name);
        }
        ed_die("generate: --effect: unknown effect '%s' (%s; and layers, outside the library)",
               name, list);
    }
    for (int i = 0; i < *nfx; i++)
        if (fx[i].id == id)
            ed_die("generate: --effect %s is given twice", name);
    double v = NAN;
    if (eq) {
        char *end;
        v = strtod(eq + 1, &end);
        if (end == eq + 1 || *end || isnan(v))
            ed_die("generate: --effect %s: VALUE must be a number, got '%s'", name, eq + 1);
        ed_err err;
        if (ed_effect_check_value(id, v, &err))
            ed_die("generate: %s", err.msg);
    }
    memset(&fx[*nfx], 0, sizeof fx[*nfx]);
    fx[*nfx].id = id;
    value[*nfx] = v;
    (*nfx)++;
}

static void json_array(FILE *f, const double *v, int n)
{
    fputc('[', f);
    for (int i = 0; i < n; i++)
        fprintf(f, "%s%.17g", i ? ", " : "", v[i]);
    fputc(']', f);
}

/* The markers with the effects: each effect's theta from its VALUE (own
 * substream of the seed); with sag, the declared mesh becomes the sagged
 * capture of the generated rest shape; the truth model is the generated
 * dataset with the model-side effects; markers = observe(S x_truth) + noise.
 * *json receives the "effects" array for truth/generator.json. */
static int inject_effects(ed_dataset *ds, const double *k_true, ed_effect *fx, int nfx,
                          const double *value, double noise, unsigned long seed, double *worst,
                          char **json, ed_err *err)
{
    for (int i = 0; i < nfx; i++) {
        if (ed_effect_inject_theta(fx[i].id, ds, value[i], seed, fx[i].theta, err))
            return -1;
        const ed_effect_info *in = ed_effect_get_info(fx[i].id);
        ed_log(1, "generate: effect %s = %.6g %s%s", in->name,
               ed_effect_value(fx[i].id, fx[i].theta), in->units,
               isnan(value[i]) ? " (default)" : "");
    }
    ed_dataset rest, truth;
    if (ed_dataset_clone(ds, &rest, err))
        return -1;
    ed_effect model[ED_FX_COUNT];
    int nmodel = 0, isag = -1;
    for (int i = 0; i < nfx; i++) {
        if (fx[i].id == ED_FX_SAG)
            isag = i;
        else
            model[nmodel++] = fx[i];
    }
    double sag_dir[3] = {0, 0, 0}, sag_max = 0;
    if (isag >= 0) {
        ed_sag_direction(ds, sag_dir);
        if (ed_effect_sag_capture(ds, k_true, fx[isag].theta[0], err)) {
            ed_dataset_free(&rest);
            return -1;
        }
        for (int v = 0; v < ds->mesh.nv; v++) {
            double d = 0;
            for (int c = 0; c < 3; c++) {
                double e = ds->mesh.X[3 * v + c] - rest.mesh.X[3 * v + c];
                d += e * e;
            }
            sag_max = fmax(sag_max, sqrt(d));
        }
        ed_log(1, "generate: sagged capture: largest vertex displacement %.3g", sag_max);
    }
    int rc = ed_effects_apply(&rest, model, nmodel, &truth, err);
    ed_dataset_free(&rest);
    if (rc)
        return -1;
    /* the frame turns about the centroid of the mesh the dataset declares */
    double c[3];
    ed_mesh_centroid(&ds->mesh, c);
    rc = fill_markers(&truth, ds, fx, nfx, c, k_true, noise, seed, worst, err);
    ed_dataset_free(&truth);
    if (rc)
        return -1;
    size_t len = 0;
    FILE *f = open_memstream(json, &len);
    if (!f)
        return ed_errf(err, "out of memory");
    fputc('[', f);
    for (int i = 0; i < nfx; i++) {
        const ed_effect_info *in = ed_effect_get_info(fx[i].id);
        fprintf(f,
                "%s\n    {\"name\": \"%s\", \"value\": %.17g, \"default\": %s, \"units\": "
                "\"%s\",\n     \"param_names\": [",
                i ? "," : "", in->name, ed_effect_value(fx[i].id, fx[i].theta),
                isnan(value[i]) ? "true" : "false", in->units);
        for (int p = 0; p < in->np; p++)
            fprintf(f, "%s\"%s\"", p ? ", " : "", in->param_names[p]);
        fprintf(f, "],\n     \"theta\": ");
        json_array(f, fx[i].theta, in->np);
        if (fx[i].id == ED_FX_FRAME) {
            fprintf(f, ",\n     \"centroid\": ");
            json_array(f, c, 3);
        }
        if (fx[i].id == ED_FX_SAG) {
            fprintf(f, ",\n     \"direction\": ");
            json_array(f, sag_dir, 3);
            fprintf(f, ", \"max_displacement\": %.17g", sag_max);
        }
        fputc('}', f);
    }
    fputs(nfx ? "\n  ]" : "]", f);
    if (fclose(f) || !*json)
        return ed_errf(err, "out of memory");
    return 0;
}

#define ED_MAX_LOAD_LEVELS 16

/* "1,2.5,4" -> levels; dies with a one-line message on anything else. */
static int parse_load_levels(const char *spec, double *levels)
{
    int n = 0;
    const char *p = spec;
    for (;;) {
        char *end;
        double v = strtod(p, &end);
        if (end == p || !(v > 0) || v > 1e6 || (*end && *end != ','))
            ed_die("generate: --load-levels '%s': expected positive factors separated by "
                   "commas, such as 1,3",
                   spec);
        if (n == ED_MAX_LOAD_LEVELS)
            ed_die("generate: --load-levels '%s': at most %d levels", spec, ED_MAX_LOAD_LEVELS);
        levels[n++] = v;
        if (!*end)
            return n;
        p = end + 1;
    }
}

/* Sample j of ds becomes samples j*nl .. j*nl+nl-1, with forces times
 * levels[0..nl-1]; springs and markers are copied unchanged. */
static void expand_load_levels(ed_dataset *ds, const double *levels, int nl)
{
    ed_sample *out = calloc((size_t)ds->nsamples * (size_t)nl, sizeof *out);
    if (!out)
        ed_die("generate: out of memory");
    for (int j = 0; j < ds->nsamples; j++)
        for (int l = 0; l < nl; l++) {
            ed_sample *s = &out[j * nl + l];
            if (ed_sample_copy(s, &ds->samples[j]))
                ed_die("generate: out of memory");
            for (int q = 0; q < 3 * s->nforce; q++)
                s->force[q] *= levels[l];
        }
    for (int j = 0; j < ds->nsamples; j++)
        ed_sample_free(&ds->samples[j]);
    free(ds->samples);
    ds->samples = out;
    ds->nsamples *= nl;
}

int cmd_generate(int argc, char **argv)
{
    ed_args a = {argc, argv, 1, "generate"};
    const char *name = NULL, *out = NULL, *cache = getenv("EDBENCH_CACHE");
    ed_gen_opts o = {.seed = 1};
    double noise = 0;
    int force = 0;
    ed_effect fx[ED_FX_COUNT];
    double fx_value[ED_FX_COUNT];
    int nfx = 0;
    const char *spec = NULL;
    double layers = NAN, load_scale = 1, spring_scale = 1;
    double levels[ED_MAX_LOAD_LEVELS] = {1};
    int nlevels = 1;
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            fputs(help, stdout);
            print_effects();
            return 0;
        }
        if (ed_arg_str(&a, "--load-levels", &spec)) {
            nlevels = parse_load_levels(spec, levels);
            continue;
        }
        if (ed_arg_str(&a, "--effect", &spec)) {
            parse_effect(spec, fx, fx_value, &nfx, &layers);
            continue;
        }
        if (ed_arg_common(&a) || ed_arg_str(&a, "-o", &out) ||
            ed_arg_int(&a, "--samples", &o.samples, 1, 100000) ||
            ed_arg_double(&a, "--noise", &noise, 0, 1e300) || ed_arg_ulong(&a, "--seed", &o.seed) ||
            ed_arg_int(&a, "--tets", &o.tets, 6, 100000000) ||
            ed_arg_int(&a, "--res", &o.res, 1, 1000) ||
            ed_arg_int(&a, "--markers", &o.markers, 1, 100000000) ||
            ed_arg_double(&a, "--load-scale", &load_scale, 1e-6, 1e6) ||
            ed_arg_double(&a, "--spring-scale", &spring_scale, 1e-9, 1e9) ||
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
    if (ed_path_in_use(out) && !force) {
        ed_refuse_existing(out, &err);
        ed_die("generate: %s", err.msg);
    }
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
    if (nlevels > 1)
        expand_load_levels(&ds, levels, nlevels);
    for (int j = 0; j < ds.nsamples; j++) {
        ed_sample *s = &ds.samples[j];
        s->index_base = 1;
        for (int q = 0; q < 3 * s->nforce; q++)
            s->force[q] *= load_scale;
        for (int q = 0; q < s->nspring; q++)
            s->stiffness[q] *= spring_scale;
    }
    ds.noise = noise > 0 ? noise : 0;
    /* the material the markers are solved with: k_true, or striped */
    double *k_phys = k_true, layers_dir[3] = {0, 0, 0}, layers_w = 0;
    char outside[512] = "[]";
    if (!isnan(layers)) {
        k_phys = malloc(sizeof(double) * (size_t)ds.mesh.nt);
        if (!k_phys)
            ed_die("generate: out of memory");
        ed_layers_stiffness(&ds.mesh, k_true, layers, o.seed, k_phys, layers_dir, &layers_w);
        ed_log(1, "generate: effect layers (outside the library) = %.6g, wavelength %.4g", layers,
               layers_w);
        snprintf(outside, sizeof outside,
                 "[\n    {\"name\": \"layers\", \"value\": %.17g, \"in_library\": false, "
                 "\"direction\": [%.17g, %.17g, %.17g], \"wavelength\": %.17g}\n  ]",
                 layers, layers_dir[0], layers_dir[1], layers_dir[2], layers_w);
    }
    double worst = 0;
    char *fxjson = NULL;
    if (nfx == 0)
        rc = fill_markers(&ds, &ds, NULL, 0, NULL, k_phys, noise, o.seed, &worst, &err);
    else
        rc = inject_effects(&ds, k_phys, fx, nfx, fx_value, noise, o.seed, &worst, &fxjson, &err);
    if (k_phys != k_true)
        free(k_phys);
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
                    "  \"load_scale\": %.17g,\n  \"spring_scale\": %.17g,\n"
                    "  \"load_levels\": ",
                    name, o.seed, noise, load_scale, spring_scale);
            json_array(af.f, levels, nlevels);
            fprintf(af.f,
                    ",\n  \"truth_rel_residual_max\": %.3g,\n  \"effects\": %s,\n"
                    "  \"outside_effects\": %s,\n  \"info\": %s\n}\n",
                    worst, fxjson ? fxjson : "[]", outside, info ? info : "{}");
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
    free(fxjson);
    ed_dataset_free(&ds);
    return rc ? 1 : 0;
}
