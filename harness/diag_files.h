/* The inputs and outputs of a diagnosis (docs/effects.md): a run folder's
 * model.json and k.txt in, diagnose.json, residual.vtk and the residual
 * against the chosen effect's signature (diagnose.png with its .gp and
 * .dat) out. */
#ifndef ED_DIAG_FILES_H
#define ED_DIAG_FILES_H

#include "dataset.h"
#include "diagnose.h"
#include "effects.h"

typedef struct {
    ed_dataset ds;      /* fitting markers only */
    ed_sample *heldout; /* per sample */
    ed_effect fx[ED_FX_COUNT];
    int nfx;
    double *k;
    double heldout_fraction;
    unsigned long split_seed;
    double k_rel_err; /* from summary.json, NaN if absent */
} ed_run_model;

int ed_run_model_load(const char *run, ed_run_model *m, ed_err *err);
void ed_run_model_free(ed_run_model *m);

/* Writes RUN/diagnose.json (atomically), residual.vtk and the figure; the
 * figure is skipped with a warning when gnuplot is missing. */
int ed_diag_write(const char *run, const ed_run_model *m, const ed_diag_result *r, ed_err *err);
/* Loads RUN, diagnoses it (sigma: noise if > 0, else problem.json's if
 * declared, else estimated) and writes the files (harness/cmd_diagnose.c). */
int ed_diagnose_run(const char *run, double alpha, double explain_min, double noise,
                    ed_diag_result *res, ed_run_model *m, ed_err *err);

/* The JSON text of a diagnosis (malloc'd). */
char *ed_diag_json(const ed_run_model *m, const ed_diag_result *r);

#endif
