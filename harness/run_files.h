/* The run folder (docs/formats.md): meta.json, iterations.csv (row by row),
 * summary.json, k.txt and k.vtk. */
#ifndef ED_RUN_FILES_H
#define ED_RUN_FILES_H

#include <jansson.h>
#include <stdio.h>

#include "dataset.h"
#include "effects.h"
#include "err.h"
#include "fit.h"

typedef struct {
    FILE *csv;
    char dir[4096];
    char aside[4200]; /* the replaced run, until this one has a row */
    int created;      /* dir was made by this run (else: an empty folder given) */
    int rows;
} ed_run_files;

/* Creates DIR (refusing a non-empty one unless replace) and opens
 * iterations.csv with its header. A run that DIR held is moved aside
 * and deleted only once the new run has written its first row. */
int ed_run_open(ed_run_files *rf, const char *dir, int replace, ed_err *err);
/* Writes and flushes one row (NaN/Inf fields are written empty). */
int ed_run_row(ed_run_files *rf, const ed_fit_row *row);
/* Closes iterations.csv. A run that failed (failed != 0) before its first
 * row is removed, and the run it replaced, if any, is put back. Safe to
 * call twice. */
void ed_run_close(ed_run_files *rf, int failed);

/* meta.json: command line, composition, options, build and machine. */
int ed_run_write_meta(const char *dir, int argc, char **argv, const char *method,
                      const ed_fit_opts *o, const ed_dataset *ds, const char *extra_json,
                      ed_err *err);
int ed_run_write_summary(const char *dir, const char *method, const ed_fit_result *r,
                         const ed_dataset *ds, ed_err *err);
/* k.txt and k.vtk (cell data k, and k_true when given). */
int ed_run_write_k(const char *dir, const ed_dataset *ds, const double *k, const double *k_true,
                   ed_err *err);

/* model.json: the dataset (absolute path), the held-out split and the
 * effects in the model with their parameters (read by diagnose and loop). */
int ed_run_write_model(const char *dir, const ed_dataset *ds, double heldout,
                       unsigned long split_seed, const ed_effect *fx, int nfx, ed_err *err);

/* A run's label: its method (summary.json's, else meta.json's) followed by
 * "+PART" for each part that meta.json's composition has other than the
 * method's own (e.g. "type1-exact+lbfgs"). Either object may be NULL.
 * Returns 0, or -1 with out empty when neither names a method. */
int ed_run_label(const json_t *summary, const json_t *meta, char *out, size_t n);

/* A JSON number, or null for NaN and infinities. */
json_t *ed_json_num(double v);
/* Loads path as a JSON object: 1 with *out set, 0 if the file is absent,
 * -1 if it is malformed (err: file:line: problem). */
int ed_json_load_object(const char *path, json_t **out, ed_err *err);

/* Facts about the build and machine, as a JSON object text (malloc'd). */
/* The source tree's commit now, else the configure-time one (a rebuilt
 * binary of a tree configured earlier would report a stale commit). */
const char *ed_git_commit(void);
char *ed_build_info_json(void);

#endif
