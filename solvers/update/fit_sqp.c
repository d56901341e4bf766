/* SQP: Ipopt on the full-space problem (eq. 18), all states and k as the
 * variables, the equilibria as equality constraints grad_x E_j = 0 (minus
 * the paper's f_j), bounds kmin <= k <= kmax from the dataset and none on
 * x. The exact Lagrangian Hessian comes from sqp_hessian.c (third
 * derivatives of the energy from model/tet_kernel_d2.h), or Ipopt's
 * limited-memory quasi-Newton approximation. See fit_sqp.h. */
#include "fit_sqp.h"

#include <IpStdCInterface.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <unistd.h>

#include "log.h"
#include "sqp_hessian.h"

typedef struct {
    ed_fit_run *R;
    ed_sqp_nlp nlp;
    double *z_acc; /* last point of an eval_grad_f / eval_jac_g (accepted iterates) */
    double *z_any; /* last point of any evaluation */
    int acc_fresh; /* z_acc was updated since the last intermediate callback */
    double eval_s; /* seconds in the callbacks since the last row */
    int iters;
    int last_row; /* iteration of the last row written */
    int user_stop;
    int eval_failures;
    double *gscr; /* nt: carries inf_du into fit_emit_row's grad_norm */
} sqp_ctx;

static void note_point(sqp_ctx *c, const double *z, int accepted)
{
    size_t b = sizeof(double) * (size_t)c->nlp.nvar;
    if (accepted) {
        memcpy(c->z_acc, z, b);
        c->acc_fresh = 1;
    }
    memcpy(c->z_any, z, b);
}

static int all_finite(size_t n, const double *v)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

static Bool cb_f(Index n, Number *x, Bool new_x, Number *obj, UserDataPtr ud)
{
    (void)n;
    (void)new_x;
    sqp_ctx *c = ud;
    double t0 = ed_now();
    *obj = ed_sqp_objective(&c->nlp, x, NULL);
    note_point(c, x, 0);
    c->eval_s += ed_now() - t0;
    return isfinite(*obj) ? TRUE : FALSE;
}

static Bool cb_grad_f(Index n, Number *x, Bool new_x, Number *grad, UserDataPtr ud)
{
    (void)new_x;
    sqp_ctx *c = ud;
    double t0 = ed_now();
    ed_sqp_objective(&c->nlp, x, grad);
    note_point(c, x, 1);
    c->eval_s += ed_now() - t0;
    return all_finite((size_t)n, grad) ? TRUE : FALSE;
}

static Bool cb_g(Index n, Number *x, Bool new_x, Index m, Number *g, UserDataPtr ud)
{
    (void)n;
    (void)new_x;
    sqp_ctx *c = ud;
    double t0 = ed_now();
    int rc = ed_sqp_constraints(&c->nlp, x, g);
    note_point(c, x, 0);
    c->eval_s += ed_now() - t0;
    if (rc || !all_finite((size_t)m, g)) {
        /* an inverted tet: Ipopt cuts the step */
        c->eval_failures++;
        return FALSE;
    }
    return TRUE;
}

static Bool cb_jac_g(Index n, Number *x, Bool new_x, Index m, Index nele, Index *iRow, Index *jCol,
                     Number *values, UserDataPtr ud)
{
    (void)n;
    (void)new_x;
    (void)m;
    sqp_ctx *c = ud;
    if (!values) {
        memcpy(iRow, c->nlp.jac_row, sizeof(int) * (size_t)nele);
        memcpy(jCol, c->nlp.jac_col, sizeof(int) * (size_t)nele);
        return TRUE;
    }
    double t0 = ed_now();
    ed_sqp_jacobian(&c->nlp, x, values);
    note_point(c, x, 1);
    c->eval_s += ed_now() - t0;
    return all_finite((size_t)nele, values) ? TRUE : FALSE;
}

static Bool cb_h(Index n, Number *x, Bool new_x, Number sigma, Index m, Number *lambda,
                 Bool new_lambda, Index nele, Index *iRow, Index *jCol, Number *values,
                 UserDataPtr ud)
{
    (void)n;
    (void)new_x;
    (void)m;
    (void)new_lambda;
    sqp_ctx *c = ud;
    if (!values) {
        memcpy(iRow, c->nlp.hess_row, sizeof(int) * (size_t)nele);
        memcpy(jCol, c->nlp.hess_col, sizeof(int) * (size_t)nele);
        return TRUE;
    }
    double t0 = ed_now();
    ed_sqp_hessian(&c->nlp, x, sigma, lambda, values);
    c->eval_s += ed_now() - t0;
    return all_finite((size_t)nele, values) ? TRUE : FALSE;
}

/* The budget and the row callback: FALSE (stop) with stop_reason set. */
static Bool keep_going(sqp_ctx *c, double obj_exact)
{
    ed_fit_run *R = c->R;
    if (R->stop_requested) {
        snprintf(R->res->stop_reason, sizeof R->res->stop_reason, "stopped by the row callback");
        c->user_stop = 1;
        return FALSE;
    }
    if (fit_budget_done(R, obj_exact)) {
        c->user_stop = 1;
        return FALSE;
    }
    return TRUE;
}

static Bool cb_intermediate(Index alg_mod, Index iter, Number obj, Number inf_pr, Number inf_du,
                            Number mu, Number d_norm, Number regularization, Number alpha_du,
                            Number alpha_pr, Index ls_trials, UserDataPtr ud)
{
    (void)mu;
    (void)d_norm;
    (void)regularization;
    sqp_ctx *c = ud;
    ed_fit_run *R = c->R;
    ed_fit_state *fs = &R->fs;
    const ed_fit_opts *o = R->o;
    c->iters = iter;
    /* the accepted iterate: Ipopt evaluated grad f and the Jacobian there
     * for its convergence test just before this call */
    const double *z = c->acc_fresh ? c->z_acc : c->z_any;
    c->acc_fresh = 0;
    memcpy(R->k, z + c->nlp.nx, sizeof(double) * (size_t)fs->nt);
    if (iter <= c->last_row) {
        /* iteration 0: ed_fit wrote the start row; entering the restoration
         * phase, Ipopt reports the current iteration again */
        return keep_going(c, NAN);
    }
    c->last_row = iter;
    double obj_exact = NAN;
    if (o->P > 0 && iter % o->P == 0) {
        /* scoring only: keep it out of time_s */
        double t0 = ed_now(), Ce, mf;
        ed_err e;
        if (fs_exact_objective(fs, R->k, &Ce, &mf, &e) == 0) {
            obj_exact = Ce;
            for (int j = 0; j < fs->J; j++) {
                memcpy(fs->x[j], fs->ex.x[j], sizeof(double) * (size_t)fs->n);
                fs->misfit[j] = fs->ex.misfit[j];
            }
        } else
            ed_log(1, "  sqp: exact objective at iteration %d failed: %s", iter, e.msg);
        R->t_start += ed_now() - t0;
    }
    char event[64];
    snprintf(event, sizeof event, "%sinf_pr=%.3e", alg_mod == 1 ? "resto;" : "", inf_pr);
    /* grad_norm = |gscr| = inf_du (the reduced gradient is not at hand: the
     * callback has no multipliers) */
    c->gscr[0] = inf_du;
    fit_emit_row(R, iter, obj, obj_exact, c->gscr, alpha_pr, alpha_du,
                 ls_trials > 0 ? ls_trials - 1 : 0, event);
    /* fit_emit_row queued this row as R->pending: fill the SQP meanings */
    R->pending.forward_s = c->eval_s;
    R->pending.adjoint_s = NAN;
    c->eval_s = 0;
    fs->fwd_s = fs->adj_s = 0;
    R->res->iters = iter;
    return keep_going(c, obj_exact);
}

const char *ed_sqp_status_name(int st)
{
    switch (st) {
    case Solve_Succeeded:
        return "Solve_Succeeded";
    case Solved_To_Acceptable_Level:
        return "Solved_To_Acceptable_Level";
    case Infeasible_Problem_Detected:
        return "Infeasible_Problem_Detected";
    case Search_Direction_Becomes_Too_Small:
        return "Search_Direction_Becomes_Too_Small";
    case Diverging_Iterates:
        return "Diverging_Iterates";
    case User_Requested_Stop:
        return "User_Requested_Stop";
    case Feasible_Point_Found:
        return "Feasible_Point_Found";
    case Maximum_Iterations_Exceeded:
        return "Maximum_Iterations_Exceeded";
    case Restoration_Failed:
        return "Restoration_Failed";
    case Error_In_Step_Computation:
        return "Error_In_Step_Computation";
    case Maximum_CpuTime_Exceeded:
        return "Maximum_CpuTime_Exceeded";
    case Not_Enough_Degrees_Of_Freedom:
        return "Not_Enough_Degrees_Of_Freedom";
    case Invalid_Problem_Definition:
        return "Invalid_Problem_Definition";
    case Invalid_Option:
        return "Invalid_Option";
    case Invalid_Number_Detected:
        return "Invalid_Number_Detected";
    case Unrecoverable_Exception:
        return "Unrecoverable_Exception";
    case NonIpopt_Exception_Thrown:
        return "NonIpopt_Exception_Thrown";
    case Insufficient_Memory:
        return "Insufficient_Memory";
    case Internal_Error:
        return "Internal_Error";
    default:
        return "unknown_Ipopt_status";
    }
}

/* 1 if the status is an error of the set-up rather than an outcome. */
static int status_is_error(int st)
{
    return st == Not_Enough_Degrees_Of_Freedom || st == Invalid_Problem_Definition ||
           st == Invalid_Option || st == Unrecoverable_Exception ||
           st == NonIpopt_Exception_Thrown || st == Insufficient_Memory || st == Internal_Error;
}

static int parse_int(const char *s, int *v)
{
    char *end;
    errno = 0;
    long l = strtol(s, &end, 10);
    if (end == s || *end || errno || l < -2147483647L || l > 2147483647L)
        return 0;
    *v = (int)l;
    return 1;
}

static int parse_num(const char *s, double *v)
{
    char *end;
    errno = 0;
    double d = strtod(s, &end);
    if (end == s || *end || errno)
        return 0;
    *v = d;
    return 1;
}

int ed_sqp_apply_options(void *problem, const char *const *opts, int nopts, ed_err *err)
{
    IpoptProblem P = problem;
    for (int i = 0; i < nopts; i++) {
        const char *eq = strchr(opts[i], '=');
        if (!eq || eq == opts[i] || !eq[1])
            return ed_errf(err, "--ipopt-opt expects NAME=VALUE, got '%s'", opts[i]);
        char name[128], val[256];
        size_t ln = (size_t)(eq - opts[i]);
        if (ln >= sizeof name || strlen(eq + 1) >= sizeof val)
            return ed_errf(err, "--ipopt-opt '%s': too long", opts[i]);
        memcpy(name, opts[i], ln);
        name[ln] = 0;
        snprintf(val, sizeof val, "%s", eq + 1);
        int iv;
        double dv;
        Bool ok = FALSE;
        /* Ipopt's string options take no numbers: an integer is an Int
         * option or a Num one written without a point (tol=1) */
        if (parse_int(val, &iv))
            ok = AddIpoptIntOption(P, name, iv) || AddIpoptNumOption(P, name, (double)iv);
        else if (parse_num(val, &dv))
            ok = AddIpoptNumOption(P, name, dv);
        else
            ok = AddIpoptStrOption(P, name, val);
        if (!ok)
            return ed_errf(err,
                           "--ipopt-opt %s: Ipopt %s refused the option or its value (Ipopt "
                           "says why on standard output)",
                           opts[i], EDBENCH_IPOPT_VERSION);
    }
    return 0;
}

/* Ipopt's explanation, written to standard output while stdout pointed at
 * cap, as one line of at most n - 1 characters */
static void captured_line(FILE *cap, char *out, size_t n)
{
    size_t l = 0;
    int c, space = 0;
    rewind(cap);
    while ((c = fgetc(cap)) != EOF && l + 1 < n) {
        if (c == '\n' || c == '\r' || c == '\t' || c == ' ') {
            space = l > 0;
            continue;
        }
        if (space && l + 2 < n)
            out[l++] = ' ';
        space = 0;
        out[l++] = (char)c;
    }
    out[l] = 0;
    /* the reason only: the last of Ipopt's messages (a Num attempt follows
     * a refused Int one), without the option's documentation ("###") */
    static const char *const starts[] = {"Tried to set Option:", "Setting:"};
    char *last = out;
    for (size_t w = 0; w < sizeof starts / sizeof *starts; w++)
        for (char *p = strstr(out, starts[w]); p; p = strstr(p + 1, starts[w]))
            last = p > last ? p : last;
    memmove(out, last, strlen(last) + 1);
    char *doc = strstr(out, " ###");
    if (doc)
        *doc = 0;
}

int ed_sqp_check_options(const char *const *opts, int nopts, ed_err *err)
{
    if (nopts == 0)
        return 0;
    Number lo = 0, hi = 1;
    IpoptProblem P = CreateIpoptProblem(1, &lo, &hi, 0, NULL, NULL, 0, 0, 0, cb_f, cb_g, cb_grad_f,
                                        cb_jac_g, cb_h);
    if (!P)
        return ed_errf(err, "sqp: Ipopt refused a one-variable test problem");
    int rc = 0;
    for (int i = 0; i < nopts && !rc; i++) {
        fflush(stdout);
        FILE *cap = tmpfile();
        int saved = cap ? dup(STDOUT_FILENO) : -1;
        if (saved >= 0 && dup2(fileno(cap), STDOUT_FILENO) < 0) {
            close(saved);
            saved = -1;
        }
        rc = ed_sqp_apply_options(P, &opts[i], 1, err);
        fflush(stdout);
        if (saved >= 0) {
            dup2(saved, STDOUT_FILENO);
            close(saved);
        }
        char why[600] = "";
        if (rc && saved >= 0)
            captured_line(cap, why, sizeof why);
        if (rc && why[0])
            ed_errf(err, "--ipopt-opt %s: Ipopt %s says: %s", opts[i], EDBENCH_IPOPT_VERSION, why);
        else if (rc && saved >= 0) /* its output was caught, and held no reason */
            ed_errf(err, "--ipopt-opt %s: Ipopt %s refused the option or its value", opts[i],
                    EDBENCH_IPOPT_VERSION);
        if (cap)
            fclose(cap);
    }
    FreeIpoptProblem(P);
    return rc;
}

/* peak resident set size of this process in bytes (0 if unknown) */
static double peak_rss_bytes(void)
{
    struct rusage ru;
    if (getrusage(RUSAGE_SELF, &ru) != 0)
        return 0;
    return (double)ru.ru_maxrss * 1024.0; /* Linux: kilobytes */
}

static double phys_mem_bytes(void)
{
    long pages = sysconf(_SC_PHYS_PAGES), psize = sysconf(_SC_PAGESIZE);
    return pages > 0 && psize > 0 ? (double)pages * (double)psize : 0;
}

int fit_sqp(ed_fit_run *R)
{
    return fit_sqp_run(R, NULL, NULL);
}

int fit_sqp_run(ed_fit_run *R, const ed_sqp_opts *so_in, ed_sqp_info *info)
{
    ed_fit_state *fs = &R->fs;
    const ed_fit_opts *o = R->o;
    const ed_system *sys = fs->sys;
    ed_sqp_opts sod = ed_sqp_defaults();
    const ed_sqp_opts *so = so_in ? so_in : &sod;
    int nt = fs->nt, rc = -1;
    sqp_ctx c;
    memset(&c, 0, sizeof c);
    c.R = R;
    IpoptProblem P = NULL;
    if (info) {
        memset(info, 0, sizeof *info);
        info->status = -1000;
        info->constr_rel_residual = NAN;
        info->obj = NAN;
    }
    double *z = NULL, *xl = NULL, *xu = NULL, *gb = NULL, *g = NULL;

    if (sys->distributed)
        return ed_errf(R->err, "sqp: the full-space problem holds every sample's state in one "
                               "Ipopt process; run sqp-ipopt without MPI");
    if (o->tau3_start > 1) {
        ed_log(1,
               "  sqp: tau3 continuation does not apply to the full-space solve; using the "
               "final tau3 = %g",
               R->tau3_final);
        fs->reg.tau3 = R->tau3_final;
    }
    if (ed_sqp_nlp_init(&c.nlp, sys, &fs->reg, R->err))
        return -1;
    const ed_sqp_nlp *p = &c.nlp;
    int lm = so->hessian == ED_SQP_HESSIAN_LBFGS;

    /* memory estimate before anything large */
    const double fill = ed_sqp_fill_guess(p);
    double est = ed_sqp_memory_estimate(p, lm, fill), phys = phys_mem_bytes();
    ed_log(1,
           "  sqp: %d variables (%d states x %d samples + %d k), %d constraints; Jacobian "
           "%d and Hessian %d nonzeros; estimated memory %.3g GiB (MUMPS fill guess %.0fx)",
           p->nvar, p->n3, p->J, nt, p->ncon, p->jac_nnz, lm ? 0 : p->hess_nnz, est / (1 << 30),
           fill);
    if (phys > 0 && est > so->mem_frac * phys) {
        ed_errf(R->err,
                "sqp: the full-space problem needs an estimated %.3g GiB (%d variables, %d "
                "Jacobian and %d Hessian nonzeros, MUMPS fill guessed at %.0fx), more than %.0f%% "
                "of this machine's %.3g GiB: refusing (use a smaller mesh or fewer samples)",
                est / (1 << 30), p->nvar, p->jac_nnz, lm ? 0 : p->hess_nnz, fill,
                100 * so->mem_frac, phys / (1 << 30));
        goto done;
    }

    size_t nv = (size_t)p->nvar, nc = (size_t)p->ncon;
    z = malloc(sizeof(double) * nv);
    xl = malloc(sizeof(double) * nv);
    xu = malloc(sizeof(double) * nv);
    gb = calloc(nc, sizeof(double));
    g = malloc(sizeof(double) * nc);
    c.z_acc = malloc(sizeof(double) * nv);
    c.z_any = malloc(sizeof(double) * nv);
    c.gscr = calloc((size_t)nt, sizeof(double));
    if (!z || !xl || !xu || !gb || !g || !c.z_acc || !c.z_any || !c.gscr) {
        ed_errf(R->err, "out of memory");
        goto done;
    }
    for (int j = 0; j < p->J; j++)
        memcpy(z + (size_t)j * p->n3, fs->x[j], sizeof(double) * (size_t)p->n3);
    memcpy(z + p->nx, R->k, sizeof(double) * (size_t)nt);
    memcpy(c.z_acc, z, sizeof(double) * nv);
    memcpy(c.z_any, z, sizeof(double) * nv);
    for (size_t i = 0; i < (size_t)p->nx; i++) {
        xl[i] = -1e20; /* below nlp_lower_bound_inf (-1e19): no bound */
        xu[i] = 1e20;
    }
    for (int t = 0; t < nt; t++) {
        xl[p->nx + t] = sys->ds->kmin;
        xu[p->nx + t] = sys->ds->kmax;
    }
    P = CreateIpoptProblem(p->nvar, xl, xu, p->ncon, gb, gb, p->jac_nnz, lm ? 0 : p->hess_nnz, 0,
                           cb_f, cb_g, cb_grad_f, cb_jac_g, cb_h);
    if (!P) {
        ed_errf(R->err, "sqp: Ipopt refused the problem definition (CreateIpoptProblem)");
        goto done;
    }
    ed_sqp_setting st[ED_SQP_NSETTINGS];
    double C0 = fs_objective(fs, R->k); /* x = X(k0) at entry */
    int ns = ed_sqp_settings(so, sys, o->iters, C0, st, ED_SQP_NSETTINGS);
    for (int i = 0; i < ns; i++) {
        Bool ok = st[i].type == 0   ? AddIpoptIntOption(P, (char *)st[i].name, st[i].ival)
                  : st[i].type == 1 ? AddIpoptNumOption(P, (char *)st[i].name, st[i].dval)
                                    : AddIpoptStrOption(P, (char *)st[i].name, (char *)st[i].sval);
        if (!ok) {
            ed_errf(R->err, "sqp: Ipopt %s refused edbench's option %s", EDBENCH_IPOPT_VERSION,
                    st[i].name);
            goto done;
        }
        if (strcmp(st[i].name, "obj_scaling_factor") == 0)
            ed_log(1, "  sqp: obj_scaling_factor = 1 / C(k0) = %.6g", st[i].dval);
    }
    if (ed_sqp_apply_options(P, so->opt, so->nopt, R->err))
        goto done;
    SetIntermediateCallback(P, cb_intermediate);

    double obj = NAN;
    enum ApplicationReturnStatus status = IpoptSolve(P, z, g, &obj, NULL, NULL, NULL, &c);
    const char *sname = ed_sqp_status_name(status);
    if (status_is_error(status)) {
        ed_errf(R->err, "sqp: Ipopt failed: %s (%d)", sname, (int)status);
        goto done;
    }
    if (status == User_Requested_Stop) {
        char why[96];
        snprintf(why, sizeof why, "%.95s", R->res->stop_reason);
        snprintf(R->res->stop_reason, sizeof R->res->stop_reason, "User_Requested_Stop: %s", why);
    } else
        snprintf(R->res->stop_reason, sizeof R->res->stop_reason, "%s", sname);
    R->res->iters = c.iters;
    /* the final point */
    memcpy(R->k, z + p->nx, sizeof(double) * (size_t)nt);
    double worst = 0;
    int feasible = ed_sqp_constraints(p, z, g) == 0;
    for (int j = 0; feasible && j < p->J; j++) {
        double r = ed_system_rel_residual(sys, j, g + (size_t)j * p->n3);
        if (!isfinite(r))
            feasible = 0;
        else if (r > worst)
            worst = r;
    }
    if (!feasible)
        worst = INFINITY;
    if (info) {
        info->status = (int)status;
        info->iters = c.iters;
        info->obj = obj;
        info->constr_rel_residual = worst;
        info->eval_failures = c.eval_failures;
    }
    if (feasible && worst <= 1e-6)
        for (int j = 0; j < p->J; j++)
            memcpy(fs->x[j], z + (size_t)j * p->n3, sizeof(double) * (size_t)p->n3);
    ed_log(1,
           "  sqp: Ipopt %s after %d iterations: objective %.6e, max |grad E_j| / |fext_j| "
           "= %.3e%s; peak memory of the process %.3g GiB (estimated %.3g GiB)",
           sname, c.iters, obj, worst,
           c.eval_failures ? " (steps into inverted tets were cut)" : "",
           peak_rss_bytes() / (1 << 30), est / (1 << 30));
    rc = 0;
done:
    if (P)
        FreeIpoptProblem(P);
    free(z);
    free(xl);
    free(xu);
    free(gb);
    free(g);
    free(c.z_acc);
    free(c.z_any);
    free(c.gscr);
    ed_sqp_nlp_free(&c.nlp);
    return rc;
}
