/* edbench loop DATASET --method M -o DIR: fit -> diagnose -> refit with the
 * chosen effect, while a significant effect remains (docs/effects.md). */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "atomic_file.h"
#include "cli.h"
#include "diag_files.h"
#include "fsutil.h"
#include "gnuplot_run.h"
#include "log.h"
#include "run_files.h"

static const char *help =
    "usage: edbench loop DATASET --method M -o DIR [options] [fit options]\n"
    "Stage 0 fits the declared model; each later stage adds the effect that the\n"
    "diagnosis of the previous stage chose and refits (fit --with-effect), until\n"
    "no significant effect remains or --max-effects is reached.\n"
    "  --max-effects N   at most N effects added (default 3)\n"
    "  --heldout F       held-out fraction of the marker vertices (default 0.2)\n"
    "  --split-seed S    seed of the held-out split (default 1)\n"
    "  --alpha A         significance level of the diagnosis (default 1e-3)\n"
    "  --explain F       claim an effect only when it explains the fraction F of\n"
    "                    the residual beyond the noise (default 0.5)\n"
    "  --confirm N       when an effect is chosen, refit the N best significant\n"
    "                    candidates and keep the refit of lowest BIC (default 3)\n"
    "  --screen on|off   when the residual is unexplained, refit every candidate\n"
    "                    (default on; only with a declared or given noise)\n"
    "A refit is kept only when it lowers the BIC and the held-out residual and\n"
    "explains the fraction --explain of the excess over the noise.\n"
    "  --noise S         marker noise sigma (default: declared, else estimated)\n"
    "  --force           replace DIR if it exists\n"
    "Any other option goes to every fit (e.g. --lbfgs --iters 100).\n"
    "Writes DIR/stageN/ (a run with its diagnosis), DIR/loop.json, DIR/report.md\n"
    "and DIR/loop.png.\n";

typedef struct {
    int effect; /* id added at this stage, -1 for stage 0 */
    double theta[ED_EFFECT_MAXP];
    double rms_fit, rms_heldout, k_rel_err, noise; /* noise: the sigma this stage used */
    int noise_declared;
    char decision[128];
} stage_row;

static int write_loop_json(const char *dir, const stage_row *st, int ns, double noise, ed_err *err)
{
    json_t *root = json_object(), *sa = json_array(), *ch = json_array();
    for (int s = 0; s < ns; s++) {
        json_t *o = json_object(), *th = json_array();
        if (st[s].effect >= 0)
            for (int i = 0; i < ed_effect_get_info(st[s].effect)->np; i++)
                json_array_append_new(th, ed_json_num(st[s].theta[i]));
        json_object_set_new(o, "stage", json_integer(s));
        json_object_set_new(o, "effect",
                            st[s].effect >= 0 ? json_string(ed_effect_get_info(st[s].effect)->name)
                                              : json_null());
        json_object_set_new(o, "theta", th);
        json_object_set_new(o, "rms_fit", ed_json_num(st[s].rms_fit));
        json_object_set_new(o, "rms_heldout", ed_json_num(st[s].rms_heldout));
        json_object_set_new(o, "k_rel_err", ed_json_num(st[s].k_rel_err));
        json_object_set_new(o, "noise", ed_json_num(st[s].noise));
        json_object_set_new(o, "decision", json_string(st[s].decision));
        json_array_append_new(sa, o);
        if (st[s].effect >= 0)
            json_array_append_new(ch, json_string(ed_effect_get_info(st[s].effect)->name));
    }
    json_object_set_new(root, "stages", sa);
    json_object_set_new(root, "chosen", ch);
    json_object_set_new(root, "noise", ed_json_num(noise));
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
        fprintf(f, "%d %.9g %.9g %.9g \"%s\"\n", s, st[s].rms_fit, st[s].rms_heldout, st[s].noise,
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
    if (ed_gnuplot_script(dir, "loop.gp") != 0)
        ed_log(1, "loop: gnuplot did not draw %s/loop.png (loop.gp and loop.dat are there)", dir);
    snprintf(path, sizeof path, "%s/report.md", dir);
    ed_atomic_file af;
    if (ed_atomic_open(&af, path, err))
        return -1;
    if (st[ns - 1].noise_declared)
        fprintf(
            af.f,
            "# Discrepancy loop\n\nDataset `%s`, method `%s`, marker noise %.4g (declared).\n\n",
            dataset, method, noise);
    else
        fprintf(
            af.f,
            "# Discrepancy loop\n\nDataset `%s`, method `%s`. The marker noise is not declared: "
            "each stage estimates it as its held-out RMS (an upper bound); the last stage's "
            "estimate is %.4g.\n\n",
            dataset, method, noise);
    fprintf(af.f, "| stage | effect added | theta estimated | fit-set RMS | held-out RMS | "
                  "k_rel_err | diagnosis |\n|---|---|---|---|---|---|---|\n");
    for (int s = 0; s < ns; s++) {
        char th[256];
        theta_str(&st[s], th, sizeof th);
        char ke[32] = "-"; /* no truth/ */
        if (isfinite(st[s].k_rel_err))
            snprintf(ke, sizeof ke, "%.4f", st[s].k_rel_err);
        fprintf(af.f, "| %d | %s | %s | %.4g | %.4g | %s | %s |\n", s,
                st[s].effect >= 0 ? ed_effect_get_info(st[s].effect)->name : "(declared model)", th,
                st[s].rms_fit, st[s].rms_heldout, ke, st[s].decision);
    }
    fprintf(af.f, "\nRMS is per marker coordinate. ![residual per stage](loop.png)\n");
    return ed_atomic_commit(&af, err);
}

typedef struct {
    const char *dataset, *method;
    char **fwd;
    int nfwd;
    char hs[32], ss[32];
    double alpha, explain, sigma;
} loop_cfg;

/* fit DIR with the effects model[0..n) (started from their theta), then
 * diagnose it; r and m receive the diagnosis and the run's model. */
static int fit_and_diagnose(const loop_cfg *c, const char *dir, const ed_effect *model, int n,
                            ed_diag_result *r, ed_run_model *m, ed_err *err)
{
    char specs[ED_FX_COUNT][512];
    char **fa = malloc(sizeof(char *) * (size_t)(c->nfwd + 16 + 2 * ED_FX_COUNT));
    if (!fa)
        return ed_errf(err, "out of memory");
    int na = 0;
    fa[na++] = "edbench"; /* cmd_fit records argv[-1..] in meta.json */
    fa[na++] = "fit";
    fa[na++] = (char *)c->dataset;
    fa[na++] = "--method";
    fa[na++] = (char *)c->method;
    fa[na++] = "-o";
    fa[na++] = (char *)dir;
    fa[na++] = "--heldout";
    fa[na++] = (char *)c->hs;
    fa[na++] = "--split-seed";
    fa[na++] = (char *)c->ss;
    fa[na++] = "--force";
    for (int i = 0; i < c->nfwd; i++)
        fa[na++] = c->fwd[i];
    for (int f = 0; f < n; f++) {
        const ed_effect_info *in = ed_effect_get_info(model[f].id);
        size_t l = (size_t)snprintf(specs[f], sizeof specs[f], "%s=", in->name);
        for (int i = 0; i < in->np; i++)
            l += (size_t)snprintf(specs[f] + l, sizeof specs[f] - l, "%s%.17g", i ? "," : "",
                                  model[f].theta[i]);
        fa[na++] = "--with-effect";
        fa[na++] = specs[f];
    }
    fa[na] = NULL;
    int frc = cmd_fit(na - 1, fa + 1);
    free(fa);
    if (frc)
        return ed_errf(err, "%s: the fit failed", dir);
    return ed_diagnose_run(dir, c->alpha, c->explain, c->sigma, r, m, err);
}

/* A linearised estimate can leave an effect's physical range: start the
 * refit inside it. A contact patch smaller than the distance to the
 * nearest surface vertex spreads nothing, and the misfit is flat in its
 * radius there: start it at one mean surface edge at least. */
static void clamp_start(ed_effect *e, const ed_mesh *mesh)
{
    double *t = e->theta, edge = ed_mesh_mean_surface_edge(mesh);
    if (e->id == ED_FX_MOONEY)
        t[0] = t[0] < 0 ? 0.05 : t[0] > 0.9 ? 0.9 : t[0];
    else if (e->id == ED_FX_COMPLIANCE && !(t[0] > 0.1))
        t[0] = 1;
    else if (e->id == ED_FX_PATCH && !(t[0] >= edge))
        t[0] = edge;
    else if (e->id == ED_FX_SAG && !(t[0] >= 0))
        t[0] = 0;
}

static void fill_row(stage_row *row, int effect, const ed_diag_result *r, const ed_run_model *m)
{
    row->effect = effect;
    for (int f = 0; f < m->nfx; f++)
        if (m->fx[f].id == effect)
            memcpy(row->theta, m->fx[f].theta, sizeof row->theta);
    row->rms_fit = r->rms_fit;
    row->rms_heldout = r->rms_heldout;
    row->noise = r->noise;
    row->noise_declared = r->noise_declared;
    row->k_rel_err = m->k_rel_err;
    snprintf(row->decision, sizeof row->decision, "%s", ed_diag_decision_text(r));
}

int cmd_loop(int argc, char **argv)
{
    if (argc >= 2 && (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0)) {
        fputs(help, stdout);
        return 0;
    }
    if (argc < 2 || argv[1][0] == '-')
        ed_die("loop: the dataset folder comes first (edbench loop DATASET --method M -o DIR)");
    loop_cfg c = {.dataset = argv[1], .alpha = 1e-3, .explain = 0.5, .sigma = -1};
    const char *out = NULL;
    int max_effects = 3, force = 0, confirm = 3, screen = 1;
    double heldout = 0.2;
    unsigned long seed = 1;
    c.fwd = malloc(sizeof(char *) * (size_t)(argc + 1));
    ed_args a = {argc, argv, 2, "loop"};
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            fputs(help, stdout);
            return 0;
        }
        if (ed_arg_str(&a, "--method", &c.method) || ed_arg_str(&a, "-o", &out) ||
            ed_arg_int(&a, "--max-effects", &max_effects, 0, ED_FX_COUNT) ||
            ed_arg_int(&a, "--confirm", &confirm, 1, ED_FX_COUNT) ||
            ed_arg_double(&a, "--heldout", &heldout, 0.01, 0.9) ||
            ed_arg_ulong(&a, "--split-seed", &seed) ||
            ed_arg_double(&a, "--alpha", &c.alpha, 1e-300, 0.5) ||
            ed_arg_double(&a, "--explain", &c.explain, 0, 1) ||
            ed_arg_double(&a, "--noise", &c.sigma, 1e-300, 1e300))
            continue;
        if (ed_arg_set(&a, "--force", &force))
            continue;
        if (ed_arg_onoff(&a, "--screen", &screen))
            continue;
        if (strcmp(argv[a.i], "--with-effect") == 0 || strcmp(argv[a.i], "-o") == 0)
            ed_die("loop: %s is chosen by the loop itself", argv[a.i]);
        if (strcmp(argv[a.i], "-v") == 0 || strcmp(argv[a.i], "-q") == 0) {
            ed_arg_common(&a);
            a.i--;
        }
        c.fwd[c.nfwd++] = argv[a.i++];
    }
    if (!c.method)
        ed_die("loop: --method M is required (see 'edbench fit --help')");
    if (!out)
        ed_die("loop: -o DIR is required");
    snprintf(c.hs, sizeof c.hs, "%.6g", heldout);
    snprintf(c.ss, sizeof c.ss, "%lu", seed);
    ed_err err = {{0}};
    /* a replaced folder is kept aside until stage 0 has been fitted */
    char aside[4200] = "";
    if (ed_path_in_use(out) &&
        (force ? ed_move_aside(out, aside, sizeof aside, &err) : ed_refuse_existing(out, &err)))
        ed_die("loop: %s", err.msg);
    if (ed_mkdir_p(out, &err)) {
        if (aside[0])
            ed_put_back(aside, out);
        ed_die("loop: %s", err.msg);
    }

    stage_row st[ED_FX_COUNT + 1];
    memset(st, 0, sizeof st);
    ed_effect model[ED_FX_COUNT + 1];
    memset(model, 0, sizeof model);
    int nmodel = 0, rc = 1, ns = 0;
    char dir[4200], alt[4300];
    ed_diag_result r;
    ed_run_model m;
    snprintf(dir, sizeof dir, "%s/stage0", out);
    ed_log(1, "loop: stage 0: fit of the declared model");
    if (fit_and_diagnose(&c, dir, model, 0, &r, &m, &err)) {
        if (aside[0])
            ed_put_back(aside, out);
        goto fail;
    }
    if (aside[0])
        ed_rm_rf(aside);
    /* a declared sigma holds for every stage; an estimated one (the
     * held-out RMS, an upper bound) is re-estimated at each stage, as the
     * effects added take their part out of the held-out residual */
    if (r.noise_declared)
        c.sigma = r.noise;
    fill_row(&st[ns++], -1, &r, &m);
    if (write_loop_json(out, st, ns, r.noise, &err))
        goto fail_free;
    /* the screen's likelihood ratio needs a known sigma: with an estimated
     * one (the held-out RMS) any refit that converges a little further
     * would pass */
    if (screen && !r.noise_declared) {
        ed_log(1, "loop: the marker noise is not declared: an unexplained residual is not "
                  "screened by refits (give --noise S to screen)");
        screen = 0;
    }
    while (nmodel < max_effects &&
           (r.decision == ED_DIAG_CHOSEN || (screen && r.decision == ED_DIAG_UNEXPLAINED))) {
        /* the significant candidates (one of them explains the residual),
         * best linearised BIC gain first; each is refitted, and the refit of
         * lowest BIC (misfit / sigma^2 + p ln N) becomes the next stage: the
         * linearisation cannot tell apart effects whose signatures the
         * unfinished k fit blurs, and under-credits what k has absorbed.
         * An unexplained residual is screened by refitting every candidate
         * (a likelihood-ratio test): the linearised test at the fitted k
         * misses an effect that k has partly absorbed. */
        int screening = r.decision != ED_DIAG_CHOSEN;
        int order[ED_FX_COUNT], nc = 0;
        for (int i = 0; i < r.ncand; i++)
            if (r.cand[i].significant || screening)
                order[nc++] = i;
        for (int i = 1; i < nc; i++)
            for (int j = i; j > 0 && r.cand[order[j]].bic_gain > r.cand[order[j - 1]].bic_gain;
                 j--) {
                int t = order[j];
                order[j] = order[j - 1];
                order[j - 1] = t;
            }
        if (nc > confirm && !screening)
            nc = confirm;
        if (screening)
            ed_log(1, "loop: stage %d: unexplained residual: refitting all %d candidates", ns, nc);
        int best = -1;
        double best_bic = INFINITY, N = 3.0 * r.nfit;
        int p_cur = 0;
        for (int f = 0; f < m.nfx; f++)
            p_cur += ed_effect_get_info(m.fx[f].id)->np;
        double sig = r.noise, s2 = sig * sig, ss_cur = r.rms_fit * r.rms_fit * N;
        double bic_cur = ss_cur / s2 + p_cur * log(N);
        ed_diag_result br;
        ed_run_model bm;
        memset(&br, 0, sizeof br);
        memset(&bm, 0, sizeof bm);
        snprintf(dir, sizeof dir, "%s/stage%d", out, ns);
        for (int i = 0; i < nc; i++) {
            const ed_diag_candidate *cd = &r.cand[order[i]];
            const char *name = ed_effect_get_info(cd->id)->name;
            memset(&model[nmodel], 0, sizeof model[nmodel]);
            model[nmodel].id = cd->id;
            memcpy(model[nmodel].theta, cd->theta, sizeof model[nmodel].theta);
            clamp_start(&model[nmodel], &m.ds.mesh);
            snprintf(alt, sizeof alt, "%s/stage%d-%s", out, ns, name);
            ed_log(1, "loop: stage %d: refit with %s (candidate %d of %d)", ns, name, i + 1, nc);
            ed_diag_result tr;
            ed_run_model tm;
            if (fit_and_diagnose(&c, alt, model, nmodel + 1, &tr, &tm, &err)) {
                /* a candidate whose model cannot be solved is dropped */
                fprintf(stderr, "edbench: loop: stage %d: refit with %s failed (%s); skipped\n", ns,
                        name, err.msg);
                ed_rm_rf(alt);
                continue;
            }
            int p = 0;
            for (int f = 0; f < tm.nfx; f++)
                p += ed_effect_get_info(tm.fx[f].id)->np;
            double bic = tr.rms_fit * tr.rms_fit * N / s2 + p * log(N);
            ed_log(1, "loop: stage %d: %s: RMS fit %.4g, held out %.4g, BIC %.6g", ns, name,
                   tr.rms_fit, tr.rms_heldout, bic);
            if (bic < best_bic) {
                if (best >= 0) {
                    ed_diag_free(&br);
                    ed_run_model_free(&bm);
                }
                best_bic = bic;
                best = order[i];
                br = tr;
                bm = tm;
            } else {
                ed_diag_free(&tr);
                ed_run_model_free(&tm);
            }
        }
        if (best < 0) {
            ed_log(1, "loop: stage %d: no candidate could be refitted; stopping", ns);
            break;
        }
        /* the refit must earn its parameters (BIC), lower the held-out
         * residual and explain the fraction --explain of the excess over
         * the noise; otherwise the loop stops at the current model */
        double ss_new = br.rms_fit * br.rms_fit * N, ex = ss_cur - N * s2;
        double explained = ex > 0 ? (ss_cur - ss_new) / ex : 1;
        if (!(best_bic < bic_cur && br.rms_heldout < r.rms_heldout && explained >= c.explain)) {
            ed_log(1,
                   "loop: stage %d: the best refit (%s: BIC %.6g against %.6g, held-out RMS %.4g "
                   "against %.4g, %.0f%% of the excess explained) is not kept; stopping",
                   ns, ed_effect_get_info(r.cand[best].id)->name, best_bic, bic_cur, br.rms_heldout,
                   r.rms_heldout, 100 * explained);
            size_t l = strlen(st[ns - 1].decision);
            snprintf(st[ns - 1].decision + l, sizeof st[ns - 1].decision - l,
                     screening ? " (no refit explains it)" : " (not confirmed by its refit)");
            ed_diag_free(&br);
            ed_run_model_free(&bm);
            break;
        }
        int id = r.cand[best].id;
        snprintf(alt, sizeof alt, "%s/stage%d-%s", out, ns, ed_effect_get_info(id)->name);
        if (rename(alt, dir) != 0) {
            ed_errf(&err, "cannot rename %s to %s", alt, dir);
            ed_diag_free(&br);
            ed_run_model_free(&bm);
            goto fail_free;
        }
        ed_diag_free(&r);
        ed_run_model_free(&m);
        r = br;
        m = bm;
        memset(&model[nmodel], 0, sizeof model[nmodel]);
        model[nmodel].id = id;
        for (int f = 0; f < m.nfx; f++)
            for (int g = 0; g <= nmodel; g++)
                if (model[g].id == m.fx[f].id) {
                    /* the next stage starts from the fitted values, inside
                     * the ranges that fit's --with-effect accepts */
                    memcpy(model[g].theta, m.fx[f].theta, sizeof model[g].theta);
                    clamp_start(&model[g], &m.ds.mesh);
                }
        nmodel++;
        fill_row(&st[ns++], id, &r, &m);
        ed_log(1,
               "loop: stage %d: %s added; RMS fit %.4g, held out %.4g (noise %.4g); "
               "diagnosis: %s",
               ns - 1, ed_effect_get_info(id)->name, r.rms_fit, r.rms_heldout, r.noise,
               st[ns - 1].decision);
        if (write_loop_json(out, st, ns, r.noise, &err))
            goto fail_free;
    }
    double sigma_final = r.noise;
    ed_diag_free(&r);
    ed_run_model_free(&m);
    if (write_loop_json(out, st, ns, sigma_final, &err) ||
        write_report(out, c.dataset, c.method, st, ns, sigma_final, &err))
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
fail_free:
    ed_diag_free(&r);
    ed_run_model_free(&m);
fail:
    fprintf(stderr, "edbench: loop: %s\n", err.msg);
done:
    free(c.fwd);
    return rc;
}
