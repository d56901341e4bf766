#include "diagnose.h"

#include <gsl/gsl_cdf.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "effect_model.h"
#include "eval_exact.h"
#include "log.h"
#include "system.h"

static int count_markers(const ed_sample *s, int J)
{
    int n = 0;
    for (int j = 0; j < J; j++)
        n += s ? s[j].nmarker : 0;
    return n;
}

static double sumsq(const double *v, int n)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += v[i] * v[i];
    return s;
}

/* Correlation of the residual vectors of markers joined by a surface edge:
 * about 0 for noise, near 1 for a smooth unexplained field. */
static double neighbour_corr(const ed_mesh *m, const ed_sample *mk, int J, const double *r)
{
    int *slot = malloc(sizeof(int) * (size_t)m->nv);
    if (!slot)
        return NAN;
    double num = 0, den = 0;
    int o = 0;
    for (int j = 0; j < J; j++) {
        for (int v = 0; v < m->nv; v++)
            slot[v] = -1;
        for (int q = 0; q < mk[j].nmarker; q++)
            slot[mk[j].marker_v[q]] = o + q;
        for (int t = 0; t < m->nsurf_tri; t++)
            for (int e = 0; e < 3; e++) {
                int a = slot[m->surf_tri[3 * t + e]], b = slot[m->surf_tri[3 * t + (e + 1) % 3]];
                if (a < 0 || b < 0)
                    continue;
                const double *ra = r + 3 * a, *rb = r + 3 * b;
                num += ra[0] * rb[0] + ra[1] * rb[1] + ra[2] * rb[2];
                den += 0.5 * (sumsq(ra, 3) + sumsq(rb, 3));
            }
        o += mk[j].nmarker;
    }
    free(slot);
    return den > 0 ? num / den : 0;
}

const char *ed_diag_decision_text(const ed_diag_result *res)
{
    if (res->decision == ED_DIAG_CHOSEN)
        return ed_effect_get_info(res->cand[res->chosen].id)->name;
    if (res->decision == ED_DIAG_UNEXPLAINED)
        return "structured residual not explained by any candidate";
    return "no significant effect";
}

void ed_diag_free(ed_diag_result *res)
{
    free(res->r_fit);
    free(res->r_heldout);
    free(res->signature);
    memset(res, 0, sizeof *res);
}

int ed_diagnose(const ed_dataset *declared, const ed_sample *heldout, const ed_effect *fx_in,
                int nfx, const double *k, double noise, double alpha, double explain_min,
                ed_diag_result *res, ed_err *err)
{
    memset(res, 0, sizeof *res);
    res->chosen = -1;
    res->alpha = alpha;
    res->explain_min = explain_min;
    int J = declared->nsamples, rc = -1;
    res->nfit = count_markers(declared->samples, J);
    res->nheldout = count_markers(heldout, J);
    int nf3 = 3 * res->nfit, nh3 = 3 * res->nheldout;
    ed_effect fx[ED_FX_COUNT + 1];
    memset(fx, 0, sizeof fx);
    memcpy(fx, fx_in, sizeof(ed_effect) * (size_t)nfx);
    ed_dataset md;
    memset(&md, 0, sizeof md);
    ed_system sys;
    memset(&sys, 0, sizeof sys);
    ed_eval_exact ev;
    memset(&ev, 0, sizeof ev);
    double *Jf[ED_EFFECT_MAXP] = {0}, *Jh[ED_EFFECT_MAXP] = {0}, *tmp = NULL;
    res->r_fit = malloc(sizeof(double) * (size_t)(nf3 + 1));
    res->r_heldout = malloc(sizeof(double) * (size_t)(nh3 + 1));
    res->signature = calloc((size_t)(nf3 + 1), sizeof(double));
    tmp = malloc(sizeof(double) * (size_t)(nf3 + nh3 + 1));
    for (int i = 0; i < ED_EFFECT_MAXP; i++) {
        Jf[i] = malloc(sizeof(double) * (size_t)(nf3 + 1));
        Jh[i] = malloc(sizeof(double) * (size_t)(nh3 + 1));
        if (!Jf[i] || !Jh[i])
            goto oom;
    }
    if (!res->r_fit || !res->r_heldout || !res->signature || !tmp)
        goto oom;

    /* the exact states of the model at the fit */
    if (ed_fx_model_dataset(declared, fx, nfx, &md, err) || ed_system_init(&sys, &md, 1, err) ||
        ed_eval_exact_init(&ev, &sys, 0, err))
        goto out;
    if (ed_eval_exact_run(&ev, k, &res->objective, NULL, err))
        goto out;
    double c[3];
    ed_mesh_centroid(&declared->mesh, c);
    ed_fx_residual(fx, nfx, c, declared->samples, J, ev.x, res->r_fit);
    if (heldout)
        ed_fx_residual(fx, nfx, c, heldout, J, ev.x, res->r_heldout);
    double ss_fit = sumsq(res->r_fit, nf3), ss_ho = sumsq(res->r_heldout, nh3);
    res->rms_fit = sqrt(ss_fit / (nf3 > 0 ? nf3 : 1));
    res->rms_heldout = nh3 > 0 ? sqrt(ss_ho / nh3) : NAN;
    res->noise_declared = noise > 0;
    /* without a declared sigma: the held-out RMS, an upper bound (it also
     * holds whatever the model misses) */
    res->noise = noise > 0 ? noise : nh3 > 0 ? res->rms_heldout : res->rms_fit;
    if (!(res->noise > 0))
        res->noise = 1e-300;
    double s2 = res->noise * res->noise;
    res->chi2_ratio = ss_fit / (s2 * (nf3 > 0 ? nf3 : 1));
    res->neighbour_corr = neighbour_corr(&declared->mesh, declared->samples, J, res->r_fit);
    ed_log(1, "diagnose: %d fitting and %d held-out markers; RMS %.4g / %.4g; noise %.4g (%s)",
           res->nfit, res->nheldout, res->rms_fit, res->rms_heldout, res->noise,
           res->noise_declared ? "declared" : "estimated from the held-out markers");

    /* every effect the model lacks */
    int ncand = 0;
    for (int id = 0; id < ED_FX_COUNT; id++) {
        int have = 0;
        for (int f = 0; f < nfx; f++)
            have |= fx[f].id == id;
        ncand += !have;
    }
    double best = -INFINITY, ex = ss_fit - s2 * nf3; /* the excess over the noise */
    for (int id = 0; id < ED_FX_COUNT; id++) {
        int have = 0;
        for (int f = 0; f < nfx; f++)
            have |= fx[f].id == id;
        if (have)
            continue;
        ed_diag_candidate *cd = &res->cand[res->ncand++];
        cd->id = id;
        cd->np = ed_effect_get_info(id)->np;
        ed_effect *e = &fx[nfx];
        memset(e, 0, sizeof *e);
        e->id = id;
        ed_effect_neutral(id, e->theta);
        if (id == ED_FX_SAG && ed_effect_prepare_sag(e, &md, k, err))
            goto out;
        int square = 0;
        int src =
            ed_fx_sensitivity(declared, fx, nfx + 1, nfx, k, &ev, heldout, Jf, Jh, &square, err);
        ed_effect_free(e);
        if (src)
            goto out;
        double d[ED_EFFECT_MAXP];
        cd->dss_fit = ed_fx_lsq(Jf, cd->np, res->r_fit, nf3, d);
        if (square && d[0] < 0) {
            /* a negative r^2: no physical patch explains it */
            d[0] = 0;
            cd->dss_fit = 0;
        }
        for (int i = 0; i < cd->np; i++)
            cd->theta[i] = square ? sqrt(d[i]) : fx[nfx].theta[i] + d[i];
        for (int l = 0; l < nh3; l++) {
            double s = res->r_heldout[l];
            for (int i = 0; i < cd->np; i++)
                s += Jh[i][l] * d[i];
            tmp[l] = s;
        }
        cd->dss_heldout = ss_ho - sumsq(tmp, nh3);
        cd->stat = cd->dss_fit / s2;
        cd->pvalue = gsl_cdf_chisq_Q(cd->stat > 0 ? cd->stat : 0, cd->np);
        cd->bic_gain = cd->stat - cd->np * log(nf3 > 1 ? nf3 : 2);
        cd->significant = cd->pvalue < alpha / (ncand > 0 ? ncand : 1) && cd->bic_gain > 0 &&
                          (nh3 == 0 || cd->dss_heldout > 0);
        /* how much of the residual beyond the noise it accounts for: a
         * significant effect can still explain a sliver of a residual that
         * something outside the library makes */
        cd->excess_explained = ex > 0 ? cd->dss_fit / ex : 1;
        cd->explains = cd->significant && cd->excess_explained >= explain_min;
        ed_log(1,
               "diagnose: %-10s stat %.4g (p = %.3g), BIC gain %.4g, held-out reduction %.3g, "
               "excess explained %.3g%s",
               ed_effect_get_info(id)->name, cd->stat, cd->pvalue, cd->bic_gain,
               ss_ho > 0 ? cd->dss_heldout / ss_ho : 0, cd->excess_explained,
               cd->explains      ? "  explains"
               : cd->significant ? "  significant (partial)"
                                 : "");
        if (cd->explains && cd->bic_gain > best) {
            best = cd->bic_gain;
            res->chosen = res->ncand - 1;
            for (int l = 0; l < nf3; l++) {
                double s = 0;
                for (int i = 0; i < cd->np; i++)
                    s += Jf[i][l] * d[i];
                res->signature[l] = -s; /* the part of the residual it explains */
            }
        }
    }
    /* "structured": more than noise (a chi-square excess of 4 standard
     * deviations when sigma is declared), and spatially smooth, or so large
     * (RMS above twice the noise) that it is not noise whatever its shape.
     * An unfinished fit leaves a small rough excess, which is not claimed. */
    int excess =
        res->noise_declared ? res->chi2_ratio > 1 + 4 * sqrt(2.0 / (nf3 > 0 ? nf3 : 1)) : 1;
    if (res->chosen >= 0)
        res->decision = ED_DIAG_CHOSEN;
    else if (excess && (res->neighbour_corr > 0.3 || (res->noise_declared && res->chi2_ratio > 4)))
        res->decision = ED_DIAG_UNEXPLAINED;
    else
        res->decision = ED_DIAG_NONE;
    rc = 0;
    goto out;
oom:
    ed_errf(err, "out of memory in the diagnosis");
out:
    for (int i = 0; i < ED_EFFECT_MAXP; i++) {
        free(Jf[i]);
        free(Jh[i]);
    }
    free(tmp);
    if (ev.sys)
        ed_eval_exact_free(&ev);
    if (sys.ds)
        ed_system_free(&sys);
    ed_dataset_free(&md);
    if (rc)
        ed_diag_free(res);
    return rc;
}
