#include "sqp_opts.h"

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "log.h"

#ifndef EDBENCH_IPOPT_VERSION
#define EDBENCH_IPOPT_VERSION "unknown"
#endif

ed_sqp_opts ed_sqp_defaults(void)
{
    ed_sqp_opts so;
    memset(&so, 0, sizeof so);
    so.hessian = ED_SQP_HESSIAN_EXACT;
    so.mem_frac = 0.5;
    so.print_level = -1;
    return so;
}

int ed_sqp_hessian_parse(const char *s)
{
    if (strcmp(s, "exact") == 0)
        return ED_SQP_HESSIAN_EXACT;
    if (strcmp(s, "limited-memory") == 0)
        return ED_SQP_HESSIAN_LBFGS;
    return -1;
}

const char *ed_sqp_hessian_name(int h)
{
    return h == ED_SQP_HESSIAN_LBFGS ? "limited-memory" : "exact";
}

int ed_sqp_add_opt(ed_sqp_opts *so, const char *nv, ed_err *err)
{
    const char *eq = strchr(nv, '=');
    if (!eq || eq == nv || !eq[1])
        return ed_errf(err, "--ipopt-opt expects NAME=VALUE (e.g. mu_strategy=adaptive), got '%s'",
                       nv);
    for (const char *p = nv; p < eq; p++)
        if (!((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') ||
              *p == '_'))
            return ed_errf(err, "--ipopt-opt '%s': '%.*s' is not an Ipopt option name", nv,
                           (int)(eq - nv), nv);
    if (so->nopt >= ED_SQP_MAX_OPTS)
        return ed_errf(err, "--ipopt-opt: at most %d options", ED_SQP_MAX_OPTS);
    so->opt[so->nopt++] = nv;
    return 0;
}

int ed_sqp_settings(const ed_sqp_opts *so, const ed_system *sys, int max_iter, double C0,
                    ed_sqp_setting *out, int cap)
{
    ed_sqp_setting s[ED_SQP_NSETTINGS];
    memset(s, 0, sizeof s);
    int n = 0;
    s[n].name = "hessian_approximation";
    s[n].type = 2;
    s[n++].sval = ed_sqp_hessian_name(so->hessian);
    s[n].name = "max_iter";
    s[n].type = 0;
    s[n++].ival = max_iter;
    double fmin = INFINITY;
    for (int j = 0; j < sys->nsamples; j++)
        fmin = fmin < sys->fext_norm[j] ? fmin : sys->fext_norm[j];
    s[n].name = "constr_viol_tol";
    s[n].type = 1;
    s[n++].dval = 1e-9 * fmin / sqrt((double)sys->n);
    if (!isnan(C0)) {
        s[n].name = "obj_scaling_factor";
        s[n].type = 1;
        s[n++].dval = C0 > 0 && isfinite(C0) ? 1 / C0 : 1;
    }
    /* a warm start: (x_j(k0), k0) is feasible and k0 interior, the bounds
     * inactive in the unobservable directions of k: start the barrier at
     * a tenth of tol, with bound multipliers mu / slack (see sqp_opts.h) */
    s[n].name = "mu_strategy";
    s[n].type = 2;
    s[n++].sval = "monotone";
    s[n].name = "mu_init";
    s[n].type = 1;
    s[n++].dval = 1e-9;
    s[n].name = "bound_mult_init_method";
    s[n].type = 2;
    s[n++].sval = "mu-based";
    s[n].name = "print_level";
    s[n].type = 0;
    s[n++].ival = so->print_level >= 0 ? so->print_level : (ed_log_level >= 2 ? 5 : 0);
    s[n].name = "sb";
    s[n].type = 2;
    s[n++].sval = "yes";
    s[n].name = "linear_solver";
    s[n].type = 2;
    s[n++].sval = "mumps";
    s[n].name = "mumps_pivot_order";
    s[n].type = 0;
    s[n++].ival = 4;
    int m = n < cap ? n : cap;
    memcpy(out, s, sizeof(ed_sqp_setting) * (size_t)m);
    return m;
}

char *ed_sqp_meta_json(const ed_sqp_opts *so, const ed_system *sys, int max_iter)
{
    json_t *root = json_object();
    json_object_set_new(root, "version", json_string(EDBENCH_IPOPT_VERSION));
    ed_sqp_setting s[ED_SQP_NSETTINGS];
    int n = ed_sqp_settings(so, sys, max_iter, NAN, s, ED_SQP_NSETTINGS);
    json_t *st = json_object();
    for (int i = 0; i < n; i++)
        json_object_set_new(st, s[i].name,
                            s[i].type == 0   ? json_integer(s[i].ival)
                            : s[i].type == 1 ? json_real(s[i].dval)
                                             : json_string(s[i].sval));
    json_object_set_new(st, "obj_scaling_factor",
                        json_string("1 / C(k0), computed at the start "
                                    "of the fit (logged)"));
    json_object_set_new(root, "settings", st);
    json_t *uo = json_array();
    for (int i = 0; i < so->nopt; i++)
        json_array_append_new(uo, json_string(so->opt[i]));
    json_object_set_new(root, "user_options", uo);
    /* Ipopt 3.11's documented defaults of the main options edbench leaves
     * alone (a --ipopt-opt listed above overrides the one of its name) */
    json_object_set_new(
        root, "defaults_kept",
        json_pack("{sfsfsisfsfsfsssfsfsfsisssisf}", "tol", 1e-8, "acceptable_tol", 1e-6,
                  "acceptable_iter", 15, "dual_inf_tol", 1.0, "compl_inf_tol", 1e-4, "mu_min",
                  1e-11, "nlp_scaling_method", "gradient-based", "nlp_scaling_max_gradient", 100.0,
                  "bound_relax_factor", 1e-8, "bound_push", 1e-2, "limited_memory_max_history", 6,
                  "line_search_method", "filter", "mumps_mem_percent", 1000, "mumps_pivtol", 1e-6));
    json_object_set_new(root, "variables", json_string("x_1..x_J (3 nv each), then k (nt)"));
    json_object_set_new(root, "constraints", json_string("grad_x E_j(x_j; k) = 0 (= -f_j)"));
    json_object_set_new(root, "k_bounds", json_pack("[ff]", sys->ds->kmin, sys->ds->kmax));
    json_t *wrap = json_object();
    json_object_set_new(wrap, "ipopt", root);
    char *txt = json_dumps(wrap, JSON_COMPACT);
    json_decref(wrap);
    return txt;
}
