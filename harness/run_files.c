#define _XOPEN_SOURCE 700 /* realpath */
#include "run_files.h"

#include <cholmod.h>
#include <errno.h>
#include <gsl/gsl_version.h>
#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "atomic_file.h"
#include "fsutil.h"
#include "gpu.h"
#include "mesh_io.h"
#include "methods.h"

char *openblas_get_config(void);

static const char *csv_header = "iter,time_s,obj_inexact,obj_exact,grad_norm,step,step_up,A,B,eta,"
                                "backtracks,k_rel_err,forward_s,adjoint_s,event,tau3,grad_err\n";

int ed_run_open(ed_run_files *rf, const char *dir_arg, int replace, ed_err *err)
{
    memset(rf, 0, sizeof *rf);
    /* "run/" is "run": the aside name must not fall inside the folder */
    size_t n = strlen(dir_arg);
    while (n > 1 && dir_arg[n - 1] == '/')
        n--;
    char dir[sizeof rf->dir];
    if (n == 0)
        return ed_errf(err, "-o: empty folder name");
    if (n + 64 >= sizeof dir) /* room for the aside suffix and the file names */
        return ed_errf(err, "%.60s...: path too long", dir_arg);
    memcpy(dir, dir_arg, n);
    dir[n] = 0;
    struct stat st;
    int existed = stat(dir, &st) == 0;
    if (ed_path_in_use(dir)) {
        if (!replace)
            return ed_refuse_existing(dir, err);
        if (ed_move_aside(dir, rf->aside, sizeof rf->aside, err))
            return -1;
        existed = 0;
    }
    /* from here on, ed_run_close may empty dir: this run makes it, or it
     * was an empty folder */
    snprintf(rf->dir, sizeof rf->dir, "%s", dir);
    rf->created = !existed;
    char path[sizeof rf->dir + 32];
    snprintf(path, sizeof path, "%s/iterations.csv", dir);
    if (ed_mkdir_p(dir, err)) {
        ed_run_close(rf, 1);
        return -1;
    }
    rf->csv = fopen(path, "w");
    if (!rf->csv) {
        ed_errf(err, "%s: cannot write: %s", path, strerror(errno));
        ed_run_close(rf, 1);
        return -1;
    }
    fputs(csv_header, rf->csv);
    fflush(rf->csv);
    return 0;
}

static void num(FILE *f, double v, const char *fmt)
{
    if (isfinite(v))
        fprintf(f, fmt, v);
}

int ed_run_row(ed_run_files *rf, const ed_fit_row *r)
{
    FILE *f = rf->csv;
    /* the whole row goes out in one write, so a killed run leaves whole rows */
    char buf[1024];
    FILE *m = fmemopen(buf, sizeof buf, "w");
    if (!m)
        return -1;
    fprintf(m, "%d,", r->iter);
    num(m, r->time_s, "%.6f");
    fputc(',', m);
    num(m, r->obj_inexact, "%.12e");
    fputc(',', m);
    num(m, r->obj_exact, "%.12e");
    fputc(',', m);
    num(m, r->grad_norm, "%.6e");
    fputc(',', m);
    num(m, r->step, "%.6e");
    fputc(',', m);
    num(m, r->step_up, "%.6e");
    fprintf(m, ",%d,%d,", r->A, r->B);
    num(m, r->eta, "%.4f");
    fprintf(m, ",%d,", r->backtracks);
    num(m, r->k_rel_err, "%.8f");
    fputc(',', m);
    num(m, r->forward_s, "%.6f");
    fputc(',', m);
    num(m, r->adjoint_s, "%.6f");
    fprintf(m, ",%s,", r->event);
    num(m, r->tau3, "%.6e");
    fputc(',', m);
    num(m, r->grad_err, "%.6e");
    fputc('\n', m);
    fclose(m);
    fputs(buf, f);
    fflush(f);
    rf->rows++;
    if (rf->aside[0]) {
        ed_rm_rf(rf->aside);
        rf->aside[0] = 0;
    }
    return ferror(f) ? -1 : 0;
}

void ed_run_close(ed_run_files *rf, int failed)
{
    if (rf->csv)
        fclose(rf->csv);
    rf->csv = NULL;
    if (failed && rf->rows == 0 && rf->dir[0]) {
        if (rf->aside[0]) {
            ed_put_back(rf->aside, rf->dir);
        } else {
            ed_rm_rf(rf->dir);
            if (!rf->created)
                mkdir(rf->dir, 0755); /* the empty folder given stays, empty */
        }
    } else if (rf->aside[0]) {
        ed_rm_rf(rf->aside);
    }
    rf->dir[0] = 0;
    rf->aside[0] = 0;
}

static int write_json(const char *path, json_t *root, ed_err *err)
{
    ed_atomic_file af;
    if (ed_atomic_open(&af, path, err))
        return -1;
    char *txt = json_dumps(root, JSON_INDENT(2) | JSON_REAL_PRECISION(12));
    fputs(txt, af.f);
    fputc('\n', af.f);
    free(txt);
    return ed_atomic_commit(&af, err);
}

static void cpu_name(char *buf, size_t n)
{
    snprintf(buf, n, "unknown");
    FILE *f = fopen("/proc/cpuinfo", "r");
    if (!f)
        return;
    char line[512];
    while (fgets(line, sizeof line, f))
        if (strncmp(line, "model name", 10) == 0) {
            char *c = strchr(line, ':');
            if (c) {
                c++;
                while (*c == ' ')
                    c++;
                c[strcspn(c, "\n")] = 0;
                snprintf(buf, n, "%s", c);
            }
            break;
        }
    fclose(f);
}

/* The source tree's commit now (the build may be older than the tree's
 * last commit only if it was not rebuilt), else the configure-time one. */
const char *ed_git_commit(void)
{
    static char buf[64];
    FILE *p = popen("git -C '" EDBENCH_SOURCE_DIR "' rev-parse --short HEAD 2>/dev/null", "r");
    buf[0] = 0;
    if (p) {
        if (!fgets(buf, sizeof buf, p))
            buf[0] = 0;
        pclose(p);
    }
    buf[strcspn(buf, "\n")] = 0;
    return buf[0] ? buf : EDBENCH_GIT_COMMIT;
}

char *ed_build_info_json(void)
{
    json_t *b = json_object();
    char cpu[256], gpu[256] = "", why[256] = "";
    double peak = 0;
    cpu_name(cpu, sizeof cpu);
    json_object_set_new(b, "git_commit", json_string(ed_git_commit()));
    json_object_set_new(b, "compiler", json_string(__VERSION__));
    json_object_set_new(b, "cpu", json_string(cpu));
    json_object_set_new(b, "cores", json_integer(sysconf(_SC_NPROCESSORS_ONLN)));
    if (ed_gpu_available(gpu, sizeof gpu, &peak, why, sizeof why))
        json_object_set_new(b, "gpu", json_pack("{sssf}", "name", gpu, "peak_gbs", peak));
    else
        json_object_set_new(b, "gpu", json_string(why));
    char v[64];
    snprintf(v, sizeof v, "%d.%d.%d", CHOLMOD_MAIN_VERSION, CHOLMOD_SUB_VERSION,
             CHOLMOD_SUBSUB_VERSION);
    json_t *lib = json_object();
    json_object_set_new(lib, "cholmod", json_string(v));
    json_object_set_new(lib, "suitesparse", json_string(EDBENCH_SUITESPARSE_VERSION));
    json_object_set_new(lib, "ipopt", json_string(EDBENCH_IPOPT_VERSION));
    json_object_set_new(lib, "liblbfgs", json_string(EDBENCH_LBFGS_VERSION));
    json_object_set_new(lib, "gsl", json_string(GSL_VERSION));
    json_object_set_new(lib, "jansson", json_string(JANSSON_VERSION));
    json_object_set_new(lib, "blas", json_string(openblas_get_config()));
    json_object_set_new(lib, "cuda", json_string(EDBENCH_CUDA_VERSION));
    json_object_set_new(b, "libraries", lib);
    char *s = json_dumps(b, JSON_COMPACT);
    json_decref(b);
    return s;
}

int ed_run_write_meta(const char *dir, int argc, char **argv, const char *method,
                      const ed_fit_opts *o, const ed_dataset *ds, const char *extra_json,
                      ed_err *err)
{
    json_t *root = json_object();
    json_t *cmd = json_array();
    for (int i = 0; i < argc; i++)
        json_array_append_new(cmd, json_string(argv[i]));
    json_object_set_new(root, "command", cmd);
    json_object_set_new(root, "dataset", json_string(ds->dir));
    json_object_set_new(root, "method", json_string(method));
    json_object_set_new(root, "composition",
                        json_pack("{sssssssb}", "forward", ed_forward_name(o->forward), "adjoint",
                                  ed_adjoint_name(o->adjoint), "update", ed_update_name(o->update),
                                  "exact", o->exact));
    json_t *op = json_object();
    json_object_set_new(op, "A", json_integer(o->A));
    json_object_set_new(op, "B", json_integer(o->B));
    json_object_set_new(op, "P", json_integer(o->P));
    json_object_set_new(op, "eta", o->eta_opt ? json_string("opt") : json_real(o->eta));
    json_object_set_new(op, "eta0", json_real(o->eta0));
    json_object_set_new(op, "dual_step", json_boolean(o->dual_step));
    json_object_set_new(op, "dual_ratio", json_real(o->dual_ratio));
    json_object_set_new(op, "ls_refresh", json_boolean(ed_fit_ls_refresh(o)));
    json_object_set_new(op, "cap_regrow", json_boolean(ed_fit_cap_regrow(o)));
    json_object_set_new(op, "precond", json_string(ed_precond_name(o->precond)));
    if (o->precond == ED_PRECOND_GN_DIAG) {
        json_object_set_new(op, "precond_probes", json_integer(o->precond_probes));
        if (o->update == ED_UPD_LBFGS) {
            json_object_set_new(op, "precond_refresh", json_integer(o->precond_refresh));
            json_object_set_new(op, "precond_refresh_stall", json_integer(o->precond_stall));
        }
    }
    json_object_set_new(op, "gamma", o->gamma_auto ? json_string("auto") : json_real(o->gamma));
    json_object_set_new(op, "armijo", json_real(o->armijo));
    json_object_set_new(op, "beta", json_real(o->beta));
    json_object_set_new(op, "step_growth", json_real(o->step_growth));
    json_object_set_new(op, "iters", json_integer(o->iters));
    json_object_set_new(op, "time_limit", json_real(o->time_limit));
    json_object_set_new(op, "threads", json_integer(o->threads));
    json_object_set_new(op, "newton_tol", json_real(o->newton_tol));
    json_object_set_new(op, "cheb_tol", json_real(o->cheb_tol));
    json_object_set_new(op, "exact_solver",
                        json_string(o->exact_chebyshev ? "chebyshev" : "newton"));
    json_object_set_new(op, "rho", o->rho > 0 ? json_real(o->rho) : json_string("auto"));
    json_object_set_new(
        op, "tau",
        json_pack("{sfsfsf}", "tau1", ds->reg.tau1, "tau2", ds->reg.tau2, "tau3", ds->reg.tau3));
    json_object_set_new(op, "tau3_start", json_real(o->tau3_start));
    json_object_set_new(op, "tau3_every", json_integer(o->tau3_every));
    json_object_set_new(op, "lbfgs_m", json_integer(o->lbfgs_m));
    json_object_set_new(op, "lbfgs_linesearch", json_integer(ed_fit_lbfgs_linesearch(o)));
    json_object_set_new(op, "lbfgs_linesearch_accurate",
                        json_integer(ed_fit_lbfgs_linesearch_long(o)));
    json_object_set_new(op, "lbfgs_max_dk", json_real(ed_fit_lbfgs_max_dk(o)));
    json_object_set_new(op, "lbfgs_lazy_gradient", json_boolean(o->lbfgs_lazy_gradient));
    json_object_set_new(op, "lbfgs_stale_check", json_boolean(ed_fit_lbfgs_stale_check(o)));
    json_object_set_new(op, "grad_check", json_boolean(ed_fit_grad_check(o)));
    json_object_set_new(op, "device", json_string(o->device_gpu ? "gpu" : "cpu"));
    json_object_set_new(op, "precision", json_string(o->gpu_float ? "float" : "double"));
    json_object_set_new(root, "options", op);
    char *bi = ed_build_info_json();
    json_object_set_new(root, "build", json_loads(bi, 0, NULL));
    free(bi);
    if (extra_json) {
        json_t *ex = json_loads(extra_json, 0, NULL);
        if (ex)
            json_object_set_new(root, "extra", ex);
    }
    char path[4200];
    snprintf(path, sizeof path, "%s/meta.json", dir);
    int rc = write_json(path, root, err);
    json_decref(root);
    return rc;
}

json_t *ed_json_num(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

int ed_json_load_object(const char *path, json_t **out, ed_err *err)
{
    *out = NULL;
    if (access(path, F_OK) != 0)
        return 0;
    json_error_t je;
    json_t *j = json_load_file(path, 0, &je);
    if (!j)
        return ed_errf(err, "%s:%d: %s", path, je.line > 0 ? je.line : 1, je.text);
    if (!json_is_object(j)) {
        json_decref(j);
        return ed_errf(err, "%s:1: expected a JSON object", path);
    }
    *out = j;
    return 1;
}

int ed_run_write_summary(const char *dir, const char *method, const ed_fit_result *r,
                         const ed_dataset *ds, ed_err *err)
{
    json_t *root = json_object();
    json_object_set_new(root, "method", json_string(method));
    json_object_set_new(root, "dataset", json_string(ds->dir));
    json_object_set_new(root, "iterations", json_integer(r->iters));
    json_object_set_new(root, "time_s", ed_json_num(r->time_s));
    json_object_set_new(root, "obj_exact_initial", ed_json_num(r->obj_exact_initial));
    json_object_set_new(root, "obj_exact_final", ed_json_num(r->obj_exact_final));
    json_object_set_new(root, "k_rel_err_initial", ed_json_num(r->k_rel_err_initial));
    json_object_set_new(root, "k_rel_err_final", ed_json_num(r->k_rel_err_final));
    json_object_set_new(root, "watchdog_passes", json_integer(r->watchdog_passes));
    json_object_set_new(root, "watchdog_backtracks", json_integer(r->watchdog_backtracks));
    json_object_set_new(root, "lbfgs_restarts", json_integer(r->lbfgs_restarts));
    json_object_set_new(root, "ls_refreshes", json_integer(r->ls_refreshes));
    json_object_set_new(root, "lbfgs_evaluations", json_integer(r->lbfgs_evaluations));
    json_object_set_new(root, "lbfgs_gradients_skipped", json_integer(r->lbfgs_gradients_skipped));
    json_object_set_new(root, "lbfgs_stale_checks", json_integer(r->lbfgs_stale_checks));
    json_object_set_new(root, "lbfgs_stale_searches", json_integer(r->lbfgs_stale_searches));
    json_object_set_new(root, "precond_refreshes", json_integer(r->precond_refreshes));
    json_object_set_new(root, "nan_events", json_integer(r->nan_events));
    json_object_set_new(root, "A_final", json_integer(r->A_final));
    json_object_set_new(root, "B_final", json_integer(r->B_final));
    json_object_set_new(root, "gamma", ed_json_num(r->gamma));
    json_object_set_new(root, "chebyshev_rho", ed_json_num(r->rho));
    json_object_set_new(root, "jacobi_alpha", ed_json_num(r->alpha_jacobi));
    json_object_set_new(root, "stop_reason", json_string(r->stop_reason));
    char path[4200];
    snprintf(path, sizeof path, "%s/summary.json", dir);
    int rc = write_json(path, root, err);
    json_decref(root);
    return rc;
}

int ed_run_write_k(const char *dir, const ed_dataset *ds, const double *k, const double *k_true,
                   ed_err *err)
{
    char path[4200];
    snprintf(path, sizeof path, "%s/k.txt", dir);
    if (ed_write_k(path, ds->mesh.nt, k, err))
        return -1;
    ed_vtk_field cells[2] = {{"k", 1, k}, {"k_true", 1, k_true}};
    snprintf(path, sizeof path, "%s/k.vtk", dir);
    return ed_write_vtk(path, &ds->mesh, NULL, cells, k_true ? 2 : 1, NULL, 0, err);
}

int ed_run_write_model(const char *dir, const ed_dataset *ds, double heldout,
                       unsigned long split_seed, const ed_effect *fx, int nfx, ed_err *err)
{
    char abs[4096];
    json_t *root = json_object();
    json_object_set_new(root, "dataset", json_string(realpath(ds->dir, abs) ? abs : ds->dir));
    json_object_set_new(root, "heldout_fraction", json_real(heldout));
    json_object_set_new(root, "split_seed", json_integer((json_int_t)split_seed));
    json_t *arr = json_array();
    for (int f = 0; f < nfx; f++) {
        const ed_effect_info *in = ed_effect_get_info(fx[f].id);
        json_t *e = json_object(), *th = json_array(), *pn = json_array();
        for (int i = 0; i < in->np; i++) {
            json_array_append_new(th, ed_json_num(fx[f].theta[i]));
            json_array_append_new(pn, json_string(in->param_names[i]));
        }
        json_object_set_new(e, "name", json_string(in->name));
        json_object_set_new(e, "theta", th);
        json_object_set_new(e, "param_names", pn);
        json_array_append_new(arr, e);
    }
    json_object_set_new(root, "effects", arr);
    char path[4200];
    snprintf(path, sizeof path, "%s/model.json", dir);
    int rc = write_json(path, root, err);
    json_decref(root);
    return rc;
}

int ed_run_label(const json_t *summary, const json_t *meta, char *out, size_t n)
{
    const json_t *sm = summary ? json_object_get(summary, "method") : NULL;
    const json_t *mm = meta ? json_object_get(meta, "method") : NULL;
    const char *m = json_is_string(sm)   ? json_string_value(sm)
                    : json_is_string(mm) ? json_string_value(mm)
                                         : NULL;
    out[0] = 0;
    if (!m)
        return -1;
    snprintf(out, n, "%s", m);
    /* parts overridden on the command line (--lbfgs, --forward, ...) */
    const ed_method *em = ed_method_find(m);
    const json_t *comp = meta ? json_object_get(meta, "composition") : NULL;
    if (!em || !json_is_object(comp))
        return 0;
    const char *key[3] = {"forward", "adjoint", "update"};
    const char *def[3] = {ed_forward_name(em->forward), ed_adjoint_name(em->adjoint),
                          ed_update_name(em->update)};
    for (int p = 0; p < 3; p++) {
        const json_t *v = json_object_get(comp, key[p]);
        if (json_is_string(v) && def[p] && strcmp(json_string_value(v), def[p]) != 0) {
            size_t l = strlen(out);
            snprintf(out + l, n - l, "+%s", json_string_value(v));
        }
    }
    /* a preconditioned gradient descent (--precond) is another method too */
    const json_t *op = json_object_get(meta, "options");
    const json_t *pc = json_is_object(op) ? json_object_get(op, "precond") : NULL;
    if (json_is_string(pc) && strcmp(json_string_value(pc), "none") != 0) {
        size_t l = strlen(out);
        snprintf(out + l, n - l, "+%s", json_string_value(pc));
    }
    return 0;
}
