// GPU Type-II solvers for all samples at once (API in gpu.h, kernels in
// gpu_kernels.cuh).
//
// One call = a fixed sequence of launches into one stream, with a single
// synchronisation at the end (to read back per-sample scalars or the
// gradient). The inner loop is A (or B) repetitions of three kernels
//   k_vec<STEP>  -> the Jacobi+Chebyshev step and the linear terms
//   k_tet_*      -> elastic (and spring) energy/gradient or Hessian product
//   k_decide     -> per-sample safeguard: accept, or undo and restart
// replayed from CUDA graphs of c.graph_block iterations when graphs are on,
// each kernel a programmatic dependent of the one before it when c.pdl.
//
// Precision. In double mode every step is the CPU's (forward_chebyshev.c,
// adjoint_chebyshev.c, warm_start.c, fit_state.c), up to the order of
// floating-point sums (atomics) and FMA contraction inside the kernels, so
// results agree with the CPU to rounding (~1e-14 relative in the host
// emulation, gpu_emulate.h), unless a safeguard test lands within rounding
// of its threshold. The Chebyshev weights and the safeguard threshold are
// computed with the CPU's operations, bit for bit. In float mode (use_float):
//   - states, D^-1, gradients and Hessian products are float and use the
//     ed_k_*_f kernels;
//   - the forward energy that the safeguard monitors is evaluated per tet
//     in double from the float displacements (tet_energy_double), so the
//     safeguard means what it means on the CPU;
//   - the adjoint's quadratic is Q = -r.lam + 1/2 sum_t lam_t.(H_t lam_t),
//     the per-tet products of float results summed in double; a rise
//     counts only above 64 FLT_EPSILON sum_t |lam_t.H_t lam_t| / 2 (plus
//     the CPU's ED_CHEB_RISE_TOL |Q|), the float noise level of Q, since otherwise
//     rounding alone would trigger resets and shrink alpha near convergence;
//   - energies, quadratics, misfits and dot products accumulate in double.
//
// States. The forward's states (x, x_prev, the trial and the pools' copies)
// are displacements u = x - X on the device, in both precisions; the host
// sees positions (states_io converts in double). In float this is what
// keeps the states' rounding independent of where the mesh lies: a float
// position is rounded to FLT_EPSILON |x|, so an edge vector, and F, carry
// an error FLT_EPSILON |x| / h that a translation of the mesh alone makes
// as large as one likes, while a displacement's error is FLT_EPSILON |u|.
// (The safeguard's tolerance, ED_CHEB_RISE_TOL |E|, still moves with the
// mesh, through -f_ext.X in E, as on the CPU.) Springs
// and markers are stored as offsets from their vertex's rest position, and
// the energy's constant -f_ext.X is added per sample (k_vec), so energies,
// misfits and residuals are the CPU's. The adjoint's lam is not a position
// and is stored as is.
#ifdef ED_GPU_EMULATE
#include "gpu_emulate.h" /* host emulation for machines without a GPU (CI) */
#else
#include <cuda_runtime.h>
#endif
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <algorithm>
#include <cstdint>
#include <vector>

extern "C" {
#include "gpu.h"
#include "log.h"
}

#include "gpu_kernels.cuh"

using namespace edg;

namespace
{

constexpr int GRAPH_BLOCK = 16; // iterations per CUDA graph (EDBENCH_GPU_GRAPH_BLOCK)
constexpr int MAX_ALLOCS = 64;

#define CK(call)                                                                                   \
    do {                                                                                           \
        cudaError_t e_ = (call);                                                                   \
        if (e_ != cudaSuccess)                                                                     \
            return ed_errf(err, "CUDA: %s: %s (%s:%d)", #call, cudaGetErrorString(e_), __FILE__,   \
                           __LINE__);                                                              \
    } while (0)

static inline unsigned nblk(long n, int tpb)
{
    return (unsigned)((n + tpb - 1) / tpb);
}

// Common (precision-independent) part of a context.
struct Base {
    int use_float = 0;
    int J = 0, nv = 0, nt = 0;
    size_t n = 0; // 3 nv
    int nspr = 0, max_spr = 0, nmk = 0, max_mk = 0;
    int gather = 0, graphs = 1, batch = 0;
    int pdl = 0;                   // programmatic dependent launches (grid_dep_entry)
    int graph_block = GRAPH_BLOCK; // iterations per CUDA graph
    double tol = 0; // > 0: inner solves stop at this relative residual (ed_gpu_set_tolerance)
    cudaStream_t st = nullptr;
    cudaEvent_t e0 = nullptr, e1 = nullptr;
    void *allocs[MAX_ALLOCS];
    int nalloc = 0;
    ed_gpu_stats stats;
    double cur_bytes = 0;                  // bytes of the current call
    long launches = 0;                     // kernels launched (or replayed) in total
    int have_ck[ED_GPU_CHECKPOINTS] = {0}; // slot s holds a saved state
    std::vector<int> res_fwd, res_adj;     // per-sample resets of the last calls
    std::vector<int> it_fwd, it_adj;       // per-sample iterations of the last calls
    std::vector<double> rr_fwd, rr_adj;    // per-sample relative residuals at their end
    // The device numbering (see renumber()): device vertex i is the mesh's
    // vertex v_old[i], device tet t is the mesh's tet t_old[t].
    std::vector<int> v_old, t_old;
    int order_used = ED_GPU_ORDER_MORTON; // ED_GPU_ORDER_MORTON or _MESH
    std::vector<double> X;                // rest positions in the device numbering (3 nv)
    // A per-vertex 3-vector from the mesh's numbering to the device's, and back.
    template <class T> void to_device_order(const double *h, T *d) const
    {
        for (int v = 0; v < nv; v++)
            for (int i = 0; i < 3; i++)
                d[3 * (size_t)v + i] = (T)h[3 * (size_t)v_old[v] + i];
    }
    template <class T> void to_mesh_order(const T *d, double *h) const
    {
        for (int v = 0; v < nv; v++)
            for (int i = 0; i < 3; i++)
                h[3 * (size_t)v_old[v] + i] = (double)d[3 * (size_t)v + i];
    }
    virtual ~Base()
    {
    }
};

template <class T> struct Ctx : Base {
    // mesh and data
    int4 *tet = nullptr;
    T *Bm = nullptr, *vol = nullptr, *k = nullptr;
    double base[3], dir[3];
    // block-reduced scatter (DMesh, reduce_slots in gpu_kernels.cuh)
    int *bs_off = nullptr, *sc_ptr = nullptr, *sc_v = nullptr, *sc_dst = nullptr;
    unsigned short *sc_ent = nullptr;
    int nrun = 0;         // slots in all, = the gather variant's stored sums per sample
    int *vptr = nullptr;  // gather variant: vertex v's sums are [vptr[v], vptr[v+1])
    T *contrib = nullptr; // gather variant: 3 nrun per sample
    int *spr_off = nullptr, *spr_v = nullptr;
    T *spr_a = nullptr, *spr_k = nullptr;
    int *mk_off = nullptr, *mk_v = nullptr;
    double *mk_y = nullptr;
    T *fext = nullptr;
    // states (J n each): accepted, previous, trial, adjoint, adjoint's copy of x
    T *x = nullptr, *xprev = nullptr, *xt = nullptr, *lam = nullptr, *xa = nullptr;
    // checkpoint slots (ED_GPU_CHECKPOINTS; each allocated at its first save)
    T *ck_x[ED_GPU_CHECKPOINTS] = {}, *ck_xprev[ED_GPU_CHECKPOINTS] = {},
      *ck_lam[ED_GPU_CHECKPOINTS] = {};
    // workspace
    T *P3 = nullptr, *P2 = nullptr, *Dinv = nullptr, *r = nullptr, *aux = nullptr;
    SampleCtl *ctl = nullptr;
    Params *prm = nullptr;
    double *acc = nullptr, *eta = nullptr, *grad = nullptr;
    SampleOut *out = nullptr;
    int *nfallback = nullptr;
    double *fnorm = nullptr;  // |f_ext| per sample (ed_system's fext_norm)
    double *fX = nullptr;     // f_ext.X per sample (k_vec: the energy's constant)
    int *nact = nullptr;      // with a tolerance: samples still iterating (k_active)
    unsigned *dcnt = nullptr; // per grid row: blocks finished (decide_if_last), 0 between launches
    int fused_decide = 0;     // the decision inside the iteration's last kernel
    // pinned host staging
    Params *h_prm = nullptr;
    T *h_k = nullptr;
    double *h_eta = nullptr, *h_grad = nullptr;
    SampleOut *h_out = nullptr;
    int *h_nact = nullptr;
    // CUDA graphs of graph_block iterations: [0] forward, [1] adjoint
    cudaGraphExec_t gexec[2] = {nullptr, nullptr};
    long g_launches[2] = {0, 0};
    double g_bytes[2] = {0, 0};

    ~Ctx() override
    {
        for (int m = 0; m < 2; m++)
            if (gexec[m])
                cudaGraphExecDestroy(gexec[m]);
        for (int i = 0; i < nalloc; i++)
            cudaFree(allocs[i]);
        if (h_prm)
            cudaFreeHost(h_prm);
        if (h_k)
            cudaFreeHost(h_k);
        if (h_eta)
            cudaFreeHost(h_eta);
        if (h_grad)
            cudaFreeHost(h_grad);
        if (h_out)
            cudaFreeHost(h_out);
        if (h_nact)
            cudaFreeHost(h_nact);
        if (e0)
            cudaEventDestroy(e0);
        if (e1)
            cudaEventDestroy(e1);
        if (st)
            cudaStreamDestroy(st);
    }

    DMesh<T> mesh() const
    {
        DMesh<T> m;
        m.tet = tet;
        m.bs_off = bs_off;
        m.sc_ptr = sc_ptr;
        m.sc_v = sc_v;
        m.sc_dst = sc_dst;
        m.sc_ent = sc_ent;
        m.nrun = nrun;
        m.Bm = Bm;
        m.vol = vol;
        m.k = k;
        m.nt = nt;
        m.nv = nv;
        for (int i = 0; i < 3; i++) {
            m.base[i] = (T)base[i];
            m.dir[i] = (T)dir[i];
            m.based[i] = base[i];
            m.dird[i] = dir[i];
        }
        return m;
    }
    DSprings<T> springs() const
    {
        return DSprings<T>{spr_off, spr_v, spr_a, spr_k};
    }
};

} // namespace

struct ed_gpu {
    Base *b;
};

namespace
{

template <class P> static int dalloc(Base &c, P **p, size_t count, ed_err *err)
{
    *p = nullptr;
    if (c.nalloc >= MAX_ALLOCS)
        return ed_errf(err, "GPU: too many allocations");
    void *q = nullptr;
    cudaError_t e = cudaMalloc(&q, (count ? count : 1) * sizeof(P));
    if (e != cudaSuccess)
        return ed_errf(err, "CUDA: allocating %zu bytes on the device: %s", count * sizeof(P),
                       cudaGetErrorString(e));
    c.allocs[c.nalloc++] = q;
    *p = (P *)q;
    return 0;
}

template <class P> static int upload(P *d, const P *h, size_t count, ed_err *err)
{
    CK(cudaMemcpy(d, h, count * sizeof(P), cudaMemcpyHostToDevice));
    return 0;
}

// Launches a kernel into the context's stream, counting it and its traffic.
// nph: the kernel's phases around block-wide barriers (ED_PHASE in
// gpu_kernels.cuh), which only the host emulation runs one by one.
template <class... P, class... A>
static int launch_n(Base &c, int nph, void (*kern)(P...), dim3 grid, int tpb, double bytes,
                    ed_err *err, A... args)
{
    if (grid.x == 0 || grid.y == 0)
        return 0;
#ifdef ED_GPU_EMULATE
    ed_emu_launch(kern, grid, tpb, nph, args...);
#else
    (void)nph;
    if (c.pdl) {
        cudaLaunchAttribute at;
        at.id = cudaLaunchAttributeProgrammaticStreamSerialization;
        at.val.programmaticStreamSerializationAllowed = 1;
        cudaLaunchConfig_t cfg = {};
        cfg.gridDim = grid;
        cfg.blockDim = dim3((unsigned)tpb);
        cfg.stream = c.st;
        cfg.attrs = &at;
        cfg.numAttrs = 1;
        CK(cudaLaunchKernelEx(&cfg, kern, args...));
    } else {
        kern<<<grid, tpb, 0, c.st>>>(args...);
    }
#endif
    c.launches++;
    c.cur_bytes += bytes;
    CK(cudaGetLastError());
    return 0;
}

template <class... P, class... A>
static int launch(Base &c, void (*kern)(P...), dim3 grid, int tpb, double bytes, ed_err *err,
                  A... args)
{
    return launch_n(c, 1, kern, grid, tpb, bytes, err, args...);
}

// ---- traffic estimates (bytes loaded + stored; atomics count twice) ---------
template <class T> struct Traffic {
    static constexpr double S = sizeof(T);
    // per (sample, vertex) of k_vec: the step reads x, x_prev, g, D^-1 (6,
    // packed) and writes x_new (18 S), else x is read (3 S); b is read (3 S)
    // and g written (3 S)
    static double vec(bool step, bool lin)
    {
        return (step ? 18 : 3) * S + (lin ? 3 * S : 0) + 3 * S;
    }
    // per (sample, tet) of the tet kernels: indices, Bm, vol, k (once per
    // sj samples in the batched kernels), gathered vectors; then per
    // (sample, corner) its entry of the block's slot lists (2 bytes), and
    // per (sample, slot) the list bounds and target (12 bytes) and the 3
    // sums (atomic: load + store; gather: store)
    static double tet(int nvec, bool gather, double slots_per_tet, int sj)
    {
        return (16 + 11 * S) / sj + 12 * S * nvec + 4 * 2 +
               slots_per_tet * (12 + (gather ? 3 : 6) * S);
    }
    static double spring(int nvec)
    {
        return 4 + 4 * S + 3 * S * nvec + 6 * S;
    }
    // per sample of k_gather: the run bounds and g (load + store) per
    // vertex, the 3 stored sums per run position
    static double gatherk(int nv, int nrun)
    {
        return nv * (8 + 6 * S) + (double)nrun * 3 * S;
    }
};

// One pass of a tet kernel over all samples: energy + gradient at x into g
// (hvp = 0), or g += H(xfix) x (hvp = 1); then, in the gather variant, the
// per-vertex sums.
template <class T, bool GATHER, int SJ>
static int tet_kernel(Ctx<T> &c, int hvp, VRef<T> xfix, VRef<T> x, VRef<T> g, double bytes,
                      Decide dec, ed_err *err)
{
    const unsigned nbt = nblk(c.nt, TPB_T), nbs = nblk(c.max_spr, TPB_T);
    const dim3 gt(nbt + nbs, nblk(c.J, SJ));
    if (hvp)
        return launch_n(c, 3, k_tet_hvp<T, GATHER, SJ>, gt, TPB_T, bytes, err, c.ctl, c.mesh(),
                        c.springs(), xfix, x, g, c.contrib, (int)nbt, c.J, dec);
    return launch_n(c, 3, k_tet_grad<T, GATHER, SJ>, gt, TPB_T, bytes, err, c.ctl, c.mesh(),
                    c.springs(), x, g, c.contrib, (int)nbt, c.J, dec);
}

// One pass of a tet kernel over all samples: energy + gradient at x into g
// (hvp = 0), or g += H(xfix) x (hvp = 1); then, in the gather variant, the
// per-vertex sums. dec: the decision fused into the pass's last kernel
// (cnt == nullptr: none).
template <class T>
static int tet_pass(Ctx<T> &c, int hvp, VRef<T> xfix, VRef<T> x, VRef<T> g, Decide dec, ed_err *err)
{
    const Decide none = {nullptr, nullptr, nullptr}, dtet = c.gather ? none : dec;
    typedef Traffic<T> Tr;
    constexpr int SB = tet_batch<T>();
    const int J = c.J, nv = c.nv, nt = c.nt;
    double bytes =
        (double)J * nt * Tr::tet(hvp ? 2 : 1, c.gather, (double)c.nrun / nt, c.batch ? SB : 1) +
        (double)c.nspr * Tr::spring(1);
    int rc;
    if (c.gather)
        rc = c.batch ? tet_kernel<T, true, SB>(c, hvp, xfix, x, g, bytes, dtet, err)
                     : tet_kernel<T, true, 1>(c, hvp, xfix, x, g, bytes, dtet, err);
    else
        rc = c.batch ? tet_kernel<T, false, SB>(c, hvp, xfix, x, g, bytes, dtet, err)
                     : tet_kernel<T, false, 1>(c, hvp, xfix, x, g, bytes, dtet, err);
    if (rc)
        return -1;
    if (!c.gather)
        return 0;
    return launch_n(c, 2, k_gather<T>, dim3(nblk(nv, TPB), J), TPB,
                    (double)J * Tr::gatherk(nv, c.nrun), err, c.ctl, (const int *)c.vptr,
                    (const T *)c.contrib, g, nv, c.nrun, dec);
}

// The per-sample constant that k_vec adds with the linear term -b.x: the
// forward's -f_ext.X (its states are displacements), none for the adjoint.
template <class T> static const double *linear_constant(const Ctx<T> &c, const T *b)
{
    return b == c.fext ? c.fX : nullptr;
}

// One inner iteration for all samples (mode 0 forward, 1 adjoint): the
// step (k_vec), the tet pass, with a tolerance |g|^2 (k_res2), and the
// per-sample decision: its own launch, or with c.fused_decide
// (EDBENCH_GPU_FUSED=1) fused into the last of these kernels.
template <class T> static int iteration(Ctx<T> &c, int mode, ed_err *err)
{
    typedef Traffic<T> Tr;
    const int J = c.J, nv = c.nv;
    VRef<T> xc = vslot(c.P3, 3, S_XC), xp = vslot(c.P3, 3, S_XP), xn = vslot(c.P3, 3, S_XN);
    VRef<T> gcur = vslot(c.P2, 2, S_GC), gnew = vslot(c.P2, 2, S_GN);
    const T *b = mode == 0 ? c.fext : c.r;
    const Decide none = {nullptr, nullptr, nullptr},
                 dec = c.fused_decide ? Decide{c.prm, c.acc, c.dcnt} : none;
    if (launch(c, k_vec<T, true>, dim3(nblk(nv, TPB), J), TPB, (double)J * nv * Tr::vec(true, true),
               err, c.ctl, xc, xp, gcur, (const T *)c.Dinv, xn, gnew, b, linear_constant(c, b),
               nv) ||
        tet_pass(c, mode, vfixed(c.xa, 1, 0), xn, gnew, c.tol > 0 ? none : dec, err))
        return -1;
    if (c.tol > 0 && launch_n(c, 2, k_res2<T>, dim3(nblk(nv, TPB), J), TPB,
                              (double)J * nv * 3 * sizeof(T), err, c.ctl, gnew, c.acc, nv, dec))
        return -1;
    if (c.fused_decide)
        return 0;
    return launch(c, k_decide, dim3(nblk(J, TPB_S)), TPB_S, (double)J * 2 * sizeof(SampleCtl), err,
                  c.ctl, (const Params *)c.prm, c.acc, J);
}

// Captures c.graph_block iterations into c.gexec[mode], once: every kernel
// argument is fixed for the context's lifetime (per-call values live in
// device memory). If the capture itself fails, graphs are switched off
// and the loop runs from plain launches (nothing was executed meanwhile).
template <class T> static int capture(Ctx<T> &c, int mode, ed_err *err)
{
    long l0 = c.launches;
    double b0 = c.cur_bytes;
    cudaGraph_t graph = nullptr;
    cudaError_t ce = cudaStreamBeginCapture(c.st, cudaStreamCaptureModeThreadLocal);
    int rc = 0;
    if (ce == cudaSuccess) {
        for (int i = 0; i < c.graph_block && !rc; i++)
            rc = iteration(c, mode, err);
        ce = cudaStreamEndCapture(c.st, &graph);
    }
    if (ce == cudaSuccess && !rc)
        ce = cudaGraphInstantiate(&c.gexec[mode], graph, 0);
    if (graph)
        cudaGraphDestroy(graph);
    c.g_launches[mode] = c.launches - l0;
    c.g_bytes[mode] = c.cur_bytes - b0;
    c.launches = l0;
    c.cur_bytes = b0;
    if (ce != cudaSuccess || rc) {
        (void)cudaGetLastError(); // a failed capture is not a sticky error
        c.gexec[mode] = nullptr;
        c.graphs = 0;
        ed_log(1, "GPU: CUDA graph capture failed (%s%s); using plain launches",
               ce != cudaSuccess ? cudaGetErrorString(ce) : "", rc && err ? err->msg : "");
    }
    return 0;
}

// With a tolerance: 1 while some sample still iterates (a sync per call).
template <class T> static int any_active(Ctx<T> &c, int *active, ed_err *err)
{
    if (launch(c, k_active, dim3(1), 1, 0, err, (const SampleCtl *)c.ctl, c.J, c.nact))
        return -1;
    CK(cudaMemcpyAsync(c.h_nact, c.nact, sizeof(int), cudaMemcpyDeviceToHost, c.st));
    CK(cudaStreamSynchronize(c.st));
    *active = *c.h_nact > 0;
    return 0;
}

// Runs `iters` iterations of the inner loop (mode 0 forward, 1 adjoint).
// With a tolerance, `iters` is the cap: after every block of c.graph_block
// iterations the host asks whether a sample still iterates (samples that
// are done skip the kernels, so a block past a sample's stop leaves it as
// it is).
template <class T> static int run_iterations(Ctx<T> &c, int mode, int iters, ed_err *err)
{
    int done = 0, active = 1;
    if (c.tol > 0 && any_active(c, &active, err))
        return -1;
    if (c.graphs && iters >= c.graph_block) {
        if (!c.gexec[mode] && capture(c, mode, err))
            return -1;
        for (; active && c.gexec[mode] && done + c.graph_block <= iters; done += c.graph_block) {
            CK(cudaGraphLaunch(c.gexec[mode], c.st));
            c.launches += c.g_launches[mode];
            c.cur_bytes += c.g_bytes[mode];
            if (c.tol > 0 && any_active(c, &active, err))
                return -1;
        }
    }
    for (; active && done < iters; done++) {
        if (iteration(c, mode, err))
            return -1;
        if (c.tol > 0 && (done + 1) % c.graph_block == 0 && any_active(c, &active, err))
            return -1;
    }
    return 0;
}

template <class T> static void drop_graphs(Ctx<T> &c)
{
    for (int m = 0; m < 2; m++)
        if (c.gexec[m]) {
            cudaGraphExecDestroy(c.gexec[m]);
            c.gexec[m] = nullptr;
        }
}

// Block-Jacobi D^-1 at x for the active samples (ed_jacobi_blocks).
template <class T> static int jacobi_blocks(Ctx<T> &c, VRef<T> x, ed_err *err)
{
    const int J = c.J, nv = c.nv, nt = c.nt;
    const unsigned nbt = nblk(nt, TPB_T), nbs = nblk(c.max_spr, TPB_T);
    const double S = sizeof(T);
    CK(cudaMemsetAsync(c.Dinv, 0, sizeof(T) * 6 * (size_t)nv * J, c.st));
    if (launch(c, k_diag<T>, dim3(nbt + nbs, J), TPB_T,
               (double)J * nt * (16 + 23 * S + 48 * S) + J * 6.0 * nv * S, err, c.ctl, c.mesh(),
               c.springs(), x, c.Dinv, (int)nbt))
        return -1;
    return launch(c, k_invert<T>, dim3(nblk(nv, TPB), J), TPB, (double)J * nv * 12 * S, err, c.ctl,
                  c.Dinv, nv, c.nfallback);
}

// Energy (forward) or quadratic (adjoint) evaluation at a start state:
// g = -b at x (-b.x into En), then the tet kernel's part.
template <class T>
static int evaluate(Ctx<T> &c, int hvp, VRef<T> xfix, VRef<T> x, VRef<T> g, const T *b, ed_err *err)
{
    typedef Traffic<T> Tr;
    const int J = c.J, nv = c.nv;
    VRef<T> unused = vfixed(c.P3, 3, 0);
    if (launch(c, k_vec<T, false>, dim3(nblk(nv, TPB), J), TPB,
               (double)J * nv * Tr::vec(false, b != nullptr), err, c.ctl, unused, unused, unused,
               (const T *)c.Dinv, x, g, b, linear_constant(c, b), nv))
        return -1;
    return tet_pass(c, hvp, xfix, x, g, Decide{nullptr, nullptr, nullptr}, err);
}

template <class T> static int upload_k(Ctx<T> &c, const double *k, ed_err *err)
{
    for (int t = 0; t < c.nt; t++)
        c.h_k[t] = (T)k[c.t_old[t]];
    CK(cudaMemcpyAsync(c.k, c.h_k, sizeof(T) * c.nt, cudaMemcpyHostToDevice, c.st));
    return 0;
}

// Params::shrink_plain_only: the forward's safeguard shrinks alpha only after
// the rise of a plain step (forward_chebyshev.c), the adjoint's at every reset
// (adjoint_chebyshev.c).
enum { SHRINK_AT_EVERY_RESET = 0, SHRINK_PLAIN_ONLY = 1 };

template <class T>
static int upload_params(Ctx<T> &c, const ed_cheb_params *p, int iters, double tol_noise,
                         int eta_opt, double eta_fixed, double eta0, int shrink_plain_only,
                         ed_err *err)
{
    Params *h = c.h_prm;
    memset(h, 0, sizeof *h);
    h->alpha0 = p->alpha;
    h->rho = p->rho;
    h->delay = p->delay;
    h->limit = 50 + iters / 4;
    h->tol_rel = ED_CHEB_RISE_TOL;
    h->tol_noise = tol_noise;
    h->eta_opt = eta_opt;
    h->eta_fixed = eta_fixed;
    h->eta0 = eta0;
    h->tol = c.tol;
    h->shrink_plain_only = shrink_plain_only;
    CK(cudaMemcpyAsync(c.prm, h, sizeof *h, cudaMemcpyHostToDevice, c.st));
    return 0;
}

// ---- the calls -----------------------------------------------------------------

// Spreads the low 21 bits of x to every third bit (for a Morton key).
static uint64_t spread3(uint64_t x)
{
    uint64_t r = 0;
    for (int b = 0; b < 21; b++)
        r |= ((x >> b) & 1u) << (3 * b);
    return r;
}

// The device numbering. The tet kernels gather their 4 vertices' vectors
// and k_gather reads each vertex's corner results; the memory sectors a
// warp touches depend on how close neighbours are in memory. A mesher's
// numbering need not be local: in a Gmsh teddy, a warp of 32 consecutive
// tets touches about 150 bytes of 32-byte sectors per tet to read its
// vertex vectors (in float), against about 20 after renumbering. So vertices
// can be renumbered along a Morton (Z-order) curve of their rest
// positions, with tets sorted by their lowest new vertex (ties in file
// order). Some numberings are better still: a structured mesher's (the
// cube's, the skull's) touches fewer sectors than Morton's, whose curve
// jumps between octants. ED_GPU_ORDER_AUTO therefore counts, for both
// numberings, the distinct 32-byte sectors of a vertex vector that each
// warp of 32 tets gathers (warp_sectors), and keeps the numbering with
// fewer (ties: Morton). Results are the same up to the order of
// floating-point sums.
static double warp_sectors(const ed_mesh *m, const std::vector<int> &t_old,
                           const std::vector<int> &v_new, int elem_bytes)
{
    const int nt = m->nt;
    long total = 0;
    std::vector<long> sec;
    for (int w = 0; w < nt; w += 32) {
        sec.clear();
        for (int t = w; t < nt && t < w + 32; t++)
            for (int a = 0; a < 4; a++) {
                long b = (long)v_new[m->tet[4 * (size_t)t_old[t] + a]] * elem_bytes;
                for (long q = b / 32; q <= (b + elem_bytes - 1) / 32; q++)
                    sec.push_back(q);
            }
        std::sort(sec.begin(), sec.end());
        total += std::unique(sec.begin(), sec.end()) - sec.begin();
    }
    return (double)total / nt;
}

static void renumber(Base &c, const ed_mesh *m, int order, int elem_bytes, std::vector<int> &v_new)
{
    const int nv = m->nv, nt = m->nt;
    c.v_old.resize(nv);
    v_new.resize(nv);
    c.t_old.resize(nt);
    for (int v = 0; v < nv; v++)
        c.v_old[v] = v_new[v] = v;
    for (int t = 0; t < nt; t++)
        c.t_old[t] = t;
    if (order == ED_GPU_ORDER_MESH) {
        c.order_used = ED_GPU_ORDER_MESH;
        return;
    }
    std::vector<int> mv_old(nv), mv_new(nv), mt_old(nt);
    {
        double lo[3], hi[3];
        for (int i = 0; i < 3; i++)
            lo[i] = hi[i] = m->X[i];
        for (int v = 0; v < nv; v++)
            for (int i = 0; i < 3; i++) {
                lo[i] = std::min(lo[i], m->X[3 * (size_t)v + i]);
                hi[i] = std::max(hi[i], m->X[3 * (size_t)v + i]);
            }
        std::vector<uint64_t> key(nv);
        for (int v = 0; v < nv; v++) {
            uint64_t k = 0;
            for (int i = 0; i < 3; i++) {
                double f = hi[i] > lo[i] ? (m->X[3 * (size_t)v + i] - lo[i]) / (hi[i] - lo[i]) : 0;
                k |= spread3((uint64_t)(f * 2097151.0)) << i;
            }
            key[v] = k;
            mv_old[v] = v;
        }
        std::stable_sort(mv_old.begin(), mv_old.end(),
                         [&](int a, int b) { return key[a] < key[b]; });
        for (int v = 0; v < nv; v++)
            mv_new[mv_old[v]] = v;
        std::vector<int> low(nt);
        for (int t = 0; t < nt; t++) {
            const int *q = m->tet + 4 * (size_t)t;
            low[t] = std::min(std::min(mv_new[q[0]], mv_new[q[1]]),
                              std::min(mv_new[q[2]], mv_new[q[3]]));
            mt_old[t] = t;
        }
        std::stable_sort(mt_old.begin(), mt_old.end(),
                         [&](int a, int b) { return low[a] < low[b]; });
    }
    if (order == ED_GPU_ORDER_AUTO) {
        double s_mesh = warp_sectors(m, c.t_old, v_new, elem_bytes);
        double s_morton = warp_sectors(m, mt_old, mv_new, elem_bytes);
        int keep_mesh = s_mesh < s_morton;
        ed_log(2,
               "GPU: vertex numbering %s (32-byte sectors per tet that a warp gathers: the "
               "mesh's %.3f, Morton's %.3f)",
               keep_mesh ? "of the mesh" : "Morton", s_mesh, s_morton);
        if (keep_mesh) {
            c.order_used = ED_GPU_ORDER_MESH;
            return;
        }
    }
    c.order_used = ED_GPU_ORDER_MORTON;
    c.v_old.swap(mv_old);
    v_new.swap(mv_new);
    c.t_old.swap(mt_old);
}

// The block-reduced scatter's tables (DMesh in gpu_kernels.cuh): per
// block of TPB_T tets, one slot per distinct vertex, listing the block's
// corners at that vertex; the slots of one vertex, in block order, are its
// run of the gather variant's stored sums.
template <class T> static int block_slots(Ctx<T> &c, const std::vector<int4> &tv, ed_err *err)
{
    const int nt = c.nt, nv = c.nv, nb = (int)nblk(nt, TPB_T);
    std::vector<int> bs_off(nb + 1, 0), sc_ptr(1, 0), sc_v, sc_dst;
    std::vector<unsigned short> sc_ent;
    std::vector<std::pair<int, int>> vc; // (vertex, corner) of one block
    for (int b = 0; b < nb; b++) {
        vc.clear();
        for (int t = b * TPB_T; t < nt && t < (b + 1) * TPB_T; t++) {
            const int q[4] = {tv[t].x, tv[t].y, tv[t].z, tv[t].w};
            for (int a = 0; a < 4; a++)
                vc.push_back({q[a], 4 * (t - b * TPB_T) + a});
        }
        std::sort(vc.begin(), vc.end());
        for (size_t i = 0; i < vc.size(); i++) {
            if (i == 0 || vc[i].first != vc[i - 1].first) {
                if (i)
                    sc_ptr.push_back((int)sc_ent.size());
                sc_v.push_back(vc[i].first);
            }
            sc_ent.push_back((unsigned short)vc[i].second);
        }
        if (!vc.empty())
            sc_ptr.push_back((int)sc_ent.size());
        bs_off[b + 1] = (int)sc_v.size();
    }
    const int ns = (int)sc_v.size();
    std::vector<int> vptr(nv + 1, 0);
    for (int q = 0; q < ns; q++)
        vptr[sc_v[q] + 1]++;
    for (int v = 0; v < nv; v++)
        vptr[v + 1] += vptr[v];
    std::vector<int> fill(vptr.begin(), vptr.end() - 1);
    sc_dst.resize(ns);
    for (int q = 0; q < ns; q++) /* blocks in order: a vertex's run is in block order */
        sc_dst[q] = fill[sc_v[q]]++;
    c.nrun = ns;
    if (dalloc(c, &c.bs_off, nb + 1, err) || dalloc(c, &c.sc_ptr, ns + 1, err) ||
        dalloc(c, &c.sc_v, ns, err) || dalloc(c, &c.sc_dst, ns, err) ||
        dalloc(c, &c.sc_ent, sc_ent.size(), err) || dalloc(c, &c.vptr, nv + 1, err) ||
        upload(c.bs_off, bs_off.data(), nb + 1, err) ||
        upload(c.sc_ptr, sc_ptr.data(), ns + 1, err) || upload(c.sc_v, sc_v.data(), ns, err) ||
        upload(c.sc_dst, sc_dst.data(), ns, err) ||
        upload(c.sc_ent, sc_ent.data(), sc_ent.size(), err) ||
        upload(c.vptr, vptr.data(), nv + 1, err))
        return -1;
    return 0;
}

template <class T> static int create(Ctx<T> &c, const ed_system *sys, int order, ed_err *err)
{
    const ed_mesh *m = sys->mesh;
    const ed_dataset *ds = sys->ds;
    const int J = c.J = sys->nsamples, nv = c.nv = m->nv, nt = c.nt = m->nt;
    const size_t n = c.n = 3 * (size_t)nv;
    if (J < 1 || J > 65535)
        return ed_errf(err, "GPU: %d samples (1 to 65535 supported)", J);
    if (nt < 1 || (long)nt * 4 > 0x7fffffffL)
        return ed_errf(err, "GPU: %d tets not supported", nt);
    CK(cudaStreamCreateWithFlags(&c.st, cudaStreamNonBlocking));
    CK(cudaEventCreate(&c.e0));
    CK(cudaEventCreate(&c.e1));
    for (int i = 0; i < 3; i++) {
        c.base[i] = ds->mat.base[i];
        c.dir[i] = ds->mat.dir[i];
    }
    // mesh, in the device numbering
    std::vector<int> v_new; // the inverse of c.v_old, for the mesh's indices
    renumber(c, m, order, 3 * (int)sizeof(T), v_new);
    c.X.resize(n);
    c.to_device_order(m->X, c.X.data());
    const std::vector<int> &t_old = c.t_old;
    {
        std::vector<int4> tv(nt);
        std::vector<T> bm(9 * (size_t)nt), vol(nt);
        for (int t = 0; t < nt; t++) {
            const int *q = m->tet + 4 * (size_t)t_old[t];
            tv[t] = make_int4(v_new[q[0]], v_new[q[1]], v_new[q[2]], v_new[q[3]]);
            for (int e = 0; e < 9; e++)
                bm[(size_t)e * nt + t] = (T)m->Bm[9 * (size_t)t_old[t] + e];
            vol[t] = (T)m->vol[t_old[t]];
        }
        if (dalloc(c, &c.tet, nt, err) || dalloc(c, &c.Bm, 9 * (size_t)nt, err) ||
            dalloc(c, &c.vol, nt, err) || dalloc(c, &c.k, nt, err) ||
            upload(c.tet, tv.data(), nt, err) || upload(c.Bm, bm.data(), 9 * (size_t)nt, err) ||
            upload(c.vol, vol.data(), nt, err))
            return -1;
        if (block_slots(c, tv, err))
            return -1;
    }
    // springs, markers, f_ext
    {
        std::vector<int> soff(J + 1, 0), moff(J + 1, 0), sv, mv;
        std::vector<T> sa, sk;
        std::vector<double> my;
        std::vector<T> fe(n * J);
        std::vector<double> fX(J);
        for (int j = 0; j < J; j++) {
            const ed_sample *s = &ds->samples[j];
            for (int q = 0; q < s->nspring; q++) {
                sv.push_back(v_new[s->spring_v[q]]);
                const double *Xv = m->X + 3 * (size_t)s->spring_v[q];
                for (int i = 0; i < 3; i++)
                    sa.push_back((T)(s->anchor[3 * q + i] - Xv[i]));
                sk.push_back((T)s->stiffness[q]);
            }
            for (int q = 0; q < s->nmarker; q++) {
                mv.push_back(v_new[s->marker_v[q]]);
                const double *Xv = m->X + 3 * (size_t)s->marker_v[q];
                for (int i = 0; i < 3; i++)
                    my.push_back(s->marker[3 * q + i] - Xv[i]);
            }
            soff[j + 1] = soff[j] + s->nspring;
            moff[j + 1] = moff[j] + s->nmarker;
            if (s->nspring > c.max_spr)
                c.max_spr = s->nspring;
            if (s->nmarker > c.max_mk)
                c.max_mk = s->nmarker;
            c.to_device_order(sys->fext[j], &fe[(size_t)j * n]);
            double fx = 0; /* with f_ext as the device holds it */
            for (size_t i = 0; i < n; i++)
                fx += (double)fe[(size_t)j * n + i] * c.X[i];
            fX[j] = fx;
        }
        c.nspr = soff[J];
        c.nmk = moff[J];
        if (dalloc(c, &c.spr_off, J + 1, err) || dalloc(c, &c.spr_v, sv.size(), err) ||
            dalloc(c, &c.spr_a, sa.size(), err) || dalloc(c, &c.spr_k, sk.size(), err) ||
            dalloc(c, &c.mk_off, J + 1, err) || dalloc(c, &c.mk_v, mv.size(), err) ||
            dalloc(c, &c.mk_y, my.size(), err) || dalloc(c, &c.fext, n * J, err) ||
            upload(c.spr_off, soff.data(), J + 1, err) ||
            upload(c.mk_off, moff.data(), J + 1, err) || upload(c.fext, fe.data(), n * J, err) ||
            dalloc(c, &c.fX, J, err) || upload(c.fX, fX.data(), J, err))
            return -1;
        if ((sv.size() && (upload(c.spr_v, sv.data(), sv.size(), err) ||
                           upload(c.spr_a, sa.data(), sa.size(), err) ||
                           upload(c.spr_k, sk.data(), sk.size(), err))) ||
            (mv.size() && (upload(c.mk_v, mv.data(), mv.size(), err) ||
                           upload(c.mk_y, my.data(), my.size(), err))))
            return -1;
    }
    // states and workspace
    size_t Jn = n * J;
    if (dalloc(c, &c.x, Jn, err) || dalloc(c, &c.xprev, Jn, err) || dalloc(c, &c.xt, Jn, err) ||
        dalloc(c, &c.lam, Jn, err) || dalloc(c, &c.xa, Jn, err) || dalloc(c, &c.P3, 3 * Jn, err) ||
        dalloc(c, &c.P2, 2 * Jn, err) || dalloc(c, &c.Dinv, 2 * Jn, err) ||
        dalloc(c, &c.r, Jn, err) || dalloc(c, &c.aux, Jn, err) || dalloc(c, &c.ctl, J, err) ||
        dalloc(c, &c.prm, 1, err) || dalloc(c, &c.acc, (size_t)NACC * J, err) ||
        dalloc(c, &c.eta, J, err) || dalloc(c, &c.grad, nt, err) || dalloc(c, &c.out, J, err) ||
        dalloc(c, &c.nfallback, 1, err) || dalloc(c, &c.fnorm, J, err) ||
        dalloc(c, &c.nact, 1, err) || dalloc(c, &c.dcnt, J, err) ||
        upload(c.fnorm, sys->fext_norm, J, err))
        return -1;
    CK(cudaMallocHost((void **)&c.h_prm, sizeof(Params)));
    CK(cudaMallocHost((void **)&c.h_k, sizeof(T) * nt));
    CK(cudaMallocHost((void **)&c.h_eta, sizeof(double) * J));
    CK(cudaMallocHost((void **)&c.h_grad, sizeof(double) * nt));
    CK(cudaMallocHost((void **)&c.h_out, sizeof(SampleOut) * J));
    CK(cudaMallocHost((void **)&c.h_nact, sizeof(int)));
    CK(cudaMemset(c.ctl, 0, sizeof(SampleCtl) * J));
    CK(cudaMemset(c.dcnt, 0, sizeof(unsigned) * J));
    CK(cudaMemset(c.lam, 0, sizeof(T) * Jn));
    CK(cudaMemset(c.P3, 0, sizeof(T) * 3 * Jn));
    CK(cudaMemset(c.P2, 0, sizeof(T) * 2 * Jn));
    // the rest shape: displacement 0
    CK(cudaMemset(c.x, 0, sizeof(T) * Jn));
    CK(cudaMemset(c.xprev, 0, sizeof(T) * Jn));
    CK(cudaMemset(c.xt, 0, sizeof(T) * Jn));
    // the plain copies and memsets above ran in the legacy stream, which the
    // context's (non-blocking) stream does not wait for
    CK(cudaDeviceSynchronize());
    c.res_fwd.assign(J, 0);
    c.res_adj.assign(J, 0);
    c.it_fwd.assign(J, 0);
    c.it_adj.assign(J, 0);
    c.rr_fwd.assign(J, 0);
    c.rr_adj.assign(J, 0);
    memset(&c.stats, 0, sizeof c.stats);
    return 0;
}

// Programmatic dependent launches are safe only for kernels that contain
// grid_dep_entry's wait, which is compiled for compute capability 9.0 and
// later, on a device that has it; otherwise they stay off.
static int pdl_supported()
{
#ifdef ED_GPU_EMULATE
    return 1; /* launches run one after another */
#else
    int dev = 0, major = 0;
    cudaFuncAttributes fa;
    if (cudaGetDevice(&dev) != cudaSuccess ||
        cudaDeviceGetAttribute(&major, cudaDevAttrComputeCapabilityMajor, dev) != cudaSuccess ||
        cudaFuncGetAttributes(&fa, k_reset) != cudaSuccess) {
        (void)cudaGetLastError();
        return 0;
    }
    if (major >= 9 && fa.binaryVersion >= 90)
        return 1;
    ed_log(2, "GPU: programmatic dependent launches off (device %d.x, kernels built for %d.%d)",
           major, fa.binaryVersion / 10, fa.binaryVersion % 10);
    return 0;
#endif
}

template <class T>
static int set_variant(Ctx<T> &c, int gather, int graphs, int batch, int fused, int pdl,
                       ed_err *err)
{
    if (pdl && !pdl_supported())
        pdl = 0;
    if (gather && !c.contrib && dalloc(c, &c.contrib, 3 * (size_t)c.nrun * c.J, err))
        return -1;
    if ((gather != 0) != c.gather || (batch != 0) != c.batch || (fused != 0) != c.fused_decide ||
        (pdl != 0) != c.pdl)
        drop_graphs(c); // the captured kernels differ
    c.gather = gather != 0;
    c.graphs = graphs != 0;
    c.batch = batch != 0;
    c.fused_decide = fused != 0;
    c.pdl = pdl != 0;
    return 0;
}

// Host states <-> device states. disp: the device holds displacements
// (forward states), converted from and to the host's positions in double.
template <class T>
static int states_io(Ctx<T> &c, double *const *h, T *d, int to_device, int disp, ed_err *err)
{
    // through the context's stream (ordered with its kernels), one sample at a time
    std::vector<T> buf(c.n);
    std::vector<double> hd(c.n);
    for (int j = 0; j < c.J; j++) {
        T *dj = d + (size_t)j * c.n;
        if (to_device) {
            c.to_device_order(h[j], hd.data());
            for (size_t i = 0; i < c.n; i++)
                buf[i] = (T)(disp ? hd[i] - c.X[i] : hd[i]);
            CK(cudaMemcpyAsync(dj, buf.data(), sizeof(T) * c.n, cudaMemcpyHostToDevice, c.st));
            CK(cudaStreamSynchronize(c.st));
        } else {
            CK(cudaMemcpyAsync(buf.data(), dj, sizeof(T) * c.n, cudaMemcpyDeviceToHost, c.st));
            CK(cudaStreamSynchronize(c.st));
            for (size_t i = 0; i < c.n; i++)
                hd[i] = disp ? c.X[i] + (double)buf[i] : (double)buf[i];
            c.to_mesh_order(hd.data(), h[j]);
        }
    }
    return 0;
}

// Sync, read back the outputs, time the call.
template <class T> static int finish_call(Ctx<T> &c, int fwd, ed_err *err)
{
    CK(cudaEventRecord(c.e1, c.st));
    CK(cudaMemcpyAsync(c.h_out, c.out, sizeof(SampleOut) * c.J, cudaMemcpyDeviceToHost, c.st));
    if (!fwd)
        CK(cudaMemcpyAsync(c.h_grad, c.grad, sizeof(double) * c.nt, cudaMemcpyDeviceToHost, c.st));
    CK(cudaStreamSynchronize(c.st));
    float ms = 0;
    CK(cudaEventElapsedTime(&ms, c.e0, c.e1));
    long resets = 0;
    for (int j = 0; j < c.J; j++) {
        (fwd ? c.res_fwd : c.res_adj)[j] = c.h_out[j].resets;
        (fwd ? c.it_fwd : c.it_adj)[j] = c.h_out[j].iters;
        (fwd ? c.rr_fwd : c.rr_adj)[j] = c.h_out[j].rel_res;
        resets += c.h_out[j].resets;
    }
    if (fwd) {
        c.stats.forward_s += ms * 1e-3;
        c.stats.bytes_forward += c.cur_bytes;
        c.stats.resets_forward += resets;
    } else {
        c.stats.adjoint_s += ms * 1e-3;
        c.stats.bytes_adjoint += c.cur_bytes;
        c.stats.resets_adjoint += resets;
    }
    c.stats.launches = c.launches;
    c.cur_bytes = 0;
    return 0;
}

template <class T>
static int forward_trial(Ctx<T> &c, const double *k, int iters, const ed_cheb_params *p,
                         int eta_opt, double eta_fixed, double eta0, double *misfit,
                         double *eta_used, int *ok, ed_err *err)
{
    const int J = c.J, nv = c.nv;
    const double S = sizeof(T);
    const dim3 gv(nblk(nv, TPB), J), gs(nblk(J, TPB_S));
    if (iters < 0)
        iters = 0;
    c.cur_bytes = 0;
    if (upload_k(c, k, err) ||
        upload_params(c, p, iters, 0.0, eta_opt, eta_fixed, eta0, SHRINK_PLAIN_ONLY, err))
        return -1;
    CK(cudaEventRecord(c.e0, c.st));
    CK(cudaMemsetAsync(c.acc, 0, sizeof(double) * NACC * J, c.st));
    if (launch(c, k_reset, gs, TPB_S, 0, err, c.ctl, J))
        return -1;
    VRef<T> X = vfixed(c.x, 1, 0), XP = vfixed(c.xprev, 1, 0), D = vfixed(c.aux, 1, 0);
    VRef<T> P3_0 = vfixed(c.P3, 3, 0), P2_0 = vfixed(c.P2, 2, 0), P2_1 = vfixed(c.P2, 2, 1);
    if (eta_opt) {
        // eq. 14: d = x - x_prev, grad E(x), H(x) d, then the dot products
        if (launch(c, k_diff<T>, gv, TPB, (double)J * nv * 9 * S, err, c.ctl, X, XP, D, c.acc,
                   (int)A_DD, nv) ||
            evaluate(c, 0, X, X, P2_1, (const T *)c.fext, err) ||
            evaluate(c, 1, X, D, P2_0, (const T *)nullptr, err) ||
            launch(c, k_dot<T>, gv, TPB, (double)J * nv * 6 * S, err, c.ctl, P2_0, P2_1, c.acc,
                   (int)A_NUM, nv) ||
            launch(c, k_dot<T>, gv, TPB, (double)J * nv * 6 * S, err, c.ctl, P2_0, P2_0, c.acc,
                   (int)A_DEN, nv))
            return -1;
    }
    if (launch(c, k_eta, gs, TPB_S, 0, err, c.ctl, (const Params *)c.prm, (const double *)c.acc, J))
        return -1;
    // warm start, its energy; restart from x where it is inverted
    if (launch(c, k_warm<T>, gv, TPB, (double)J * nv * 9 * S, err, c.ctl, X, XP, P3_0, nv, 0) ||
        evaluate(c, 0, X, P3_0, P2_0, (const T *)c.fext, err) ||
        launch(c, k_start, gs, TPB_S, 0, err, c.ctl, (const Params *)c.prm, c.acc,
               (const double *)c.fnorm, J, 0) ||
        launch(c, k_warm<T>, gv, TPB, 0, err, c.ctl, X, XP, P3_0, nv, 1) ||
        evaluate(c, 0, X, P3_0, P2_0, (const T *)c.fext, err) ||
        (c.tol > 0 && launch(c, k_dot<T>, gv, TPB, (double)J * nv * 3 * S, err, c.ctl, P2_0, P2_0,
                             c.acc, (int)A_RES2, nv)) ||
        launch(c, k_start, gs, TPB_S, 0, err, c.ctl, (const Params *)c.prm, c.acc,
               (const double *)c.fnorm, J, 1))
        return -1;
    // D^-1 at the start, then the iterations
    if (jacobi_blocks(c, vslot(c.P3, 3, S_XC), err) || run_iterations(c, 0, iters, err))
        return -1;
    // trial state out of the pool, residual check, misfit
    VRef<T> XT = vfixed(c.xt, 1, 0);
    if (launch(c, k_copy<T>, gv, TPB, (double)J * nv * 6 * S, err, c.ctl, vslot(c.P3, 3, S_XC), XT,
               nv, 0) ||
        launch(c, k_dot<T>, gv, TPB, (double)J * nv * 3 * S, err, c.ctl, vslot(c.P2, 2, S_GC),
               vslot(c.P2, 2, S_GC), c.acc, (int)A_RES2, nv) ||
        (c.max_mk > 0 &&
         launch(c, k_misfit<T>, dim3(nblk(c.max_mk, TPB), J), TPB, (double)c.nmk * (4 + 24 + 3 * S),
                err, c.ctl, (const int *)c.mk_off, (const int *)c.mk_v, (const double *)c.mk_y, XT,
                (T *)nullptr, c.acc, (int)A_MIS, nv)) ||
        launch(c, k_finish, gs, TPB_S, 0, err, c.ctl, (const double *)c.acc, c.out, J, 0))
        return -1;
    if (finish_call(c, 1, err))
        return -1;
    for (int j = 0; j < J; j++) {
        if (misfit)
            misfit[j] = c.h_out[j].misfit;
        if (eta_used)
            eta_used[j] = c.h_out[j].eta;
        if (ok)
            ok[j] = c.h_out[j].ok;
    }
    return 0;
}

template <class T>
static int gradient(Ctx<T> &c, const double *k, int iters, const ed_cheb_params *p,
                    const double *eta, double eta_max, double *grad, int *ok, ed_err *err)
{
    const int J = c.J, nv = c.nv, nt = c.nt;
    const double S = sizeof(T);
    const dim3 gv(nblk(nv, TPB), J), gs(nblk(J, TPB_S));
    if (iters < 0)
        iters = 0;
    c.cur_bytes = 0;
    double tol_noise = sizeof(T) == sizeof(float) ? 64 * (double)FLT_EPSILON : 0.0;
    if (upload_k(c, k, err) ||
        upload_params(c, p, iters, tol_noise, 0, 0, 0, SHRINK_AT_EVERY_RESET, err))
        return -1;
    for (int j = 0; j < J; j++)
        c.h_eta[j] = eta ? eta[j] : 0.0;
    CK(cudaMemcpyAsync(c.eta, c.h_eta, sizeof(double) * J, cudaMemcpyHostToDevice, c.st));
    CK(cudaEventRecord(c.e0, c.st));
    CK(cudaMemsetAsync(c.acc, 0, sizeof(double) * NACC * J, c.st));
    CK(cudaMemsetAsync(c.r, 0, sizeof(T) * c.n * J, c.st));
    VRef<T> XA = vfixed(c.xa, 1, 0), R = vfixed(c.r, 1, 0), L = vfixed(c.lam, 1, 0);
    VRef<T> P3_0 = vfixed(c.P3, 3, 0), P2_0 = vfixed(c.P2, 2, 0);
    // fixed copy of the accepted x (keeps the adjoint graph's arguments
    // fixed), r = S^T (S x - y), |r|^2
    if (launch(c, k_reset, gs, TPB_S, 0, err, c.ctl, J) ||
        launch(c, k_copy<T>, gv, TPB, (double)J * nv * 6 * S, err, c.ctl, vfixed(c.x, 1, 0), XA, nv,
               0) ||
        (c.max_mk > 0 &&
         launch(c, k_misfit<T>, dim3(nblk(c.max_mk, TPB), J), TPB, (double)c.nmk * (4 + 24 + 9 * S),
                err, c.ctl, (const int *)c.mk_off, (const int *)c.mk_v, (const double *)c.mk_y, XA,
                c.r, c.acc, (int)A_MIS, nv)) ||
        launch(c, k_dot<T>, gv, TPB, (double)J * nv * 3 * S, err, c.ctl, R, R, c.acc, (int)A_RN2,
               nv) ||
        launch(c, k_adj_begin, gs, TPB_S, 0, err, c.ctl, (const double *)c.acc,
               (const double *)c.eta, J))
        return -1;
    // the adjoint's own optimal eta: H lam, r.H lam, |H lam|^2, then
    // k_adj_eta sets eta (times the host's) as adjoint_chebyshev does
    if (eta_max > 0 &&
        (evaluate(c, 1, XA, L, P2_0, (const T *)nullptr, err) ||
         launch(c, k_dot<T>, gv, TPB, (double)J * nv * 6 * S, err, c.ctl, R, P2_0, c.acc,
                (int)A_NUM, nv) ||
         launch(c, k_dot<T>, gv, TPB, (double)J * nv * 3 * S, err, c.ctl, P2_0, P2_0, c.acc,
                (int)A_DEN, nv) ||
         launch(c, k_adj_eta, gs, TPB_S, 0, err, c.ctl, (const double *)c.acc, eta_max, J)))
        return -1;
    // warm start eta lam, its quadratic, D^-1, the iterations
    if (launch(c, k_warm<T>, gv, TPB, (double)J * nv * 6 * S, err, c.ctl, L, L, P3_0, nv, 2) ||
        evaluate(c, 1, XA, P3_0, P2_0, (const T *)c.r, err) ||
        (c.tol > 0 && launch(c, k_dot<T>, gv, TPB, (double)J * nv * 3 * S, err, c.ctl, P2_0, P2_0,
                             c.acc, (int)A_RES2, nv)) ||
        launch(c, k_start, gs, TPB_S, 0, err, c.ctl, (const Params *)c.prm, c.acc,
               (const double *)c.fnorm, J, 2) ||
        jacobi_blocks(c, XA, err) || run_iterations(c, 1, iters, err))
        return -1;
    // lam out of the pool, residual check, gradient contraction
    if (launch(c, k_copy<T>, gv, TPB, (double)J * nv * 6 * S, err, c.ctl, vslot(c.P3, 3, S_XC), L,
               nv, 1) ||
        launch(c, k_dot<T>, gv, TPB, (double)J * nv * 3 * S, err, c.ctl, vslot(c.P2, 2, S_GC),
               vslot(c.P2, 2, S_GC), c.acc, (int)A_RES2, nv) ||
        launch(c, k_finish, gs, TPB_S, 0, err, c.ctl, (const double *)c.acc, c.out, J, 1) ||
        launch(c, k_dgrad<T>, dim3(nblk(nt, TPB_S)), TPB_S,
               (double)nt * (16 + 11 * S + 8) + (double)J * nt * 24 * S, err,
               (const SampleCtl *)c.ctl, c.mesh(), (const T *)c.xa, (const T *)c.lam, c.grad, J))
        return -1;
    if (finish_call(c, 0, err))
        return -1;
    for (int t = 0; t < nt; t++)
        grad[c.t_old[t]] = c.h_grad[t];
    for (int j = 0; j < J; j++)
        if (ok)
            ok[j] = c.h_out[j].ok;
    return 0;
}

template <class T> static void accept(Ctx<T> &c)
{
    T *t = c.xprev;
    c.xprev = c.x;
    c.x = c.xt;
    c.xt = t;
}

template <class T> static int checkpoint(Ctx<T> &c, int slot, int save, ed_err *err)
{
    if (slot < 0 || slot >= ED_GPU_CHECKPOINTS)
        return ed_errf(err, "GPU: no checkpoint slot %d (0 to %d)", slot, ED_GPU_CHECKPOINTS - 1);
    if (!save && !c.have_ck[slot])
        return ed_errf(err, "GPU: checkpoint restore without a saved checkpoint in slot %d", slot);
    size_t Jn = c.n * c.J, b = sizeof(T) * Jn;
    if (!c.ck_x[slot] &&
        (dalloc(c, &c.ck_x[slot], Jn, err) || dalloc(c, &c.ck_xprev[slot], Jn, err) ||
         dalloc(c, &c.ck_lam[slot], Jn, err)))
        return -1;
    T *cx = c.ck_x[slot], *cp = c.ck_xprev[slot], *cl = c.ck_lam[slot];
    CK(cudaMemcpyAsync(save ? cx : c.x, save ? c.x : cx, b, cudaMemcpyDeviceToDevice, c.st));
    CK(cudaMemcpyAsync(save ? cp : c.xprev, save ? c.xprev : cp, b, cudaMemcpyDeviceToDevice,
                       c.st));
    CK(cudaMemcpyAsync(save ? cl : c.lam, save ? c.lam : cl, b, cudaMemcpyDeviceToDevice, c.st));
    CK(cudaStreamSynchronize(c.st));
    if (save)
        c.have_ck[slot] = 1;
    return 0;
}

#define DISPATCH(g, call)                                                                          \
    ((g)->b->use_float ? call(*static_cast<Ctx<float> *>((g)->b))                                  \
                       : call(*static_cast<Ctx<double> *>((g)->b)))

} // namespace

// ---- C API -----------------------------------------------------------------------

#ifdef ED_GPU_EMULATE
/* gpu_device.cu is not compiled in the emulation */
extern "C" int ed_gpu_available(char *name, size_t n, double *peak_gbs, char *why, size_t why_n)
{
    (void)why;
    (void)why_n;
    if (name && n)
        snprintf(name, n, "host emulation of the CUDA kernels (not a GPU)");
    if (peak_gbs)
        *peak_gbs = 0;
    return 1;
}
#endif

extern "C" int ed_gpu_create_ordered(ed_gpu **gp, const ed_system *sys, int use_float, int order,
                                     ed_err *err)
{
    *gp = nullptr;
    if (order != ED_GPU_ORDER_AUTO && order != ED_GPU_ORDER_MORTON && order != ED_GPU_ORDER_MESH)
        return ed_errf(err, "GPU: unknown vertex order %d", order);
    char why[256];
    if (!ed_gpu_available(NULL, 0, NULL, why, sizeof why))
        return ed_errf(err, "GPU solver: %s", why);
#ifndef ED_GPU_EMULATE
    /* under mpirun, each rank takes the GPU of its local rank */
    const char *lr = getenv("OMPI_COMM_WORLD_LOCAL_RANK");
    if (!lr)
        lr = getenv("MPI_LOCALRANKID");
    if (!lr)
        lr = getenv("SLURM_LOCALID");
    int ndev = 0;
    if (lr && cudaGetDeviceCount(&ndev) == cudaSuccess && ndev > 0 &&
        cudaSetDevice(atoi(lr) % ndev) != cudaSuccess)
        return ed_errf(err, "GPU solver: cannot select device %d of %d", atoi(lr) % ndev, ndev);
#endif
    /* a tuning knob for benchmarks, so read here (bench-gpu creates through
     * this function too); the solves do not depend on it */
    const char *gb = getenv("EDBENCH_GPU_GRAPH_BLOCK");
    char *end = NULL;
    long graph_block = gb ? strtol(gb, &end, 10) : GRAPH_BLOCK;
    if (gb && (end == gb || *end || graph_block < 1 || graph_block > 1024))
        return ed_errf(err, "EDBENCH_GPU_GRAPH_BLOCK: '%s' is not a count of 1 to 1024", gb);
    ed_gpu *g = (ed_gpu *)calloc(1, sizeof *g);
    if (!g)
        return ed_errf(err, "out of memory");
    int rc;
    if (use_float) {
        Ctx<float> *c = new Ctx<float>();
        c->use_float = 1;
        g->b = c;
        rc = create(*c, sys, order, err);
    } else {
        Ctx<double> *c = new Ctx<double>();
        g->b = c;
        rc = create(*c, sys, order, err);
    }
    if (rc) {
        ed_gpu_destroy(g);
        return -1;
    }
    g->b->graph_block = (int)graph_block;
    *gp = g;
    return 0;
}

// An environment switch: def if NAME is unset, 0 or 1 if so set, else -1
// with an error naming it.
static int env_switch(const char *name, int def, ed_err *err)
{
    const char *v = getenv(name);
    if (!v)
        return def;
    if (strcmp(v, "0") && strcmp(v, "1"))
        return ed_errf(err, "%s: unknown value '%s' (0 or 1)", name, v);
    return v[0] == '1';
}

extern "C" int ed_gpu_create(ed_gpu **gp, const ed_system *sys, int use_float, ed_err *err)
{
    *gp = nullptr;
    const char *ord = getenv("EDBENCH_GPU_ORDER"), *sc = getenv("EDBENCH_GPU_SCATTER");
    if (ord && strcmp(ord, "mesh") && strcmp(ord, "morton") && strcmp(ord, "auto"))
        return ed_errf(err, "EDBENCH_GPU_ORDER: unknown value '%s' (auto, mesh or morton)", ord);
    int order = !ord || !strcmp(ord, "auto") ? ED_GPU_ORDER_AUTO
                : !strcmp(ord, "mesh")       ? ED_GPU_ORDER_MESH
                                             : ED_GPU_ORDER_MORTON;
    if (sc && strcmp(sc, "atomic") && strcmp(sc, "gather"))
        return ed_errf(err, "EDBENCH_GPU_SCATTER: unknown value '%s' (atomic or gather)", sc);
    int graphs, batch, fused, pdl;
    if ((graphs = env_switch("EDBENCH_GPU_GRAPHS", 1, err)) < 0 ||
        (batch = env_switch("EDBENCH_GPU_BATCH", 0, err)) < 0 ||
        (fused = env_switch("EDBENCH_GPU_FUSED", 0, err)) < 0 ||
        (pdl = env_switch("EDBENCH_GPU_PDL", 1, err)) < 0)
        return -1;
    ed_gpu *g = nullptr;
    if (ed_gpu_create_ordered(&g, sys, use_float, order, err))
        return -1;
    if (ed_gpu_configure(g, sc && !strcmp(sc, "gather"), graphs, batch, fused, pdl, err)) {
        ed_gpu_destroy(g);
        return -1;
    }
    *gp = g;
    return 0;
}

extern "C" int ed_gpu_order_used(const ed_gpu *g)
{
    return g->b->order_used;
}

extern "C" void ed_gpu_destroy(ed_gpu *g)
{
    if (!g)
        return;
    if (g->b && g->b->st)
        cudaStreamSynchronize(g->b->st);
    delete g->b;
    free(g);
}

extern "C" int ed_gpu_configure(ed_gpu *g, int gather, int graphs, int batch, int fused, int pdl,
                                ed_err *err)
{
    if (g->b->use_float)
        return set_variant(*static_cast<Ctx<float> *>(g->b), gather, graphs, batch, fused, pdl,
                           err);
    return set_variant(*static_cast<Ctx<double> *>(g->b), gather, graphs, batch, fused, pdl, err);
}

extern "C" int ed_gpu_upload_states(ed_gpu *g, double *const *x, double *const *xprev,
                                    double *const *lam, ed_err *err)
{
    auto f = [&](auto &c) {
        if (x && states_io(c, x, c.x, 1, 1, err))
            return -1;
        if (xprev && states_io(c, xprev, c.xprev, 1, 1, err))
            return -1;
        if (lam && states_io(c, lam, c.lam, 1, 0, err))
            return -1;
        return 0;
    };
    return DISPATCH(g, f);
}

extern "C" int ed_gpu_download_x(ed_gpu *g, double **x, ed_err *err)
{
    auto f = [&](auto &c) { return states_io(c, x, c.x, 0, 1, err); };
    return DISPATCH(g, f);
}

extern "C" int ed_gpu_download_lam(ed_gpu *g, double **lam, ed_err *err)
{
    auto f = [&](auto &c) { return states_io(c, lam, c.lam, 0, 0, err); };
    return DISPATCH(g, f);
}

extern "C" int ed_gpu_forward_trial(ed_gpu *g, const double *k, int iters, const ed_cheb_params *p,
                                    int eta_opt, double eta_fixed, double eta0, double *misfit,
                                    double *eta_used, int *ok, ed_err *err)
{
    auto f = [&](auto &c) {
        return forward_trial(c, k, iters, p, eta_opt, eta_fixed, eta0, misfit, eta_used, ok, err);
    };
    return DISPATCH(g, f);
}

extern "C" void ed_gpu_accept(ed_gpu *g)
{
    auto f = [&](auto &c) {
        accept(c);
        return 0;
    };
    (void)DISPATCH(g, f);
}

extern "C" int ed_gpu_gradient(ed_gpu *g, const double *k, int iters, const ed_cheb_params *p,
                               const double *eta, double eta_max, double *grad, int *ok,
                               ed_err *err)
{
    auto f = [&](auto &c) { return gradient(c, k, iters, p, eta, eta_max, grad, ok, err); };
    return DISPATCH(g, f);
}

extern "C" int ed_gpu_checkpoint_save(ed_gpu *g, int slot, ed_err *err)
{
    auto f = [&](auto &c) { return checkpoint(c, slot, 1, err); };
    return DISPATCH(g, f);
}

extern "C" int ed_gpu_checkpoint_restore(ed_gpu *g, int slot, ed_err *err)
{
    auto f = [&](auto &c) { return checkpoint(c, slot, 0, err); };
    return DISPATCH(g, f);
}

extern "C" void ed_gpu_get_stats(const ed_gpu *g, ed_gpu_stats *s, int reset)
{
    Base *b = g->b;
    *s = b->stats;
    s->launches = b->launches;
    if (reset) {
        memset(&b->stats, 0, sizeof b->stats);
        b->launches = 0;
    }
}

extern "C" int ed_gpu_set_tolerance(ed_gpu *g, double tol, ed_err *err)
{
    Base *b = g->b;
    if (!(tol >= 0) || !isfinite(tol))
        return ed_errf(err, "GPU: tolerance %g (>= 0 expected)", tol);
    if (tol > 0 && b->use_float)
        return ed_errf(err,
                       "GPU: a residual tolerance (exact methods) needs --precision double; "
                       "float states cannot reach a relative residual of %g",
                       tol);
    if (tol != b->tol) {
        b->tol = tol;
        // the captured iteration gains (or loses) the residual kernel
        auto f = [&](auto &c) {
            drop_graphs(c);
            return 0;
        };
        (void)DISPATCH(g, f);
    }
    return 0;
}

extern "C" void ed_gpu_get_inner(const ed_gpu *g, int adjoint, int *iters, int *resets,
                                 double *rel_res)
{
    const Base *b = g->b;
    for (int j = 0; j < b->J; j++) {
        if (iters)
            iters[j] = adjoint ? b->it_adj[j] : b->it_fwd[j];
        if (resets)
            resets[j] = adjoint ? b->res_adj[j] : b->res_fwd[j];
        if (rel_res)
            rel_res[j] = adjoint ? b->rr_adj[j] : b->rr_fwd[j];
    }
}

extern "C" void ed_gpu_get_resets(const ed_gpu *g, int *forward_resets, int *adjoint_resets)
{
    ed_gpu_get_inner(g, 0, NULL, forward_resets, NULL);
    ed_gpu_get_inner(g, 1, NULL, adjoint_resets, NULL);
}
