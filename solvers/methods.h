/* The descent methods as compositions of parts (DESIGN.md): each method name
 * picks a forward solver, an adjoint solver, an update rule and whether the
 * inner solves run to a tolerance (exact) or a fixed count (inexact). */
#ifndef ED_METHODS_H
#define ED_METHODS_H

enum ed_forward_kind { ED_FWD_NEWTON = 0, ED_FWD_CHEBYSHEV = 1 };
enum ed_adjoint_kind { ED_ADJ_DIRECT = 0, ED_ADJ_CHEBYSHEV = 1 };
enum ed_update_kind { ED_UPD_GD = 0, ED_UPD_LBFGS = 1, ED_UPD_SQP = 2 };

typedef struct {
    const char *name;
    int forward; /* enum ed_forward_kind */
    int adjoint; /* enum ed_adjoint_kind */
    int update;  /* enum ed_update_kind */
    int exact;   /* 1: inner solves to tolerance; 0: A and B iterations + watchdog */
    const char *summary;
} ed_method;

/* NULL if unknown. */
const ed_method *ed_method_find(const char *name);
/* For --help: the table, one method a line. */
void ed_method_print_table(void *file);

int ed_forward_parse(const char *s); /* -1 if unknown */
int ed_adjoint_parse(const char *s);
int ed_update_parse(const char *s);
const char *ed_forward_name(int f);
const char *ed_adjoint_name(int a);
const char *ed_update_name(int u);

#endif
