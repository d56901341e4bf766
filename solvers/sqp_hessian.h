/* The full-space problem of eq. 18 as a nonlinear program, for Ipopt
 * (solvers/update/fit_sqp.c) and its tests; no Ipopt types here.
 *
 * Variables z = (x_0, ..., x_{J-1}, k): nx = 3 nv J state values, then nt
 * parameters (nvar = nx + nt).
 *   objective   C(z) = 1/2 sum_j |S x_j - y_j|^2 + R(k)          (R1 + R2 + R3)
 *   constraints g_j(x_j, k) = grad_x E_j(x_j; k) = 0,  j = 0..J-1  (ncon = nx)
 * The constraint is the energy gradient, i.e. minus the paper's force:
 * g_j = -f_j(k, x_j). Its Jacobian is [H_j(x_j) | d(grad E_j)/dk]: the
 * stiffness (springs included) and, per tet t, the gradient of
 * vol_t sum_i dir_i phi_i (12 entries in column t). The energy is affine in
 * k, so the Lagrangian L = sigma C + sum_j lambda_j . g_j has
 *   x_j x_j block  sigma S^T S + sum_t D^3(vol_t Psi_t)[., ., lambda_j]
 *   k x_j block    row t: H_dir,t(x_j) lambda_j (the dir-energy Hessian)
 *   k k block      sigma * Hessian of R (2 tau1 I; 2 tau2 outside [kmin,
 *                  kmax]; 2 tau3 w the weighted graph Laplacian of eq. 17)
 * with no k-k term from the constraints.
 *
 * Triplet patterns are built once (0-based rows and columns):
 *   Jacobian  per sample j: the full symmetric stiffness pattern (both
 *             triangles, expanded from model/hess_pattern.h), then 12 nt
 *             k-column entries;
 *   Hessian   lower triangle (row >= col): per sample j the stiffness
 *             pattern transposed to the lower triangle, then 12 nt k-x
 *             entries; then the nt k diagonals and one entry per adjacent
 *             tet pair. */
#ifndef ED_SQP_HESSIAN_H
#define ED_SQP_HESSIAN_H

#include "dataset.h"
#include "err.h"
#include "system.h"

typedef struct {
    const ed_system *sys;
    ed_reg reg;
    double kmin, kmax;
    int J, nv, n3, nt, nx, nvar, ncon;
    int nnz_u;     /* stiffness pattern, upper triangle (sys->pattern) */
    int nnz_full;  /* both triangles: 2 nnz_u - n3 */
    int *full_src; /* nnz_full: upper index each full entry copies */
    int jac_nnz, *jac_row, *jac_col;
    int hess_nnz, *hess_row, *hess_col;
    int *kx_pos; /* 12 nt: local dof 3*tet[4t+a]+i of entry 12t + 3a + i */
    double *hu;  /* nnz_u scratch */
} ed_sqp_nlp;

/* sys must have its Hessian pattern (ed_system_init(..., 1, ...)). */
int ed_sqp_nlp_init(ed_sqp_nlp *p, const ed_system *sys, const ed_reg *reg, ed_err *err);
void ed_sqp_nlp_free(ed_sqp_nlp *p);

/* C(z); grad (nvar) when non-NULL. */
double ed_sqp_objective(const ed_sqp_nlp *p, const double *z, double *grad);

/* g (ncon); returns 0, or -1 if a tet is inverted somewhere (g undefined). */
int ed_sqp_constraints(const ed_sqp_nlp *p, const double *z, double *g);

/* Jacobian values (jac_nnz) in the pattern's order. Requires J > 0 everywhere. */
void ed_sqp_jacobian(ed_sqp_nlp *p, const double *z, double *vals);

/* Lower-triangle Lagrangian Hessian values (hess_nnz): sigma is Ipopt's
 * obj_factor, lambda the ncon multipliers. Requires J > 0 everywhere. */
void ed_sqp_hessian(ed_sqp_nlp *p, const double *z, double sigma, const double *lambda,
                    double *vals);

/* Memory estimate in bytes of an Ipopt solve with MUMPS: the triplets
 * (Ipopt keeps about three copies of values and indices), the KKT matrix
 * (dimension N = nvar + ncon, nonzeros jac + hess + diagonals) and its
 * LDL^T factor at fill * nnz(KKT) entries, plus about 40 vectors of length
 * N. limited_memory: no Hessian triplets, a diagonal instead. fill <= 0:
 * ed_sqp_fill_guess. */
double ed_sqp_memory_estimate(const ed_sqp_nlp *p, int limited_memory, double fill);

/* The fill factor guess max(30, 2 N^(1/3)): nested dissection of a 3D mesh
 * gives nnz(L) ~ N^(4/3). Calibrated on the cube (MUMPS 5.5 through Ipopt
 * 3.11, peak RSS over a run without Ipopt): res 5 (N = 4638) 65 MB
 * measured, res 7 (N = 11274) 240 MB. With PORD ordering (edbench's
 * mumps_pivot_order = 4) it errs high: res-8 cube (N = 16194) 0.39 GiB
 * estimated, 0.28 GiB peak RSS; teddy with 8,377 tets and 2 samples
 * (N = 33637) 0.92 GiB estimated, 0.39 GiB peak. */
double ed_sqp_fill_guess(const ed_sqp_nlp *p);

#endif
