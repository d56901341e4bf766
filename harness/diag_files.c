#include "diag_files.h"

#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "atomic_file.h"
#include "gnuplot_run.h"
#include "log.h"
#include "marker_split.h"
#include "mesh_io.h"
#include "run_files.h"

int ed_run_model_load(const char *run, ed_run_model *m, ed_err *err)
{
    memset(m, 0, sizeof *m);
    m->k_rel_err = NAN;
    char path[4200];
    snprintf(path, sizeof path, "%s/model.json", run);
    json_t *root;
    int lr = ed_json_load_object(path, &root, err);
    if (lr <= 0)
        return lr < 0 ? -1
                      : ed_errf(err, "%s: no such file (is %s a fit's run folder?)", path, run);
    int rc = -1;
    const char *dir = json_string_value(json_object_get(root, "dataset"));
    json_t *fxa = json_object_get(root, "effects");
    if (!dir || !json_is_array(fxa)) {
        ed_errf(err, "%s:1: 'dataset' (string) and 'effects' (array) are required", path);
        goto out;
    }
    m->heldout_fraction = json_number_value(json_object_get(root, "heldout_fraction"));
    m->split_seed = (unsigned long)json_integer_value(json_object_get(root, "split_seed"));
    if ((int)json_array_size(fxa) > ED_FX_COUNT) {
        ed_errf(err, "%s:1: too many effects", path);
        goto out;
    }
    for (size_t f = 0; f < json_array_size(fxa); f++) {
        json_t *e = json_array_get(fxa, f), *th = json_object_get(e, "theta");
        const char *name = json_string_value(json_object_get(e, "name"));
        int id = name ? ed_effect_find(name) : -1;
        if (id < 0 || !json_is_array(th) ||
            (int)json_array_size(th) != ed_effect_get_info(id)->np) {
            ed_errf(err, "%s:1: effect %zu: unknown name or wrong parameter count", path, f);
            goto out;
        }
        m->fx[m->nfx].id = id;
        for (size_t i = 0; i < json_array_size(th); i++)
            m->fx[m->nfx].theta[i] = json_number_value(json_array_get(th, i));
        m->nfx++;
    }
    if (ed_dataset_load(dir, &m->ds, err))
        goto out;
    m->k = malloc(sizeof(double) * (size_t)m->ds.mesh.nt);
    snprintf(path, sizeof path, "%s/k.txt", run);
    if (!m->k || ed_read_k(path, m->ds.mesh.nt, m->k, err))
        goto out;
    if (ed_marker_split(&m->ds, m->heldout_fraction, m->split_seed, &m->heldout, err))
        goto out;
    for (int f = 0; f < m->nfx; f++)
        if (m->fx[f].id == ED_FX_SAG &&
            ed_effect_prepare_sag_secant(&m->fx[f], &m->ds, m->k, m->fx[f].theta[0], err))
            goto out;
    json_t *sum;
    snprintf(path, sizeof path, "%s/summary.json", run);
    ed_err e2;
    if (ed_json_load_object(path, &sum, &e2) > 0) {
        json_t *v = json_object_get(sum, "k_rel_err_final");
        if (json_is_number(v))
            m->k_rel_err = json_number_value(v);
        json_decref(sum);
    }
    rc = 0;
out:
    json_decref(root);
    if (rc)
        ed_run_model_free(m);
    return rc;
}

void ed_run_model_free(ed_run_model *m)
{
    ed_marker_split_free(m->heldout, m->ds.nsamples);
    for (int f = 0; f < m->nfx; f++)
        ed_effect_free(&m->fx[f]);
    free(m->k);
    ed_dataset_free(&m->ds);
    memset(m, 0, sizeof *m);
}

static json_t *theta_json(int id, const double *th)
{
    json_t *a = json_array();
    for (int i = 0; i < ed_effect_get_info(id)->np; i++)
        json_array_append_new(a, ed_json_num(th[i]));
    return a;
}

static json_t *diag_object(const ed_run_model *m, const ed_diag_result *r)
{
    json_t *root = json_object();
    json_object_set_new(root, "decision", json_string(ed_diag_decision_text(r)));
    json_object_set_new(root, "chosen",
                        r->chosen >= 0
                            ? json_string(ed_effect_get_info(r->cand[r->chosen].id)->name)
                            : json_null());
    json_t *in = json_array();
    for (int f = 0; f < m->nfx; f++) {
        json_t *e = json_object();
        json_object_set_new(e, "name", json_string(ed_effect_get_info(m->fx[f].id)->name));
        json_object_set_new(e, "theta", theta_json(m->fx[f].id, m->fx[f].theta));
        json_array_append_new(in, e);
    }
    json_object_set_new(root, "model_effects", in);
    json_object_set_new(root, "markers_fit", json_integer(r->nfit));
    json_object_set_new(root, "markers_heldout", json_integer(r->nheldout));
    json_object_set_new(root, "rms_fit", ed_json_num(r->rms_fit));
    json_object_set_new(root, "rms_heldout", ed_json_num(r->rms_heldout));
    json_object_set_new(root, "noise", ed_json_num(r->noise));
    json_object_set_new(
        root, "noise_source",
        json_string(r->noise_declared ? "declared" : "estimated from the held-out RMS"));
    json_object_set_new(root, "chi2_ratio", ed_json_num(r->chi2_ratio));
    json_object_set_new(root, "neighbour_correlation", ed_json_num(r->neighbour_corr));
    json_object_set_new(root, "objective", ed_json_num(r->objective));
    json_object_set_new(root, "alpha", ed_json_num(r->alpha));
    json_object_set_new(root, "explain_min", ed_json_num(r->explain_min));
    json_object_set_new(root, "heldout_fraction", ed_json_num(m->heldout_fraction));
    json_object_set_new(root, "split_seed", json_integer((json_int_t)m->split_seed));
    /* candidates, best BIC gain first */
    int order[ED_FX_COUNT];
    for (int i = 0; i < r->ncand; i++)
        order[i] = i;
    for (int i = 1; i < r->ncand; i++)
        for (int j = i; j > 0 && r->cand[order[j]].bic_gain > r->cand[order[j - 1]].bic_gain; j--) {
            int t = order[j];
            order[j] = order[j - 1];
            order[j - 1] = t;
        }
    json_t *ca = json_array();
    for (int i = 0; i < r->ncand; i++) {
        const ed_diag_candidate *c = &r->cand[order[i]];
        json_t *e = json_object();
        json_object_set_new(e, "effect", json_string(ed_effect_get_info(c->id)->name));
        json_object_set_new(e, "params", json_integer(c->np));
        json_object_set_new(e, "theta", theta_json(c->id, c->theta));
        json_object_set_new(e, "statistic", ed_json_num(c->stat));
        json_object_set_new(e, "p_value", ed_json_num(c->pvalue));
        json_object_set_new(e, "bic_gain", ed_json_num(c->bic_gain));
        json_object_set_new(e, "explained_fit",
                            ed_json_num(c->dss_fit / (r->rms_fit * r->rms_fit * 3 * r->nfit)));
        json_object_set_new(
            e, "explained_heldout",
            r->nheldout
                ? ed_json_num(c->dss_heldout / (r->rms_heldout * r->rms_heldout * 3 * r->nheldout))
                : json_null());
        json_object_set_new(e, "excess_explained", ed_json_num(c->excess_explained));
        json_object_set_new(e, "significant", json_boolean(c->significant));
        json_object_set_new(e, "explains", json_boolean(c->explains));
        json_array_append_new(ca, e);
    }
    json_object_set_new(root, "candidates", ca);
    return root;
}

char *ed_diag_json(const ed_run_model *m, const ed_diag_result *r)
{
    json_t *o = diag_object(m, r);
    char *s = json_dumps(o, JSON_INDENT(2) | JSON_REAL_PRECISION(10));
    json_decref(o);
    return s;
}

int ed_diag_write(const char *run, const ed_run_model *m, const ed_diag_result *r, ed_err *err)
{
    char path[4200];
    snprintf(path, sizeof path, "%s/diagnose.json", run);
    ed_atomic_file af;
    char *txt = ed_diag_json(m, r);
    if (!txt)
        return ed_errf(err, "out of memory writing %s", path);
    if (ed_atomic_open(&af, path, err)) {
        free(txt);
        return -1;
    }
    fprintf(af.f, "%s\n", txt);
    free(txt);
    if (ed_atomic_commit(&af, err))
        return -1;

    /* residual field: one vector field per sample on the mesh vertices
     * (zero away from markers), and which markers were held out */
    const ed_mesh *mesh = &m->ds.mesh;
    int J = m->ds.nsamples, nv = mesh->nv, nf = J < 8 ? J : 8;
    double *fields = calloc((size_t)nv * 3 * (size_t)(nf + 1) + (size_t)nv, sizeof(double));
    if (!fields)
        return ed_errf(err, "out of memory writing the residual field");
    double *ho = fields + (size_t)nv * 3 * (size_t)(nf + 1);
    ed_vtk_field pf[10];
    char names[9][32];
    int of = 0, oh = 0;
    for (int j = 0; j < J; j++) {
        double *f = fields + (size_t)nv * 3 * (size_t)(j < nf ? j : nf);
        for (int q = 0; q < m->ds.samples[j].nmarker; q++, of++)
            if (j < nf)
                memcpy(f + 3 * m->ds.samples[j].marker_v[q], r->r_fit + 3 * of, 3 * sizeof(double));
        for (int q = 0; q < m->heldout[j].nmarker; q++, oh++) {
            int v = m->heldout[j].marker_v[q];
            if (j < nf)
                memcpy(f + 3 * v, r->r_heldout + 3 * oh, 3 * sizeof(double));
            ho[v] = 1;
        }
    }
    for (int j = 0; j < nf; j++) {
        snprintf(names[j], sizeof names[j], "residual_%03d", j);
        pf[j] = (ed_vtk_field){names[j], 3, fields + (size_t)nv * 3 * (size_t)j};
    }
    pf[nf] = (ed_vtk_field){"heldout", 1, ho};
    snprintf(path, sizeof path, "%s/residual.vtk", run);
    int rc = ed_write_vtk(path, mesh, NULL, NULL, 0, pf, nf + 1, err);
    free(fields);
    if (rc)
        return -1;

    /* residual against the chosen effect's predicted signature */
    if (r->chosen < 0)
        return 0;
    snprintf(path, sizeof path, "%s/diagnose.dat", run);
    FILE *f = fopen(path, "w");
    if (!f)
        return ed_errf(err, "%s: cannot write", path);
    fprintf(f, "# predicted_signature residual (fitting markers, every coordinate)\n");
    for (int l = 0; l < 3 * r->nfit; l++)
        fprintf(f, "%.9g %.9g\n", r->signature[l], r->r_fit[l]);
    fclose(f);
    snprintf(path, sizeof path, "%s/diagnose.gp", run);
    f = fopen(path, "w");
    if (!f)
        return ed_errf(err, "%s: cannot write", path);
    const char *name = ed_effect_get_info(r->cand[r->chosen].id)->name;
    fprintf(f,
            "set terminal pngcairo size 800,700\nset output 'diagnose.png'\n"
            "set title 'residual against the predicted %s signature'\n"
            "set xlabel 'predicted by %s (linearised fit)'\nset ylabel 'residual S x - y'\n"
            "set key top left\nset grid\n"
            "plot 'diagnose.dat' using 1:2 with dots lc rgb '#0072B2' title 'marker coordinates', "
            "x with lines lc rgb '#D55E00' title 'y = x'\n",
            name, name);
    fclose(f);
    if (ed_gnuplot_script(run, "diagnose.gp") != 0)
        ed_log(1, "diagnose: gnuplot did not draw %s/diagnose.png (the .gp and .dat are there)",
               run);
    return 0;
}
