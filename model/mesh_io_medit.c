/* MEDIT ASCII .mesh reader (Vertices and Tetrahedra; other sections skipped). */
#include "mesh_io.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/types.h>

/* Token reader over a free-format file: whitespace separated tokens, '#'
 * starts a comment. Keeps the line number of the last token returned. */
typedef struct {
    FILE *f;
    const char *path;
    int line;
    char *buf;
    size_t cap;
    char *save; /* strtok_r position in buf, NULL when a new line is needed */
    int have;   /* buf holds a line being tokenized */
} treader;

static int tr_eof_line(const treader *r)
{
    return r->line > 0 ? r->line : 1;
}

/* Next token in *tok: 1, 0 at the end of the file, -1 on a read error. */
static int tr_next(treader *r, const char **tok, ed_err *err)
{
    for (;;) {
        if (r->have) {
            char *t = strtok_r(NULL, " \t\r\n\v\f", &r->save);
            if (t) {
                *tok = t;
                return 1;
            }
            r->have = 0;
        }
        ssize_t n = getline(&r->buf, &r->cap, r->f);
        if (n < 0) {
            if (ferror(r->f))
                return ed_errf(err, "%s:%d: read error", r->path, tr_eof_line(r));
            return 0;
        }
        r->line++;
        if (memchr(r->buf, '\0', (size_t)n))
            return ed_errf(err, "%s:%d: unexpected NUL byte (binary file?)", r->path, r->line);
        char *hash = strchr(r->buf, '#');
        if (hash)
            *hash = '\0';
        char *t = strtok_r(r->buf, " \t\r\n\v\f", &r->save);
        if (t) {
            r->have = 1;
            *tok = t;
            return 1;
        }
    }
}

/* Next token, which must exist: "what" says what was expected. */
static int tr_need(treader *r, const char **tok, const char *what, ed_err *err)
{
    int s = tr_next(r, tok, err);
    if (s < 0)
        return -1;
    if (s == 0)
        return ed_errf(err, "%s:%d: file ends, expected %s", r->path, tr_eof_line(r), what);
    return 0;
}

static int tr_int(treader *r, long lo, long hi, const char *what, long *out, ed_err *err)
{
    const char *t;
    if (tr_need(r, &t, what, err) != 0)
        return -1;
    char *end;
    errno = 0;
    long v = strtol(t, &end, 10);
    if (end == t || *end != '\0' || errno == ERANGE)
        return ed_errf(err, "%s:%d: expected %s, found '%.40s'", r->path, r->line, what, t);
    if (v < lo || v > hi)
        return ed_errf(err, "%s:%d: %s %ld out of range [%ld, %ld]", r->path, r->line, what, v, lo,
                       hi);
    *out = v;
    return 0;
}

static int tr_double(treader *r, const char *what, double *out, ed_err *err)
{
    const char *t;
    if (tr_need(r, &t, what, err) != 0)
        return -1;
    char *end;
    double v = strtod(t, &end);
    if (end == t || *end != '\0')
        return ed_errf(err, "%s:%d: expected %s, found '%.40s'", r->path, r->line, what, t);
    if (!isfinite(v))
        return ed_errf(err, "%s:%d: non-finite %s '%.40s'", r->path, r->line, what, t);
    *out = v;
    return 0;
}

/* Sections skipped, with the number of values per entity (3D). */
static const struct {
    const char *name;
    int width;
} skip_sections[] = {
    {"Edges", 3},
    {"Triangles", 4},
    {"Quadrilaterals", 5},
    {"Hexahedra", 9},
    {"Prisms", 7},
    {"Pyramids", 6},
    {"Corners", 1},
    {"Ridges", 1},
    {"RequiredVertices", 1},
    {"RequiredEdges", 1},
    {"RequiredTriangles", 1},
    {"RequiredQuadrilaterals", 1},
    {"RequiredTetrahedra", 1},
    {"Normals", 3},
    {"Tangents", 3},
    {"NormalAtVertices", 2},
    {"NormalAtTriangleVertices", 3},
    {"NormalAtQuadrilateralVertices", 3},
    {"TangentAtVertices", 2},
    {"TangentAtEdges", 3},
    {"EdgesP2", 4},
    {"TrianglesP2", 7},
    {"QuadrilateralsQ2", 10},
    {"TetrahedraP2", 11},
    {"HexahedraQ2", 28},
};

static int grow(void **p, size_t *cap, size_t n, size_t bytes_per_item, const treader *r,
                ed_err *err)
{
    if (n <= *cap)
        return 0;
    size_t nc = *cap ? 2 * *cap : 1024;
    while (nc < n)
        nc *= 2;
    void *np = realloc(*p, nc * bytes_per_item);
    if (!np)
        return ed_errf(err, "%s:%d: out of memory", r->path, r->line);
    *p = np;
    *cap = nc;
    return 0;
}

int ed_read_medit(const char *path, ed_mesh *m, ed_err *err)
{
    memset(m, 0, sizeof *m);
    treader r;
    memset(&r, 0, sizeof r);
    r.path = path;
    r.f = fopen(path, "r");
    if (!r.f)
        return ed_errf(err, "%s: cannot open: %s", path, strerror(errno));

    double *X = NULL;
    int *tet = NULL;
    size_t xcap = 0, tcap = 0;
    long nv = -1, nt = -1;
    int rc = -1, nkw = 0;
    for (;;) {
        const char *kw;
        int s = tr_next(&r, &kw, err);
        if (s < 0)
            goto done;
        if (s == 0)
            break;
        int kwline = r.line;
        long v;
        nkw++;
        if (!strcasecmp(kw, "MeshVersionFormatted")) {
            if (tr_int(&r, 1, 4, "the mesh version after 'MeshVersionFormatted'", &v, err) != 0)
                goto done;
        } else if (nkw == 1) {
            ed_errf(err,
                    "%s:%d: expected 'MeshVersionFormatted', found '%.40s' (not a MEDIT file?)",
                    path, kwline, kw);
            goto done;
        } else if (!strcasecmp(kw, "Dimension")) {
            if (tr_int(&r, LONG_MIN, LONG_MAX, "the dimension after 'Dimension'", &v, err) != 0)
                goto done;
            if (v != 3) {
                ed_errf(err, "%s:%d: dimension %ld is not supported (need 3)", path, r.line, v);
                goto done;
            }
        } else if (!strcasecmp(kw, "Vertices")) {
            if (nv >= 0) {
                ed_errf(err, "%s:%d: second 'Vertices' section", path, kwline);
                goto done;
            }
            if (tr_int(&r, 0, INT_MAX / 3, "the vertex count after 'Vertices'", &v, err) != 0)
                goto done;
            for (long i = 0; i < v; i++) {
                if (grow((void **)&X, &xcap, (size_t)i + 1, 3 * sizeof *X, &r, err) != 0)
                    goto done;
                long ref;
                for (int k = 0; k < 3; k++)
                    if (tr_double(&r, "a vertex coordinate", &X[3 * i + k], err) != 0)
                        goto done;
                if (tr_int(&r, LONG_MIN, LONG_MAX, "a vertex reference", &ref, err) != 0)
                    goto done;
            }
            nv = v;
        } else if (!strcasecmp(kw, "Tetrahedra")) {
            if (nt >= 0) {
                ed_errf(err, "%s:%d: second 'Tetrahedra' section", path, kwline);
                goto done;
            }
            if (nv < 0) {
                ed_errf(err, "%s:%d: 'Tetrahedra' section before 'Vertices'", path, kwline);
                goto done;
            }
            if (tr_int(&r, 0, INT_MAX / 4, "the tetrahedron count after 'Tetrahedra'", &v, err) !=
                0)
                goto done;
            for (long i = 0; i < v; i++) {
                if (grow((void **)&tet, &tcap, (size_t)i + 1, 4 * sizeof *tet, &r, err) != 0)
                    goto done;
                long idx, ref;
                for (int k = 0; k < 4; k++) {
                    if (tr_int(&r, 1, nv, "a tetrahedron vertex index", &idx, err) != 0)
                        goto done;
                    tet[4 * i + k] = (int)(idx - 1);
                }
                if (tr_int(&r, LONG_MIN, LONG_MAX, "a tetrahedron reference", &ref, err) != 0)
                    goto done;
            }
            nt = v;
        } else if (!strcasecmp(kw, "End")) {
            break;
        } else if (!strcasecmp(kw, "Identifier") || !strcasecmp(kw, "Geometry")) {
            /* A quoted string, possibly with spaces. */
            const char *t;
            if (tr_need(&r, &t, "a quoted string", err) != 0)
                goto done;
            size_t len = strlen(t);
            if (t[0] == '"' && (len == 1 || t[len - 1] != '"'))
                do {
                    if (tr_need(&r, &t, "the end of a quoted string", err) != 0)
                        goto done;
                    len = strlen(t);
                } while (t[len - 1] != '"');
        } else {
            int width = 0;
            for (size_t j = 0; j < sizeof skip_sections / sizeof skip_sections[0]; j++)
                if (!strcasecmp(kw, skip_sections[j].name))
                    width = skip_sections[j].width;
            if (!width) {
                ed_errf(err, "%s:%d: unknown keyword '%.40s'", path, kwline, kw);
                goto done;
            }
            char what[96];
            snprintf(what, sizeof what, "the entity count after '%s'", kw);
            if (tr_int(&r, 0, INT_MAX, what, &v, err) != 0)
                goto done;
            snprintf(what, sizeof what, "more values of the '%s' section", kw);
            for (long long i = 0; i < (long long)v * width; i++) {
                const char *t;
                if (tr_need(&r, &t, what, err) != 0)
                    goto done;
            }
        }
    }
    if (nkw == 0) {
        ed_errf(err, "%s:%d: empty file", path, tr_eof_line(&r));
        goto done;
    }
    if (nv < 0) {
        ed_errf(err, "%s:%d: no 'Vertices' section", path, tr_eof_line(&r));
        goto done;
    }
    if (nt < 0) {
        ed_errf(err, "%s:%d: no 'Tetrahedra' section", path, tr_eof_line(&r));
        goto done;
    }
    if (nv == 0 || nt == 0) {
        ed_errf(err, "%s:%d: mesh has %ld vertices and %ld tetrahedra", path, tr_eof_line(&r), nv,
                nt);
        goto done;
    }
    m->nv = (int)nv;
    m->nt = (int)nt;
    m->X = X;
    m->tet = tet;
    m->index_base = 1;
    X = NULL;
    tet = NULL;
    rc = 0;
done:
    free(X);
    free(tet);
    free(r.buf);
    fclose(r.f);
    return rc;
}
