/* Error reporting: every fallible call fills an ed_err with one line,
 * "file:line: problem" where a file is involved, and returns -1. */
#ifndef ED_ERR_H
#define ED_ERR_H

#include <stddef.h>
#include <stdio.h>

typedef struct {
    char msg[1024];
} ed_err;

/* Formats into err->msg (if err is non-NULL) and returns -1. */
int ed_errf(ed_err *err, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Allocation that reports failure through err; returns NULL on failure. */
void *ed_calloc(size_t n, size_t size, ed_err *err);

/* fopen(path, "r") of an input file; NULL with "path: cannot open: why"
 * in err, or "path: is a folder, not a file" for a directory (which
 * fopen opens, and whose reads then fail). */
FILE *ed_fopen_read(const char *path, ed_err *err);

#endif
