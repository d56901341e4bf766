/* Synthetic problem generators (teddy, skull, cube). A generator builds the
 * mesh, the material, the ground-truth k and each sample's declared forces,
 * springs and marker vertices. Marker positions are filled afterwards by an
 * exact forward solve at the truth (harness/cmd_generate.c). */
#ifndef ED_PROBLEMS_H
#define ED_PROBLEMS_H

#include "dataset.h"
#include "err.h"

typedef struct {
    int samples;           /* 0: the problem's default */
    unsigned long seed;    /* deterministic output for a given seed */
    int tets;              /* approximate target tet count, 0: default */
    int res;               /* cube cells per side, 0: default */
    int markers;           /* 0: all surface vertices */
    int verbose;           /* progress to stderr */
    const char *cache_dir; /* where extracted/generated meshes are cached (may be NULL) */
} ed_gen_opts;

/* Each fills ds (mesh prepared, material finished, samples with forces,
 * springs and marker_v, marker positions zero; gravity, density, kmin,
 * kmax, k0, reg, noise = -1, name, units) and *k_true (nt values, malloc'd).
 * *info receives a short malloc'd JSON object text describing what was
 * built (mesh quality, inclusion geometry, ...), for truth/. */
int ed_problem_teddy(const ed_gen_opts *o, ed_dataset *ds, double **k_true, char **info,
                     ed_err *err);
int ed_problem_skull(const ed_gen_opts *o, ed_dataset *ds, double **k_true, char **info,
                     ed_err *err);
int ed_problem_cube(const ed_gen_opts *o, ed_dataset *ds, double **k_true, char **info,
                    ed_err *err);

#endif
