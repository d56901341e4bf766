/* edbench fit DATASET --method NAME -o RUN [options] */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "comm.h"
#include "effect_model.h"
#include "effects.h"
#include "fit.h"
#include "fit_effects.h"
#include "fit_sqp.h"
#include "fsutil.h"
#include "gpu.h"
#include "log.h"
#include "marker_split.h"
#include "methods.h"
#include "run_files.h"
#include "sqp_opts.h"

static void help(void)
{
    printf("usage: edbench fit DATASET --method NAME -o RUN [options]\n"
           "\nmethods (a forward solver, an adjoint solver and an update rule each):\n");
    ed_method_print_table(stdout);
    printf(
        "\noptions:\n"
        "  --lbfgs             L-BFGS (libLBFGS) instead of gradient descent\n"
        "  --lbfgs-linesearch N\n"
        "                      L-BFGS: evaluations per line search before a restart\n"
        "                      (default 40; for inexact Chebyshev forwards 10, and 40\n"
        "                      while the last gradient check measured grad_err <= 0.1)\n"
        "  --lbfgs-max-dk F    L-BFGS: a trial point changes no k by more than F max|k|\n"
        "                      (default 0.1 for inexact Chebyshev forwards, else 0: no cap)\n"
        "  --lbfgs-lazy-gradient on|off\n"
        "                      L-BFGS: no adjoint solve at a trial point that the line\n"
        "                      search's Armijo test rejects (default on; same iterates)\n"
        "  --lbfgs-stale-check on|off\n"
        "                      inexact L-BFGS: after 3 rejected trials, try a step of 0;\n"
        "                      if it fails too, end the line search (default on)\n"
        "  --forward newton|chebyshev, --adjoint direct|chebyshev, --update gd|lbfgs|sqp\n"
        "                      override a part of the method\n"
        "  --A N, --B N        inner forward/adjoint iterations of inexact methods\n"
        "                      (default: 1 Newton step or 256 Chebyshev iterations; B 256)\n"
        "  --P N               watchdog period (default 32)\n"
        "  --eta 0|0.9|1|opt   warm-start decay factor (default opt: eq. 14's, in [0, 0.9],\n"
        "                      for x; the Chebyshev adjoint's own, in [0, 1], for a)\n"
        "  --dual-step on|off  larger step where k increases (default on)\n"
        "  --dual-ratio R      step_up / step (default 1.5)\n"
        "  --ls-refresh on|off inexact gradient descent: when 3 trials fail and a step of\n"
        "                      0 fails too (the objective at k was too low), take that\n"
        "                      forward at k as the new state and retry (default on)\n"
        "  --cap-regrow on|off inexact gradient descent: each watchdog pass doubles the\n"
        "                      step cap that a long-range backtrack left (default on)\n"
        "  --precond none|gn-diag\n"
        "                      gradient descent's direction: the gradient (default, the\n"
        "                      paper's Algorithm 1) or M^-1 g, M = diag(J^T J) + the\n"
        "                      regularizer's Hessian (Gauss-Newton diagonal, from exact\n"
        "                      adjoint solves at the start; docs/methods.md); with\n"
        "                      --lbfgs, L-BFGS in variables scaled by diag(M)^-1/2\n"
        "  --precond-probes N  gn-diag: diag(J^T J) exact for samples with up to N marker\n"
        "                      coordinates, else N random probes per sample (default 256)\n"
        "  --precond-refresh N gn-diag with --lbfgs: every N iterations, the diagonal again\n"
        "                      at the current k and L-BFGS restarted in the new variables\n"
        "                      (default 0: the diagonal at the start only)\n"
        "  --precond-refresh-stall N\n"
        "                      gn-diag with --lbfgs: when a line search fails and L-BFGS\n"
        "                      restarts, the diagonal again there if the last one is N or\n"
        "                      more iterations old (default 0: never)\n"
        "  --grad-check on|off inexact methods: at each watchdog check, also the exact\n"
        "                      gradient, and the inexact one's relative error in the\n"
        "                      grad_err column (default on; not with --exact-solver\n"
        "                      chebyshev; the same iterates, but for L-BFGS's default\n"
        "                      line-search cap under an inexact Chebyshev forward)\n"
        "  --gamma G|auto      looseness of the inexact Armijo condition, eq. 12 (default auto)\n"
        "  --iters N           outer iteration budget (default 200; unlimited when only\n"
        "                      --time-limit is given)\n"
        "  --time-limit S      wall-clock budget in seconds, S > 0 (default none)\n"
        "  --target C          stop once the exact objective is <= C\n"
        "  --threads T         OpenMP threads (default: all cores)\n"
        "  --device cpu|gpu    where the Chebyshev inner solves run (default cpu); gpu:\n"
        "                      type2-* and type3-*, with gradient descent or --lbfgs\n"
        "                      (the exact ones in double only)\n"
        "  --precision double|float\n"
        "                      GPU arithmetic (default double; float keeps double sums)\n"
        "  --step0 S           first step length (default: largest change 10%% of k)\n"
        "  --newton-tol T      exact Newton tolerance (default 1e-10)\n"
        "  --cheb-tol T        exact Chebyshev tolerance (default 1e-7)\n"
        "  --exact-solver newton|chebyshev\n"
        "                      the exact evaluations (x(0), the watchdog's, gamma's, the\n"
        "                      final objective): Newton to --newton-tol on the CPU (default),\n"
        "                      or Chebyshev to --cheb-tol on the fit's device (type2-*,\n"
        "                      type3-*; on the GPU in double)\n"
        "  --rho R             Chebyshev spectral radius (default: estimated)\n"
        "  --tau3-start F      tau3 continuation: start at F * tau3 (default 1: off)\n"
        "  --tau3-every N      ... and divide by 10 every N iterations (default 50)\n"
        "  --k FILE            start from these parameters (default: the dataset's k0)\n"
        "  --ipopt-hessian exact|limited-memory\n"
        "                      sqp-ipopt: the exact Lagrangian Hessian (default) or Ipopt's\n"
        "                      limited-memory quasi-Newton approximation\n"
        "  --ipopt-opt NAME=VALUE\n"
        "                      sqp-ipopt: any Ipopt option, applied after edbench's own\n"
        "                      (repeatable; e.g. mu_strategy=adaptive, print_level=5)\n"
        "  --heldout F         hold the fraction F of the marker vertices out of the fit\n"
        "                      (default 0; the split is seeded, docs/effects.md)\n"
        "  --split-seed S      seed of the held-out split (default 1)\n"
        "  --with-effect NAME[=V,...]\n"
        "                      add an effect to the model and fit its parameters with k\n"
        "                      (repeatable; gravity, frame, compliance, patch, mooney, sag;\n"
        "                      V: starting parameters, default none)\n"
        "  --effect-rounds N   rounds of k fit + parameter step (default 4)\n"
        "  --force             replace RUN if it exists (the old run is kept until the new\n"
        "                      one has written its first row)\n"
        "Writes RUN/meta.json, iterations.csv (row by row), summary.json, k.txt, k.vtk,\n"
        "model.json (held-out split, effects and their fitted parameters).\n");
}

static int on_row(void *ctx, const ed_fit_row *row)
{
    return ed_run_row(ctx, row) ? 1 : 0;
}

int cmd_fit(int argc, char **argv)
{
    ed_args a = {argc, argv, 1, "fit"};
    const char *dir = NULL, *out = NULL, *mname = NULL, *fwd = NULL, *adj = NULL, *upd = NULL;
    const char *eta = NULL, *gamma = NULL, *kfile = NULL, *precond = NULL;
    int dual_step = -1, ls_refresh = -1, cap_regrow = -1; /* -1: the method's default */
    int lazy_gradient = -1, stale_check = -1, grad_check = -1;
    int lbfgs = 0, force = 0;
    const char *device = NULL, *precision = NULL, *exact_solver = NULL;
    int A = -1, B = -1, P = -1, iters = -1, threads = 0, tau3_every = -1, lbfgs_ls = -1;
    int precond_probes = -1, precond_refresh = -1, precond_refresh_stall = -1;
    double dual_ratio = -1, time_limit = -1, target = -1, step0 = -1, ntol = -1, ctol = -1;
    double rho = -1, tau3_start = -1, lbfgs_max_dk = -1;
    const char *ipopt_hessian = NULL;
    ed_sqp_opts sqo = ed_sqp_defaults();
    ed_effect fx[ED_FX_COUNT];
    memset(fx, 0, sizeof fx);
    int nfx = 0, rounds = 4;
    double heldout = 0;
    unsigned long split_seed = 1;
    while (a.i < argc) {
        if (ed_arg_flag(&a, "--help") || ed_arg_flag(&a, "-h")) {
            help();
            return 0;
        }
        if (ed_arg_common(&a) || ed_arg_str(&a, "--method", &mname) || ed_arg_str(&a, "-o", &out) ||
            ed_arg_str(&a, "--forward", &fwd) || ed_arg_str(&a, "--adjoint", &adj) ||
            ed_arg_str(&a, "--update", &upd) || ed_arg_int(&a, "--A", &A, 1, 1 << 20) ||
            ed_arg_int(&a, "--B", &B, 1, 1 << 20) || ed_arg_int(&a, "--P", &P, 1, 1 << 20) ||
            ed_arg_str(&a, "--eta", &eta) || ed_arg_onoff(&a, "--dual-step", &dual_step) ||
            ed_arg_onoff(&a, "--ls-refresh", &ls_refresh) ||
            ed_arg_onoff(&a, "--cap-regrow", &cap_regrow) ||
            ed_arg_onoff(&a, "--grad-check", &grad_check) ||
            ed_arg_onoff(&a, "--lbfgs-lazy-gradient", &lazy_gradient) ||
            ed_arg_onoff(&a, "--lbfgs-stale-check", &stale_check) ||
            ed_arg_double(&a, "--dual-ratio", &dual_ratio, 1, 100) ||
            ed_arg_str(&a, "--gamma", &gamma) || ed_arg_int(&a, "--iters", &iters, 0, 100000000) ||
            ed_arg_double(&a, "--time-limit", &time_limit, 0, 1e9) ||
            ed_arg_double(&a, "--target", &target, 0, 1e300) ||
            ed_arg_int(&a, "--threads", &threads, 1, 1024) ||
            ed_arg_double(&a, "--step0", &step0, 1e-300, 1e300) ||
            ed_arg_double(&a, "--newton-tol", &ntol, 1e-16, 1e-2) ||
            ed_arg_double(&a, "--cheb-tol", &ctol, 1e-16, 1e-1) ||
            ed_arg_double(&a, "--rho", &rho, 0.01, 0.999999) ||
            ed_arg_double(&a, "--tau3-start", &tau3_start, 1, 1e12) ||
            ed_arg_int(&a, "--tau3-every", &tau3_every, 1, 1 << 20) ||
            ed_arg_int(&a, "--lbfgs-linesearch", &lbfgs_ls, 1, 1000) ||
            ed_arg_double(&a, "--lbfgs-max-dk", &lbfgs_max_dk, 0, 1e6) ||
            ed_arg_str(&a, "--k", &kfile))
            continue;
        const char *iopt = NULL, *wfx = NULL;
        if (ed_arg_str(&a, "--ipopt-hessian", &ipopt_hessian) ||
            ed_arg_double(&a, "--heldout", &heldout, 0, 0.9) ||
            ed_arg_ulong(&a, "--split-seed", &split_seed) ||
            ed_arg_int(&a, "--effect-rounds", &rounds, 1, 1000) ||
            ed_arg_str(&a, "--precond", &precond) ||
            ed_arg_int(&a, "--precond-probes", &precond_probes, 1, 1 << 20) ||
            ed_arg_int(&a, "--precond-refresh", &precond_refresh, 0, 1 << 20) ||
            ed_arg_int(&a, "--precond-refresh-stall", &precond_refresh_stall, 0, 1 << 20))
            continue;
        if (ed_arg_str(&a, "--with-effect", &wfx)) {
            ed_err e;
            if (nfx == ED_FX_COUNT)
                ed_die("fit: at most %d effects", ED_FX_COUNT);
            if (ed_effect_parse_spec(wfx, &fx[nfx], &e))
                ed_die("fit: --with-effect: %s", e.msg);
            /* returned, not ed_die: loop calls cmd_fit with fitted values
             * and skips a refit that fails */
            if (ed_effect_check_value(fx[nfx].id, ed_effect_value(fx[nfx].id, fx[nfx].theta), &e)) {
                fprintf(stderr, "edbench: fit: --with-effect: %s\n", e.msg);
                return 2;
            }
            for (int f = 0; f < nfx; f++)
                if (fx[f].id == fx[nfx].id)
                    ed_die("fit: --with-effect %s given twice", ed_effect_get_info(fx[f].id)->name);
            nfx++;
            continue;
        }
        if (ed_arg_str(&a, "--ipopt-opt", &iopt)) {
            ed_err e;
            if (ed_sqp_add_opt(&sqo, iopt, &e))
                ed_die("fit: %s", e.msg);
            continue;
        }
        if (ed_arg_str(&a, "--device", &device) || ed_arg_str(&a, "--precision", &precision) ||
            ed_arg_str(&a, "--exact-solver", &exact_solver))
            continue;
        if (ed_arg_set(&a, "--lbfgs", &lbfgs))
            continue;
        if (ed_arg_set(&a, "--force", &force))
            continue;
        if (ed_arg_positional(&a, &dir))
            continue;
        ed_arg_unknown(&a);
    }
    if (!dir)
        ed_die("fit: dataset folder required (see --help)");
    if (!mname)
        ed_die("fit: --method NAME is required (see --help)");
    if (!out)
        ed_die("fit: -o RUN is required");
    const ed_method *m = ed_method_find(mname);
    if (!m)
        ed_die("fit: unknown method '%s' (see 'edbench fit --help' for the table)", mname);
    ed_fit_opts o = ed_fit_defaults(m);
    if (fwd && (o.forward = ed_forward_parse(fwd)) < 0)
        ed_die("fit: unknown forward solver '%s' (newton, chebyshev)", fwd);
    if (adj && (o.adjoint = ed_adjoint_parse(adj)) < 0)
        ed_die("fit: unknown adjoint solver '%s' (direct, chebyshev)", adj);
    if (upd && (o.update = ed_update_parse(upd)) < 0)
        ed_die("fit: unknown update rule '%s' (gd, lbfgs, sqp)", upd);
    o.sqp = sqo;
    if (ipopt_hessian && (o.sqp.hessian = ed_sqp_hessian_parse(ipopt_hessian)) < 0)
        ed_die("fit: --ipopt-hessian expects exact or limited-memory, got '%s'", ipopt_hessian);
    if (lbfgs)
        o.update = ED_UPD_LBFGS;
    if ((ipopt_hessian || sqo.nopt) && o.update != ED_UPD_SQP)
        ed_die("fit: --ipopt-hessian and --ipopt-opt apply to the sqp update only (--method "
               "sqp-ipopt)");
    if (sqo.nopt) {
        ed_err e;
        if (ed_sqp_check_options(sqo.opt, sqo.nopt, &e))
            ed_die("fit: %s", e.msg);
    }
    /* the default A depends on the (possibly overridden) forward solver */
    o.A = o.forward == ED_FWD_NEWTON ? 1 : 256;
    if (A > 0)
        o.A = A;
    if (B > 0)
        o.B = B;
    if (P > 0)
        o.P = P;
    if (eta) {
        if (strcmp(eta, "opt") == 0)
            o.eta_opt = 1;
        else {
            char *end;
            double v = strtod(eta, &end);
            if (*end || end == eta || !(v >= 0 && v <= 1))
                ed_die("fit: --eta expects 0, 0.9, 1 (any value in [0, 1]) or opt, got '%s'", eta);
            o.eta_opt = 0;
            o.eta = v;
        }
    }
    if (dual_step >= 0)
        o.dual_step = dual_step;
    if (ls_refresh >= 0)
        o.ls_refresh = ls_refresh;
    if (cap_regrow >= 0)
        o.cap_regrow = cap_regrow;
    if (lazy_gradient >= 0)
        o.lbfgs_lazy_gradient = lazy_gradient;
    if (stale_check >= 0)
        o.lbfgs_stale_check = stale_check;
    if (grad_check >= 0)
        o.grad_check = grad_check;
    if (precond && (o.precond = ed_precond_parse(precond)) < 0)
        ed_die("fit: --precond expects none or gn-diag, got '%s'", precond);
    if (o.precond != ED_PRECOND_NONE && o.update == ED_UPD_SQP)
        ed_die("fit: --precond %s applies to gradient descent and L-BFGS (not sqp)", precond);
    if (precond_probes > 0) {
        if (o.precond != ED_PRECOND_GN_DIAG)
            ed_die("fit: --precond-probes applies to --precond gn-diag only");
        o.precond_probes = precond_probes;
    }
    if ((precond_refresh >= 0 || precond_refresh_stall >= 0) &&
        (o.precond != ED_PRECOND_GN_DIAG || o.update != ED_UPD_LBFGS))
        ed_die("fit: %s applies to --precond gn-diag with --lbfgs only",
               precond_refresh >= 0 ? "--precond-refresh" : "--precond-refresh-stall");
    if (precond_refresh >= 0)
        o.precond_refresh = precond_refresh;
    if (precond_refresh_stall >= 0)
        o.precond_stall = precond_refresh_stall;
    if (dual_ratio > 0)
        o.dual_ratio = dual_ratio;
    if (gamma) {
        if (strcmp(gamma, "auto") == 0)
            o.gamma_auto = 1;
        else {
            char *end;
            double v = strtod(gamma, &end);
            if (*end || end == gamma || !(v >= 0) || !isfinite(v))
                ed_die("fit: --gamma expects a number >= 0 or auto, got '%s'", gamma);
            o.gamma_auto = 0;
            o.gamma = v;
        }
    }
    if (iters >= 0)
        o.iters = iters;
    if (time_limit >= 0)
        o.time_limit = time_limit;
    if (time_limit > 0 && iters < 0)
        o.iters = 100000000; /* the time limit is the budget */
    if (device && strcmp(device, "gpu") == 0)
        o.device_gpu = 1;
    else if (device && strcmp(device, "cpu") != 0)
        ed_die("fit: --device expects cpu or gpu, got '%s'", device);
    if (precision && strcmp(precision, "float") == 0)
        o.gpu_float = 1;
    else if (precision && strcmp(precision, "double") != 0)
        ed_die("fit: --precision expects double or float, got '%s'", precision);
    if (exact_solver && strcmp(exact_solver, "chebyshev") == 0)
        o.exact_chebyshev = 1;
    else if (exact_solver && strcmp(exact_solver, "newton") != 0)
        ed_die("fit: --exact-solver expects newton or chebyshev, got '%s'", exact_solver);
    if (o.device_gpu) {
        char gname[128], why[256];
        double peak;
        if (!ed_gpu_available(gname, sizeof gname, &peak, why, sizeof why))
            ed_die("fit: --device gpu: %s", why);
    }
    if (time_limit == 0)
        ed_die("fit: --time-limit 0 is a zero budget (give S > 0, or leave it out for no limit)");
    if (o.iters == 0 && !(o.time_limit > 0))
        ed_die("fit: the budget is zero (--iters must be > 0, or give --time-limit S > 0)");
    if (target > 0)
        o.target = target;
    o.threads = threads;
    if (step0 > 0)
        o.step0 = step0;
    if (lbfgs_ls > 0)
        o.lbfgs_linesearch = lbfgs_ls;
    if (lbfgs_max_dk >= 0)
        o.lbfgs_max_dk = lbfgs_max_dk;
    if (ntol > 0)
        o.newton_tol = ntol;
    if (ctol > 0)
        o.cheb_tol = ctol;
    if (rho > 0)
        o.rho = rho;
    if (tau3_start >= 1)
        o.tau3_start = tau3_start;
    if (tau3_every > 0)
        o.tau3_every = tau3_every;

    ed_dataset ds;
    ed_err err = {{0}};
    if (ed_dataset_load(dir, &ds, &err)) {
        /* every rank reads the same files and fails alike: one message */
        if (ed_comm_rank() == 0)
            fprintf(stderr, "edbench: %s\n", err.msg);
        return 1;
    }
    int nt = ds.mesh.nt, rc = 1;
    double *k = malloc(sizeof(double) * (size_t)nt), *kt = malloc(sizeof(double) * (size_t)nt);
    memcpy(k, ds.k0, sizeof(double) * (size_t)nt);
    ed_system sys;
    memset(&sys, 0, sizeof sys);
    ed_run_files rf;
    memset(&rf, 0, sizeof rf);
    ed_sample *ho = NULL;
    if (kfile && ed_read_k(kfile, nt, k, &err))
        goto out;
    int tr = ed_dataset_read_truth(&ds, kt, &err);
    if (tr < 0)
        goto out;
    const double *k_true = tr == 0 ? kt : NULL;
    int rank = ed_comm_rank(), nranks = ed_comm_size();
    char split[4096] = "";
    if (nranks > 1) {
        if (nranks > ds.nsamples) {
            ed_errf(&err, "%d MPI ranks for %d samples: use at most one rank per sample", nranks,
                    ds.nsamples);
            goto out;
        }
        /* record the split: rank r owns samples r, r + R, r + 2R, ... */
        size_t l =
            (size_t)snprintf(split, sizeof split, "{\"ranks\": %d, \"samples_of_rank\": [", nranks);
        for (int r = 0; r < nranks && l < sizeof split - 64; r++) {
            l += (size_t)snprintf(split + l, sizeof split - l, "%s[", r ? ", " : "");
            for (int j = r; j < ds.nsamples && l < sizeof split - 32; j += nranks)
                l += (size_t)snprintf(split + l, sizeof split - l, "%s%d", j > r ? ", " : "", j);
            l += (size_t)snprintf(split + l, sizeof split - l, "]");
        }
        snprintf(split + l, sizeof split - l, "]}");
        ed_dataset_keep_samples(&ds, rank, nranks);
    }
    if (nfx && nranks > 1) {
        ed_errf(&err, "--with-effect runs in one process (no MPI ranks)");
        goto out;
    }
    if (nfx && o.update == ED_UPD_SQP) {
        ed_errf(&err, "--with-effect works with the descent methods, not sqp-ipopt");
        goto out;
    }
    if (heldout > 0 && ed_marker_split(&ds, heldout, split_seed, &ho, &err))
        goto out;
    if (ed_system_init(&sys, &ds, 1, &err))
        goto out;
    sys.distributed = nranks > 1;
    sys.sample_first = rank;
    sys.sample_stride = nranks;
    /* rank 0 writes the run folder; the others must not go on alone */
    if (ed_comm_agree(rank == 0 ? ed_run_open(&rf, out, force, &err) : 0, &err))
        goto out;
    char *sqp_meta = o.update == ED_UPD_SQP ? ed_sqp_meta_json(&o.sqp, &sys, o.iters) : NULL;
    int mrc = rank == 0 && ed_run_write_meta(out, argc + 1, argv - 1, mname, &o, &ds,
                                             sqp_meta   ? sqp_meta
                                             : split[0] ? split
                                                        : NULL,
                                             &err);
    free(sqp_meta);
    if (ed_comm_agree(mrc ? -1 : 0, &err))
        goto out;
    ed_log(1, "fit: %s on %s (%d tets, %d samples): forward=%s adjoint=%s update=%s %s", mname, dir,
           nt, ds.nsamples, ed_forward_name(o.forward), ed_adjoint_name(o.adjoint),
           ed_update_name(o.update), o.exact ? "exact" : "inexact");
    ed_fit_callbacks cb = {&rf, rank == 0 ? on_row : NULL};
    ed_fit_result res;
    if (nfx ? ed_fit_with_effects(&ds, fx, nfx, &o, rounds, k, k_true, &cb, &res, &err)
            : ed_fit(&sys, &o, k, k_true, &cb, &res, &err))
        goto out;
    if (rank == 0 && (ed_run_write_summary(out, mname, &res, &ds, &err) ||
                      ed_run_write_k(out, &ds, k, k_true, &err) ||
                      ed_run_write_model(out, &ds, heldout, split_seed, fx, nfx, &err)))
        goto out;
    ed_log(1,
           "fit: %d iterations in %.2f s (%s); exact objective %.6e -> %.6e, k_rel_err %.4f -> "
           "%.4f",
           res.iters, res.time_s, res.stop_reason, res.obj_exact_initial, res.obj_exact_final,
           res.k_rel_err_initial, res.k_rel_err_final);
    rc = 0;
out:
    if (rc && ed_comm_rank() == 0)
        fprintf(stderr, "edbench: fit: %s\n", err.msg);
    /* a fit refused or failed before its first row leaves no run behind
     * (one that fails later keeps its whole rows) */
    ed_run_close(&rf, rc);
    ed_marker_split_free(ho, ds.nsamples);
    for (int f = 0; f < nfx; f++)
        ed_effect_free(&fx[f]);
    if (sys.ds)
        ed_system_free(&sys);
    free(k);
    free(kt);
    ed_dataset_free(&ds);
    return rc;
}
