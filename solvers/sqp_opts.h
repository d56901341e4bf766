/* Options of the SQP update rule (Ipopt on the full-space problem, eq. 3 /
 * eq. 18; solvers/update/fit_sqp.c). Kept apart from fit_sqp.h so that
 * fit.h can hold an ed_sqp_opts in ed_fit_opts without a cycle, and free
 * of Ipopt's headers. */
#ifndef ED_SQP_OPTS_H
#define ED_SQP_OPTS_H

#include "err.h"
#include "system.h"

#define ED_SQP_MAX_OPTS 32

enum ed_sqp_hessian { ED_SQP_HESSIAN_EXACT = 0, ED_SQP_HESSIAN_LBFGS = 1 };

typedef struct {
    int hessian; /* enum ed_sqp_hessian: Ipopt's hessian_approximation */
    int nopt;    /* --ipopt-opt NAME=VALUE, applied after edbench's own settings */
    const char *opt[ED_SQP_MAX_OPTS]; /* not owned (argv strings) */
    double mem_frac; /* refuse when the memory estimate exceeds this fraction of RAM */
    int print_level; /* Ipopt print_level; -1: 0 at log level <= 1, 5 above */
} ed_sqp_opts;

ed_sqp_opts ed_sqp_defaults(void);

/* "exact" or "limited-memory" (Ipopt's names); -1 if neither. */
int ed_sqp_hessian_parse(const char *s);
const char *ed_sqp_hessian_name(int h);

/* Appends one "NAME=VALUE" (checked for form only: Ipopt checks the name
 * and the value when the problem is created). Returns 0 or -1 with err. */
int ed_sqp_add_opt(ed_sqp_opts *so, const char *name_value, ed_err *err);

/* One Ipopt option as edbench sets it. */
typedef struct {
    const char *name;
    int type; /* 0 int, 1 number, 2 string */
    int ival;
    double dval;
    const char *sval;
} ed_sqp_setting;

/* At least the number of settings ed_sqp_settings returns. */
#define ED_SQP_NSETTINGS 16

/* The options edbench itself gives Ipopt for this system (before the
 * --ipopt-opt ones), in order; returns their count (<= cap):
 *   hessian_approximation  exact | limited-memory (so->hessian)
 *   max_iter               the iteration budget
 *   constr_viol_tol        1e-9 min_j |fext_j| / sqrt(3 nv): the max-norm
 *                          bound that makes |grad E_j| <= 1e-9 |fext_j|
 *   obj_scaling_factor     1 / C(k0) (1 if C(k0) is not > 0), so that Ipopt's
 *                          scaled objective starts at 1: the misfit is
 *                          tiny in the dataset's length unit squared and,
 *                          unscaled, Ipopt's steps and tolerances are
 *                          dominated by the constraints (on the res-3
 *                          cube: 11 instead of 57 iterations with the exact
 *                          Hessian; limited-memory converges instead of
 *                          diverging). C0 = NaN (meta.json, before the
 *                          fit) leaves it out.
 *   mu_strategy            monotone, also with limited-memory (where Ipopt
 *                          would pick adaptive)
 *   mu_init                1e-9 (a tenth of tol; Ipopt's default is 0.1)
 *   bound_mult_init_method mu-based (z = mu / slack; default: z = 1)
 *                          The start is a warm start: (X(k0), k0) is
 *                          feasible and k0 lies inside [kmin, kmax]. With a
 *                          large mu the barrier subproblems' minimizers lie
 *                          far away in the directions of k the markers do
 *                          not see (the objective is nearly flat there,
 *                          curved only by tau3), and Ipopt walks there and
 *                          back: on the res-8 cube, mu_init = 0.1 took k to
 *                          k_rel_err 5 with the objective 80x its start
 *                          after 8 iterations; adaptive mu starts at 1 and
 *                          is worse. With mu_init = 1e-9 and multipliers
 *                          consistent with it, Ipopt takes Newton steps on
 *                          the KKT system from the start (6 iterations on
 *                          the res-8 cube, 9 on the 8,000-tet teddy); the
 *                          fraction-to-the-boundary rule still keeps k
 *                          strictly inside its bounds.
 *   print_level            so->print_level (see above)
 *   sb                     yes (no banner)
 *   linear_solver          mumps (the Debian build's only solver)
 *   mumps_pivot_order      4 (PORD, built into every MUMPS): MUMPS's
 *                          automatic choice (AMF here) costs 2-3x the time
 *                          and 2x the memory per factorization of the KKT
 *                          matrix on the res-8 cube (PORD 5.8 s, SCOTCH
 *                          6.8 s, METIS 7.2 s, AMF 20 s for one iteration;
 *                          on the teddy PORD also had the least CPU time) */
int ed_sqp_settings(const ed_sqp_opts *so, const ed_system *sys, int max_iter, double C0,
                    ed_sqp_setting *out, int cap);

/* {"ipopt": {"version": IPOPT_VERSION, "settings": {edbench's settings},
 *  "user_options": ["NAME=VALUE", ...], "defaults_kept": {Ipopt 3.11
 *  defaults of the main options left alone}, "variables", "constraints",
 *  "k_bounds"}} as JSON text (malloc'd), for meta.json (cmd_fit passes it
 * as extra_json: it lands under meta.json's "extra"). */
char *ed_sqp_meta_json(const ed_sqp_opts *so, const ed_system *sys, int max_iter);

#endif
