/* Tetrahedral mesh with its rest geometry and adjacency. */
#ifndef ED_MESH_H
#define ED_MESH_H

#include "err.h"

typedef struct {
    int nv;         /* vertices */
    int nt;         /* tetrahedra */
    double *X;      /* rest positions, 3*nv */
    int *tet;       /* 4*nt vertex indices (0-based), positively oriented */
    int index_base; /* first index used by the source file (0 or 1); sample files use it too */

    /* Derived by ed_mesh_prepare(). */
    double *vol;   /* rest volume per tet, nt */
    double *Bm;    /* inverse rest edge matrix Dm^-1 per tet, 9*nt, row-major */
    double *vmass; /* lumped volume per vertex (sum of vol/4), nv */
    int npairs;    /* face-adjacent tet pairs (for R3, eq. 17) */
    int *pairs;    /* 2*npairs */
    int nsurf;     /* surface vertices, ascending */
    int *surf;
    int nsurf_tri; /* boundary triangles, outward oriented */
    int *surf_tri; /* 3*nsurf_tri */
} ed_mesh;

/* Computes the derived arrays. Tets with negative volume are flipped
 * (counted in *nflipped if non-NULL); a tet whose volume is not above
 * 1e-14 times the mean is degenerate and reported as an error naming
 * its index (src names the source file in the message). */
int ed_mesh_prepare(ed_mesh *m, const char *src, int *nflipped, ed_err *err);

void ed_mesh_free(ed_mesh *m);

/* Mesh quality: minimum dihedral angle (degrees) and maximum
 * radius-edge ratio over all tets. */
void ed_mesh_quality(const ed_mesh *m, double *min_dihedral_deg, double *max_radius_edge);

/* Signed volume of tet t for positions x (3*nv). */
double ed_tet_signed_volume(const double *x, const int *tv);
/* The median of |v[0..n)| (0 if n is 0 or memory runs out): given the tet
 * volumes, the scale for "degenerate", which one misplaced vertex cannot
 * move as it moves the mean. */
double ed_median_abs(const double *v, size_t n);

#endif
