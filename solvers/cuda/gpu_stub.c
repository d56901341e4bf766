/* Built when EDBENCH_CUDA is off: every GPU entry point reports that there
 * is no GPU. */
#include "gpu.h"

#include <stdio.h>
#include <string.h>

#define ED_NO_CUDA "edbench was built without CUDA (EDBENCH_CUDA=OFF)"

int ed_gpu_available(char *name, size_t n, double *peak_gbs, char *why, size_t why_n)
{
    if (name && n)
        name[0] = 0;
    if (peak_gbs)
        *peak_gbs = 0;
    if (why && why_n)
        snprintf(why, why_n, "%s", ED_NO_CUDA);
    return 0;
}

int ed_gpu_create(ed_gpu **g, const ed_system *sys, int use_float, ed_err *err)
{
    (void)sys;
    (void)use_float;
    if (g)
        *g = NULL;
    return ed_errf(err, "GPU solver unavailable: %s", ED_NO_CUDA);
}

int ed_gpu_create_ordered(ed_gpu **g, const ed_system *sys, int use_float, int order, ed_err *err)
{
    (void)order;
    return ed_gpu_create(g, sys, use_float, err);
}

int ed_gpu_order_used(const ed_gpu *g)
{
    (void)g;
    return ED_GPU_ORDER_MORTON;
}

void ed_gpu_destroy(ed_gpu *g)
{
    (void)g;
}

int ed_gpu_upload_states(ed_gpu *g, double *const *x, double *const *xprev, double *const *lam,
                         ed_err *err)
{
    (void)g;
    (void)x;
    (void)xprev;
    (void)lam;
    return ed_errf(err, "GPU solver unavailable: %s", ED_NO_CUDA);
}

int ed_gpu_download_x(ed_gpu *g, double **x, ed_err *err)
{
    (void)g;
    (void)x;
    return ed_errf(err, "GPU solver unavailable: %s", ED_NO_CUDA);
}

int ed_gpu_download_lam(ed_gpu *g, double **lam, ed_err *err)
{
    (void)g;
    (void)lam;
    return ed_errf(err, "GPU solver unavailable: %s", ED_NO_CUDA);
}

int ed_gpu_forward_trial(ed_gpu *g, const double *k, int iters, const ed_cheb_params *p,
                         int eta_opt, double eta_fixed, double eta0, double *misfit,
                         double *eta_used, int *ok, ed_err *err)
{
    (void)g;
    (void)k;
    (void)iters;
    (void)p;
    (void)eta_opt;
    (void)eta_fixed;
    (void)eta0;
    (void)misfit;
    (void)eta_used;
    (void)ok;
    return ed_errf(err, "GPU solver unavailable: %s", ED_NO_CUDA);
}

void ed_gpu_accept(ed_gpu *g)
{
    (void)g;
}

int ed_gpu_gradient(ed_gpu *g, const double *k, int iters, const ed_cheb_params *p,
                    const double *eta, double eta_max, double *grad, int *ok, ed_err *err)
{
    (void)g;
    (void)k;
    (void)iters;
    (void)p;
    (void)eta;
    (void)eta_max;
    (void)grad;
    (void)ok;
    return ed_errf(err, "GPU solver unavailable: %s", ED_NO_CUDA);
}

int ed_gpu_checkpoint_save(ed_gpu *g, int slot, ed_err *err)
{
    (void)g;
    (void)slot;
    return ed_errf(err, "GPU solver unavailable: %s", ED_NO_CUDA);
}

int ed_gpu_checkpoint_restore(ed_gpu *g, int slot, ed_err *err)
{
    (void)g;
    (void)slot;
    return ed_errf(err, "GPU solver unavailable: %s", ED_NO_CUDA);
}

void ed_gpu_get_stats(const ed_gpu *g, ed_gpu_stats *s, int reset)
{
    (void)g;
    (void)reset;
    if (s)
        memset(s, 0, sizeof *s);
}

void ed_gpu_get_resets(const ed_gpu *g, int *forward_resets, int *adjoint_resets)
{
    (void)g;
    (void)forward_resets;
    (void)adjoint_resets;
}

int ed_gpu_configure(ed_gpu *g, int gather, int graphs, int batch, int fused, int pdl, ed_err *err)
{
    (void)g;
    (void)gather;
    (void)graphs;
    (void)batch;
    (void)fused;
    (void)pdl;
    return ed_errf(err, "GPU solver unavailable: %s", ED_NO_CUDA);
}

int ed_gpu_set_tolerance(ed_gpu *g, double tol, ed_err *err)
{
    (void)g;
    (void)tol;
    return ed_errf(err, "GPU solver unavailable: %s", ED_NO_CUDA);
}

void ed_gpu_get_inner(const ed_gpu *g, int adjoint, int *iters, int *resets, double *rel_res)
{
    (void)g;
    (void)adjoint;
    (void)iters;
    (void)resets;
    (void)rel_res;
}
