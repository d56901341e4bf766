/* Legacy ASCII VTK unstructured grid writer. */
#include "atomic_file.h"
#include "mesh_io.h"

#include <ctype.h>
#include <string.h>

static int check_fields(const char *path, const ed_vtk_field *f, int n, const char *kind,
                        ed_err *err)
{
    if (n < 0 || (n > 0 && !f))
        return ed_errf(err, "%s: bad %s field list", path, kind);
    for (int i = 0; i < n; i++) {
        if (!f[i].name || !f[i].name[0])
            return ed_errf(err, "%s: %s field %d has no name", path, kind, i);
        if (f[i].ncomp != 1 && f[i].ncomp != 3)
            return ed_errf(err, "%s: %s field '%s' has %d components (need 1 or 3)", path, kind,
                           f[i].name, f[i].ncomp);
        if (!f[i].data)
            return ed_errf(err, "%s: %s field '%s' has no data", path, kind, f[i].name);
    }
    return 0;
}

/* Field names may not contain whitespace in the legacy format. */
static void put_name(FILE *out, const char *name)
{
    for (const char *c = name; *c; c++)
        fputc(isspace((unsigned char)*c) || !isprint((unsigned char)*c) ? '_' : *c, out);
}

static void put_fields(FILE *out, const ed_vtk_field *f, int nf, size_t n)
{
    for (int i = 0; i < nf; i++) {
        if (f[i].ncomp == 1) {
            fputs("SCALARS ", out);
            put_name(out, f[i].name);
            fputs(" double 1\nLOOKUP_TABLE default\n", out);
            for (size_t j = 0; j < n; j++)
                fprintf(out, "%.17g\n", f[i].data[j]);
        } else {
            fputs("VECTORS ", out);
            put_name(out, f[i].name);
            fputs(" double\n", out);
            for (size_t j = 0; j < n; j++)
                fprintf(out, "%.17g %.17g %.17g\n", f[i].data[3 * j], f[i].data[3 * j + 1],
                        f[i].data[3 * j + 2]);
        }
    }
}

int ed_write_vtk(const char *path, const ed_mesh *m, const double *x,
                 const ed_vtk_field *cell_fields, int ncell, const ed_vtk_field *point_fields,
                 int npoint, ed_err *err)
{
    if (!x)
        x = m->X;
    if (m->nv < 1 || !x || m->nt < 0 || (m->nt > 0 && !m->tet))
        return ed_errf(err, "%s: cannot write an empty mesh", path);
    if (check_fields(path, cell_fields, ncell, "cell", err) != 0 ||
        check_fields(path, point_fields, npoint, "point", err) != 0)
        return -1;
    size_t nv = (size_t)m->nv, nt = (size_t)m->nt;
    ed_atomic_file af;
    if (ed_atomic_open(&af, path, err) != 0)
        return -1;
    FILE *out = af.f;
    fputs("# vtk DataFile Version 3.0\nedbench tetrahedral mesh\nASCII\n"
          "DATASET UNSTRUCTURED_GRID\n",
          out);
    fprintf(out, "POINTS %zu double\n", nv);
    for (size_t i = 0; i < nv; i++)
        fprintf(out, "%.17g %.17g %.17g\n", x[3 * i], x[3 * i + 1], x[3 * i + 2]);
    fprintf(out, "CELLS %zu %zu\n", nt, 5 * nt);
    for (size_t t = 0; t < nt; t++)
        fprintf(out, "4 %d %d %d %d\n", m->tet[4 * t], m->tet[4 * t + 1], m->tet[4 * t + 2],
                m->tet[4 * t + 3]);
    fprintf(out, "CELL_TYPES %zu\n", nt);
    for (size_t t = 0; t < nt; t++)
        fputs("10\n", out);
    if (ncell > 0) {
        fprintf(out, "CELL_DATA %zu\n", nt);
        put_fields(out, cell_fields, ncell, nt);
    }
    if (npoint > 0) {
        fprintf(out, "POINT_DATA %zu\n", nv);
        put_fields(out, point_fields, npoint, nv);
    }
    return ed_atomic_commit(&af, err);
}
