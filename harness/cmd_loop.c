/* edbench loop DATASET --method M -o DIR: fit -> diagnose -> refit with the
 * chosen effect, while a significant effect remains (docs/effects.md). */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "atomic_file.h"
#include "cli.h"
#include "diag_files.h"
#include "fsutil.h"
#include "log.h"

static const char *help =
    "usage: edbench loop DATASET --method M -o DIR [options] [fit options]\n"
    "Stage 0 fits the declared model; each later stage adds the effect that the\n"
    "diagnosis of the previous stage chose and refits (fit --with-effect), until\n"
    "no significant effect remains or --max-effects is reached.\n"
    "  --max-effects N   at most N effects added (default 3)\n"
    "  --heldout F       held-out fraction of the marker vertices (default 0.2)\n"
    "  --split-seed S    seed of the held-out split (default 1)\n"
    "  --alpha A         significance level of the diagnosis (default 1e-3)\n"
    "  --noise S         marker noise sigma (default: declared, else estimated)\n"
    "  --force           replace DIR if it exists\n"
    "Any other option goes to every fit (e.g. --lbfgs --iters 100).\n"
    "Writes DIR/stageN/ (a run with its diagnosis), DIR/loop.json, DIR/report.md\n"
    "and DIR/loop.png.\n";

typedef struct {
    int effect; /* id added at this stage, -1 for stage 0 */
    double theta[ED_EFFECT_MAXP];
    double rms_fit, rms_heldout, k_rel_err, noise;
    char decision[96];
} stage_row;

static json_t *jnum(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

static int write_loop_json(const char *dir, const stage_row *st, int ns, double noise, ed_err *err)
{
    json_t *root = json_object(), *sa = json_array(), *ch = json_array();
    for (int s = 0; s < ns; s++) {
        json_t *o = json_object(), *th = json_array();
        if (st[s].effect >= 0)
            for (int i = 0; i < ed_effect_get_info(st[s].effect)->np; i++)
                json_array_append_new(th, jnum(st[s].theta[i]));
        json_object_set_new(o, "stage", json_integer(s));
        json_object_set_new(o, "effect",
                            st[s].effect >= 0 ? json_string(ed_effect_get_info(st[s].effect)->name)
                                              : json_null());
        json_object_set_new(o, "theta", th);
        json_object_set_new(o, "rms_fit", jnum(st[s].rms_fit));
        json_object_set_new(o, "rms_heldout", jnum(st[s].rms_heldout));
        json_object_set_new(o, "k_rel_err", jnum(st[s].k_rel_err));
        json_object_set_new(o, "decision", json_string(st[s].decision));
        json_array_append_new(sa, o);
        if (st[s].effect >= 0)
            json_array_append_new(ch, json_string(ed_effect_get_info(st[s].effect)->name));
    }
    json_object_set_new(root, "stages", sa);
    json_object_set_new(root, "chosen", ch);
    json_object_set_new(root, "noise", jnum(noise));
    char path[4200];
    snprintf(path, sizeof path, "%s/loop.json", dir);
    ed_atomic_file af;
    if (ed_atomic_open(&af, path, err)) {
        json_decref(root);
        return -1;
    }
    char *t = json_dumps(root, JSON_INDENT(2) | JSON_REAL_PRECISION(10));
    fprintf(af.f, "%s\n", t ? t : "{}");
    free(t);
    json_decref(root);
    return ed_atomic_commit(&af, err);
}

static void theta_str(const stage_row *s, char *buf, size_t n)
{
    size_t l = 0;
    buf[0] = 0;
    if (s->effect < 0) {
        snprintf(buf, n, "-");
        return;
    }
    const ed_effect_info *in = ed_effect_get_info(s->effect);
    for (int i = 0; i < in->np && l + 32 < n; i++)
        l += (size_t)snprintf(buf + l, n - l, "%s%s = %.4g", i ? ", " : "", in->param_names[i],
                              s->theta[i]);
}

static int write_report(const char *dir, const char *dataset, const char *method,
                        const stage_row *st, int ns, double noise, ed_err *err)
{
    char path[4200];
    snprintf(path, sizeof path, "%s/loop.dat", dir);
    FILE *f = fopen(path, "w");
    if (!f)
        return ed_errf(err, "%s: cannot write", path);
    fprintf(f, "# stage rms_fit rms_heldout noise label\n");
    for (int s = 0; s < ns; s++)
        fprintf(f, "%d %.9g %.9g %.9g \"%s\"\n", s, st[s].rms_fit, st[s].rms_heldout, noise,
                st[s].effect >= 0 ? ed_effect_get_info(st[s].effect)->name : "declared");
    fclose(f);
    snprintf(path, sizeof path, "%s/loop.gp", dir);
    f = fopen(path, "w");
    if (!f)
        return ed_errf(err, "%s: cannot write", path);
    fprintf(f, "set terminal pngcairo size 800,500\nset output 'loop.png'\n"
               "set title 'marker residual per stage'\nset ylabel 'RMS per coordinate'\n"
               "set style data histograms\nset style fill solid 0.8\nset key top right\n"
               "set grid ytics\nset yrange [0:*]\n"
               "plot 'loop.dat' using 2:xtic(5) title 'fitting markers' lc rgb '#0072B2', "
               "'' using 3 title 'held-out markers' lc rgb '#D55E00', "
               "'' using 0:4 with lines lw 2 lc rgb 'black' title 'noise'\n");
    fclose(f);
    pid_t pid = fork();
    if (pid == 0) {
        if (chdir(dir) == 0)
            execlp("gnuplot", "gnuplot", "loop.gp", (char *)NULL);
        _exit(127);
    }
    int stt = 0;
    if (pid < 0 || waitpid(pid, &stt, 0) < 0 || !WIFEXITED(stt) || WEXITSTATUS(stt))
        ed_log(1, "loop: gnuplot did not draw %s/loop.png (loop.gp and loop.dat are there)", dir);
    snprintf(path, sizeof path, "%s/report.md", dir);
    ed_atomic_file af;
    if (ed_atomic_open(&af, path, err))
        return -1;
    fprintf(af.f, "# Discrepancy loop\n\nDataset `%s`, method `%s`, marker noise %.4g.\n\n",
            dataset, method, noise);
    fprintf(af.f, "| stage | effect added | theta estimated | fit-set RMS | held-out RMS | "
                  "k_rel_err | diagnosis |\n|---|---|---|---|---|---|---|\n");
    for (int s = 0; s < ns; s++) {
        char th[256];
        theta_str(&st[s], th, sizeof th);
        fprintf(af.f, "| %d | %s | %s | %.4g | %.4g | %.4f | %s |\n", s,
                st[s].effect >= 0 ? ed_effect_get_info(st[s].effect)->name : "(declared model)", th,
                st[s].rms_fit, st[s].rms_heldout, st[s].k_rel_err, st[s].decision);
    }
    fprintf(af.f, "\nRMS is per marker coordinate. ![residual per stage](loop.png)\n");
    return ed_atomic_commit(&af, err);
}

int cmd_loop(int argc, char **argv)
{
    if (argc >= 2 && (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0)) {
        fputs(help, stdout);
        return 0;
    }
    if (argc < 2 || argv[1][0] == '-')
        ed_die("loop: the dataset folder comes first (edbench loop DATASET --method M -o DIR)");
    const char *dataset = argv[1], *method = NULL, *out = NULL;
    int max_effects = 3, force = 0;
    double heldout = 0.2, alpha = 1e-3, noise = -1;
    unsigned long seed = 1;
    char **fwd = malloc(sizeof(char *) * (size_t)(argc + 1));
    int nfwd = 0;
    ed_args a = {argc, argv, 2, "loop"};
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            fputs(help, stdout);
            return 0;
        }
        if (ed_arg_str(&a, "--method", &method) || ed_arg_str(&a, "-o", &out) ||
            ed_arg_int(&a, "--max-effects", &max_effects, 0, ED_FX_COUNT) ||
            ed_arg_double(&a, "--heldout", &heldout, 0.01, 0.9) ||
            ed_arg_ulong(&a, "--split-seed", &seed) ||
            ed_arg_double(&a, "--alpha", &alpha, 1e-300, 0.5) ||
            ed_arg_double(&a, "--noise", &noise, 1e-300, 1e300))
            continue;
        if (ed_arg_set(&a, "--force", &force))
            continue;
        if (strcmp(argv[a.i], "--with-effect") == 0 || strcmp(argv[a.i], "--heldout") == 0)
            ed_die("loop: %s is chosen by the loop itself", argv[a.i]);
        if (strcmp(argv[a.i], "-v") == 0 || strcmp(argv[a.i], "-q") == 0)
            ed_arg_common(&a), a.i--;
        fwd[nfwd++] = argv[a.i++];
    }
    if (!method)
        ed_die("loop: --method M is required (see 'edbench fit --help')");
    if (!out)
        ed_die("loop: -o DIR is required");
    ed_err err = {{0}};
    if (ed_path_in_use(out) && !force)
        ed_die("loop: %s already exists and is not empty (use --force to replace it)", out);
    if (force)
        ed_rm_rf(out);
    if (ed_mkdir_p(out, &err))
        ed_die("loop: %s", err.msg);

    stage_row st[ED_FX_COUNT + 1];
    memset(st, 0, sizeof st);
    ed_effect model[ED_FX_COUNT];
    int nmodel = 0, rc = 1;
    double sigma = noise;
    char hs[32], ss[32], stage_dir[4200], specs[ED_FX_COUNT][512];
    snprintf(hs, sizeof hs, "%.6g", heldout);
    snprintf(ss, sizeof ss, "%lu", seed);
    int ns = 0;
    for (int s = 0; s <= max_effects; s++) {
        snprintf(stage_dir, sizeof stage_dir, "%s/stage%d", out, s);
        /* the fit of this stage: the effects chosen so far, each started
         * from its last estimate */
        char **fa = malloc(sizeof(char *) * (size_t)(nfwd + 16 + 2 * ED_FX_COUNT));
        int n = 0;
        fa[n++] = "fit";
        fa[n++] = (char *)dataset;
        fa[n++] = "--method";
        fa[n++] = (char *)method;
        fa[n++] = "-o";
        fa[n++] = stage_dir;
        fa[n++] = "--heldout";
        fa[n++] = hs;
        fa[n++] = "--split-seed";
        fa[n++] = ss;
        for (int i = 0; i < nfwd; i++)
            fa[n++] = fwd[i];
        for (int f = 0; f < nmodel; f++) {
            const ed_effect_info *in = ed_effect_get_info(model[f].id);
            size_t l = (size_t)snprintf(specs[f], sizeof specs[f], "%s=", in->name);
            for (int i = 0; i < in->np; i++)
                l += (size_t)snprintf(specs[f] + l, sizeof specs[f] - l, "%s%.17g", i ? "," : "",
                                      model[f].theta[i]);
            fa[n++] = "--with-effect";
            fa[n++] = specs[f];
        }
        fa[n] = NULL;
        ed_log(1, "loop: stage %d: fit%s", s, nmodel ? " with effects" : " (declared model)");
        int frc = cmd_fit(n, fa);
        free(fa);
        if (frc) {
            fprintf(stderr, "edbench: loop: stage %d: the fit failed\n", s);
            goto done;
        }
        ed_diag_result r;
        ed_run_model m;
        if (ed_diagnose_run(stage_dir, alpha, sigma, &r, &m, &err)) {
            fprintf(stderr, "edbench: loop: stage %d: diagnose: %s\n", s, err.msg);
            goto done;
        }
        if (s == 0)
            sigma = r.noise;
        stage_row *row = &st[ns++];
        row->effect = s ? model[nmodel - 1].id : -1;
        for (int f = 0; f < m.nfx; f++)
            if (s && m.fx[f].id == row->effect)
                memcpy(row->theta, m.fx[f].theta, sizeof row->theta);
        for (int f = 0; f < m.nfx; f++)
            for (int g = 0; g < nmodel; g++)
                if (model[g].id == m.fx[f].id)
                    memcpy(model[g].theta, m.fx[f].theta, sizeof model[g].theta);
        row->rms_fit = r.rms_fit;
        row->rms_heldout = r.rms_heldout;
        row->k_rel_err = m.k_rel_err;
        snprintf(row->decision, sizeof row->decision, "%s", ed_diag_decision_text(&r));
        ed_log(1, "loop: stage %d: RMS fit %.4g, held out %.4g (noise %.4g); diagnosis: %s", s,
               r.rms_fit, r.rms_heldout, sigma, row->decision);
        int next = r.decision == ED_DIAG_CHOSEN ? r.cand[r.chosen].id : -1;
        if (next >= 0) {
            memset(&model[nmodel], 0, sizeof model[nmodel]);
            model[nmodel].id = next;
            memcpy(model[nmodel].theta, r.cand[r.chosen].theta, sizeof model[nmodel].theta);
        }
        ed_diag_free(&r);
        ed_run_model_free(&m);
        if (write_loop_json(out, st, ns, sigma, &err))
            goto fail;
        if (next < 0 || nmodel == max_effects)
            break;
        nmodel++;
    }
    if (write_report(out, dataset, method, st, ns, sigma, &err))
        goto fail;
    for (int s = 0; s < ns; s++) {
        char th[256];
        theta_str(&st[s], th, sizeof th);
        printf("stage %d: %-10s %-40s RMS fit %.4g held-out %.4g k_rel_err %.4f  -> %s\n", s,
               st[s].effect >= 0 ? ed_effect_get_info(st[s].effect)->name : "-", th, st[s].rms_fit,
               st[s].rms_heldout, st[s].k_rel_err, st[s].decision);
    }
    rc = 0;
    goto done;
fail:
    fprintf(stderr, "edbench: loop: %s\n", err.msg);
done:
    free(fwd);
    return rc;
}
