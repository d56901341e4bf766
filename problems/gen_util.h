/* Shared pieces of the problem generators (problems/problem_*.c): the mesh
 * cache and archive extraction, the Kuhn lattice, surface normals, marker
 * subsets, springs and local contact loads. Internal to problems/. */
#ifndef ED_GEN_UTIL_H
#define ED_GEN_UTIL_H

#include <stddef.h>

#include "dataset.h"
#include "err.h"
#include "mesh.h"
#include "rng.h"

/* RNG substreams, so that e.g. the marker subset does not change when the
 * number of samples does. */
enum { ED_STREAM_MARKERS = 1, ED_STREAM_CONTACTS = 2, ED_STREAM_OTHER = 3 };

/* ---- cache -------------------------------------------------------------- */
typedef struct {
    char dir[4096];
    int temp; /* 1: a mkdtemp folder, removed (flat) by ed_gen_cache_close */
} ed_gen_cache;

/* Uses dir (created with its parents if missing), or a fresh mkdtemp folder
 * under $TMPDIR (or /tmp) when dir is NULL or empty. */
int ed_gen_cache_open(const char *dir, ed_gen_cache *c, ed_err *err);
void ed_gen_cache_close(ed_gen_cache *c);

/* The CGAL demo archive: $EDBENCH_CGAL_DATA if set, else the compiled-in path. */
const char *ed_gen_archive(void);

/* Extracts member (e.g. "data/meshes/bear.off") from the archive into
 * CACHE/basename(member), unless that file already exists. The extraction
 * runs tar through posix_spawnp (no shell) into a private temporary folder
 * and renames the file into place, so concurrent runs never see a partial
 * file. path receives the cached file's path. */
int ed_gen_extract(const ed_gen_cache *c, const char *member, char *path, size_t pathsz,
                   ed_err *err);

int ed_gen_file_exists(const char *path);

/* ---- meshes ------------------------------------------------------------- */
/* Kuhn (Freudenthal) lattice: every cell (i,j,k) of an n[0] x n[1] x n[2]
 * grid with mask[i + n0*(j + n1*k)] != 0 (mask NULL: all cells) is split into
 * six positively oriented tets along its main diagonal (0,0,0)-(1,1,1),
 * one per axis order; all cells are split alike, so faces conform. Cell
 * (i,j,k) spans origin + h*(i..i+1, j..j+1, k..k+1). Only corners of used
 * cells become vertices, numbered in lexicographic (k, j, i) order. Tets are
 * in cell order, six per cell. tet_cell (may be NULL) receives the cell
 * index of each tet (malloc'd). Fills nv, nt, X, tet only. */
int ed_gen_lattice(const int n[3], const double origin[3], const double h[3],
                   const unsigned char *mask, ed_mesh *m, int **tet_cell, ed_err *err);

/* Mean length over the six edges of all tets (each edge counted once per tet). */
double ed_gen_mean_edge(const ed_mesh *m);

/* Axis-aligned bounds of the vertices. */
void ed_gen_bounds(const ed_mesh *m, double lo[3], double hi[3]);

/* Area-weighted outward unit normals at the surface vertices (3*nv,
 * zero elsewhere), from m->surf_tri. */
int ed_gen_vertex_normals(const ed_mesh *m, double **nrm, ed_err *err);

/* Marker vertices: all surface vertices when want <= 0 or want >= nsurf,
 * else a random subset of that size, ascending. */
int ed_gen_markers(const ed_mesh *m, int want, ed_rng *rng, int **mv, int *n, ed_err *err);

/* Picks n distinct vertices from cand[0..ncand) spread apart by best-candidate
 * sampling: each pick is the one of `tries` random candidates farthest from
 * the picks so far. Needs n <= ncand. */
void ed_gen_pick_spread(const ed_mesh *m, const int *cand, int ncand, int n, int tries, ed_rng *rng,
                        int *out);

/* ---- samples ------------------------------------------------------------ */
/* Copies the marker vertices into s (observed positions zeroed). */
int ed_gen_sample_markers(ed_sample *s, const int *mv, int n, ed_err *err);

/* Springs at vertices v[0..n), anchored at their rest positions. */
int ed_gen_sample_springs(ed_sample *s, const ed_mesh *m, const int *v, int n, double stiffness,
                          ed_err *err);

/* A local contact load at surface vertex v: the npatch surface vertices
 * nearest v whose normals face the same way (n_i . n_v > 0) share `total`
 * with Gaussian weights exp(-d^2 / (2 sigma^2)), sigma = half the patch
 * radius; all forces point along the inward patch normal (minus the
 * weighted mean of the outward normals), so the forces sum to exactly
 * total * dir. dir (may be NULL) receives the unit direction; *radius (may
 * be NULL) the patch radius. Appends to s's forces. */
int ed_gen_sample_contact(ed_sample *s, const ed_mesh *m, const double *nrm, int v, int npatch,
                          double total, double dir[3], double *radius, ed_err *err);

/* Frees what the generators put into ds, for their error paths. */
void ed_gen_dataset_clear(ed_dataset *ds);

/* ---- text --------------------------------------------------------------- */
/* A growing string for the info JSON. */
typedef struct {
    char *s;
    size_t len, cap;
    int oom;
} ed_gen_buf;

void ed_gen_printf(ed_gen_buf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* Hands over the string (or NULL after an allocation failure, reported in err). */
char *ed_gen_buf_take(ed_gen_buf *b, ed_err *err);

#endif
