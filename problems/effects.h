/* Physical effects that a dataset may leave undeclared (docs/effects.md).
 *
 * The generator injects them into synthetic markers (generate --effect),
 * and the discrepancy loop adds them back to the model (fit --with-effect,
 * diagnose, loop). An effect has a few parameters theta, in physical units:
 *
 *   gravity     3  body acceleration g (length/s^2): extra force
 *                  density * g * vmass on every vertex
 *   frame       6  markers seen in a frame rotated by the rotation vector
 *                  w (rad) about the mesh centroid c and shifted by t:
 *                  y = c + R(w) (x - c) + t;  theta = (w, t)
 *   compliance  1  the springs are softer than declared by the factor
 *                  theta (stiffness = declared / theta)
 *   patch       1  each declared force is spread over the surface vertices
 *                  within the radius theta (length) of its vertex
 *   mooney      1  the fraction theta of the shear modulus carried by a
 *                  Mooney-Rivlin I2 term (same small-strain shear modulus)
 *   sag         1  the captured rest shape sagged by a body acceleration
 *                  theta (length/s^2) along the sag direction before the
 *                  reference was taken; the model's rest shape is
 *                  X - theta * U, with U the sag per unit acceleration
 *
 * theta = 0 means "no effect" for every effect except compliance, whose
 * neutral value is 1 (ed_effect_neutral). */
#ifndef ED_EFFECTS_H
#define ED_EFFECTS_H

#include "dataset.h"
#include "err.h"

#define ED_EFFECT_MAXP 6

enum ed_effect_id {
    ED_FX_GRAVITY = 0,
    ED_FX_FRAME,
    ED_FX_COMPLIANCE,
    ED_FX_PATCH,
    ED_FX_MOONEY,
    ED_FX_SAG,
    ED_FX_COUNT
};

typedef struct {
    const char *name;
    int np;                                  /* parameters */
    const char *param_names[ED_EFFECT_MAXP]; /* for JSON and tables */
    const char *units;                       /* of the VALUE on the command line */
    const char *summary;                     /* one line for --help */
} ed_effect_info;

/* One effect with its parameters. For sag, U (3*nv, owned; NULL until
 * ed_effect_prepare_sag) is the sag displacement per unit acceleration
 * at the captured shape. */
typedef struct {
    int id;
    double theta[ED_EFFECT_MAXP];
    double *sag_U;
    double fd_scale[ED_EFFECT_MAXP]; /* difference-step scales (effect_model.c; 0: not yet) */
} ed_effect;

const ed_effect_info *ed_effect_get_info(int id);
/* The id of an effect name, or -1. */
int ed_effect_find(const char *name);
/* The parameters of "no effect" (theta[] filled). */
void ed_effect_neutral(int id, double *theta);

/* generate: the injected parameters for VALUE (NaN: the effect's default;
 * directions, axes and shifts are drawn from the seed). */
int ed_effect_inject_theta(int id, const ed_dataset *ds, double value, unsigned long seed,
                           double *theta, ed_err *err);

/* A deep copy of a dataset (mesh with its derived arrays, samples, k0). */
int ed_dataset_clone(const ed_dataset *src, ed_dataset *dst, ed_err *err);

/* The model with the effects: *out = declared with the model-side effects
 * (all but frame) applied; out is a new deep copy (ed_dataset_free it).
 * Markers are copied unchanged. Sag needs sag_U set. */
int ed_effects_apply(const ed_dataset *declared, const ed_effect *fx, int nfx, ed_dataset *out,
                     ed_err *err);

/* The observation side (frame): maps n points (3*n, in place) from the
 * simulation frame to the frame the markers are seen in. centroid is the
 * mesh centroid (ed_mesh_centroid). */
void ed_effects_observe(const ed_effect *fx, int nfx, const double *centroid, double *pts, int n);
/* Its inverse: maps n observed points back to the simulation frame. */
void ed_effects_unobserve(const ed_effect *fx, int nfx, const double *centroid, double *pts, int n);
void ed_mesh_centroid(const ed_mesh *m, double *c);

/* The unit sag field U at the dataset's shape for the parameters k: the
 * linear displacement under a unit body acceleration along the sag
 * direction (the declared gravity's if any, else -z), held by the springs
 * of sample 0. Sets fx->sag_U. */
int ed_effect_prepare_sag(ed_effect *fx, const ed_dataset *declared, const double *k, ed_err *err);
/* The same, made exact at theta0 > 0: U = (X - X_r) / theta0 with X_r
 * the rest shape whose exact sag at theta0 (ed_effect_sag_capture) is the
 * dataset's shape, found by fixed-point iterations from the linear guess.
 * The model's rest shape X - theta U is then exact at theta0 and first
 * order around it. theta0 <= 0: the linear field. */
int ed_effect_prepare_sag_secant(ed_effect *fx, const ed_dataset *declared, const double *k,
                                 double theta0, ed_err *err);
/* The sag direction (unit). */
void ed_sag_direction(const ed_dataset *ds, double *d);

void ed_effect_free(ed_effect *fx);

/* generate --effect sag: the captured shape, the exact equilibrium of the
 * rest shape under theta * density along the sag direction with the springs
 * of sample 0 (at k_true); replaces ds->mesh.X and re-prepares the mesh. */
int ed_effect_sag_capture(ed_dataset *ds, const double *k_true, double theta, ed_err *err);

/* Checks a command-line VALUE for the effect (NaN, the default, passes),
 * without a dataset: the ranges of docs/effects.md. */
int ed_effect_check_value(int id, double value, ed_err *err);
/* The VALUE that theta corresponds to (gravity: |g|; frame: |w| in
 * degrees; the others: theta[0]). */
double ed_effect_value(int id, const double *theta);

/* Outside the library (generate only; docs/effects.md): "layers", a
 * striped stiffness k_true (1 + A sin(2 pi c.d / w)) that neither k nor any
 * library effect can represent. A in [0, 1) (NaN: the default 0.5 passes). */
#define ED_LAYERS_DEFAULT 0.5
int ed_layers_check_value(double amplitude, ed_err *err);
/* k_out (nt) for the tets' centroids; the seeded direction (dir[3]) and
 * the wavelength w (four mean surface edges) are returned for truth/. */
void ed_layers_stiffness(const ed_mesh *m, const double *k_true, double amplitude,
                         unsigned long seed, double *k_out, double *dir, double *wavelength);

/* Length of the diagonal of the vertices' bounding box. */
double ed_mesh_bbox_diagonal(const ed_mesh *m);
/* Mean edge length of the boundary triangles (prepared mesh). */
double ed_mesh_mean_surface_edge(const ed_mesh *m);

#endif
