// Device kernels of the GPU Type-II solvers (included by gpu_solver.cu only).
//
// Every kernel covers all samples in one launch: blockIdx.y is the sample j,
// blockIdx.x runs over the vertices, tets (and, in the tet kernels, the
// sample's springs after the tets) of that sample. The per-tet FEM math is
// that of model/tet_kernel_impl.h (ed_k_* in double, ed_k_*_f in float);
// nothing of it is re-derived here.
//
// Per-sample vectors live in pools of slots: P3 holds 3 state slots per
// sample (current, previous, new iterate), P2 2 gradient slots (at the
// current and at the new iterate). The decision kernel (k_decide) rotates a
// sample's slot indices instead of copying vectors, so that the accept /
// undo logic of forward_chebyshev.c and adjoint_chebyshev.c costs nothing:
//   accept: (prev, cur, new) <- (cur, new, the third slot); swap g slots
//   undo:   prev <- cur (the CPU's memcpy(xprev, x)), new is reused.
//
// The forward and the adjoint are the same iteration on a function with
// gradient g (Wang and Yang 2016; the paper's section 4):
//   y = D^-1 g;  x_new = omega (x - alpha y - x_prev) + x_prev
// forward: g = grad E(x)          = sum_t grad(vol Psi_t) + springs - f_ext
// adjoint: g = H lam - r          (so -g is the CPU's residual r - H lam),
//          with the monitored quadratic Q = -r.lam + 1/2 lam.H lam.
// The linear terms (-f_ext, -r) are written by the vertex kernel (which
// also produces the new iterate), the tet kernel adds the elastic and
// spring parts with atomics (or, in the gather variant, stores per-tet
// results that k_gather sums per vertex).
#pragma once

#include <math.h>
#include <stdint.h>

#ifdef ED_GPU_EMULATE
/* host emulation (gpu_emulate.h): the float kernels are instantiated here,
 * as tet_kernel.h does under nvcc */
#include "tet_kernel.h"
#define ED_REAL float
#define ED_FN(name) name##_f
#include "tet_kernel_impl.h"
#undef ED_REAL
#undef ED_FN
#else
#include <cuda_runtime.h>

#include "tet_kernel.h"
#endif

namespace edg
{

constexpr int TPB = 256;   // threads per block of the vertex / marker kernels
constexpr int TPB_T = 128; // threads per block of the tet kernels (~100-170 registers
                           // per thread: smaller blocks keep more warps resident)
constexpr int TPB_S = 128; // threads per block of the per-sample kernels
constexpr int NACC = 8;    // per-sample double accumulators (acc[j * NACC + A_*])
// the block-reduced scatter numbers a block's corners 4 i + a in 16 bits
static_assert(4 * TPB_T <= 65536, "corner ids of a tet block must fit in unsigned short");

// Kernels with a block-wide barrier (the tet kernels) are written in two
// phases around block_sync(). On the GPU both phases run in one pass; the
// host emulation runs threads one after another, so it runs each block's
// threads once per phase (ed_emu_launch with 2 phases), and whatever phase 1
// needs from phase 0 lives in __shared__ arrays.
#ifdef ED_GPU_EMULATE
#define ED_PHASE(p) (ed_emu_phase == (p))
#else
#define ED_PHASE(p) true
#endif
__device__ __forceinline__ void block_sync()
{
#ifndef ED_GPU_EMULATE
    __syncthreads();
#endif
}
// Programmatic dependent launch (EDBENCH_GPU_PDL, Hopper): a kernel may
// then be launched before the one ahead of it in the stream has finished,
// so every kernel first waits here for that one's results (a no-op when it
// was launched plainly), then lets the next one launch: its launch and its
// blocks' start then overlap this kernel's run instead of following it.
__device__ __forceinline__ void grid_dep_entry()
{
#if defined(__CUDA_ARCH__) && __CUDA_ARCH__ >= 900
    cudaGridDependencySynchronize();
    cudaTriggerProgrammaticLaunchCompletion();
#endif
}
enum { A_DD = 0, A_NUM, A_DEN, A_RES2, A_MIS, A_RN2 };

// Per-sample scalars of the inner iteration, in device memory. 16-byte
// aligned so that the decision loads and stores it in 16-byte words.
struct alignas(16) SampleCtl {
    double E;     // energy (forward) / quadratic Q (adjoint) at the accepted iterate
    double En;    // accumulator: the same at the new iterate
    double Eabs;  // accumulator: sum of |terms| of En (noise level, float adjoint)
    double alpha; // current Jacobi damping (shrinks by 0.7 at each reset)
    double omega; // Chebyshev weight of the next step
    double eta;   // warm-start factor of this call
    double bn;    // the residual's scale: |f_ext| (forward), |r| (adjoint)
    int accel;    // steps since the acceleration (re)started, counting the next one
    int resets;   // safeguard resets (CPU: line_search_cuts / resets)
    int iters;    // iterations run
    int done;     // 1: the iteration kernels skip this sample
    int bad;      // an inverted tet was met in the current evaluation
    int ok;       // 0: failed
    int retry;    // forward: restart from x with eta = 0
    int zero;     // adjoint: r = 0, so lam = 0 and no iterations
    int slot[5];  // S_XC, S_XP, S_XN (slots of P3), S_GC, S_GN (slots of P2)
};
enum { S_XC = 0, S_XP, S_XN, S_GC, S_GN };
static_assert(sizeof(SampleCtl) % 16 == 0, "SampleCtl is copied in 16-byte words");

// Parameters of one call, in device memory (so that CUDA graphs stay valid).
struct Params {
    double alpha0, rho; // ed_cheb_params
    double tol_rel;     // ED_CHEB_RISE_TOL: a rise by more than tol_rel |E| is a rise (CPU)
    double tol_noise;   // float adjoint: also tolerate tol_noise * Eabs
    double eta_fixed, eta0;
    double tol;       // > 0: a sample stops once |g| <= tol * bn (exact methods); 0: fixed count
    int delay, limit; // Chebyshev delay; stop after `limit` resets (50 + iters/4)
    int eta_opt;
    int shrink_plain_only; // forward: alpha shrinks only at a rise of a plain step (adjoint: any)
};

// What the host reads back per sample.
struct SampleOut {
    double misfit, eta, rel_res; // rel_res = |g| / bn at the returned iterate
    int ok, resets, iters, pad;
};

// A per-sample vector: sample j's copy starts at p + (j * nslot + s) * n,
// with s a fixed slot (which >= 0) or the sample's slot[-which - 1].
template <class T> struct VRef {
    T *p;
    int nslot, which;
};
template <class T> static inline VRef<T> vfixed(T *p, int nslot, int s)
{
    return VRef<T>{p, nslot, s};
}
template <class T> static inline VRef<T> vslot(T *p, int nslot, int S)
{
    return VRef<T>{p, nslot, -S - 1};
}

template <class T> __device__ __forceinline__ T *at(VRef<T> r, const SampleCtl *c, int j, size_t n)
{
    int s = r.which >= 0 ? r.which : c->slot[-r.which - 1];
    return r.p + ((size_t)j * r.nslot + s) * n;
}

// Shared mesh data (one copy for all samples).
template <class T> struct DMesh {
    const int4 *tet; // 4 vertex indices per tet
    // Block-reduced scatter (see reduce_slots): block b of the tet kernels
    // owns the slots [bs_off[b], bs_off[b+1]), one per distinct vertex of
    // its tets; slot q sums the block's corners sc_ent[sc_ptr[q] ..
    // sc_ptr[q+1]) (corner 4 i + a: thread i's corner a) into vertex
    // sc_v[q] (atomic variant) or into the vertex-ordered run position
    // sc_dst[q] of the gather variant's store.
    const int *bs_off, *sc_ptr, *sc_v, *sc_dst;
    const unsigned short *sc_ent;
    const T *Bm; // Dm^-1, structure of arrays: Bm[e * nt + t]
    const T *vol;
    const T *k; // the parameters of the current call
    int nt, nv;
    int nrun;                 // gather variant: stored partial sums per sample
    T base[3], dir[3];        // material coefficients c = base + k dir (material.h)
    double based[3], dird[3]; // the same in double (float-mode energies)
};

// Springs of all samples, concatenated: sample j owns [off[j], off[j+1]).
// anchor is the anchor's offset from its vertex's rest position (anchor -
// X_v), since the states are displacements.
template <class T> struct DSprings {
    const int *off, *v;
    const T *anchor, *stiff;
};

// ---- precision dispatch onto the shared per-tet kernels -------------------
// The device's forward states are displacements u = x - X (see gpu_solver.cu,
// "States"), so F comes from ed_k_deformation_disp; the rest is the CPU's.
__device__ __forceinline__ double kern_energy_grad(const double *c, const double *Bm, double vol,
                                                   const double *us, double *g)
{
    double F[9];
    ed_k_deformation_disp(us, Bm, F);
    return ed_k_energy_grad_at(c, F, Bm, vol, g);
}
__device__ __forceinline__ float kern_energy_grad(const float *c, const float *Bm, float vol,
                                                  const float *us, float *g)
{
    float F[9];
    ed_k_deformation_disp_f(us, Bm, F);
    return ed_k_energy_grad_at_f(c, F, Bm, vol, g);
}
__device__ __forceinline__ void kern_hvp(const double *c, const double *Bm, double vol,
                                         const double *us, const double *dxs, double *o)
{
    double F[9];
    ed_k_deformation_disp(us, Bm, F);
    ed_k_hvp_at(c, F, Bm, vol, dxs, o);
}
__device__ __forceinline__ void kern_hvp(const float *c, const float *Bm, float vol,
                                         const float *us, const float *dxs, float *o)
{
    float F[9];
    ed_k_deformation_disp_f(us, Bm, F);
    ed_k_hvp_at_f(c, F, Bm, vol, dxs, o);
}
__device__ __forceinline__ void kern_diag_blocks(const double *c, const double *Bm, double vol,
                                                 const double *us, double *D)
{
    double F[9];
    ed_k_deformation_disp(us, Bm, F);
    ed_k_hessian_diag_blocks_at(c, F, Bm, vol, 0, D);
}
__device__ __forceinline__ void kern_diag_blocks(const float *c, const float *Bm, float vol,
                                                 const float *us, float *D)
{
    float F[9];
    ed_k_deformation_disp_f(us, Bm, F);
    ed_k_hessian_diag_blocks_at_f(c, F, Bm, vol, 0, D);
}

// Tet energy vol * Psi evaluated in double from (float) displacements: the
// float-mode forward monitors the true energy of its float iterates, so the
// safeguard (a rise above ED_CHEB_RISE_TOL |E|) means the same as on the CPU.
template <class T>
__device__ __forceinline__ double tet_energy_double(const double *c, const T *Bm, T vol,
                                                    const T *us)
{
    double ud[12], Bd[9], F[9], phi[3];
    for (int i = 0; i < 12; i++)
        ud[i] = (double)us[i];
    for (int i = 0; i < 9; i++)
        Bd[i] = (double)Bm[i];
    ed_k_deformation_disp(ud, Bd, F);
    if (ed_k_basis_energy(F, phi))
        return INFINITY;
    return (double)vol * (c[0] * phi[0] + c[1] * phi[1] + c[2] * phi[2]);
}

// Sums a and b over the block and adds them (one atomic each) to *ta, *tb.
// Must be reached by every thread of the block; may be called repeatedly.
__device__ __forceinline__ void block_add(double a, double b, double *ta, double *tb)
{
#ifdef ED_GPU_EMULATE
    /* threads run one after the other: add directly */
    if (a != 0)
        *ta += a;
    if (tb && b != 0)
        *tb += b;
#else
    __shared__ double sa[32], sb[32];
    for (int o = 16; o > 0; o >>= 1) {
        a += __shfl_down_sync(0xffffffffu, a, o);
        b += __shfl_down_sync(0xffffffffu, b, o);
    }
    int lane = threadIdx.x & 31, w = threadIdx.x >> 5, nw = (blockDim.x + 31) >> 5;
    if (lane == 0) {
        sa[w] = a;
        sb[w] = b;
    }
    __syncthreads();
    if (w == 0) {
        a = lane < nw ? sa[lane] : 0.0;
        b = lane < nw ? sb[lane] : 0.0;
        for (int o = 16; o > 0; o >>= 1) {
            a += __shfl_down_sync(0xffffffffu, a, o);
            b += __shfl_down_sync(0xffffffffu, b, o);
        }
        if (lane == 0) {
            if (a != 0)
                atomicAdd(ta, a);
            if (tb && b != 0)
                atomicAdd(tb, b);
        }
    }
    __syncthreads(); /* sa, sb are reused by the next call (batched tet kernels) */
#endif
}

// Chebyshev weight, ed_cheb_omega of jacobi_precond.h with the same
// operations in the same order and no contraction into FMAs: the weights
// are bit-identical to the CPU's.
__device__ __forceinline__ double cheb_omega(int it, double rho, double prev)
{
    if (it <= 1)
        return 1.0;
    double r2 = __dmul_rn(rho, rho);
    if (it == 2)
        return __ddiv_rn(2.0, __dsub_rn(2.0, r2));
    return __ddiv_rn(4.0, __dsub_rn(4.0, __dmul_rn(r2, prev)));
}

// The CPU's "accel++; omega = accel > delay ? ed_cheb_omega(...) : 1",
// done after each decision for the next step.
__device__ __forceinline__ void next_omega(SampleCtl *c, const Params *p)
{
    c->accel++;
    c->omega = c->accel > p->delay ? cheb_omega(c->accel - p->delay, p->rho, c->omega) : 1.0;
}

// Start of an inner solve from the evaluated slot 0: x_prev = x (aliased
// slots), alpha = alpha0, acceleration restarted.
__device__ __forceinline__ void begin_iter(SampleCtl *c, const Params *p)
{
    c->slot[S_XC] = 0;
    c->slot[S_XP] = 0;
    c->slot[S_XN] = 1;
    c->slot[S_GC] = 0;
    c->slot[S_GN] = 1;
    c->alpha = p->alpha0;
    c->accel = 0;
    c->omega = 1.0;
    c->resets = 0;
    c->iters = 0;
    next_omega(c, p);
}

// The safeguard of forward_chebyshev.c / adjoint_chebyshev.c, for sample j:
// if !(E_new <= E + ED_CHEB_RISE_TOL |E|) undo the step, restart the acceleration and
// alpha *= 0.7 (in the forward only after a plain step, omega = 1, as on the CPU; stop
// after 50 + iters/4 resets); else accept it, and with a
// tolerance stop once the accepted iterate's |g| / bn <= tol (k_res2 summed
// |g|^2 into acc[A_RES2]). One thread per sample runs it, so its cost is
// the latency of its memory round trips: the control block, the
// parameters and the residual are loaded at once into registers (past L1,
// __ldcg, so that the fused variant, decide_if_last, sees what other
// blocks of the same launch added to En, Eabs, bad and acc), and the
// block is stored back at once.
union CtlWords {
    SampleCtl s;
    int4 w[sizeof(SampleCtl) / 16];
};
__device__ __forceinline__ SampleCtl load_ctl(const SampleCtl *c)
{
    CtlWords u;
    const int4 *src = reinterpret_cast<const int4 *>(c);
#pragma unroll
    for (int i = 0; i < (int)(sizeof u.w / sizeof u.w[0]); i++)
        u.w[i] = __ldcg(src + i);
    return u.s;
}
__device__ __forceinline__ void store_ctl(SampleCtl *c, const SampleCtl &s)
{
    CtlWords u;
    u.s = s;
    int4 *dst = reinterpret_cast<int4 *>(c);
#pragma unroll
    for (int i = 0; i < (int)(sizeof u.w / sizeof u.w[0]); i++)
        dst[i] = u.w[i];
}
__device__ __forceinline__ void decide_sample(SampleCtl *cg, const Params *pg, double *acc, int j)
{
    SampleCtl s = load_ctl(cg);
    const Params p = *pg; /* constant during a call: plain loads */
    const double res2 = p.tol > 0 ? __ldcg(&acc[j * NACC + A_RES2]) : 0.0;
    if (s.done)
        return;
    SampleCtl *c = &s;
    double En = c->bad ? INFINITY : c->En;
    double lim = __dadd_rn(c->E, __dmul_rn(p.tol_rel, fabs(c->E)));
    if (p.tol_noise > 0)
        lim += p.tol_noise * c->Eabs;
    c->iters++;
    if (!(En <= lim)) {
        c->resets++;
        if (!p.shrink_plain_only || c->omega == 1.0)
            c->alpha = __dmul_rn(c->alpha, 0.7);
        c->accel = 0;
        c->omega = 1.0;
        c->slot[S_XP] = c->slot[S_XC];
        if (c->resets > p.limit)
            c->done = 1;
    } else {
        int xc = c->slot[S_XC], xn = c->slot[S_XN];
        c->slot[S_XP] = xc;
        c->slot[S_XC] = xn;
        c->slot[S_XN] = 3 - xc - xn;
        int gc = c->slot[S_GC];
        c->slot[S_GC] = c->slot[S_GN];
        c->slot[S_GN] = gc;
        c->E = En;
        if (p.tol > 0 && sqrt(res2) / c->bn <= p.tol)
            c->done = 1;
    }
    if (p.tol > 0)
        acc[j * NACC + A_RES2] = 0;
    next_omega(c, &p);
    c->En = c->Eabs = 0;
    c->bad = 0;
    store_ctl(cg, s);
}

// The decision as its own launch, after the iteration's last kernel.
__global__ void k_decide(SampleCtl *ctl, const Params *p, double *acc, int J)
{
    grid_dep_entry();
    int j = blockIdx.x * blockDim.x + threadIdx.x;
    if (j < J)
        decide_sample(ctl + j, p, acc, j);
}

// The decision fused into the iteration's last kernel (one launch fewer per
// inner iteration): the last block of the grid's row blockIdx.y to finish
// (blocks count themselves in cnt[blockIdx.y], which that block resets)
// decides the row's samples [j0, j0 + nj). cnt == nullptr: no decision
// (the kernel is not the last of an iteration). Must be reached by every
// thread of a block that did not return as a whole (a block whose samples
// are all done may return: nothing of those samples is decided).
struct Decide {
    const Params *p;
    double *acc;
    unsigned *cnt;
};
__device__ __forceinline__ void decide_if_last(const Decide &d, SampleCtl *ctl, int j0, int nj)
{
    if (!d.cnt)
        return;
#ifdef ED_GPU_EMULATE
    /* blocks run one after another: the row's last block is the last one run */
    if (threadIdx.x != 0 || ++d.cnt[blockIdx.y] != gridDim.x)
        return;
    d.cnt[blockIdx.y] = 0;
    for (int jj = 0; jj < nj; jj++)
        decide_sample(ctl + j0 + jj, d.p, d.acc, j0 + jj);
#else
    __shared__ int last;
    __threadfence(); /* this thread's atomics and stores before the count */
    __syncthreads();
    if (threadIdx.x == 0) {
        last = atomicAdd(&d.cnt[blockIdx.y], 1u) == gridDim.x - 1;
        if (last) {
            __threadfence();
            d.cnt[blockIdx.y] = 0;
        }
    }
    __syncthreads();
    if (last && (int)threadIdx.x < nj)
        decide_sample(ctl + j0 + threadIdx.x, d.p, d.acc, j0 + threadIdx.x);
#endif
}

// ---- vertex kernels --------------------------------------------------------

// STEP: the Jacobi + Chebyshev step of forward_chebyshev.c / adjoint_chebyshev.c,
//   x_out = omega (x - alpha D^-1 g - x_prev) + x_prev,
// and, in both modes, g_out = -b at x_out with -b.x_out added to the
// sample's En (b = f_ext for the forward, r for the adjoint, none if NULL).
// The forward's x is a displacement u = x - X, so bX (if not NULL) holds
// each sample's f_ext.X, and -bX[j] is added too: En is then the CPU's
// energy, whose size sets the safeguard's tolerance.
// !STEP: only the second part, at x_out as given (start of a solve).
template <class T, bool STEP>
__global__ void __launch_bounds__(TPB)
    k_vec(SampleCtl *ctl, VRef<T> xc, VRef<T> xp, VRef<T> gc, const T *__restrict__ Dinv,
          VRef<T> xo, VRef<T> go, const T *__restrict__ b, const double *__restrict__ bX, int nv)
{
    grid_dep_entry();
    int j = blockIdx.y;
    SampleCtl *c = ctl + j;
    if (c->done)
        return;
    size_t n = 3 * (size_t)nv;
    int v = blockIdx.x * blockDim.x + threadIdx.x;
    double e = 0, ea = 0;
    if (v < nv) {
        T *xov = at(xo, c, j, n) + 3 * (size_t)v;
        T *gov = at(go, c, j, n) + 3 * (size_t)v;
        T xn[3];
        if (STEP) {
            const T *x = at(xc, c, j, n) + 3 * (size_t)v;
            const T *xq = at(xp, c, j, n) + 3 * (size_t)v;
            const T *g = at(gc, c, j, n) + 3 * (size_t)v;
            const T *B = Dinv + ((size_t)j * nv + v) * 6; /* packed, see k_invert */
            T alpha = (T)c->alpha, omega = (T)c->omega;
            T g0 = g[0], g1 = g[1], g2 = g[2];
            T y[3] = {B[0] * g0 + B[1] * g1 + B[2] * g2, B[1] * g0 + B[3] * g1 + B[4] * g2,
                      B[2] * g0 + B[4] * g1 + B[5] * g2};
            for (int i = 0; i < 3; i++) {
                T xh = x[i] - alpha * y[i];
                xn[i] = omega * (xh - xq[i]) + xq[i];
                xov[i] = xn[i];
            }
        } else {
            for (int i = 0; i < 3; i++)
                xn[i] = xov[i];
        }
        if (b) {
            const T *bv = b + (size_t)j * n + 3 * (size_t)v;
            for (int i = 0; i < 3; i++) {
                gov[i] = -bv[i];
                double w = (double)bv[i] * (double)xn[i];
                e -= w;
                ea += fabs(w);
            }
        } else {
            for (int i = 0; i < 3; i++)
                gov[i] = 0;
        }
        if (bX && v == 0) {
            e -= bX[j];
            ea += fabs(bX[j]);
        }
    }
    block_add(e, ea, &c->En, &c->Eabs);
}

// Gather variant: g[v] += the partial sums that the tet blocks at v stored
// into v's run of positions [vptr[v], vptr[v+1]) (3 values each,
// contiguous; nrun positions per sample).
template <class T>
__global__ void __launch_bounds__(TPB)
    k_gather(SampleCtl *ctl, const int *__restrict__ vptr, const T *__restrict__ contrib,
             VRef<T> gr, int nv, int nrun, Decide dec)
{
    grid_dep_entry();
    int j = blockIdx.y;
    SampleCtl *c = ctl + j;
    if (c->done)
        return;
    int v = blockIdx.x * blockDim.x + threadIdx.x;
    if (ED_PHASE(0) && v < nv) {
        const T *cj = contrib + (size_t)j * 3 * nrun;
        T s0 = 0, s1 = 0, s2 = 0;
        const int q1 = vptr[v + 1];
#pragma unroll 4
        for (int q = vptr[v]; q < q1; q++) {
            s0 += cj[3 * (size_t)q + 0];
            s1 += cj[3 * (size_t)q + 1];
            s2 += cj[3 * (size_t)q + 2];
        }
        T *g = at(gr, c, j, 3 * (size_t)nv) + 3 * (size_t)v;
        g[0] += s0;
        g[1] += s1;
        g[2] += s2;
    }
    if (ED_PHASE(1))
        decide_if_last(dec, ctl, j, 1);
}

// ---- tet kernels -------------------------------------------------------------

template <class T>
__device__ __forceinline__ void load_tet(const DMesh<T> &m, int t, int *vv, T *Bm, T *c, T *vol)
{
    int4 tv = m.tet[t];
    vv[0] = tv.x;
    vv[1] = tv.y;
    vv[2] = tv.z;
    vv[3] = tv.w;
    for (int e = 0; e < 9; e++)
        Bm[e] = m.Bm[(size_t)e * m.nt + t];
    T kt = m.k[t];
    for (int i = 0; i < 3; i++)
        c[i] = m.base[i] + kt * m.dir[i]; /* ed_coef */
    *vol = m.vol[t];
}

template <class T> __device__ __forceinline__ void gather12(const T *x, const int *vv, T *xs)
{
    for (int a = 0; a < 4; a++)
        for (int i = 0; i < 3; i++)
            xs[3 * a + i] = x[3 * (size_t)vv[a] + i];
}

// Block-reduced scatter. Each thread of a tet block has put its tet's 12
// results into co[12 i ..] (shared); after the barrier the block sums them
// per distinct vertex (a block of 128 Morton-ordered tets has ~75 distinct
// vertices for its 512 corners), in a fixed order, and either adds each
// sum to g with one atomic per component (atomic variant: ~7x fewer
// global atomics than one per corner) or stores it for k_gather (gather
// variant: ~7x less stored, and few enough to stay in L2).
template <class T, bool GATHER>
__device__ __forceinline__ void reduce_slots(const DMesh<T> &m, const T *co, T *cj, T *g)
{
    const int q1 = m.bs_off[blockIdx.x + 1];
    for (int q = m.bs_off[blockIdx.x] + threadIdx.x; q < q1; q += TPB_T) {
        T s0 = 0, s1 = 0, s2 = 0;
        for (int e = m.sc_ptr[q]; e < m.sc_ptr[q + 1]; e++) {
            const T *o = co + 3 * (int)m.sc_ent[e];
            s0 += o[0];
            s1 += o[1];
            s2 += o[2];
        }
        if (GATHER) {
            T *d = cj + 3 * (size_t)m.sc_dst[q];
            d[0] = s0;
            d[1] = s1;
            d[2] = s2;
        } else {
            T *d = g + 3 * (size_t)m.sc_v[q];
            atomicAdd(d, s0);
            atomicAdd(d + 1, s1);
            atomicAdd(d + 2, s2);
        }
    }
}

// Phase 1 of the tet kernels: the block-reduced scatter of each of its
// samples that is not done (results in co, SJ x 12 per thread).
template <class T, bool GATHER, int SJ>
__device__ __forceinline__ void reduce_samples(SampleCtl *ctl, const DMesh<T> &m, const T *co,
                                               T *contrib, VRef<T> gr, int j0, int J)
{
    for (int jj = 0; jj < SJ && j0 + jj < J; jj++) {
        const int j = j0 + jj;
        SampleCtl *c = ctl + j;
        if (!c->done)
            reduce_slots<T, GATHER>(m, co + jj * TPB_T * 12,
                                    GATHER ? contrib + (size_t)j * 3 * m.nrun : nullptr,
                                    at(gr, c, j, 3 * (size_t)m.nv));
    }
}

// Resident tet blocks per SM that the compiler must allow (it caps the
// registers of k_tet_grad and k_tet_hvp to fit), per kernel and precision;
// 1 leaves it free. Float: 6 blocks of 128 threads cap both at 80
// registers, which they fit without spilling (the Hessian product takes 96
// when free, so 5 blocks); double stays free, since its kernels spill at
// that cap. Build options (-DED_TET_GRAD_MIN_BLOCKS_FLOAT=N, _HVP_, and
// ED_TET_MIN_BLOCKS_DOUBLE) for occupancy measurements.
#ifndef ED_TET_GRAD_MIN_BLOCKS_FLOAT
#define ED_TET_GRAD_MIN_BLOCKS_FLOAT 6
#endif
#ifndef ED_TET_HVP_MIN_BLOCKS_FLOAT
#define ED_TET_HVP_MIN_BLOCKS_FLOAT 6
#endif
#ifndef ED_TET_MIN_BLOCKS_DOUBLE
#define ED_TET_MIN_BLOCKS_DOUBLE 1
#endif
template <class T, bool HVP> constexpr int tet_min_blocks()
{
    return sizeof(T) != sizeof(float) ? ED_TET_MIN_BLOCKS_DOUBLE
           : HVP                      ? ED_TET_HVP_MIN_BLOCKS_FLOAT
                                      : ED_TET_GRAD_MIN_BLOCKS_FLOAT;
}

// Samples per block of the batched tet kernels (SJ > 1): the block loads its
// tets' mesh data (indices, Bm, vol, k: 60 bytes per tet in float) once for
// SJ samples instead of once per sample; the shared buffer co holds SJ x 12
// results per thread (24 KB in float, 24 KB in double with SJ = 2).
template <class T> constexpr int tet_batch()
{
    return sizeof(T) == sizeof(float) ? 4 : 2;
}

// Energy and gradient at the displacements x (ed_system_energy without the
// linear term, which k_vec wrote) for the samples [SJ blockIdx.y, SJ blockIdx.y + SJ) that are
// not done: tets in blocks [0, nbt), then the samples' springs
//   E += stiff/2 |x_v - anchor|^2,  g_v += stiff (x_v - anchor).
// An inverted tet sets the sample's `bad` (energy +inf, as on the CPU).
template <class T, bool GATHER, int SJ>
__global__ void __launch_bounds__(TPB_T, tet_min_blocks<T, false>())
    k_tet_grad(SampleCtl *ctl, DMesh<T> m, DSprings<T> sp, VRef<T> xr, VRef<T> gr, T *contrib,
               int nbt, int J, Decide dec)
{
    grid_dep_entry();
    const size_t n = 3 * (size_t)m.nv;
    const int j0 = blockIdx.y * SJ;
    if ((int)blockIdx.x < nbt) {
        __shared__ T co[SJ * 12 * TPB_T];
        const int t = blockIdx.x * blockDim.x + threadIdx.x;
        const bool live = t < m.nt;
        int vv[4] = {0, 0, 0, 0};
        T Bm[9], cc[3], vol = 0;
        double cd[3] = {0, 0, 0};
        if (ED_PHASE(0) && live) {
            load_tet(m, t, vv, Bm, cc, &vol);
            if constexpr (sizeof(T) != sizeof(double)) { /* the double energy of float mode */
                double kd = (double)m.k[t];
                for (int i = 0; i < 3; i++)
                    cd[i] = m.based[i] + kd * m.dird[i];
            }
        }
        for (int jj = 0; ED_PHASE(0) && jj < SJ && j0 + jj < J; jj++) {
            const int j = j0 + jj;
            SampleCtl *c = ctl + j;
            if (c->done)
                continue;
            T gl[12] = {0};
            double e = 0;
            int bad = 0;
            if (live) {
                T xs[12];
                gather12(at(xr, c, j, n), vv, xs);
                T et = kern_energy_grad(cc, Bm, vol, xs, gl);
                double ed;
                if constexpr (sizeof(T) == sizeof(double))
                    ed = (double)et;
                else
                    ed = tet_energy_double(cd, Bm, vol, xs);
                if (!isfinite(ed)) {
                    bad = 1; /* the sample's step is rejected: its gradient is not used */
                    for (int q = 0; q < 12; q++)
                        gl[q] = 0;
                } else {
                    e = ed;
                }
            }
            T *cq = co + (jj * TPB_T + threadIdx.x) * 12;
            for (int q = 0; q < 12; q++)
                cq[q] = gl[q];
            if (bad)
                c->bad = 1;
            block_add(e, 0.0, &c->En, nullptr);
        }
        block_sync();
        if (ED_PHASE(1))
            reduce_samples<T, GATHER, SJ>(ctl, m, co, contrib, gr, j0, J);
    } else {
        for (int jj = 0; ED_PHASE(0) && jj < SJ && j0 + jj < J; jj++) {
            const int j = j0 + jj;
            SampleCtl *c = ctl + j;
            if (c->done)
                continue;
            const T *x = at(xr, c, j, n);
            T *g = at(gr, c, j, n);
            double e = 0;
            int s = sp.off[j] + (blockIdx.x - nbt) * blockDim.x + threadIdx.x;
            if (s < sp.off[j + 1]) {
                int v = sp.v[s];
                T ks = sp.stiff[s];
                for (int i = 0; i < 3; i++) {
                    T d = x[3 * (size_t)v + i] - sp.anchor[3 * (size_t)s + i];
                    e += 0.5 * (double)ks * (double)d * (double)d;
                    atomicAdd(&g[3 * (size_t)v + i], ks * d);
                }
            }
            block_add(e, 0.0, &c->En, nullptr);
        }
    }
    if (ED_PHASE(2))
        decide_if_last(dec, ctl, j0, J - j0 < SJ ? J - j0 : SJ);
}

// Hessian-vector product at the fixed state xf along v (ed_system_hvp):
// g += H v, and 1/2 v.H v (per tet, summed in double) added to En, its
// absolute value to Eabs. Springs: g_v += stiff v_v. Samples as k_tet_grad.
template <class T, bool GATHER, int SJ>
__global__ void __launch_bounds__(TPB_T, tet_min_blocks<T, true>())
    k_tet_hvp(SampleCtl *ctl, DMesh<T> m, DSprings<T> sp, VRef<T> xf, VRef<T> vr, VRef<T> gr,
              T *contrib, int nbt, int J, Decide dec)
{
    grid_dep_entry();
    const size_t n = 3 * (size_t)m.nv;
    const int j0 = blockIdx.y * SJ;
    if ((int)blockIdx.x < nbt) {
        __shared__ T co[SJ * 12 * TPB_T];
        const int t = blockIdx.x * blockDim.x + threadIdx.x;
        const bool live = t < m.nt;
        int vv[4] = {0, 0, 0, 0};
        T Bm[9], cc[3], vol = 0;
        if (ED_PHASE(0) && live)
            load_tet(m, t, vv, Bm, cc, &vol);
        for (int jj = 0; ED_PHASE(0) && jj < SJ && j0 + jj < J; jj++) {
            const int j = j0 + jj;
            SampleCtl *c = ctl + j;
            if (c->done)
                continue;
            T o[12] = {0};
            double q = 0;
            if (live) {
                T xs[12], ls[12];
                gather12(at(xf, c, j, n), vv, xs);
                gather12(at(vr, c, j, n), vv, ls);
                kern_hvp(cc, Bm, vol, xs, ls, o);
                for (int i = 0; i < 12; i++)
                    q += (double)ls[i] * (double)o[i];
            }
            T *cq = co + (jj * TPB_T + threadIdx.x) * 12;
            for (int i = 0; i < 12; i++)
                cq[i] = o[i];
            block_add(0.5 * q, 0.5 * fabs(q), &c->En, &c->Eabs);
        }
        block_sync();
        if (ED_PHASE(1))
            reduce_samples<T, GATHER, SJ>(ctl, m, co, contrib, gr, j0, J);
    } else {
        for (int jj = 0; ED_PHASE(0) && jj < SJ && j0 + jj < J; jj++) {
            const int j = j0 + jj;
            SampleCtl *c = ctl + j;
            if (c->done)
                continue;
            const T *vv_ = at(vr, c, j, n);
            T *g = at(gr, c, j, n);
            double q = 0, qa = 0;
            int s = sp.off[j] + (blockIdx.x - nbt) * blockDim.x + threadIdx.x;
            if (s < sp.off[j + 1]) {
                int v = sp.v[s];
                T ks = sp.stiff[s];
                for (int i = 0; i < 3; i++) {
                    T l = vv_[3 * (size_t)v + i], ol = ks * l;
                    double qt = (double)l * (double)ol;
                    q += qt;
                    qa += fabs(qt);
                    atomicAdd(&g[3 * (size_t)v + i], ol);
                }
            }
            block_add(0.5 * q, 0.5 * qa, &c->En, &c->Eabs);
        }
    }
    if (ED_PHASE(2))
        decide_if_last(dec, ctl, j0, J - j0 < SJ ? J - j0 : SJ);
}

// Entry e (0..5) of a packed symmetric 3x3 block (D00 D01 D02 D11 D12 D22)
// in the row-major 3x3 block: 0, 1, 2, 4, 5, 8.
__device__ __forceinline__ int packed_sym3(int e)
{
    return e < 3 ? e : e == 3 ? 4 : e == 4 ? 5 : 8;
}

// Block-Jacobi diagonal (ed_jacobi_blocks): per tet the 4 diagonal 3x3
// blocks of its Hessian (not projected) summed into D, springs adding stiff
// to the diagonal. D holds the upper triangle of each vertex's block,
// packed (D00 D01 D02 D11 D12 D22, 6 per vertex per sample): the CPU's
// inversion reads only those entries, and its inverse is symmetric, so
// k_vec reads 6 numbers per vertex instead of 9.
template <class T>
__global__ void __launch_bounds__(TPB_T)
    k_diag(SampleCtl *ctl, DMesh<T> m, DSprings<T> sp, VRef<T> xr, T *D, int nbt)
{
    grid_dep_entry();
    int j = blockIdx.y;
    SampleCtl *c = ctl + j;
    if (c->done)
        return;
    T *Dj = D + (size_t)j * 6 * m.nv;
    if ((int)blockIdx.x < nbt) {
        int t = blockIdx.x * blockDim.x + threadIdx.x;
        if (t >= m.nt)
            return;
        const T *x = at(xr, c, j, 3 * (size_t)m.nv);
        int vv[4];
        T Bm[9], cc[3], vol, xs[12], Dl[36];
        load_tet(m, t, vv, Bm, cc, &vol);
        gather12(x, vv, xs);
        kern_diag_blocks(cc, Bm, vol, xs, Dl);
        for (int a = 0; a < 4; a++)
            for (int e = 0; e < 6; e++)
                atomicAdd(&Dj[6 * (size_t)vv[a] + e], Dl[9 * a + packed_sym3(e)]);
    } else {
        int s = sp.off[j] + (blockIdx.x - nbt) * blockDim.x + threadIdx.x;
        if (s >= sp.off[j + 1])
            return;
        int v = sp.v[s];
        atomicAdd(&Dj[6 * (size_t)v + 0], sp.stiff[s]);
        atomicAdd(&Dj[6 * (size_t)v + 3], sp.stiff[s]);
        atomicAdd(&Dj[6 * (size_t)v + 5], sp.stiff[s]);
    }
}

// invert_spd3 of jacobi_precond.c: inverts a symmetric 3x3 block in place,
// returns 0 if it is positive definite.
__device__ __forceinline__ int invert_spd3(double *A)
{
    double a = A[0], b = A[1], c = A[2], d = A[4], e = A[5], f = A[8];
    double m0 = a, m1 = a * d - b * b;
    double det = a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d);
    if (!(m0 > 0 && m1 > 0 && det > 0))
        return -1;
    double inv[9] = {(d * f - e * e),
                     (c * e - b * f),
                     (b * e - c * d),
                     0,
                     (a * f - c * c),
                     (b * c - a * e),
                     0,
                     0,
                     (a * d - b * b)};
    inv[3] = inv[1];
    inv[6] = inv[2];
    inv[7] = inv[5];
    for (int i = 0; i < 9; i++)
        A[i] = inv[i] / det;
    return 0;
}

// Inverts the summed blocks in place (in double), with the CPU's fallback:
// a block that is not positive definite becomes diag(1/|D_ii|). Blocks
// packed as in k_diag, in and out.
template <class T>
__global__ void __launch_bounds__(TPB) k_invert(SampleCtl *ctl, T *D, int nv, int *nfallback)
{
    grid_dep_entry();
    int j = blockIdx.y;
    if (ctl[j].done)
        return;
    int v = blockIdx.x * blockDim.x + threadIdx.x;
    if (v >= nv)
        return;
    T *B = D + ((size_t)j * nv + v) * 6;
    double A[9], save[9];
    for (int e = 0; e < 6; e++)
        A[packed_sym3(e)] = (double)B[e];
    A[3] = A[1]; /* the lower triangle, which invert_spd3 does not read */
    A[6] = A[2];
    A[7] = A[5];
    for (int i = 0; i < 9; i++)
        save[i] = A[i];
    if (invert_spd3(A)) {
        atomicAdd(nfallback, 1);
        for (int i = 0; i < 9; i++)
            A[i] = 0;
        for (int i = 0; i < 3; i++) {
            double dii = fabs(save[4 * i]);
            A[4 * i] = dii > 0 ? 1.0 / dii : 0.0;
        }
    }
    for (int e = 0; e < 6; e++)
        B[e] = (T)A[packed_sym3(e)];
}

// ---- helpers over all samples (no `done` test) --------------------------------

// acc[j][idx] += sum_i a_i b_i (in double).
template <class T>
__global__ void __launch_bounds__(TPB)
    k_dot(SampleCtl *ctl, VRef<T> ar, VRef<T> br, double *acc, int idx, int nv)
{
    grid_dep_entry();
    int j = blockIdx.y;
    const SampleCtl *c = ctl + j;
    size_t n = 3 * (size_t)nv;
    int v = blockIdx.x * blockDim.x + threadIdx.x;
    double s = 0;
    if (v < nv) {
        const T *a = at(ar, c, j, n) + 3 * (size_t)v, *b = at(br, c, j, n) + 3 * (size_t)v;
        for (int i = 0; i < 3; i++)
            s += (double)a[i] * (double)b[i];
    }
    block_add(s, 0.0, &acc[j * NACC + idx], nullptr);
}

// Inside the inner loop with a tolerance: acc[j][A_RES2] += |g|^2 at the
// new iterate, for the samples that are not done (k_decide reads it).
template <class T>
__global__ void __launch_bounds__(TPB)
    k_res2(SampleCtl *ctl, VRef<T> gr, double *acc, int nv, Decide dec)
{
    grid_dep_entry();
    int j = blockIdx.y;
    const SampleCtl *c = ctl + j;
    if (c->done)
        return;
    size_t n = 3 * (size_t)nv;
    int v = blockIdx.x * blockDim.x + threadIdx.x;
    double s = 0;
    if (ED_PHASE(0) && v < nv) {
        const T *a = at(gr, c, j, n) + 3 * (size_t)v;
        for (int i = 0; i < 3; i++)
            s += (double)a[i] * (double)a[i];
    }
    if (ED_PHASE(0))
        block_add(s, 0.0, &acc[j * NACC + A_RES2], nullptr);
    if (ED_PHASE(1))
        decide_if_last(dec, ctl, j, 1);
}

// out = a - b, acc[j][idx] += |out|^2 (d = x - x_prev of eq. 14).
template <class T>
__global__ void __launch_bounds__(TPB)
    k_diff(SampleCtl *ctl, VRef<T> ar, VRef<T> br, VRef<T> outr, double *acc, int idx, int nv)
{
    grid_dep_entry();
    int j = blockIdx.y;
    const SampleCtl *c = ctl + j;
    size_t n = 3 * (size_t)nv;
    int v = blockIdx.x * blockDim.x + threadIdx.x;
    double s = 0;
    if (v < nv) {
        const T *a = at(ar, c, j, n) + 3 * (size_t)v, *b = at(br, c, j, n) + 3 * (size_t)v;
        T *o = at(outr, c, j, n) + 3 * (size_t)v;
        for (int i = 0; i < 3; i++) {
            T d = a[i] - b[i];
            o[i] = d;
            s += (double)d * (double)d;
        }
    }
    block_add(s, 0.0, &acc[j * NACC + idx], nullptr);
}

// Warm starts (section 5.3), eta from the sample's control block:
// mode 0: out = x + eta (x - xp) (all samples);
// mode 1: out = x for the samples that restart (retry);
// mode 2: out = eta x, or 0 where r = 0 (adjoint).
template <class T>
__global__ void __launch_bounds__(TPB)
    k_warm(SampleCtl *ctl, VRef<T> xr, VRef<T> xpr, VRef<T> outr, int nv, int mode)
{
    grid_dep_entry();
    int j = blockIdx.y;
    const SampleCtl *c = ctl + j;
    if (mode == 1 && !c->retry)
        return;
    int v = blockIdx.x * blockDim.x + threadIdx.x;
    if (v >= nv)
        return;
    size_t n = 3 * (size_t)nv;
    const T *x = at(xr, c, j, n) + 3 * (size_t)v;
    T *o = at(outr, c, j, n) + 3 * (size_t)v;
    if (mode == 0) {
        const T *xp = at(xpr, c, j, n) + 3 * (size_t)v;
        T eta = (T)c->eta;
        for (int i = 0; i < 3; i++)
            o[i] = x[i] + eta * (x[i] - xp[i]);
    } else if (mode == 1) {
        for (int i = 0; i < 3; i++)
            o[i] = x[i];
    } else {
        T eta = (T)c->eta;
        for (int i = 0; i < 3; i++)
            o[i] = c->zero ? (T)0 : eta * x[i];
    }
}

// out = src (all samples); with zero_flag, 0 where the sample's r = 0.
template <class T>
__global__ void __launch_bounds__(TPB)
    k_copy(SampleCtl *ctl, VRef<T> src, VRef<T> dst, int nv, int zero_flag)
{
    grid_dep_entry();
    int j = blockIdx.y;
    const SampleCtl *c = ctl + j;
    int v = blockIdx.x * blockDim.x + threadIdx.x;
    if (v >= nv)
        return;
    size_t n = 3 * (size_t)nv;
    const T *s = at(src, c, j, n) + 3 * (size_t)v;
    T *d = at(dst, c, j, n) + 3 * (size_t)v;
    int z = zero_flag && c->zero;
    for (int i = 0; i < 3; i++)
        d[i] = z ? (T)0 : s[i];
}

// Misfit (ed_misfit): acc[j][idx] += sum |x_v - y|^2 over the sample's
// markers (in double); r (if non-NULL, zeroed) += S^T (S x - y). With x the
// displacement u, y holds the marker's offset from its vertex's rest
// position (y - X_v), so that x_v - y is the same difference.
template <class T>
__global__ void __launch_bounds__(TPB)
    k_misfit(SampleCtl *ctl, const int *__restrict__ off, const int *__restrict__ mv,
             const double *__restrict__ y, VRef<T> xr, T *r, double *acc, int idx, int nv)
{
    grid_dep_entry();
    int j = blockIdx.y;
    const SampleCtl *c = ctl + j;
    size_t n = 3 * (size_t)nv;
    const T *x = at(xr, c, j, n);
    int q = off[j] + blockIdx.x * blockDim.x + threadIdx.x;
    double s = 0;
    if (q < off[j + 1]) {
        int v = mv[q];
        for (int i = 0; i < 3; i++) {
            double d = (double)x[3 * (size_t)v + i] - y[3 * (size_t)q + i];
            s += d * d;
            if (r)
                atomicAdd(&r[(size_t)j * n + 3 * (size_t)v + i], (T)d);
        }
    }
    block_add(s, 0.0, &acc[j * NACC + idx], nullptr);
}

// Gradient contraction (ed_system_dgrad_dk_dot with w = -1, summed over
// the samples that are ok): grad[t] = -sum_j g_t(x_j) . lam_j, where g_t is
// the gradient of vol * sum_i dir_i phi_i. One thread per tet, looping
// over the samples (no atomics, deterministic).
template <class T>
__global__ void __launch_bounds__(TPB_S)
    k_dgrad(const SampleCtl *ctl, DMesh<T> m, const T *__restrict__ x, const T *__restrict__ lam,
            double *grad, int J)
{
    grid_dep_entry();
    int t = blockIdx.x * blockDim.x + threadIdx.x;
    if (t >= m.nt)
        return;
    int vv[4];
    T Bm[9], cc[3], vol;
    load_tet(m, t, vv, Bm, cc, &vol);
    size_t n = 3 * (size_t)m.nv;
    double s = 0;
    for (int j = 0; j < J; j++) {
        if (!ctl[j].ok)
            continue;
        T xs[12], ls[12], gl[12];
        gather12(x + (size_t)j * n, vv, xs);
        gather12(lam + (size_t)j * n, vv, ls);
        kern_energy_grad(m.dir, Bm, vol, xs, gl);
        double sj = 0;
        for (int i = 0; i < 12; i++)
            sj += (double)gl[i] * (double)ls[i];
        s += sj;
    }
    grad[t] = -s;
}

// ---- per-sample control kernels (one thread per sample) ----------------------

// Start of a call: every sample active and ok, accumulators cleared.
__global__ void k_reset(SampleCtl *ctl, int J)
{
    grid_dep_entry();
    int j = blockIdx.x * blockDim.x + threadIdx.x;
    if (j >= J)
        return;
    SampleCtl *c = ctl + j;
    c->En = c->Eabs = 0;
    c->done = c->bad = c->retry = c->zero = 0;
    c->ok = 1;
    c->resets = c->iters = 0;
    c->eta = 0;
}

// eta of eq. 14 (ed_eta_linearized, clamped to [0, eta0] as fit_state.c's
// eta_optimal), or the fixed one. acc holds d.d, hd.grad and hd.hd; En and
// bad hold the energy evaluation at x (plus 1/2 d.Hd from the hvp, which is
// finite exactly when x is not inverted).
__global__ void k_eta(SampleCtl *ctl, const Params *p, const double *acc, int J)
{
    grid_dep_entry();
    int j = blockIdx.x * blockDim.x + threadIdx.x;
    if (j >= J)
        return;
    SampleCtl *c = ctl + j;
    double eta;
    if (p->eta_opt) {
        const double *a = acc + j * NACC;
        double dd = a[A_DD], num = -a[A_NUM], den = a[A_DEN];
        if (dd == 0 || c->bad || !isfinite(c->En))
            eta = 0;
        else
            eta = den > 0 ? num / den : 0;
        if (!(eta > 0))
            eta = 0;
        if (eta > p->eta0)
            eta = p->eta0;
    } else {
        eta = p->eta_fixed;
    }
    c->eta = eta;
    c->En = c->Eabs = 0;
    c->bad = 0;
}

// After the evaluation at the start of a solve.
// phase 0 (forward, at the warm start): keep a finite start (held, done = 1,
//   during the retry pass); an inverted one with eta > 0 retries from x
//   with eta = 0 (fs_forward_trial); an inverted one at eta = 0 fails.
// phase 1 (forward, after the retry pass): start the iteration of every
//   sample that is ok.
// phase 2 (adjoint, at the warm start): start the iteration (samples with
//   r = 0 stay done).
__global__ void k_start(SampleCtl *ctl, const Params *p, double *acc, const double *fnorm, int J,
                        int phase)
{
    grid_dep_entry();
    int j = blockIdx.x * blockDim.x + threadIdx.x;
    if (j >= J)
        return;
    SampleCtl *c = ctl + j;
    double E = c->bad ? INFINITY : c->En;
    if (phase == 0) {
        c->retry = 0;
        if (isfinite(E)) {
            c->E = E;
            c->done = 1;
        } else if (c->eta > 0) {
            c->retry = 1;
            c->eta = 0;
            c->done = 0;
        } else {
            c->ok = 0;
            c->done = 1;
        }
    } else if (phase == 1) {
        if (c->retry) {
            if (isfinite(E))
                c->E = E;
            else
                c->ok = 0;
        }
        c->done = !c->ok;
        if (c->ok) {
            begin_iter(c, p);
        } else {
            /* the trial of a failed sample is its (inverted) start, as on the CPU */
            c->slot[S_XC] = 0;
            c->slot[S_GC] = 0;
        }
    } else {
        c->E = E;
        c->done = c->zero;
        begin_iter(c, p);
    }
    if (phase > 0) {
        if (phase == 1)
            c->bn = fnorm[j];
        // with a tolerance, a start that meets it runs no iteration (the
        // CPU's test before each step); acc[A_RES2] holds |g|^2 at the start
        // and is cleared for the loop's own sums
        double *res2 = acc + j * NACC + A_RES2;
        if (p->tol > 0 && !c->done && sqrt(*res2) / c->bn <= p->tol)
            c->done = 1;
        *res2 = 0;
    }
    c->En = c->Eabs = 0;
    c->bad = 0;
}

// Adjoint start: r = 0 samples get lam = 0 and no iterations; eta from the host.
__global__ void k_adj_begin(SampleCtl *ctl, const double *acc, const double *eta, int J)
{
    grid_dep_entry();
    int j = blockIdx.x * blockDim.x + threadIdx.x;
    if (j >= J)
        return;
    SampleCtl *c = ctl + j;
    c->zero = acc[j * NACC + A_RN2] == 0;
    c->done = c->zero;
    c->eta = eta[j];
    c->bn = sqrt(acc[j * NACC + A_RN2]);
}

// The adjoint's optimal eta (ed_eta_adjoint) on top of the host's eta_h:
// acc holds r.H lam and |H lam|^2 of the unscaled lam, so the factor for
// eta_h lam (what adjoint_chebyshev scales) is e = r.H lam / (eta_h |H lam|^2),
// clamped to [0, eta_max] (0 when not finite); eta = eta_h e. Clears the
// evaluation's energy sums for the warm start's own.
__global__ void k_adj_eta(SampleCtl *ctl, const double *acc, double eta_max, int J)
{
    grid_dep_entry();
    int j = blockIdx.x * blockDim.x + threadIdx.x;
    if (j >= J)
        return;
    SampleCtl *c = ctl + j;
    const double *a = acc + j * NACC;
    double num = a[A_NUM], den = c->eta * a[A_DEN];
    double e = den > 0 ? num / den : 0;
    if (!(e > 0) || !isfinite(e))
        e = 0;
    if (e > eta_max)
        e = eta_max;
    c->eta *= e;
    c->En = c->Eabs = 0;
    c->bad = 0;
}

// End of a call: ok and the outputs.
// mode 0 (forward): ok = started && |g|^2 finite && misfit finite;
// mode 1 (adjoint): ok = r = 0 || |H lam - r|^2 finite.
__global__ void k_finish(SampleCtl *ctl, const double *acc, SampleOut *out, int J, int mode)
{
    grid_dep_entry();
    int j = blockIdx.x * blockDim.x + threadIdx.x;
    if (j >= J)
        return;
    SampleCtl *c = ctl + j;
    const double *a = acc + j * NACC;
    double mis = 0.5 * a[A_MIS];
    int ok;
    if (mode == 0)
        ok = c->ok && isfinite(a[A_RES2]) && isfinite(mis);
    else
        ok = c->zero || (c->ok && isfinite(a[A_RES2]));
    c->ok = ok;
    out[j].misfit = mis;
    out[j].eta = c->eta;
    out[j].rel_res = c->bn > 0 ? sqrt(a[A_RES2]) / c->bn : 0.0;
    out[j].ok = ok;
    out[j].resets = c->resets;
    out[j].iters = c->iters;
    out[j].pad = 0;
}

// With a tolerance: the number of samples still iterating, into *n (the
// host stops launching blocks of iterations at 0).
__global__ void k_active(const SampleCtl *ctl, int J, int *n)
{
    grid_dep_entry();
    if (blockIdx.x != 0 || threadIdx.x != 0)
        return;
    int a = 0;
    for (int j = 0; j < J; j++)
        a += !ctl[j].done;
    *n = a;
}

} // namespace edg
