#include "err.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

int ed_errf(ed_err *err, const char *fmt, ...)
{
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err->msg, sizeof err->msg, fmt, ap);
        va_end(ap);
    }
    return -1;
}

void *ed_calloc(size_t n, size_t size, ed_err *err)
{
    void *p = calloc(n ? n : 1, size ? size : 1);
    if (!p)
        ed_errf(err, "out of memory allocating %zu x %zu bytes", n, size);
    return p;
}
