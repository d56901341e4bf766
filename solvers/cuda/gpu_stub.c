/* Built when EDBENCH_CUDA is off. */
#include "gpu.h"

#include <stdio.h>

int ed_gpu_available(char *name, size_t n, double *peak_gbs, char *why, size_t why_n)
{
    if (name && n)
        name[0] = 0;
    if (peak_gbs)
        *peak_gbs = 0;
    if (why && why_n)
        snprintf(why, why_n, "edbench was built without CUDA (EDBENCH_CUDA=OFF)");
    return 0;
}
