// Device discovery for the CUDA build.
#include <cuda_runtime.h>
#include <stdio.h>

extern "C" {
#include "gpu.h"
}

extern "C" int ed_gpu_available(char *name, size_t n, double *peak_gbs, char *why, size_t why_n)
{
    int count = 0;
    cudaError_t e = cudaGetDeviceCount(&count);
    if (e != cudaSuccess || count == 0) {
        if (why && why_n)
            snprintf(why, why_n, "no CUDA device: %s",
                     e != cudaSuccess ? cudaGetErrorString(e) : "device count is 0");
        if (name && n)
            name[0] = 0;
        return 0;
    }
    cudaDeviceProp p;
    cudaGetDeviceProperties(&p, 0);
    if (name && n)
        snprintf(name, n, "%s", p.name);
    if (peak_gbs) {
        int clock_khz = 0, bus_bits = 0;
        cudaDeviceGetAttribute(&clock_khz, cudaDevAttrMemoryClockRate, 0);
        cudaDeviceGetAttribute(&bus_bits, cudaDevAttrGlobalMemoryBusWidth, 0);
        *peak_gbs = 2.0 * clock_khz * 1e3 * (bus_bits / 8.0) / 1e9;
    }
    return 1;
}
