/* Directory helpers for writing whole result folders atomically. */
#ifndef ED_FSUTIL_H
#define ED_FSUTIL_H

#include <stddef.h>

#include "err.h"

int ed_mkdir_p(const char *dir, ed_err *err);
/* Removes a directory tree (no error if absent). */
int ed_rm_rf(const char *path);
/* 1 if path exists and is a non-empty directory or a file. */
int ed_path_in_use(const char *path);
/* The error for a path in use that may not be replaced: "already exists
 * and is not empty", or "is not a folder" for a file. Returns -1. */
int ed_refuse_existing(const char *path, ed_err *err);
/* Renames path to a free name PATH.old.PID[.N], written to aside (n bytes);
 * -1 with err (and aside empty) if it cannot. */
int ed_move_aside(const char *path, char *aside, size_t n, ed_err *err);
/* Undoes ed_move_aside: removes what path holds now and renames aside back
 * (a failure is reported on stderr, naming where the old folder is). */
void ed_put_back(const char *aside, const char *path);
/* Renames a finished temporary folder to its final name; with replace, an
 * existing final folder is moved aside first and removed after. */
int ed_commit_dir(const char *tmp, const char *final, int replace, ed_err *err);

#endif
