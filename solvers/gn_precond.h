/* The Gauss-Newton diagonal preconditioner of gradient descent (edbench's
 * addition to Algorithm 1, `--precond gn-diag`).
 *
 * The misfit's Jacobian J = d(S x)/dk (all samples stacked) gives the
 * Gauss-Newton Hessian J^T J of the misfit. Its diagonal spans many orders
 * of magnitude (tets beside the markers against deep ones; 1e-12 to 1e-3 on
 * the small teddy), which is what makes plain gradient descent slow. The
 * preconditioned direction is
 *     p = M^-1 g,   M = diag(J^T J) + hess R(k) + delta I,
 * with R's Hessian exact (tau1, tau2 outside the bounds, tau3's weighted
 * graph Laplacian, eq. 17) and delta = 1e-9 max diag(M) keeping M definite.
 * M is sparse and symmetric positive definite, so p is a descent direction
 * (g.p > 0); it is solved by Jacobi-preconditioned conjugate gradients.
 *
 * diag(J^T J) at k comes at the start of a fit (and, under L-BFGS with
 * --precond-refresh or --precond-refresh-stall, again at the accepted states,
 * which an inexact method has not converged), from exact adjoint solves
 * at each sample's state: J^T z = -E_kx^T H^-1 S^T z. With
 * unit vectors z (one per marker coordinate) it is exact; with more marker
 * coordinates than the probe budget, Rademacher z give Hutchinson's unbiased
 * estimate, mean over probes of (J^T z)^2, seeded and independent of the
 * thread count. */
#ifndef ED_GN_PRECOND_H
#define ED_GN_PRECOND_H

#include "direct_solver.h"
#include "objective.h"
#include "system.h"

enum ed_precond_kind { ED_PRECOND_NONE = 0, ED_PRECOND_GN_DIAG = 1 };

/* "none" / "gn-diag" -> kind, or -1 */
int ed_precond_parse(const char *s);
const char *ed_precond_name(int kind);

/* Adds diag(J_j^T J_j) of the local samples j < J (states x[j], converged
 * at k) to jtj (nt), in sample order. Each sample factorizes its Hessian
 * with ctx's analysis. probes: unit vectors when the sample has at most
 * probes marker coordinates, else that many Rademacher probes (seeded by
 * seed and the sample's dataset index). Samples run in parallel on
 * nthreads. *exact receives 1 when every sample used unit vectors. Returns
 * 0 or -1 with err set. */
int ed_gn_jtj_diag(const ed_system *sys, ed_direct_ctx *ctx, double *const *x, const double *k,
                   int J, int probes, unsigned long seed, int nthreads, double *jtj, int *exact,
                   ed_err *err);

/* diag (nt) = the diagonal of M at k under reg; returns its delta. */
double ed_gn_precond_diag(const ed_mesh *m, const ed_reg *reg, double kmin, double kmax,
                          const double *k, const double *jtj, double *diag);

typedef struct {
    int nt;
    double *jtj;           /* diag(J^T J), zero after init: the caller fills it */
    double *dir;           /* room for a direction, M^-1 g (the caller's use) */
    double *diag;          /* diag(M), for the CG's Jacobi step */
    double *r, *z, *p, *q; /* CG work */
    double tol;            /* relative residual of the CG (default 1e-6) */
    int max_iters;         /* CG iterations (default 2000) */
    int last_iters;        /* of the last apply (-1: its CG lost descent to rounding
                              and the Jacobi step D^-1 g was returned) */
    double last_rel_res;   /* its final relative residual */
} ed_gn_precond;

int ed_gn_precond_init(ed_gn_precond *P, int nt, ed_err *err);
void ed_gn_precond_free(ed_gn_precond *P);

/* out = M^-1 g (see above) with R's Hessian at k under reg. A CG stopped by
 * max_iters still returns a descent direction (g.out > 0 for g != 0); so
 * does the fallback to D^-1 g, should rounding break that. */
void ed_gn_precond_apply(ed_gn_precond *P, const ed_mesh *m, const ed_reg *reg, double kmin,
                         double kmax, const double *k, const double *g, double *out);

#endif
