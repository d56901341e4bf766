#include "cli.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "log.h"

void ed_die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("edbench: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    exit(2);
}

int ed_arg_flag(ed_args *a, const char *name)
{
    if (a->i < a->argc && strcmp(a->argv[a->i], name) == 0) {
        a->i++;
        return 1;
    }
    return 0;
}

int ed_arg_set(ed_args *a, const char *name, int *flag)
{
    if (!ed_arg_flag(a, name))
        return 0;
    *flag = 1;
    return 1;
}

int ed_arg_positional(ed_args *a, const char **slot)
{
    if (a->i >= a->argc || a->argv[a->i][0] == '-' || *slot)
        return 0;
    *slot = a->argv[a->i++];
    return 1;
}

int ed_arg_str(ed_args *a, const char *name, const char **val)
{
    if (a->i >= a->argc || strcmp(a->argv[a->i], name) != 0)
        return 0;
    if (a->i + 1 >= a->argc)
        ed_die("%s: option %s needs a value", a->cmd, name);
    /* "-o --iters" is a forgotten value, not a folder named --iters */
    if (strncmp(a->argv[a->i + 1], "--", 2) == 0)
        ed_die("%s: option %s needs a value, got the option '%s'", a->cmd, name, a->argv[a->i + 1]);
    *val = a->argv[a->i + 1];
    a->i += 2;
    return 1;
}

int ed_arg_onoff(ed_args *a, const char *name, int *val)
{
    const char *v;
    if (!ed_arg_str(a, name, &v))
        return 0;
    if (strcmp(v, "on") != 0 && strcmp(v, "off") != 0)
        ed_die("%s: %s expects on or off, got '%s'", a->cmd, name, v);
    *val = strcmp(v, "on") == 0;
    return 1;
}

int ed_arg_double(ed_args *a, const char *name, double *val, double minv, double maxv)
{
    const char *s;
    if (!ed_arg_str(a, name, &s))
        return 0;
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (end == s || *end || errno || !isfinite(v))
        ed_die("%s: %s expects a number, got '%s'", a->cmd, name, s);
    if (v < minv || v > maxv)
        ed_die("%s: %s must be in [%g, %g], got %g", a->cmd, name, minv, maxv, v);
    *val = v;
    return 1;
}

int ed_arg_int(ed_args *a, const char *name, int *val, int minv, int maxv)
{
    const char *s;
    if (!ed_arg_str(a, name, &s))
        return 0;
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (end == s || *end || errno)
        ed_die("%s: %s expects an integer, got '%s'", a->cmd, name, s);
    if (v < minv || v > maxv)
        ed_die("%s: %s must be in [%d, %d], got %ld", a->cmd, name, minv, maxv, v);
    *val = (int)v;
    return 1;
}

int ed_arg_ulong(ed_args *a, const char *name, unsigned long *val)
{
    const char *s;
    if (!ed_arg_str(a, name, &s))
        return 0;
    char *end;
    errno = 0;
    unsigned long v = strtoul(s, &end, 10);
    if (end == s || *end || errno || s[0] == '-')
        ed_die("%s: %s expects a non-negative integer, got '%s'", a->cmd, name, s);
    *val = v;
    return 1;
}

int ed_arg_common(ed_args *a)
{
    if (ed_arg_flag(a, "-v") || ed_arg_flag(a, "--verbose")) {
        ed_log_level = 2;
        return 1;
    }
    if (ed_arg_flag(a, "-vv")) {
        ed_log_level = 3;
        return 1;
    }
    if (ed_arg_flag(a, "-q") || ed_arg_flag(a, "--quiet")) {
        ed_log_level = 0;
        return 1;
    }
    return 0;
}

void ed_arg_unknown(ed_args *a)
{
    const char *s = a->argv[a->i];
    if (s[0] == '-')
        ed_die("%s: unknown option '%s' (see 'edbench %s --help')", a->cmd, s, a->cmd);
    ed_die("%s: unexpected argument '%s' (see 'edbench %s --help')", a->cmd, s, a->cmd);
}
