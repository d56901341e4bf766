/* Sparsity pattern of the 3nv x 3nv stiffness matrix (upper triangle, CSC,
 * rows sorted) and, per tet, where each of its 144 entries goes. Built once
 * per mesh, so that assembly is a scatter and CHOLMOD can analyze once. */
#ifndef ED_HESS_PATTERN_H
#define ED_HESS_PATTERN_H

#include "err.h"
#include "mesh.h"

typedef struct {
    int n; /* 3*nv */
    int nnz;
    int *colptr; /* n+1 */
    int *rowind; /* nnz */
    int *tetmap; /* 144*nt: index into values, -1 for entries below the diagonal */
    int *diag;   /* n: index of each diagonal entry */
} ed_hess_pattern;

int ed_hess_pattern_build(const ed_mesh *m, ed_hess_pattern *p, ed_err *err);
void ed_hess_pattern_free(ed_hess_pattern *p);

#endif
