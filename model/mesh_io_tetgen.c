/* TetGen .node/.ele reader and writer. */
#include "atomic_file.h"
#include "mesh_io.h"

#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>

/* Line reader: whitespace separated tokens, '#' starts a comment, lines
 * without tokens are skipped. */
typedef struct {
    FILE *f;
    const char *path;
    int line;
    char *buf;
    size_t cap;
    char **tok;
    int ntok, tokcap;
} lreader;

static int lr_open(lreader *r, const char *path, ed_err *err)
{
    memset(r, 0, sizeof *r);
    r->path = path;
    r->f = ed_fopen_read(path, err);
    return r->f ? 0 : -1;
}

static void lr_close(lreader *r)
{
    if (r->f)
        fclose(r->f);
    free(r->buf);
    free(r->tok);
    memset(r, 0, sizeof *r);
}

/* Line number to report for problems found at the end of the file. */
static int lr_eof_line(const lreader *r)
{
    return r->line > 0 ? r->line : 1;
}

/* Reads the next line that has tokens: 1, or 0 at the end of the file,
 * or -1 on a read error. */
static int lr_next(lreader *r, ed_err *err)
{
    for (;;) {
        ssize_t n = getline(&r->buf, &r->cap, r->f);
        if (n < 0) {
            if (ferror(r->f))
                return ed_errf(err, "%s:%d: read error", r->path, lr_eof_line(r));
            return 0;
        }
        r->line++;
        if (memchr(r->buf, '\0', (size_t)n))
            return ed_errf(err, "%s:%d: unexpected NUL byte (binary file?)", r->path, r->line);
        char *hash = strchr(r->buf, '#');
        if (hash)
            *hash = '\0';
        r->ntok = 0;
        char *save = NULL;
        for (char *t = strtok_r(r->buf, " \t\r\n\v\f", &save); t;
             t = strtok_r(NULL, " \t\r\n\v\f", &save)) {
            if (r->ntok == r->tokcap) {
                int nc = r->tokcap ? 2 * r->tokcap : 16;
                char **nt = realloc(r->tok, (size_t)nc * sizeof *nt);
                if (!nt)
                    return ed_errf(err, "%s:%d: out of memory", r->path, r->line);
                r->tok = nt;
                r->tokcap = nc;
            }
            r->tok[r->ntok++] = t;
        }
        if (r->ntok > 0)
            return 1;
    }
}

static int parse_long(const char *s, long *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (end == s || *end != '\0' || errno == ERANGE)
        return -1;
    *out = v;
    return 0;
}

static int parse_double(const char *s, double *out)
{
    char *end;
    double v = strtod(s, &end);
    if (end == s || *end != '\0')
        return -1;
    *out = v;
    return 0;
}

/* Parses token i of the current line as an integer in [lo, hi]. */
static int tok_int(const lreader *r, int i, long lo, long hi, const char *what, long *out,
                   ed_err *err)
{
    long v;
    if (parse_long(r->tok[i], &v) != 0)
        return ed_errf(err, "%s:%d: %s: expected an integer, found '%.40s'", r->path, r->line, what,
                       r->tok[i]);
    if (v < lo || v > hi) {
        if (lo == hi)
            return ed_errf(err, "%s:%d: expected %s %ld, found %ld", r->path, r->line, what, lo, v);
        return ed_errf(err, "%s:%d: %s %ld out of range [%ld, %ld]", r->path, r->line, what, v, lo,
                       hi);
    }
    *out = v;
    return 0;
}

static int tok_double(const lreader *r, int i, const char *what, double *out, ed_err *err)
{
    if (parse_double(r->tok[i], out) != 0)
        return ed_errf(err, "%s:%d: %s: expected a number, found '%.40s'", r->path, r->line, what,
                       r->tok[i]);
    return 0;
}

/* Grows *p (elements of size sz, width per item) to hold at least n items. */
static int grow(void **p, size_t *cap, size_t n, size_t width, size_t sz, const lreader *r,
                ed_err *err)
{
    if (n <= *cap)
        return 0;
    size_t nc = *cap ? 2 * *cap : 1024;
    while (nc < n)
        nc *= 2;
    void *np = realloc(*p, nc * width * sz);
    if (!np)
        return ed_errf(err, "%s:%d: out of memory", r->path, r->line);
    *p = np;
    *cap = nc;
    return 0;
}

static int read_node(const char *path, int *nv_out, double **X_out, int *base_out, ed_err *err)
{
    lreader r;
    double *X = NULL;
    size_t cap = 0;
    int rc = -1;
    if (lr_open(&r, path, err) != 0)
        return -1;
    int s = lr_next(&r, err);
    if (s < 0)
        goto done;
    if (s == 0) {
        ed_errf(err, "%s:%d: empty file, expected the header \"<points> 3 <attributes> <markers>\"",
                path, lr_eof_line(&r));
        goto done;
    }
    if (r.ntok < 2 || r.ntok > 4) {
        ed_errf(err, "%s:%d: header has %d fields, expected \"<points> 3 <attributes> <markers>\"",
                path, r.line, r.ntok);
        goto done;
    }
    long n, dim, nattr = 0, nmark = 0;
    if (tok_int(&r, 0, 1, INT_MAX / 3, "point count", &n, err) != 0 ||
        tok_int(&r, 1, 3, 3, "dimension", &dim, err) != 0 ||
        (r.ntok > 2 && tok_int(&r, 2, 0, 1 << 20, "attribute count", &nattr, err) != 0) ||
        (r.ntok > 3 && tok_int(&r, 3, 0, 1, "boundary marker flag", &nmark, err) != 0))
        goto done;
    int want = 4 + (int)nattr + (int)nmark;
    long base = 0;
    for (long i = 0; i < n; i++) {
        s = lr_next(&r, err);
        if (s < 0)
            goto done;
        if (s == 0) {
            ed_errf(err, "%s:%d: file ends after %ld of the %ld points declared in the header",
                    path, lr_eof_line(&r), i, n);
            goto done;
        }
        if (r.ntok != want) {
            ed_errf(err, "%s:%d: point line has %d fields, expected %d", path, r.line, r.ntok,
                    want);
            goto done;
        }
        long idx;
        if (i == 0) {
            if (tok_int(&r, 0, 0, 1, "first point index", &idx, err) != 0)
                goto done;
            base = idx;
        } else if (tok_int(&r, 0, base + i, base + i, "point index", &idx, err) != 0) {
            goto done;
        }
        if (grow((void **)&X, &cap, (size_t)i + 1, 3, sizeof *X, &r, err) != 0)
            goto done;
        for (int k = 0; k < 3; k++) {
            double v;
            if (tok_double(&r, 1 + k, "coordinate", &v, err) != 0)
                goto done;
            if (!isfinite(v)) {
                ed_errf(err, "%s:%d: non-finite coordinate '%.40s'", path, r.line, r.tok[1 + k]);
                goto done;
            }
            X[3 * i + k] = v;
        }
        for (int k = 0; k < nattr; k++) {
            double v;
            if (tok_double(&r, 4 + k, "attribute", &v, err) != 0)
                goto done;
        }
        long mark;
        if (nmark &&
            tok_int(&r, 4 + (int)nattr, LONG_MIN, LONG_MAX, "boundary marker", &mark, err) != 0)
            goto done;
    }
    s = lr_next(&r, err);
    if (s < 0)
        goto done;
    if (s > 0) {
        ed_errf(err, "%s:%d: unexpected data after the %ld points declared in the header", path,
                r.line, n);
        goto done;
    }
    *nv_out = (int)n;
    *base_out = (int)base;
    *X_out = X;
    X = NULL;
    rc = 0;
done:
    free(X);
    lr_close(&r);
    return rc;
}

static int read_ele(const char *path, int nv, int vbase, int *nt_out, int **tet_out, ed_err *err)
{
    lreader r;
    int *tet = NULL;
    size_t cap = 0;
    int rc = -1;
    if (lr_open(&r, path, err) != 0)
        return -1;
    int s = lr_next(&r, err);
    if (s < 0)
        goto done;
    if (s == 0) {
        ed_errf(err, "%s:%d: empty file, expected the header \"<tetrahedra> 4 <attributes>\"", path,
                lr_eof_line(&r));
        goto done;
    }
    if (r.ntok < 2 || r.ntok > 3) {
        ed_errf(err, "%s:%d: header has %d fields, expected \"<tetrahedra> 4 <attributes>\"", path,
                r.line, r.ntok);
        goto done;
    }
    long n, npt, nattr = 0;
    if (tok_int(&r, 0, 1, INT_MAX / 4, "tetrahedron count", &n, err) != 0 ||
        tok_int(&r, 1, 4, 10, "nodes per tetrahedron", &npt, err) != 0 ||
        (r.ntok > 2 && tok_int(&r, 2, 0, 1 << 20, "attribute count", &nattr, err) != 0))
        goto done;
    if (npt != 4 && npt != 10) {
        ed_errf(err, "%s:%d: nodes per tetrahedron must be 4 or 10, found %ld", path, r.line, npt);
        goto done;
    }
    int want = 1 + (int)npt + (int)nattr;
    long base = 0;
    for (long i = 0; i < n; i++) {
        s = lr_next(&r, err);
        if (s < 0)
            goto done;
        if (s == 0) {
            ed_errf(err, "%s:%d: file ends after %ld of the %ld tetrahedra declared in the header",
                    path, lr_eof_line(&r), i, n);
            goto done;
        }
        if (r.ntok != want) {
            ed_errf(err, "%s:%d: tetrahedron line has %d fields, expected %d", path, r.line, r.ntok,
                    want);
            goto done;
        }
        long idx;
        if (i == 0) {
            if (tok_int(&r, 0, 0, 1, "first tetrahedron index", &idx, err) != 0)
                goto done;
            base = idx;
        } else if (tok_int(&r, 0, base + i, base + i, "tetrahedron index", &idx, err) != 0) {
            goto done;
        }
        if (grow((void **)&tet, &cap, (size_t)i + 1, 4, sizeof *tet, &r, err) != 0)
            goto done;
        for (int k = 0; k < npt; k++) {
            long v;
            if (tok_int(&r, 1 + k, vbase, vbase + (long)nv - 1, "vertex index", &v, err) != 0)
                goto done;
            if (k < 4)
                tet[4 * i + k] = (int)(v - vbase);
        }
        for (int k = 0; k < nattr; k++) {
            double v;
            if (tok_double(&r, 1 + (int)npt + k, "attribute", &v, err) != 0)
                goto done;
        }
    }
    s = lr_next(&r, err);
    if (s < 0)
        goto done;
    if (s > 0) {
        ed_errf(err, "%s:%d: unexpected data after the %ld tetrahedra declared in the header", path,
                r.line, n);
        goto done;
    }
    *nt_out = (int)n;
    *tet_out = tet;
    tet = NULL;
    rc = 0;
done:
    free(tet);
    lr_close(&r);
    return rc;
}

int ed_read_tetgen(const char *node_path, const char *ele_path, ed_mesh *m, ed_err *err)
{
    memset(m, 0, sizeof *m);
    int nv = 0, nt = 0, base = 0;
    double *X = NULL;
    int *tet = NULL;
    if (read_node(node_path, &nv, &X, &base, err) != 0)
        return -1;
    if (read_ele(ele_path, nv, base, &nt, &tet, err) != 0) {
        free(X);
        return -1;
    }
    m->nv = nv;
    m->nt = nt;
    m->X = X;
    m->tet = tet;
    m->index_base = base;
    return 0;
}

int ed_write_tetgen(const char *node_path, const char *ele_path, const ed_mesh *m, ed_err *err)
{
    if (m->nv < 1 || !m->X || m->nt < 1 || !m->tet)
        return ed_errf(err, "%s: cannot write an empty mesh", node_path);
    for (size_t i = 0; i < 4 * (size_t)m->nt; i++)
        if (m->tet[i] < 0 || m->tet[i] >= m->nv)
            return ed_errf(err, "%s: tet %zu references vertex %d (mesh has %d vertices)", ele_path,
                           i / 4, m->tet[i], m->nv);
    ed_atomic_file fn, fe;
    if (ed_atomic_open(&fn, node_path, err) != 0)
        return -1;
    if (ed_atomic_open(&fe, ele_path, err) != 0) {
        ed_atomic_abort(&fn);
        return -1;
    }
    fprintf(fn.f, "%d 3 0 0\n", m->nv);
    for (size_t i = 0; i < (size_t)m->nv; i++)
        fprintf(fn.f, "%zu %.17g %.17g %.17g\n", i + 1, m->X[3 * i], m->X[3 * i + 1],
                m->X[3 * i + 2]);
    fprintf(fe.f, "%d 4 0\n", m->nt);
    for (size_t t = 0; t < (size_t)m->nt; t++)
        fprintf(fe.f, "%zu %d %d %d %d\n", t + 1, m->tet[4 * t] + 1, m->tet[4 * t + 1] + 1,
                m->tet[4 * t + 2] + 1, m->tet[4 * t + 3] + 1);
    if (ed_atomic_commit(&fn, err) != 0) {
        ed_atomic_abort(&fe);
        return -1;
    }
    return ed_atomic_commit(&fe, err);
}

int ed_tetgen_line_of(const char *path, long idx)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return 0;
    char buf[1024];
    int line = 0, header = 1, found = 0;
    while (fgets(buf, sizeof buf, f)) {
        line++;
        char *s = buf;
        while (isspace((unsigned char)*s))
            s++;
        if (!*s || *s == '#')
            continue;
        if (header) {
            header = 0;
            continue;
        }
        if (strtol(s, NULL, 10) == idx) {
            found = line;
            break;
        }
    }
    fclose(f);
    return found;
}
