/* Write a file atomically: everything goes to PATH.tmp.PID, and only a
 * successful ed_atomic_commit renames it over PATH. A killed run leaves
 * no half-written result under the final name. */
#ifndef ED_ATOMIC_FILE_H
#define ED_ATOMIC_FILE_H

#include <stdio.h>

#include "err.h"

typedef struct {
    FILE *f;
    char path[4096];
    char tmp[4200];
} ed_atomic_file;

int ed_atomic_open(ed_atomic_file *af, const char *path, ed_err *err);
/* Flushes, checks for write errors, closes and renames. */
int ed_atomic_commit(ed_atomic_file *af, ed_err *err);
/* Closes and removes the temporary file. */
void ed_atomic_abort(ed_atomic_file *af);

#endif
