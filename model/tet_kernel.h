/* Per-tet elastic kernels, shared by the CPU and the GPU code.
 * The functions are defined once in tet_kernel_impl.h and instantiated here
 * for double (names ed_k_*) and, under CUDA, also for float (ed_k_*_f).
 *
 * Notation: F = Ds * Bm with Ds = [x1-x0, x2-x0, x3-x0] and Bm = Dm^-1
 * (row-major 3x3). beta_a (a = 0..3) are the rows of the 4x3 gradient
 * operator: beta_a = Bm row a-1 for a >= 1, beta_0 = -(sum of the rows), so
 * dF_ij = sum_a dx_a,i beta_a,j. Energy density Psi = sum_i c[i] phi_i(F),
 * with the basis energies of material.h. */
#ifndef ED_TET_KERNEL_H
#define ED_TET_KERNEL_H

#include <math.h>

#ifdef __CUDACC__
#define ED_HD __host__ __device__ __forceinline__
#else
#define ED_HD static inline
#endif

#define ED_REAL double
#define ED_FN(name) name
#include "tet_kernel_impl.h"
#undef ED_REAL
#undef ED_FN

#ifdef __CUDACC__
#define ED_REAL float
#define ED_FN(name) name##_f
#include "tet_kernel_impl.h"
#undef ED_REAL
#undef ED_FN
#endif

#endif
