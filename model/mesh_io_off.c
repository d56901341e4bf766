/* OFF triangle surfaces (Geomview Object File Format, the subset CGAL's
 * demo data uses):
 *
 *   OFF                      header; the counts may follow on this line
 *   nv nf ne                 ne (edges) is read and ignored
 *   x y z                    nv vertex lines (extra columns, e.g. colours, ignored)
 *   n i0 i1 ... i(n-1)       nf faces, 0-based; n >= 3; polygons with n > 3
 *                            are fan-triangulated (i0 i1 i2), (i0 i2 i3), ...
 *
 * '#' starts a comment that runs to the end of the line. Errors are one
 * line "path:line: problem". */
#include "mesh_io.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void ed_surface_free(ed_surface *s)
{
    if (!s)
        return;
    free(s->X);
    free(s->tri);
    memset(s, 0, sizeof *s);
}

/* Line cursor over an in-memory file. */
typedef struct {
    const char *path;
    char *buf;
    size_t len, pos;
    int line;  /* number of the current line (1-based) */
    char *cur; /* current line, comment stripped, NUL-terminated */
} off_reader;

/* Advances to the next line that has a token; returns 0 at end of file. */
static int next_line(off_reader *r)
{
    while (r->pos < r->len) {
        char *s = r->buf + r->pos;
        char *nl = memchr(s, '\n', r->len - r->pos);
        size_t n = nl ? (size_t)(nl - s) : r->len - r->pos;
        r->pos += n + (nl ? 1 : 0);
        r->line++;
        s[n] = '\0';
        char *hash = strchr(s, '#');
        if (hash)
            *hash = '\0';
        char *t = s;
        while (*t == ' ' || *t == '\t' || *t == '\r' || *t == '\f' || *t == '\v')
            t++;
        if (*t) {
            r->cur = t;
            return 1;
        }
    }
    r->cur = NULL;
    return 0;
}

/* Parses a long from *p, advancing; returns 0 if no number is there. */
static int read_long(char **p, long *v)
{
    char *end;
    errno = 0;
    long x = strtol(*p, &end, 10);
    if (end == *p || errno)
        return 0;
    if (*end && !strchr(" \t\r\f\v", *end))
        return 0;
    *p = end;
    *v = x;
    return 1;
}

static int read_double(char **p, double *v)
{
    char *end;
    double x = strtod(*p, &end);
    if (end == *p || !isfinite(x))
        return 0;
    if (*end && !strchr(" \t\r\f\v", *end))
        return 0;
    *p = end;
    *v = x;
    return 1;
}

static int rest_empty(const char *p)
{
    while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\f' || *p == '\v')
        p++;
    return *p == '\0';
}

int ed_read_off(const char *path, ed_surface *s, ed_err *err)
{
    memset(s, 0, sizeof *s);
    FILE *f = fopen(path, "rb");
    if (!f)
        return ed_errf(err, "%s: cannot open: %s", path, strerror(errno));
    off_reader r = {.path = path};
    size_t cap = 1 << 16;
    r.buf = malloc(cap + 1);
    if (!r.buf) {
        fclose(f);
        return ed_errf(err, "%s: out of memory", path);
    }
    for (;;) {
        size_t got = fread(r.buf + r.len, 1, cap - r.len, f);
        r.len += got;
        if (r.len < cap) {
            if (ferror(f)) {
                int e = errno;
                fclose(f);
                free(r.buf);
                return ed_errf(err, "%s: read error: %s", path, strerror(e));
            }
            break;
        }
        cap *= 2;
        char *nb = realloc(r.buf, cap + 1);
        if (!nb) {
            fclose(f);
            free(r.buf);
            return ed_errf(err, "%s: out of memory", path);
        }
        r.buf = nb;
    }
    fclose(f);
    r.buf[r.len] = '\0';

    int rc = -1;
    double *X = NULL;
    int *tri = NULL;
    long nv = 0, nf = 0, ne = 0;

    if (!next_line(&r)) {
        ed_errf(err, "%s:%d: empty file: expected the OFF header", path, r.line > 0 ? r.line : 1);
        goto done;
    }
    char *p = r.cur;
    if (strncmp(p, "OFF", 3) != 0 || (p[3] && !strchr(" \t\r\f\v", p[3]))) {
        ed_errf(err, "%s:%d: not an OFF file: the first line must start with \"OFF\"", path,
                r.line);
        goto done;
    }
    p += 3;
    if (rest_empty(p)) {
        if (!next_line(&r)) {
            ed_errf(err, "%s:%d: unexpected end of file: expected \"nv nf ne\"", path, r.line);
            goto done;
        }
        p = r.cur;
    }
    if (!read_long(&p, &nv) || !read_long(&p, &nf)) {
        ed_errf(err, "%s:%d: expected the counts \"nv nf ne\"", path, r.line);
        goto done;
    }
    if (!read_long(&p, &ne))
        ne = 0;
    if (!rest_empty(p)) {
        ed_errf(err, "%s:%d: unexpected text after the counts \"nv nf ne\"", path, r.line);
        goto done;
    }
    if (nv <= 0 || nf <= 0 || nv > 100000000L || nf > 100000000L || ne < 0) {
        ed_errf(err, "%s:%d: bad counts nv=%ld nf=%ld (need 0 < nv, nf <= 1e8)", path, r.line, nv,
                nf);
        goto done;
    }
    X = malloc(sizeof *X * 3 * (size_t)nv);
    size_t tcap = (size_t)nf, nt = 0;
    tri = malloc(sizeof *tri * 3 * tcap);
    if (!X || !tri) {
        ed_errf(err, "%s: out of memory for %ld vertices and %ld faces", path, nv, nf);
        goto done;
    }
    for (long i = 0; i < nv; i++) {
        if (!next_line(&r)) {
            ed_errf(err, "%s:%d: unexpected end of file: expected %ld vertices, got %ld", path,
                    r.line, nv, i);
            goto done;
        }
        p = r.cur;
        for (int c = 0; c < 3; c++)
            if (!read_double(&p, &X[3 * i + c])) {
                ed_errf(err, "%s:%d: vertex %ld: expected three finite coordinates", path, r.line,
                        i);
                goto done;
            }
    }
    for (long i = 0; i < nf; i++) {
        if (!next_line(&r)) {
            ed_errf(err, "%s:%d: unexpected end of file: expected %ld faces, got %ld", path, r.line,
                    nf, i);
            goto done;
        }
        p = r.cur;
        long n;
        if (!read_long(&p, &n)) {
            ed_errf(err, "%s:%d: face %ld: expected the vertex count", path, r.line, i);
            goto done;
        }
        if (n < 3 || n > 1000000) {
            ed_errf(err, "%s:%d: face %ld: bad vertex count %ld (need >= 3)", path, r.line, i, n);
            goto done;
        }
        long first = 0, prev = 0;
        for (long j = 0; j < n; j++) {
            long v;
            if (!read_long(&p, &v)) {
                ed_errf(err, "%s:%d: face %ld: expected %ld vertex indices", path, r.line, i, n);
                goto done;
            }
            if (v < 0 || v >= nv) {
                ed_errf(err, "%s:%d: face %ld: vertex index %ld out of range [0, %ld)", path,
                        r.line, i, v, nv);
                goto done;
            }
            if (j == 0)
                first = v;
            if (j >= 2) {
                if (nt == tcap) {
                    tcap *= 2;
                    int *nb = realloc(tri, sizeof *tri * 3 * tcap);
                    if (!nb) {
                        ed_errf(err, "%s: out of memory", path);
                        goto done;
                    }
                    tri = nb;
                }
                tri[3 * nt] = (int)first;
                tri[3 * nt + 1] = (int)prev;
                tri[3 * nt + 2] = (int)v;
                nt++;
            }
            prev = v;
        }
        /* Anything left on the line is a face colour: ignored. */
    }
    s->nv = (int)nv;
    s->nf = (int)nt;
    s->X = X;
    s->tri = tri;
    X = NULL;
    tri = NULL;
    rc = 0;
done:
    free(X);
    free(tri);
    free(r.buf);
    return rc;
}
