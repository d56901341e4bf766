/* A dataset (docs/formats.md): problem.json, mesh.node/.ele, samples/NNN.txt.
 * truth/ is read only by ed_dataset_read_truth, for scoring. */
#ifndef ED_DATASET_H
#define ED_DATASET_H

#include "err.h"
#include "material.h"
#include "mesh.h"

typedef struct {
    int nforce;
    int *force_v;  /* vertex per force */
    double *force; /* 3*nforce */
    int nspring;
    int *spring_v;
    double *anchor;    /* 3*nspring */
    double *stiffness; /* nspring */
    int nmarker;
    int *marker_v;
    double *marker; /* observed positions, 3*nmarker */
    int index_base; /* vertex numbering of the file (mesh.node's first index) */
} ed_sample;

typedef struct {
    double tau1, tau2, tau3; /* eqs. 15-17 */
} ed_reg;

typedef struct {
    char dir[4096];
    char name[64];
    ed_mesh mesh;
    ed_material mat;
    int nsamples;
    ed_sample *samples;
    double gravity[3]; /* acceleration */
    double density;    /* mass per rest volume; body force = density*g*vmass */
    double kmin, kmax; /* R2 range, also SQP bounds */
    double *k0;        /* initial k, nt */
    ed_reg reg;
    double noise; /* declared marker noise sigma, or -1 when unknown */
    char units_length[32], units_stiffness[32];
} ed_dataset;

int ed_dataset_load(const char *dir, ed_dataset *ds, ed_err *err);
void ed_dataset_free(ed_dataset *ds);

/* Writes problem.json, mesh.node/.ele and samples/ (all atomically).
 * k0 must be set. */
int ed_dataset_write(const char *dir, const ed_dataset *ds, ed_err *err);

int ed_sample_read(const char *path, const ed_mesh *m, ed_sample *s, ed_err *err);
int ed_sample_write(const char *path, const ed_sample *s, ed_err *err);
void ed_sample_free(ed_sample *s);
/* A deep copy of src into dst; -1 (dst zeroed) when out of memory. */
int ed_sample_copy(ed_sample *dst, const ed_sample *src);

/* Reads one value per tet ("k.txt": one number a line, '#' comments). */
int ed_read_k(const char *path, int nt, double *k, ed_err *err);
/* The same for a file of unknown length: a malloc'd array, its count in *n. */
double *ed_read_k_any(const char *path, int *n, ed_err *err);
int ed_write_k(const char *path, int nt, const double *k, ed_err *err);

/* Keeps only the samples j with j % size == rank (samples across MPI
 * ranks; the split is deterministic). Returns the count kept. */
int ed_dataset_keep_samples(ed_dataset *ds, int rank, int size);

/* Reads DIR/truth/k.txt; returns 1 if absent (k untouched), 0 if read, -1 on error. */
int ed_dataset_read_truth(const ed_dataset *ds, double *k_true, ed_err *err);

#endif
