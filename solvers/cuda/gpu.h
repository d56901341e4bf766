/* GPU entry points. Without CUDA (or without a device) every call reports
 * that no GPU is available, and callers fall back or refuse clearly.
 *
 * The GPU context runs the paper's Type-II inner solvers for ALL samples at
 * once (section 5, Algorithm 1):
 *   - forward: nonlinear block-Jacobi descent with Chebyshev acceleration
 *     and the energy safeguard (forward_chebyshev.c), warm-started with
 *     x + eta (x - x_prev), eta of eq. 14 (warm_start.c);
 *   - adjoint: linear block-Jacobi + Chebyshev on H lam = S^T(Sx - y) with
 *     the quadratic safeguard (adjoint_chebyshev.c), warm start eta * lam;
 *   - the gradient contraction g_t = -sum_j (d grad E_j / dk_t) . lam_j.
 * The forward alone also serves Type-III (download x, adjoint on the CPU).
 * States (accepted x, x_prev, lam, the trial) stay on the device between
 * calls; only k, eta and per-sample scalars/gradients cross to the host.
 * Every iteration decision (accept the step, or undo it, restart the
 * acceleration and shrink alpha) is taken per sample on the device, so a
 * call launches its whole inner loop without synchronising. */
#ifndef ED_GPU_H
#define ED_GPU_H

#include <stddef.h>

#include "err.h"
#include "jacobi_precond.h"
#include "system.h"

/* 1 if a CUDA device can be used (its name and peak bandwidth in GB/s are
 * written when non-NULL), 0 otherwise (reason in why). */
int ed_gpu_available(char *name, size_t n, double *peak_gbs, char *why, size_t why_n);

typedef struct ed_gpu ed_gpu;

/* Uploads the mesh (tet indices, Bm, vol), the material (base, dir), the
 * per-sample f_ext, springs and markers. use_float: states and per-tet
 * kernels in float (the ed_k_*_f instantiations); energies, misfits and
 * dot products are always accumulated in double (see gpu_solver.cu for the
 * float-mode safeguards). All states start at the rest shape, lam at 0.
 * The device stores the forward states as displacements from the rest
 * shape (so that their float rounding does not grow with the distance of
 * the mesh from the origin); x and xprev cross this API as positions, lam
 * as it is.
 * The device numbers vertices either as the mesh does or along a Morton
 * curve of the rest shape, with tets by their lowest vertex (memory
 * locality; gpu_solver.cu, renumber); by default it keeps whichever makes
 * each warp of tets gather fewer memory sectors. Inputs and outputs stay in
 * the mesh's numbering.
 * The environment variables EDBENCH_GPU_ORDER (auto|morton|mesh),
 * EDBENCH_GPU_SCATTER (atomic|gather) and
 * EDBENCH_GPU_GRAPHS (0|1), EDBENCH_GPU_BATCH (0|1), EDBENCH_GPU_FUSED (0|1),
 * EDBENCH_GPU_PDL (0|1) preset the layout and ed_gpu_configure (default:
 * auto, atomic, graphs, no batch, not fused, PDL on); another value is an
 * error. */
int ed_gpu_create(ed_gpu **g, const ed_system *sys, int use_float, ed_err *err);
/* The same without the layout's environment: the vertex numbering `order`
 * is one of the following; atomics and graphs (configure to change).
 * Both read EDBENCH_GPU_GRAPH_BLOCK (1 to 1024, default 16): the inner
 * iterations per CUDA graph. */
#define ED_GPU_ORDER_AUTO (-1) /* the one of the two below with fewer sectors per warp */
#define ED_GPU_ORDER_MORTON 0
#define ED_GPU_ORDER_MESH 1
int ed_gpu_create_ordered(ed_gpu **g, const ed_system *sys, int use_float, int order, ed_err *err);
/* The numbering that the device uses: ED_GPU_ORDER_MORTON or _MESH. */
int ed_gpu_order_used(const ed_gpu *g);
void ed_gpu_destroy(ed_gpu *g);

/* Host <-> device states: x (accepted), xprev, lam; arrays of J host
 * pointers, 3nv doubles each. Any of the three may be NULL (left as is). */
int ed_gpu_upload_states(ed_gpu *g, double *const *x, double *const *xprev, double *const *lam,
                         ed_err *err);
int ed_gpu_download_x(ed_gpu *g, double **x, ed_err *err);     /* accepted states (watchdog) */
int ed_gpu_download_lam(ed_gpu *g, double **lam, ed_err *err); /* adjoint states */

/* Forward trial at parameters k (nt doubles) for all samples, into the
 * device-side trial states (the accepted x, x_prev are not changed):
 *   warm start xt = x + eta (x - xprev), eta = eq. 14 clamped to [0, eta0]
 *   if eta_opt, else eta_fixed; where the extrapolated start has an
 *   inverted tet and eta > 0, that sample restarts from x with eta 0;
 *   then `iters` nonlinear Jacobi+Chebyshev iterations (tol 0), then the
 *   misfit 1/2 |S xt - y|^2 per sample.
 * Outputs per sample (each may be NULL): misfit[j], eta_used[j], ok[j] (0
 * when the start was inverted even at eta 0, or a result is non-finite). */
int ed_gpu_forward_trial(ed_gpu *g, const double *k, int iters, const ed_cheb_params *p,
                         int eta_opt, double eta_fixed, double eta0, double *misfit,
                         double *eta_used, int *ok, ed_err *err);

/* xprev <- x, x <- xt (pointer rotation on the device). */
void ed_gpu_accept(ed_gpu *g);

/* Adjoint at the accepted states: r = S^T(Sx - y); lam <- eta_j lam
 * (warm start, eta: J values), then with eta_max > 0 lam <- e lam with e
 * the ed_eta_adjoint of lam clamped to [0, eta_max], as adjoint_chebyshev
 * does (one more Hessian-vector product); `iters` Jacobi+Chebyshev
 * iterations (tol 0);
 * then grad[t] = -sum_j (d grad E_j/dk_t) . lam_j (nt doubles; elastic part
 * only, the host adds grad R), over the samples with ok[j] = 1 (ok may be
 * NULL; 0 marks a non-finite adjoint, left out of grad as on the CPU). */
int ed_gpu_gradient(ed_gpu *g, const double *k, int iters, const ed_cheb_params *p,
                    const double *eta, double eta_max, double *grad, int *ok, ed_err *err);

/* Inner solves to a tolerance (the exact Type-II and Type-III methods):
 * with tol > 0, each sample's forward (adjoint) stops as soon as its
 * accepted iterate has |grad E| <= tol |f_ext| (|H lam - r| <= tol |r|),
 * tested before every step as forward_chebyshev.c / adjoint_chebyshev.c
 * do, and the `iters` of ed_gpu_forward_trial / ed_gpu_gradient becomes
 * the cap. The host polls once per block of iterations whether a sample
 * still runs. tol = 0 (the default): exactly `iters` iterations.
 * Double precision only (error in float). */
int ed_gpu_set_tolerance(ed_gpu *g, double tol, ed_err *err);

/* Per sample, of the last forward trial (adjoint = 0) or adjoint
 * (adjoint = 1): iterations run, safeguard resets and the relative
 * residual at the returned iterate (J values each, any may be NULL). */
void ed_gpu_get_inner(const ed_gpu *g, int adjoint, int *iters, int *resets, double *rel_res);

/* Device-side copies of x, xprev, lam in slot 0 .. ED_GPU_CHECKPOINTS - 1
 * (the watchdog's checkpoint; L-BFGS also keeps its last accepted point).
 * A slot's device memory is allocated at its first save. */
#define ED_GPU_CHECKPOINTS 2
int ed_gpu_checkpoint_save(ed_gpu *g, int slot, ed_err *err);
int ed_gpu_checkpoint_restore(ed_gpu *g, int slot, ed_err *err); /* error if nothing was saved */

/* Timings and traffic of the calls since the last reset, for the
 * benchmark: seconds in forward / adjoint kernels (CUDA events around the
 * whole device-side work of each call), bytes moved as estimated from the
 * kernels' loads and stores (an atomic add counts as a load and a store;
 * mesh data is counted per sample, as if it were not cached), kernel
 * launches (kernels inside CUDA graphs included). */
typedef struct {
    double forward_s, adjoint_s, bytes_forward, bytes_adjoint;
    long launches;
    long resets_forward, resets_adjoint; /* safeguard resets, summed over samples */
} ed_gpu_stats;
void ed_gpu_get_stats(const ed_gpu *g, ed_gpu_stats *s, int reset);

/* Per-sample safeguard resets of the last forward trial / adjoint (J ints
 * each, either may be NULL), for comparison with the CPU's stats. */
void ed_gpu_get_resets(const ed_gpu *g, int *forward_resets, int *adjoint_resets);

/* Implementation variants, for the benchmark:
 *   gather = 0: per-tet results scattered with atomicAdd into per-vertex
 *               vectors; 1: per-tet results stored in per-vertex runs of
 *               corner slots, then summed per vertex (no atomics);
 *   graphs = 1: the inner loop is replayed from CUDA graphs (blocks of
 *               iterations), 0: plain launches;
 *   batch = 1:  each tet block covers several samples (4 in float, 2 in
 *               double), loading its mesh data once for them; 0: one;
 *   fused = 1:  each sample's accept/undo decision of an inner iteration
 *               runs in the last block of the iteration's last kernel;
 *               0: in a kernel of its own (one launch more per iteration);
 *   pdl = 1:    kernels are launched as programmatic dependents of the one
 *               before them (Hopper and later), so that a kernel's blocks
 *               start while the last blocks of the one before it finish. */
int ed_gpu_configure(ed_gpu *g, int gather, int graphs, int batch, int fused, int pdl, ed_err *err);

#endif
