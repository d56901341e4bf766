/* Block-Jacobi preconditioner: the inverse of each vertex's 3x3 diagonal
 * block of the stiffness matrix (elastic part plus springs), and the
 * Chebyshev parameters shared by the forward and adjoint iterations. */
#ifndef ED_JACOBI_PRECOND_H
#define ED_JACOBI_PRECOND_H

#include "err.h"
#include "system.h"

/* Inverse 3x3 diagonal blocks Dinv (9*nv) at state x of sample j. A block
 * that is not positive definite is replaced by the absolute values of its
 * diagonal (counted in the return value). */
int ed_jacobi_blocks(const ed_system *sys, int j, const double *k, const double *x, double *Dinv);

/* y = Dinv r, per vertex. */
void ed_jacobi_apply(int nv, const double *Dinv, const double *r, double *y);

typedef struct {
    double alpha;  /* Jacobi damping: x += alpha D^-1 r */
    double rho;    /* spectral radius of I - alpha D^-1 H, for the Chebyshev weights */
    int delay;     /* plain Jacobi iterations before the acceleration starts */
    double mu_max; /* largest eigenvalue of D^-1 H found by the estimate */
} ed_cheb_params;

/* The safeguard of the Chebyshev solvers (forward and adjoint, CPU and GPU)
 * counts a step as a rise when the monitored energy grows by more than
 * ED_CHEB_RISE_TOL |E|. It sits well above the rounding noise of E (a sum
 * over all tets, ~1e-14 |E| for 1e4 tets, growing as sqrt(nt)), so that a
 * decision does not depend on the order of that sum, which differs between
 * the CPU and the GPU. */
#define ED_CHEB_RISE_TOL 1e-10

/* Estimates alpha = 2 / (mu_min + mu_max) and rho = (mu_max - mu_min) /
 * (mu_max + mu_min) from the extreme eigenvalues of D^-1 H on sample j at
 * (k, x), found by `iters` Lanczos steps (with a safety margin). */
int ed_cheb_estimate(const ed_system *sys, int j, const double *k, const double *x, int iters,
                     ed_cheb_params *p, ed_err *err);

/* Chebyshev weight for step `it` counted from the start of acceleration
 * (it = 1 gives 1, it = 2 gives 2/(2 - rho^2), then 4/(4 - rho^2 w)). */
static inline double ed_cheb_omega(int it, double rho, double prev)
{
    if (it <= 1)
        return 1.0;
    if (it == 2)
        return 2.0 / (2.0 - rho * rho);
    return 4.0 / (4.0 - rho * rho * prev);
}

#endif
