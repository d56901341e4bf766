/* Host emulation of the CUDA subset used by gpu_solver.cu, for machines
 * without a GPU (CI): compiling gpu_solver.cu as C++ with -DED_GPU_EMULATE
 * runs every kernel as sequential loops over blocks and threads, so that
 * tests/test_gpu.c checks the solvers' logic (slot rotation, per-sample
 * safeguards, eta, restarts, checkpoints, both scatter variants, float
 * mode) against the CPU solvers. Graph capture reports failure, which the
 * solver turns into plain launches. Not for timing. A kernel with a
 * block-wide barrier is written in phases (ED_PHASE in gpu_kernels.cuh)
 * and launched with its number of phases; block_add has an emulated body. */
#ifndef ED_GPU_EMULATE_H
#define ED_GPU_EMULATE_H

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <cmath>

#define __global__
#define __device__
#define __host__
#define __forceinline__ inline
#define __launch_bounds__(...)
#define __restrict__ __restrict
/* one block runs at a time, so a block's shared memory can be static */
#define __shared__ static

struct dim3 {
    unsigned x, y, z;
    dim3(unsigned a = 1, unsigned b = 1, unsigned c = 1) : x(a), y(b), z(c)
    {
    }
};
struct ed_emu_uint3 {
    unsigned x, y, z;
};
/* the current block and thread of the emulated launch */
static ed_emu_uint3 blockIdx, threadIdx;
static dim3 blockDim, gridDim;

struct int4 {
    int x, y, z, w;
};
static inline int4 make_int4(int a, int b, int c, int d)
{
    return int4{a, b, c, d};
}
template <class T> static inline T atomicAdd(T *p, T v)
{
    T o = *p;
    *p += v;
    return o;
}
/* loads past L1 and fences order nothing when one thread runs at a time */
template <class T> static inline T __ldcg(const T *p)
{
    return *p;
}
static inline void __threadfence()
{
}
static inline double __dmul_rn(double a, double b)
{
    return a * b;
}
static inline double __dadd_rn(double a, double b)
{
    return a + b;
}
static inline double __dsub_rn(double a, double b)
{
    return a - b;
}
static inline double __ddiv_rn(double a, double b)
{
    return a / b;
}

typedef int cudaError_t;
enum {
    cudaSuccess = 0,
    cudaErrorNotSupported = 801,
    cudaMemcpyHostToDevice = 1,
    cudaMemcpyDeviceToHost = 2,
    cudaMemcpyDeviceToDevice = 3,
    cudaStreamNonBlocking = 1,
    cudaStreamCaptureModeThreadLocal = 1
};
typedef void *cudaStream_t;
typedef void *cudaEvent_t;
typedef void *cudaGraph_t;
typedef void *cudaGraphExec_t;
static inline const char *cudaGetErrorString(cudaError_t e)
{
    return e == cudaErrorNotSupported ? "not supported in the host emulation" : "emulated error";
}
static inline cudaError_t cudaGetLastError()
{
    return cudaSuccess;
}
/* device memory starts as garbage (0x7f bytes), to catch reads of unset data */
static inline cudaError_t cudaMalloc(void **p, size_t b)
{
    *p = malloc(b ? b : 1);
    if (!*p)
        return 2;
    memset(*p, 0x7f, b);
    return cudaSuccess;
}
static inline cudaError_t cudaMallocHost(void **p, size_t b)
{
    *p = malloc(b ? b : 1);
    return *p ? cudaSuccess : 2;
}
static inline cudaError_t cudaFree(void *p)
{
    free(p);
    return cudaSuccess;
}
static inline cudaError_t cudaFreeHost(void *p)
{
    free(p);
    return cudaSuccess;
}
static inline cudaError_t cudaMemcpy(void *d, const void *s, size_t b, int)
{
    memcpy(d, s, b);
    return cudaSuccess;
}
static inline cudaError_t cudaMemcpyAsync(void *d, const void *s, size_t b, int, cudaStream_t)
{
    memcpy(d, s, b);
    return cudaSuccess;
}
static inline cudaError_t cudaMemset(void *d, int v, size_t b)
{
    memset(d, v, b);
    return cudaSuccess;
}
static inline cudaError_t cudaMemsetAsync(void *d, int v, size_t b, cudaStream_t)
{
    memset(d, v, b);
    return cudaSuccess;
}
static inline cudaError_t cudaStreamCreateWithFlags(cudaStream_t *s, int)
{
    *s = (void *)1;
    return cudaSuccess;
}
static inline cudaError_t cudaStreamDestroy(cudaStream_t)
{
    return cudaSuccess;
}
static inline cudaError_t cudaStreamSynchronize(cudaStream_t)
{
    return cudaSuccess;
}
static inline cudaError_t cudaDeviceSynchronize()
{
    return cudaSuccess;
}
static inline cudaError_t cudaEventCreate(cudaEvent_t *e)
{
    *e = (void *)1;
    return cudaSuccess;
}
static inline cudaError_t cudaEventDestroy(cudaEvent_t)
{
    return cudaSuccess;
}
static inline cudaError_t cudaEventRecord(cudaEvent_t, cudaStream_t)
{
    return cudaSuccess;
}
static inline cudaError_t cudaEventElapsedTime(float *ms, cudaEvent_t, cudaEvent_t)
{
    *ms = 1;
    return cudaSuccess;
}
static inline cudaError_t cudaStreamBeginCapture(cudaStream_t, int)
{
    return cudaErrorNotSupported;
}
static inline cudaError_t cudaStreamEndCapture(cudaStream_t, cudaGraph_t *)
{
    return cudaErrorNotSupported;
}
static inline cudaError_t cudaGraphInstantiate(cudaGraphExec_t *, cudaGraph_t, unsigned long long)
{
    return cudaErrorNotSupported;
}
static inline cudaError_t cudaGraphLaunch(cudaGraphExec_t, cudaStream_t)
{
    return cudaErrorNotSupported;
}
static inline cudaError_t cudaGraphDestroy(cudaGraph_t)
{
    return cudaSuccess;
}
static inline cudaError_t cudaGraphExecDestroy(cudaGraphExec_t)
{
    return cudaSuccess;
}

/* the phase of the kernel that ed_emu_launch is running */
static int ed_emu_phase;

/* kern<<<grid, tpb>>>(args...) for a kernel written in nph phases separated
 * by block-wide barriers (1 for a kernel without a barrier): every thread
 * of a block runs phase 0, then every thread phase 1, ... */
template <class... P, class... A>
static inline void ed_emu_launch(void (*k)(P...), dim3 g, int tpb, int nph, A... a)
{
    gridDim = g;
    blockDim = dim3((unsigned)tpb);
    for (unsigned y = 0; y < g.y; y++)
        for (unsigned x = 0; x < g.x; x++)
            for (int ph = 0; ph < nph; ph++)
                for (int t = 0; t < tpb; t++) {
                    ed_emu_phase = ph;
                    blockIdx = ed_emu_uint3{x, y, 0};
                    threadIdx = ed_emu_uint3{(unsigned)t, 0, 0};
                    k(a...);
                }
    ed_emu_phase = 0;
}

#endif
