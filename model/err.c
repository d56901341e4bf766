#include "err.h"

#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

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

FILE *ed_fopen_read(const char *path, ed_err *err)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        ed_errf(err, "%s: cannot open: %s", path, strerror(errno));
        return NULL;
    }
    struct stat st;
    if (fstat(fileno(f), &st) == 0 && S_ISDIR(st.st_mode)) {
        fclose(f);
        ed_errf(err, "%s: is a folder, not a file", path);
        return NULL;
    }
    return f;
}
