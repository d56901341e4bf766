/* Reading the residual of a fit (docs/effects.md): residual statistics on
 * the fitting and held-out markers, and for each candidate effect that the
 * model lacks a score-type test. The linearised fit of the effect's
 * parameters to the residual (through the forward sensitivities) explains
 * the reduction dSS of the squared residual; under "noise only" dSS/sigma^2
 * is chi-square with p degrees of freedom. An effect is significant when
 * its p-value is below alpha / (number of candidates), its BIC gain
 * dSS/sigma^2 - p ln(N) is positive and it also lowers the held-out
 * residual; it explains the residual when its dSS is at least the fraction
 * explain_min of the excess |r|^2 - N sigma^2 over the noise. The
 * significant effect that explains the residual and has the largest BIC
 * gain is chosen; a significant one that explains only a small part of a
 * large residual is not claimed. */
#ifndef ED_DIAGNOSE_H
#define ED_DIAGNOSE_H

#include "effects.h"

typedef struct {
    int id, np;
    double theta[ED_EFFECT_MAXP]; /* linearised estimate */
    double dss_fit, dss_heldout;  /* reductions of the squared residual */
    double stat, pvalue, bic_gain;
    double excess_explained; /* dss_fit / (|r|^2 - N sigma^2); 1 when there is no excess */
    int significant;         /* statistically */
    int explains;            /* significant and excess_explained >= explain_min */
} ed_diag_candidate;

enum { ED_DIAG_NONE = 0, ED_DIAG_CHOSEN = 1, ED_DIAG_UNEXPLAINED = 2 };

typedef struct {
    int nfit, nheldout;          /* markers (over all samples) */
    double rms_fit, rms_heldout; /* per coordinate */
    double noise;                /* sigma used */
    int noise_declared;          /* 1: problem.json, 0: estimated */
    double chi2_ratio;           /* |r_fit|^2 / (sigma^2 * 3 nfit) */
    double neighbour_corr;       /* residual correlation of adjacent markers */
    double objective;            /* exact objective at the fit */
    int ncand;
    ed_diag_candidate cand[ED_FX_COUNT];
    int chosen; /* index into cand, or -1 */
    int decision;
    double alpha, explain_min;
    double *r_fit, *r_heldout; /* residuals, 3 per marker (sample after sample) */
    double *signature;         /* the chosen effect's predicted residual change on the fit set */
} ed_diag_result;

/* declared: the dataset with the fitting markers only; heldout: the
 * held-out markers per sample (may hold none); fx: the effects already in
 * the model (nfx); noise: the declared sigma, or <= 0 to estimate it. */
int ed_diagnose(const ed_dataset *declared, const ed_sample *heldout, const ed_effect *fx, int nfx,
                const double *k, double noise, double alpha, double explain_min,
                ed_diag_result *res, ed_err *err);
void ed_diag_free(ed_diag_result *res);
const char *ed_diag_decision_text(const ed_diag_result *res);

#endif
