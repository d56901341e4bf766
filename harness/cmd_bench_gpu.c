/* edbench bench-gpu DIR -o FILE.csv: the GPU inner solvers alone, without
 * the host's exact solves, on a dataset. For each layout variant (device
 * numbering, scatter, launch mode) and precision it runs outer iterations
 * of type2-inexact at the dataset's k0 (forward trial of A Chebyshev
 * iterations, accept, adjoint of B iterations and the gradient), one
 * warm-up iteration first, and writes one CSV row per variant as soon as
 * it is measured: seconds per call, the traffic model's bandwidth against
 * the device's peak, and how far the variant's results are from the first
 * variant's of the same precision (they differ only in the order of
 * floating-point sums, so a large difference is a bug). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "dataset.h"
#include "gpu.h"
#include "jacobi_precond.h"
#include "system.h"

typedef struct {
    const char *name;
    int order; /* ED_GPU_ORDER_* */
    int gather, graphs, batch, fused, pdl;
} layout;

/* "-fused": the per-sample decision of each inner iteration in the last
 * block of the iteration's last kernel instead of a kernel of its own */
static const layout layouts[] = {
    {"morton-atomic", ED_GPU_ORDER_MORTON, 0, 1, 0, 0, 0},
    {"morton-gather", ED_GPU_ORDER_MORTON, 1, 1, 0, 0, 0},
    {"mesh-atomic", ED_GPU_ORDER_MESH, 0, 1, 0, 0, 0},
    {"mesh-gather", ED_GPU_ORDER_MESH, 1, 1, 0, 0, 0},
    {"morton-atomic-plain", ED_GPU_ORDER_MORTON, 0, 0, 0, 0, 0},
    {"morton-atomic-batch", ED_GPU_ORDER_MORTON, 0, 1, 1, 0, 0},
    {"morton-gather-batch", ED_GPU_ORDER_MORTON, 1, 1, 1, 0, 0},
    {"morton-atomic-fused", ED_GPU_ORDER_MORTON, 0, 1, 0, 1, 0},
    {"morton-atomic-batch-fused", ED_GPU_ORDER_MORTON, 0, 1, 1, 1, 0},
    {"morton-atomic-pdl", ED_GPU_ORDER_MORTON, 0, 1, 0, 0, 1},
    {"mesh-atomic-pdl", ED_GPU_ORDER_MESH, 0, 1, 0, 0, 1},
    {"morton-atomic-batch-pdl", ED_GPU_ORDER_MORTON, 0, 1, 1, 0, 1},
    {"mesh-atomic-batch-pdl", ED_GPU_ORDER_MESH, 0, 1, 1, 0, 1},
    {"mesh-atomic-fused-pdl", ED_GPU_ORDER_MESH, 0, 1, 0, 1, 1},
    {"mesh-atomic-batch-fused-pdl", ED_GPU_ORDER_MESH, 0, 1, 1, 1, 1},
    {"auto-atomic-pdl", ED_GPU_ORDER_AUTO, 0, 1, 0, 0, 1},
};
#define NLAYOUT (int)(sizeof layouts / sizeof layouts[0])

static const layout *find_layout(const char *name)
{
    for (int i = 0; i < NLAYOUT; i++)
        if (!strcmp(layouts[i].name, name))
            return &layouts[i];
    return NULL;
}

/* Results of one variant that the others must reproduce. */
typedef struct {
    double misfit, gnorm;
    double *grad;
} outcome;

static int run_variant(const ed_system *sys, const layout *L, int use_float,
                       const ed_cheb_params *cp, int A, int B, int outer, ed_gpu_stats *st,
                       outcome *res, int *order_used, ed_err *err)
{
    const int J = sys->nsamples, nt = sys->mesh->nt;
    const double *k = sys->ds->k0;
    ed_gpu *g = NULL;
    double *mis = malloc(sizeof(double) * (size_t)J), *eta = malloc(sizeof(double) * (size_t)J);
    int *ok = malloc(sizeof(int) * (size_t)J), rc = -1;
    if (!mis || !eta || !ok) {
        ed_errf(err, "out of memory");
        goto out;
    }
    if (ed_gpu_create_ordered(&g, sys, use_float, L->order, err) ||
        ed_gpu_configure(g, L->gather, L->graphs, L->batch, L->fused, L->pdl, err))
        goto out;
    *order_used = ed_gpu_order_used(g);
    for (int it = 0; it <= outer; it++) {
        if (it == 1)
            ed_gpu_get_stats(g, st, 1); /* the first iteration is the warm-up */
        if (ed_gpu_forward_trial(g, k, A, cp, 1, 0, 0.9, mis, eta, ok, err))
            goto out;
        ed_gpu_accept(g);
        /* as a fit with --eta opt: the adjoint's own eta (fit_state.c) */
        for (int j = 0; j < J; j++)
            eta[j] = 1;
        if (ed_gpu_gradient(g, k, B, cp, eta, 1.0, res->grad, ok, err))
            goto out;
    }
    ed_gpu_get_stats(g, st, 0);
    res->misfit = 0;
    for (int j = 0; j < J; j++)
        res->misfit += mis[j];
    res->gnorm = 0;
    for (int t = 0; t < nt; t++)
        res->gnorm += res->grad[t] * res->grad[t];
    res->gnorm = sqrt(res->gnorm);
    rc = 0;
out:
    ed_gpu_destroy(g);
    free(mis);
    free(eta);
    free(ok);
    return rc;
}

int cmd_bench_gpu(int argc, char **argv)
{
    ed_args a = {argc, argv, 1, "bench-gpu"};
    const char *dir = NULL, *out = NULL, *prec = "both", *list = NULL;
    int A = 256, B = 256, outer = 4;
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            puts(
                "usage: edbench bench-gpu DIR -o FILE.csv [--A N] [--B N] [--outer N]\n"
                "                         [--precision double|float|both (default both)]\n"
                "                         [--layouts L1,L2,...]\n"
                "  Times the GPU's type2-inexact inner solvers on dataset DIR at its k0:\n"
                "  per layout and precision, one warm-up then N outer iterations (default 4)\n"
                "  of a forward trial (A Chebyshev iterations, default 256), accept, and an\n"
                "  adjoint (B, default 256) with the gradient. Layouts (default all):\n"
                "    morton-atomic        Morton-renumbered vertices, atomic scatter\n"
                "    morton-gather        ... per-vertex gather of stored corner results\n"
                "    mesh-atomic          the mesh file's numbering, atomic scatter\n"
                "    mesh-gather          the mesh file's numbering, gather\n"
                "    morton-atomic-plain  as morton-atomic, plain launches instead of CUDA graphs\n"
                "    morton-atomic-batch  as morton-atomic, each tet block covering 4 samples\n"
                "                         (2 in double) so that its mesh data is loaded once\n"
                "    morton-gather-batch  the same with gather\n"
                "    morton-atomic-fused, morton-atomic-batch-fused\n"
                "                         as morton-atomic(-batch), with each inner iteration's\n"
                "                         per-sample decision in the last block of the\n"
                "                         iteration's last kernel instead of a kernel of its own\n"
                "    morton-atomic-pdl, mesh-atomic-pdl\n"
                "                         as morton-atomic (mesh-atomic), each kernel launched as\n"
                "                         a programmatic dependent of the one before it\n"
                "                         (morton-atomic-pdl was fit --device gpu's default)\n"
                "    morton-atomic-batch-pdl, mesh-atomic-batch-pdl, mesh-atomic-fused-pdl,\n"
                "    mesh-atomic-batch-fused-pdl\n"
                "                         the same switches combined\n"
                "    auto-atomic-pdl      fit --device gpu's default: as the -pdl layouts, in\n"
                "                         whichever numbering, the mesh's or Morton's, makes a\n"
                "                         warp of 32 tets gather fewer 32-byte memory sectors\n"
                "                         (the row's environment names the one chosen)\n"
                "  Appends nothing: FILE.csv is written anew, one row per variant as it is\n"
                "  measured (bandwidth from the kernels' traffic model, mesh data counted\n"
                "  per sample). Each row also gives its results' relative difference from\n"
                "  the first layout of the same precision (summation order only), and the\n"
                "  EDBENCH_GPU_* environment that gives fit --device gpu that layout.");
            return 0;
        }
        if (ed_arg_common(&a) || ed_arg_str(&a, "-o", &out) ||
            ed_arg_int(&a, "--A", &A, 1, 1000000) || ed_arg_int(&a, "--B", &B, 1, 1000000) ||
            ed_arg_int(&a, "--outer", &outer, 1, 100000) || ed_arg_str(&a, "--precision", &prec) ||
            ed_arg_str(&a, "--layouts", &list))
            continue;
        if (ed_arg_positional(&a, &dir))
            continue;
        ed_arg_unknown(&a);
    }
    if (!dir)
        ed_die("bench-gpu: dataset folder required");
    if (!out)
        ed_die("bench-gpu: -o FILE.csv required");
    int p0, p1;
    if (!strcmp(prec, "double"))
        p0 = p1 = 0;
    else if (!strcmp(prec, "float"))
        p0 = p1 = 1;
    else if (!strcmp(prec, "both"))
        p0 = 0, p1 = 1;
    else
        ed_die("bench-gpu: --precision: '%s' is not double, float or both", prec);
    const layout *chosen[NLAYOUT];
    int nl = 0;
    if (!list) {
        for (int i = 0; i < NLAYOUT; i++)
            chosen[nl++] = &layouts[i];
    } else {
        char buf[512];
        snprintf(buf, sizeof buf, "%s", list);
        for (char *s = strtok(buf, ","); s; s = strtok(NULL, ",")) {
            const layout *L = find_layout(s);
            if (!L)
                ed_die("bench-gpu: --layouts: unknown layout '%s' (see --help)", s);
            if (nl == NLAYOUT)
                ed_die("bench-gpu: --layouts: at most %d layouts", NLAYOUT);
            chosen[nl++] = L;
        }
    }
    char gname[256], why[512];
    double peak = 0;
    if (!ed_gpu_available(gname, sizeof gname, &peak, why, sizeof why)) {
        fprintf(stderr, "edbench: bench-gpu: no GPU: %s\n", why);
        return 1;
    }
    ed_dataset ds;
    ed_err err = {{0}};
    if (ed_dataset_load(dir, &ds, &err)) {
        fprintf(stderr, "edbench: %s\n", err.msg);
        return 1;
    }
    ed_system sys;
    memset(&sys, 0, sizeof sys);
    const int nt = ds.mesh.nt;
    int rc = 1;
    FILE *f = NULL;
    outcome ref = {0}, cur = {0};
    ref.grad = malloc(sizeof(double) * (size_t)nt);
    cur.grad = malloc(sizeof(double) * (size_t)nt);
    ed_cheb_params cp = {0};
    if (!ref.grad || !cur.grad) {
        ed_errf(&err, "out of memory");
        goto done;
    }
    if (ed_system_init(&sys, &ds, 0, &err) ||
        ed_cheb_estimate(&sys, 0, ds.k0, ds.mesh.X, 200, &cp, &err))
        goto done;
    f = fopen(out, "w");
    if (!f) {
        ed_errf(&err, "%s: cannot write", out);
        goto done;
    }
    fprintf(f, "dataset,tets,vertices,samples,precision,layout,environment,A,B,outer,forward_s,"
               "adjoint_s,outer_s,forward_gbs,adjoint_gbs,peak_gbs,launches_per_outer,misfit,"
               "misfit_rel_diff,grad_rel_diff\n");
    fflush(f);
    printf("bench-gpu: %s (%d tets, %d vertices, %d samples) on %s (peak %.0f GB/s), A = %d, "
           "B = %d, %d outer iterations\n",
           ds.name, nt, ds.mesh.nv, ds.nsamples, gname, peak, A, B, outer);
    for (int p = p0; p <= p1; p++)
        for (int i = 0; i < nl; i++) {
            ed_gpu_stats st;
            outcome *o = i == 0 ? &ref : &cur;
            int order_used = 0;
            if (run_variant(&sys, chosen[i], p, &cp, A, B, outer, &st, o, &order_used, &err))
                goto done;
            double dm = fabs(o->misfit - ref.misfit) / fmax(fabs(ref.misfit), 1e-300), dg = 0;
            for (int t = 0; t < nt; t++)
                dg += (o->grad[t] - ref.grad[t]) * (o->grad[t] - ref.grad[t]);
            dg = sqrt(dg) / fmax(ref.gnorm, 1e-300);
            const layout *L = chosen[i];
            double fs = st.forward_s / outer, as = st.adjoint_s / outer;
            double fgb = st.bytes_forward / st.forward_s / 1e9;
            double agb = st.bytes_adjoint / st.adjoint_s / 1e9;
            /* the environment that gives fit --device gpu this layout (for
             * auto, the numbering that it chose) */
            char env[192];
            snprintf(env, sizeof env,
                     "EDBENCH_GPU_ORDER=%s EDBENCH_GPU_SCATTER=%s EDBENCH_GPU_GRAPHS=%d "
                     "EDBENCH_GPU_BATCH=%d EDBENCH_GPU_FUSED=%d EDBENCH_GPU_PDL=%d",
                     order_used == ED_GPU_ORDER_MESH ? "mesh" : "morton",
                     L->gather ? "gather" : "atomic", L->graphs, L->batch, L->fused, L->pdl);
            fprintf(f,
                    "%s,%d,%d,%d,%s,%s,%s,%d,%d,%d,%.6f,%.6f,%.6f,%.1f,%.1f,%.0f,%.0f,%.12e,%.3e,"
                    "%.3e\n",
                    ds.name, nt, ds.mesh.nv, ds.nsamples, p ? "float" : "double", L->name, env, A,
                    B, outer, fs, as, fs + as, fgb, agb, peak, (double)st.launches / outer,
                    o->misfit, dm, dg);
            fflush(f);
            char label[64];
            snprintf(label, sizeof label, "%s%s", L->name,
                     L->order != ED_GPU_ORDER_AUTO     ? ""
                     : order_used == ED_GPU_ORDER_MESH ? " (mesh)"
                                                       : " (morton)");
            printf("  %-6s %-20s forward %.4f s, adjoint %.4f s, outer %.4f s; %.0f / %.0f GB/s "
                   "(%.0f%% / %.0f%% of peak); results differ by %.1e (misfit), %.1e (gradient)\n",
                   p ? "float" : "double", label, fs, as, fs + as, fgb, agb,
                   peak > 0 ? 100 * fgb / peak : 0, peak > 0 ? 100 * agb / peak : 0, dm, dg);
            fflush(stdout);
        }
    rc = 0;
done:
    if (f && fclose(f) && !rc) {
        ed_errf(&err, "%s: write error", out);
        rc = 1;
    }
    if (rc)
        fprintf(stderr, "edbench: bench-gpu: %s\n", err.msg);
    free(ref.grad);
    free(cur.grad);
    ed_system_free(&sys);
    ed_dataset_free(&ds);
    return rc;
}
