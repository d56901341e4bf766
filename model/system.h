/* The quasistatic system of one sample: total energy
 *   E_j(x; k) = sum_t vol_t Psi(F_t; k_t) + sum_s stiff_s/2 |x_v - anchor_s|^2 - fext_j . x
 * whose force is f_j(k, x) = -grad_x E_j (the paper's f, with springs as
 * internal forces). J_x = -Hessian, J_k = -d(grad_x E)/dk.
 *
 * Assembly is deterministic: the tet loops write each tet's contributions
 * to a per-tet buffer in parallel, then every vertex (or Hessian entry) sums
 * its tets' contributions in increasing tet order. Energies, forces,
 * Hessian-vector products and Hessians are therefore bitwise the same for
 * any number of OpenMP threads, and equal to a serial loop over the tets. */
#ifndef ED_SYSTEM_H
#define ED_SYSTEM_H

#include "dataset.h"
#include "err.h"
#include "hess_pattern.h"

typedef struct ed_system_scratch ed_system_scratch; /* per-call buffers (system.c) */

typedef struct {
    const ed_dataset *ds;
    const ed_mesh *mesh;
    int nsamples;
    int n;             /* 3*nv */
    double **fext;     /* per sample: declared forces + gravity, 3*nv */
    double *fext_norm; /* per sample */
    ed_hess_pattern pattern;
    int have_pattern;
    int distributed; /* samples are split across MPI ranks: sums go through solvers/comm.h */
    int sample_first, sample_stride; /* local sample j is the dataset's first + j * stride */
    /* vertex v's incident (tet, corner) pairs 4 t + a, by increasing t: vt_idx[vt_ptr[v] ..] */
    int *vt_ptr, *vt_idx; /* nv + 1, 4 nt */
    /* with the pattern: Hessian entry q's contributions, as indices into the
     * per-tet packed upper-triangle values (tet t from hz_off[t]), by increasing t */
    int *hz_off;          /* nt + 1 */
    int *hz_ptr, *hz_idx; /* nnz + 1, hz_off[nt] */
    ed_system_scratch *scratch;
} ed_system;

/* The dataset's number of local sample j, for messages. */
#define ED_SAMPLE_ID(sys, j) ((sys)->sample_first + (j) * (sys)->sample_stride)

int ed_system_init(ed_system *sys, const ed_dataset *ds, int build_pattern, ed_err *err);
void ed_system_free(ed_system *sys);

/* Per-tet coefficients c[3] = base + k dir (material.h). */
static inline void ed_coef(const ed_material *m, double k, double *c)
{
    for (int i = 0; i < 3; i++)
        c[i] = m->base[i] + k * m->dir[i];
}

/* Energy of sample j at x; grad (3*nv, overwritten) if non-NULL.
 * Returns +inf if any tet is inverted. */
double ed_system_energy(const ed_system *sys, int j, const double *k, const double *x,
                        double *grad);

/* Upper-triangle Hessian values in the pattern's order (vals: nnz). */
void ed_system_hessian(const ed_system *sys, int j, const double *k, const double *x, int project,
                       double *vals);

/* D (9 per vertex, overwritten): the 3x3 diagonal blocks of sample j's
 * Hessian at x, springs included (the block-Jacobi preconditioner's). */
void ed_system_diag_blocks(const ed_system *sys, int j, const double *k, const double *x,
                           double *D);

/* out = H v (matrix-free). */
void ed_system_hvp(const ed_system *sys, int j, const double *k, const double *x, const double *v,
                   double *out);

/* For many products H v at one x (the Chebyshev adjoint's): A (81 per tet,
 * overwritten) holds each tet's vol_t dP/dF at x, and ed_system_hvp_cached
 * applies it. That product equals ed_system_hvp's to rounding and skips the
 * deformation gradient, its inverse and log det at every product. With A
 * NULL, ed_system_hvp_cached is ed_system_hvp at k and x (which it ignores
 * otherwise). */
void ed_system_stress_jacobians(const ed_system *sys, const double *k, const double *x, double *A);
void ed_system_hvp_cached(const ed_system *sys, int j, const double *A, const double *k,
                          const double *x, const double *v, double *out);

/* g = -sum_j (d grad E_j / dk)^T lam_j over the samples j < J with
 * use[j] (use NULL: all): dC/dk of the adjoint method. The samples are
 * added in their order, each term parallel over tets, so the sums do not
 * depend on which thread solved which sample. */
void ed_system_dgrad_dk_sum(const ed_system *sys, int J, double *const *x, double *const *lam,
                            const unsigned char *use, double *g);
/* gk[t] += w * sum_a lam_a . d(grad_a E)/dk_t, i.e. w * (E_kx lam)_t. */
void ed_system_dgrad_dk_dot(const ed_system *sys, const double *x, const double *lam, double w,
                            double *gk);

/* Relative residual |grad E| / |fext| for a gradient vector. */
double ed_system_rel_residual(const ed_system *sys, int j, const double *grad);

#endif
