#include "methods.h"

#include <stdio.h>
#include <string.h>

/* The whole table (paper section 5.1). */
static const ed_method methods[] = {
    /* name            forward           adjoint           update     exact */
    {"type1-exact", ED_FWD_NEWTON, ED_ADJ_DIRECT, ED_UPD_GD, 1,
     "Newton to tolerance + direct adjoint"},
    {"type1-inexact", ED_FWD_NEWTON, ED_ADJ_DIRECT, ED_UPD_GD, 0,
     "A Newton steps + direct adjoint"},
    {"type2-exact", ED_FWD_CHEBYSHEV, ED_ADJ_CHEBYSHEV, ED_UPD_GD, 1,
     "Chebyshev forward and adjoint to tolerance"},
    {"type2-inexact", ED_FWD_CHEBYSHEV, ED_ADJ_CHEBYSHEV, ED_UPD_GD, 0,
     "A and B Chebyshev iterations"},
    {"type3-exact", ED_FWD_CHEBYSHEV, ED_ADJ_DIRECT, ED_UPD_GD, 1,
     "Chebyshev forward to tolerance + direct adjoint"},
    {"type3-inexact", ED_FWD_CHEBYSHEV, ED_ADJ_DIRECT, ED_UPD_GD, 0,
     "A Chebyshev iterations + direct adjoint"},
    {"sqp-ipopt", ED_FWD_NEWTON, ED_ADJ_DIRECT, ED_UPD_SQP, 1,
     "Ipopt on the full-space problem (eq. 18): states and k together"},
};

const ed_method *ed_method_find(const char *name)
{
    for (size_t i = 0; i < sizeof methods / sizeof methods[0]; i++)
        if (strcmp(methods[i].name, name) == 0)
            return &methods[i];
    return NULL;
}

void ed_method_print_table(void *file)
{
    FILE *f = file;
    for (size_t i = 0; i < sizeof methods / sizeof methods[0]; i++)
        fprintf(f, "  %-14s forward=%-9s adjoint=%-9s update=%s  (%s)\n", methods[i].name,
                ed_forward_name(methods[i].forward), ed_adjoint_name(methods[i].adjoint),
                ed_update_name(methods[i].update), methods[i].summary);
}

int ed_forward_parse(const char *s)
{
    return strcmp(s, "newton") == 0      ? ED_FWD_NEWTON
           : strcmp(s, "chebyshev") == 0 ? ED_FWD_CHEBYSHEV
                                         : -1;
}

int ed_adjoint_parse(const char *s)
{
    return strcmp(s, "direct") == 0      ? ED_ADJ_DIRECT
           : strcmp(s, "chebyshev") == 0 ? ED_ADJ_CHEBYSHEV
                                         : -1;
}

int ed_update_parse(const char *s)
{
    return strcmp(s, "gd") == 0      ? ED_UPD_GD
           : strcmp(s, "lbfgs") == 0 ? ED_UPD_LBFGS
           : strcmp(s, "sqp") == 0   ? ED_UPD_SQP
                                     : -1;
}

const char *ed_forward_name(int f)
{
    return f == ED_FWD_CHEBYSHEV ? "chebyshev" : "newton";
}

const char *ed_adjoint_name(int a)
{
    return a == ED_ADJ_CHEBYSHEV ? "chebyshev" : "direct";
}

const char *ed_update_name(int u)
{
    return u == ED_UPD_LBFGS ? "lbfgs" : u == ED_UPD_SQP ? "sqp" : "gd";
}
