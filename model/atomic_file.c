#include "atomic_file.h"

#include <errno.h>
#include <string.h>
#include <unistd.h>

int ed_atomic_open(ed_atomic_file *af, const char *path, ed_err *err)
{
    memset(af, 0, sizeof *af);
    if (strlen(path) >= sizeof af->path)
        return ed_errf(err, "%s: path too long", path);
    strcpy(af->path, path);
    snprintf(af->tmp, sizeof af->tmp, "%s.tmp.%ld", path, (long)getpid());
    af->f = fopen(af->tmp, "w");
    if (!af->f)
        return ed_errf(err, "%s: cannot write: %s", path, strerror(errno));
    return 0;
}

int ed_atomic_commit(ed_atomic_file *af, ed_err *err)
{
    int bad = ferror(af->f);
    if (fclose(af->f) != 0)
        bad = 1;
    af->f = NULL;
    if (bad) {
        remove(af->tmp);
        return ed_errf(err, "%s: write failed", af->path);
    }
    if (rename(af->tmp, af->path) != 0) {
        int e = errno;
        remove(af->tmp);
        return ed_errf(err, "%s: cannot rename into place: %s", af->path, strerror(e));
    }
    return 0;
}

void ed_atomic_abort(ed_atomic_file *af)
{
    if (af->f)
        fclose(af->f);
    af->f = NULL;
    remove(af->tmp);
}
