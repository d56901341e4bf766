/* edbench diagnose RUN: reads the residual of a fit and names the effect
 * the model lacks (solvers/diagnose.h, docs/effects.md). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "diag_files.h"
#include "diagnose.h"
#include "log.h"

static const char *help =
    "usage: edbench diagnose RUN [options]\n"
    "Reads RUN (a fit: model.json, k.txt) and its dataset, computes the marker\n"
    "residual on the fitting and held-out markers, tests each effect the model\n"
    "lacks (gravity, frame, compliance, patch, mooney, sag) and decides.\n"
    "  --json        print the diagnosis as JSON (it is always written to\n"
    "                RUN/diagnose.json)\n"
    "  --alpha A     significance level, split over the candidates (default 1e-3)\n"
    "  --explain F   an effect is claimed only when its fit explains at least the\n"
    "                fraction F of the residual beyond the noise (default 0.5)\n"
    "  --noise S     marker noise sigma (default: problem.json's, else estimated\n"
    "                from the held-out residual)\n"
    "Writes RUN/diagnose.json, RUN/residual.vtk and, when an effect is chosen,\n"
    "RUN/diagnose.png (residual against the effect's predicted signature).\n";

int ed_diagnose_run(const char *run, double alpha, double explain_min, double noise,
                    ed_diag_result *res, ed_run_model *m, ed_err *err)
{
    if (ed_run_model_load(run, m, err))
        return -1;
    double sigma = noise > 0 ? noise : m->ds.noise > 0 ? m->ds.noise : 0;
    if (ed_diagnose(&m->ds, m->heldout, m->fx, m->nfx, m->k, sigma, alpha, explain_min, res, err)) {
        ed_run_model_free(m);
        return -1;
    }
    if (ed_diag_write(run, m, res, err)) {
        ed_diag_free(res);
        ed_run_model_free(m);
        return -1;
    }
    return 0;
}

static void print_text(const ed_run_model *m, const ed_diag_result *r)
{
    printf("markers: %d fitting, %d held out (fraction %.2f, seed %lu)\n", r->nfit, r->nheldout,
           m->heldout_fraction, m->split_seed);
    printf("RMS per coordinate: fitting %.4g, held out %.4g; noise %.4g (%s); chi2 ratio %.3f; "
           "neighbour correlation %.3f\n",
           r->rms_fit, r->rms_heldout, r->noise,
           r->noise_declared ? "declared" : "estimated from the held-out RMS", r->chi2_ratio,
           r->neighbour_corr);
    printf("%-11s %3s %12s %10s %12s %9s %9s  %s\n", "effect", "p", "statistic", "p-value",
           "BIC gain", "fit %", "held %", "theta");
    for (int i = 0; i < r->ncand; i++) {
        const ed_diag_candidate *c = &r->cand[i];
        double ef = 100 * c->dss_fit / (r->rms_fit * r->rms_fit * 3 * (r->nfit ? r->nfit : 1));
        double eh = r->nheldout
                        ? 100 * c->dss_heldout / (r->rms_heldout * r->rms_heldout * 3 * r->nheldout)
                        : NAN;
        printf("%-11s %3d %12.4g %10.3g %12.4g %9.2f %9.2f  ", ed_effect_get_info(c->id)->name,
               c->np, c->stat, c->pvalue, c->bic_gain, ef, eh);
        for (int p = 0; p < c->np; p++)
            printf("%s%.5g", p ? " " : "", c->theta[p]);
        printf("  (%.0f%% of the excess)%s\n", 100 * c->excess_explained,
               c->explains      ? "  *"
               : c->significant ? "  (significant, partial)"
                                : "");
    }
    printf("decision: %s\n", ed_diag_decision_text(r));
}

int cmd_diagnose(int argc, char **argv)
{
    ed_args a = {argc, argv, 1, "diagnose"};
    const char *run = NULL;
    int json = 0;
    double alpha = 1e-3, explain = 0.5, noise = -1;
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            fputs(help, stdout);
            return 0;
        }
        if (ed_arg_common(&a) || ed_arg_double(&a, "--alpha", &alpha, 1e-300, 0.5) ||
            ed_arg_double(&a, "--explain", &explain, 0, 1) ||
            ed_arg_double(&a, "--noise", &noise, 1e-300, 1e300))
            continue;
        if (ed_arg_set(&a, "--json", &json))
            continue;
        if (ed_arg_positional(&a, &run))
            continue;
        ed_arg_unknown(&a);
    }
    if (!run)
        ed_die("diagnose: which run? (a fit's output folder)");
    ed_err err = {{0}};
    ed_diag_result r;
    ed_run_model m;
    if (ed_diagnose_run(run, alpha, explain, noise, &r, &m, &err)) {
        fprintf(stderr, "edbench: diagnose: %s\n", err.msg);
        return 1;
    }
    if (json) {
        char *t = ed_diag_json(&m, &r);
        printf("%s\n", t ? t : "{}");
        free(t);
    } else {
        print_text(&m, &r);
    }
    ed_diag_free(&r);
    ed_run_model_free(&m);
    return 0;
}
