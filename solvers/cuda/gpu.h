/* GPU entry points. Without CUDA (or without a device) every call reports
 * that no GPU is available, and callers fall back or refuse clearly. */
#ifndef ED_GPU_H
#define ED_GPU_H

#include <stddef.h>

/* 1 if a CUDA device can be used (its name and peak bandwidth in GB/s are
 * written when non-NULL), 0 otherwise (reason in why). */
int ed_gpu_available(char *name, size_t n, double *peak_gbs, char *why, size_t why_n);

#endif
