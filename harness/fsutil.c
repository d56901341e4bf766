#define _XOPEN_SOURCE 700
#include "fsutil.h"

#include <dirent.h>
#include <errno.h>
#include <ftw.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int ed_mkdir_p(const char *dir, ed_err *err)
{
    char buf[4096];
    if (strlen(dir) >= sizeof buf)
        return ed_errf(err, "%s: path too long", dir);
    strcpy(buf, dir);
    for (char *p = buf + 1; *p; p++)
        if (*p == '/') {
            *p = 0;
            if (mkdir(buf, 0755) != 0 && errno != EEXIST)
                return ed_errf(err, "%s: cannot create directory: %s", buf, strerror(errno));
            *p = '/';
        }
    if (mkdir(buf, 0755) != 0 && errno != EEXIST)
        return ed_errf(err, "%s: cannot create directory: %s", buf, strerror(errno));
    return 0;
}

static int rm_one(const char *p, const struct stat *sb, int flag, struct FTW *ftw)
{
    (void)sb;
    (void)flag;
    (void)ftw;
    return remove(p);
}

int ed_rm_rf(const char *path)
{
    struct stat st;
    if (lstat(path, &st) != 0)
        return 0;
    return nftw(path, rm_one, 16, FTW_DEPTH | FTW_PHYS);
}

int ed_path_in_use(const char *path)
{
    struct stat st;
    if (stat(path, &st) != 0)
        return 0;
    if (!S_ISDIR(st.st_mode))
        return 1;
    DIR *d = opendir(path);
    if (!d)
        return 1;
    struct dirent *e;
    int used = 0;
    while ((e = readdir(d)))
        if (strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) {
            used = 1;
            break;
        }
    closedir(d);
    return used;
}

int ed_refuse_existing(const char *path, ed_err *err)
{
    struct stat st;
    if (stat(path, &st) == 0 && !S_ISDIR(st.st_mode))
        return ed_errf(err, "%s: already exists and is not a folder (use --force to replace it)",
                       path);
    return ed_errf(err, "%s: already exists and is not empty (use --force to replace it)", path);
}

int ed_move_aside(const char *path, char *aside, size_t n, ed_err *err)
{
    struct stat st;
    /* a name nothing holds: a killed run may have left PATH.old.PID behind */
    for (int i = 0; i < 100; i++) {
        if (i == 0)
            snprintf(aside, n, "%s.old.%ld", path, (long)getpid());
        else
            snprintf(aside, n, "%s.old.%ld.%d", path, (long)getpid(), i);
        if (lstat(aside, &st) != 0)
            break;
    }
    if (rename(path, aside) != 0) {
        int e = errno;
        aside[0] = 0;
        return ed_errf(err, "%s: cannot move the old folder aside: %s", path, strerror(e));
    }
    return 0;
}

void ed_put_back(const char *aside, const char *path)
{
    ed_rm_rf(path);
    if (rename(aside, path) != 0)
        fprintf(stderr, "edbench: %s: cannot put the old folder back (it is in %s): %s\n", path,
                aside, strerror(errno));
}

int ed_commit_dir(const char *tmp, const char *final, int replace, ed_err *err)
{
    char aside[4200];
    aside[0] = 0;
    struct stat st;
    if (stat(final, &st) == 0) {
        if (ed_path_in_use(final) && !replace)
            return ed_refuse_existing(final, err);
        if (ed_move_aside(final, aside, sizeof aside, err))
            return -1;
    }
    if (rename(tmp, final) != 0) {
        int e = errno;
        if (aside[0])
            ed_put_back(aside, final);
        return ed_errf(err, "%s: cannot rename into place: %s", final, strerror(e));
    }
    if (aside[0])
        ed_rm_rf(aside);
    return 0;
}
