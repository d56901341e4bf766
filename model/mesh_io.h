/* Mesh and image file formats. Every reader reports malformed input as
 * one line "file:line: problem" in err and returns -1, leaving its
 * outputs zeroed. Writers write to a temporary file and rename it. */
#ifndef ED_MESH_IO_H
#define ED_MESH_IO_H

#include "err.h"
#include "mesh.h"

/* Triangle surface (OFF). */
typedef struct {
    int nv, nf;
    double *X; /* 3*nv */
    int *tri;  /* 3*nf */
} ed_surface;

void ed_surface_free(ed_surface *s);

/* 3D scalar image (INRIMAGE-4, float or double voxels, little or big endian). */
typedef struct {
    int nx, ny, nz;
    double vx, vy, vz; /* voxel size */
    float *data;       /* nx*ny*nz, x fastest */
} ed_image;

void ed_image_free(ed_image *im);

int ed_read_off(const char *path, ed_surface *s, ed_err *err);
int ed_read_inr(const char *path, ed_image *im, ed_err *err);

/* TetGen .node/.ele (1- or 0-based, attributes and markers ignored).
 * Fills m->nv, m->nt, m->X, m->tet only; call ed_mesh_prepare after. */
int ed_read_tetgen(const char *node_path, const char *ele_path, ed_mesh *m, ed_err *err);
int ed_write_tetgen(const char *node_path, const char *ele_path, const ed_mesh *m, ed_err *err);
/* The line of a TetGen file (.node or .ele) that defines entry idx, as
 * numbered in the file; 0 when the file cannot be read or has no such entry. */
int ed_tetgen_line_of(const char *path, long idx);

/* MEDIT .mesh (Vertices and Tetrahedra sections). */
int ed_read_medit(const char *path, ed_mesh *m, ed_err *err);

/* Legacy VTK unstructured grid with named fields. */
typedef struct {
    const char *name;
    int ncomp;          /* 1 or 3 */
    const double *data; /* ncomp*n values */
} ed_vtk_field;

int ed_write_vtk(const char *path, const ed_mesh *m, const double *x /* 3*nv or NULL for rest */,
                 const ed_vtk_field *cell_fields, int ncell, const ed_vtk_field *point_fields,
                 int npoint, ed_err *err);

#endif
