#include "dataset.h"

#include <ctype.h>
#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "atomic_file.h"
#include "mesh_io.h"

/* ---- line reader with line numbers ------------------------------------ */

typedef struct {
    FILE *f;
    const char *path;
    int line;
    char buf[4096];
} line_reader;

/* Next non-blank, non-comment line (comment after '#' stripped), or NULL. */
static char *next_line(line_reader *lr)
{
    while (fgets(lr->buf, sizeof lr->buf, lr->f)) {
        lr->line++;
        char *h = strchr(lr->buf, '#');
        if (h)
            *h = 0;
        char *s = lr->buf;
        while (isspace((unsigned char)*s))
            s++;
        if (*s)
            return s;
    }
    return NULL;
}

static int parse_doubles(line_reader *lr, char *s, double *v, int n, ed_err *err)
{
    for (int i = 0; i < n; i++) {
        char *end;
        errno = 0;
        v[i] = strtod(s, &end);
        if (end == s)
            return ed_errf(err, "%s:%d: expected %d numbers", lr->path, lr->line, n);
        if (!isfinite(v[i]))
            return ed_errf(err, "%s:%d: value is not finite", lr->path, lr->line);
        s = end;
    }
    while (isspace((unsigned char)*s))
        s++;
    size_t tok = strcspn(s, " \t\r\n");
    if (tok) /* the stray token alone, so that the message stays one line */
        return ed_errf(err, "%s:%d: unexpected text '%.*s'", lr->path, lr->line,
                       (int)(tok < 20 ? tok : 20), s);
    return 0;
}

static int parse_vertex(line_reader *lr, char **s, const ed_mesh *m, int *v, ed_err *err)
{
    char *end;
    long idx = strtol(*s, &end, 10);
    if (end == *s || !isspace((unsigned char)*end))
        return ed_errf(err, "%s:%d: expected a vertex index", lr->path, lr->line);
    idx -= m->index_base;
    if (idx < 0 || idx >= m->nv)
        return ed_errf(err, "%s:%d: vertex index %ld out of range [%d, %d]", lr->path, lr->line,
                       idx + m->index_base, m->index_base, m->nv - 1 + m->index_base);
    *v = (int)idx;
    *s = end;
    return 0;
}

static int section_header(line_reader *lr, const char *name, int *count, ed_err *err)
{
    char *s = next_line(lr);
    if (!s)
        return ed_errf(err, "%s:%d: missing section '%s'", lr->path, lr->line, name);
    size_t nl = strlen(name);
    char *end;
    if (strncmp(s, name, nl) != 0 || !isspace((unsigned char)s[nl]))
        return ed_errf(err, "%s:%d: expected '%s COUNT'", lr->path, lr->line, name);
    long c = strtol(s + nl, &end, 10);
    while (isspace((unsigned char)*end))
        end++;
    if (end == s + nl || *end || c < 0 || c > 100000000)
        return ed_errf(err, "%s:%d: bad count in '%s' header", lr->path, lr->line, name);
    *count = (int)c;
    return 0;
}

void ed_sample_free(ed_sample *s)
{
    free(s->force_v);
    free(s->force);
    free(s->spring_v);
    free(s->anchor);
    free(s->stiffness);
    free(s->marker_v);
    free(s->marker);
    memset(s, 0, sizeof *s);
}

static void *dup_array(const void *src, size_t bytes, int *fail)
{
    if (!bytes)
        return NULL;
    void *d = malloc(bytes);
    if (!d)
        *fail = 1;
    else
        memcpy(d, src, bytes);
    return d;
}

int ed_sample_copy(ed_sample *dst, const ed_sample *src)
{
    int fail = 0;
    *dst = *src;
    dst->force_v = dup_array(src->force_v, sizeof(int) * (size_t)src->nforce, &fail);
    dst->force = dup_array(src->force, sizeof(double) * 3 * (size_t)src->nforce, &fail);
    dst->spring_v = dup_array(src->spring_v, sizeof(int) * (size_t)src->nspring, &fail);
    dst->anchor = dup_array(src->anchor, sizeof(double) * 3 * (size_t)src->nspring, &fail);
    dst->stiffness = dup_array(src->stiffness, sizeof(double) * (size_t)src->nspring, &fail);
    dst->marker_v = dup_array(src->marker_v, sizeof(int) * (size_t)src->nmarker, &fail);
    dst->marker = dup_array(src->marker, sizeof(double) * 3 * (size_t)src->nmarker, &fail);
    if (fail) {
        ed_sample_free(dst);
        return -1;
    }
    return 0;
}

/* Line q (0-based) of a section of count lines: NULL with err when the file
 * ends, or when the next section's header comes, before count lines. */
static char *section_line(line_reader *lr, const char *section, int q, int count, ed_err *err)
{
    char *l = next_line(lr);
    if (!l) {
        ed_errf(err, "%s:%d: truncated: %d of %d %s", lr->path, lr->line, q, count, section);
        return NULL;
    }
    static const char *const headers[] = {"forces", "springs", "markers"};
    for (size_t h = 0; h < sizeof headers / sizeof *headers; h++) {
        size_t n = strlen(headers[h]);
        if (strncmp(l, headers[h], n) == 0 && (isspace((unsigned char)l[n]) || !l[n])) {
            ed_errf(err, "%s:%d: '%s' section ends after %d lines, its header says %d", lr->path,
                    lr->line, section, q, count);
            return NULL;
        }
    }
    return l;
}

int ed_sample_read(const char *path, const ed_mesh *m, ed_sample *s, ed_err *err)
{
    memset(s, 0, sizeof *s);
    line_reader lr = {.f = ed_fopen_read(path, err), .path = path};
    if (!lr.f)
        return -1;
    int rc = -1;
    double v[4];
    if (section_header(&lr, "forces", &s->nforce, err))
        goto done;
    s->force_v = ed_calloc((size_t)s->nforce, sizeof(int), err);
    s->force = ed_calloc((size_t)s->nforce * 3, sizeof(double), err);
    if (!s->force_v || !s->force)
        goto done;
    for (int q = 0; q < s->nforce; q++) {
        char *l = section_line(&lr, "forces", q, s->nforce, err);
        if (!l)
            goto done;
        if (parse_vertex(&lr, &l, m, &s->force_v[q], err) || parse_doubles(&lr, l, v, 3, err))
            goto done;
        memcpy(s->force + 3 * q, v, 3 * sizeof(double));
    }
    if (section_header(&lr, "springs", &s->nspring, err))
        goto done;
    s->spring_v = ed_calloc((size_t)s->nspring, sizeof(int), err);
    s->anchor = ed_calloc((size_t)s->nspring * 3, sizeof(double), err);
    s->stiffness = ed_calloc((size_t)s->nspring, sizeof(double), err);
    if (!s->spring_v || !s->anchor || !s->stiffness)
        goto done;
    for (int q = 0; q < s->nspring; q++) {
        char *l = section_line(&lr, "springs", q, s->nspring, err);
        if (!l)
            goto done;
        if (parse_vertex(&lr, &l, m, &s->spring_v[q], err) || parse_doubles(&lr, l, v, 4, err))
            goto done;
        if (!(v[3] >= 0)) {
            ed_errf(err, "%s:%d: negative spring stiffness", path, lr.line);
            goto done;
        }
        memcpy(s->anchor + 3 * q, v, 3 * sizeof(double));
        s->stiffness[q] = v[3];
    }
    if (section_header(&lr, "markers", &s->nmarker, err))
        goto done;
    s->marker_v = ed_calloc((size_t)s->nmarker, sizeof(int), err);
    s->marker = ed_calloc((size_t)s->nmarker * 3, sizeof(double), err);
    if (!s->marker_v || !s->marker)
        goto done;
    for (int q = 0; q < s->nmarker; q++) {
        char *l = section_line(&lr, "markers", q, s->nmarker, err);
        if (!l)
            goto done;
        if (parse_vertex(&lr, &l, m, &s->marker_v[q], err) || parse_doubles(&lr, l, v, 3, err))
            goto done;
        memcpy(s->marker + 3 * q, v, 3 * sizeof(double));
    }
    if (next_line(&lr)) {
        ed_errf(err, "%s:%d: unexpected text after the markers section", path, lr.line);
        goto done;
    }
    if (s->nmarker == 0) {
        ed_errf(err, "%s:%d: the sample has no markers", path, lr.line);
        goto done;
    }
    rc = 0;
done:
    fclose(lr.f);
    if (rc)
        ed_sample_free(s);
    return rc;
}

int ed_sample_write(const char *path, const ed_sample *s, ed_err *err)
{
    ed_atomic_file af;
    if (ed_atomic_open(&af, path, err))
        return -1;
    FILE *f = af.f;
    fprintf(f, "# edbench sample: vertex indices as in mesh.node\n");
    fprintf(f, "forces %d\n", s->nforce);
    for (int q = 0; q < s->nforce; q++)
        fprintf(f, "%d %.17g %.17g %.17g\n", s->force_v[q] + s->index_base, s->force[3 * q],
                s->force[3 * q + 1], s->force[3 * q + 2]);
    fprintf(f, "springs %d\n", s->nspring);
    for (int q = 0; q < s->nspring; q++)
        fprintf(f, "%d %.17g %.17g %.17g %.17g\n", s->spring_v[q] + s->index_base, s->anchor[3 * q],
                s->anchor[3 * q + 1], s->anchor[3 * q + 2], s->stiffness[q]);
    fprintf(f, "markers %d\n", s->nmarker);
    for (int q = 0; q < s->nmarker; q++)
        fprintf(f, "%d %.17g %.17g %.17g\n", s->marker_v[q] + s->index_base, s->marker[3 * q],
                s->marker[3 * q + 1], s->marker[3 * q + 2]);
    return ed_atomic_commit(&af, err);
}

/* ---- k files ------------------------------------------------------------ */

/* The values of a k file: into k (nt of them exactly) when nt >= 0, else
 * into a growing array returned in *kall with their count in *nread. */
static int read_k_values(const char *path, int nt, double *k, double **kall, int *nread,
                         ed_err *err)
{
    line_reader lr = {.f = ed_fopen_read(path, err), .path = path};
    if (!lr.f)
        return -1;
    int n = 0, cap = 0, rc = 0;
    char *l;
    while ((l = next_line(&lr))) {
        double v;
        if (nt >= 0 && n >= nt) {
            rc = ed_errf(err, "%s:%d: more than %d values (one per tet expected)", path, lr.line,
                         nt);
            break;
        }
        if (parse_doubles(&lr, l, &v, 1, err)) {
            rc = -1;
            break;
        }
        if (!(v > 0)) { /* a modulus; fits keep k >= 0.01 k_min */
            rc = ed_errf(err, "%s:%d: k must be positive, got %g", path, lr.line, v);
            break;
        }
        if (nt < 0 && n == cap) {
            cap = cap ? 2 * cap : 1024;
            double *g = realloc(k, sizeof(double) * (size_t)cap);
            if (!g) {
                rc = ed_errf(err, "%s: out of memory", path);
                break;
            }
            k = g;
        }
        k[n++] = v;
    }
    if (!rc && nt >= 0 && n != nt)
        rc = ed_errf(err, "%s:%d: %d values, expected one per tet (%d)", path, lr.line, n, nt);
    if (!rc && nt < 0 && n == 0)
        rc = ed_errf(err, "%s: no values", path);
    fclose(lr.f);
    if (nt < 0) {
        if (rc) {
            free(k);
            k = NULL;
        }
        *kall = k;
        *nread = n;
    }
    return rc;
}

int ed_read_k(const char *path, int nt, double *k, ed_err *err)
{
    return read_k_values(path, nt, k, NULL, NULL, err);
}

double *ed_read_k_any(const char *path, int *n, ed_err *err)
{
    double *k = NULL;
    return read_k_values(path, -1, NULL, &k, n, err) ? NULL : k;
}

int ed_write_k(const char *path, int nt, const double *k, ed_err *err)
{
    ed_atomic_file af;
    if (ed_atomic_open(&af, path, err))
        return -1;
    fprintf(af.f, "# one parameter per tet, in mesh.ele order\n");
    for (int t = 0; t < nt; t++)
        fprintf(af.f, "%.17g\n", k[t]);
    return ed_atomic_commit(&af, err);
}

/* ---- problem.json ------------------------------------------------------- */

static int json_num(json_t *o, const char *key, double *v, int required, const char *path,
                    ed_err *err)
{
    json_t *j = json_object_get(o, key);
    if (!j) {
        if (required)
            return ed_errf(err, "%s:1: missing key '%s'", path, key);
        return 0;
    }
    if (!json_is_number(j))
        return ed_errf(err, "%s:1: '%s' must be a number", path, key);
    *v = json_number_value(j);
    if (!isfinite(*v))
        return ed_errf(err, "%s:1: '%s' is not finite", path, key);
    return 0;
}

/* an optional number that must be >= 0 */
static int json_nonneg(json_t *o, const char *key, double *v, const char *path, ed_err *err)
{
    if (json_num(o, key, v, 0, path, err))
        return -1;
    if (json_object_get(o, key) && !(*v >= 0))
        return ed_errf(err, "%s:1: '%s' must be >= 0, got %g", path, key, *v);
    return 0;
}

void ed_dataset_free(ed_dataset *ds)
{
    ed_mesh_free(&ds->mesh);
    if (ds->samples)
        for (int j = 0; j < ds->nsamples; j++)
            ed_sample_free(&ds->samples[j]);
    free(ds->samples);
    free(ds->k0);
    memset(ds, 0, sizeof *ds);
}

/* The error for tet t, ratio times the median volume: it names the
 * vertex farthest from the other three, the likely misplaced one. */
static int misplaced_vertex(const ed_mesh *m, int t, double ratio, const char *node_path,
                            ed_err *err)
{
    const int *tv = m->tet + 4 * t;
    int worst = tv[0];
    double dmax = -1;
    for (int a = 0; a < 4; a++) {
        double c[3] = {0, 0, 0}, d = 0;
        for (int b = 0; b < 4; b++)
            for (int i = 0; b != a && i < 3; i++)
                c[i] += m->X[3 * tv[b] + i] / 3;
        for (int i = 0; i < 3; i++) /* max norm: a square would overflow at 1e200 */
            d = fmax(d, fabs(m->X[3 * tv[a] + i] - c[i]));
        if (d > dmax) {
            dmax = d;
            worst = tv[a];
        }
    }
    long vi = worst + m->index_base;
    return ed_errf(err, "%s:%d: vertex %ld makes tet %ld %.3g times the median volume (misplaced?)",
                   node_path, ed_tetgen_line_of(node_path, vi), vi, (long)t + m->index_base,
                   fabs(ratio));
}

/* A mesh whose tets are all negatively oriented follows the other
 * convention and is flipped silently by ed_mesh_prepare; a mesh that mixes
 * orientations has inverted tets, which is an error. */
static int check_orientation(const ed_mesh *m, const char *node_path, const char *ele_path,
                             ed_err *err)
{
    double *vol = ed_calloc((size_t)m->nt, sizeof *vol, err);
    if (!vol)
        return -1;
    for (int t = 0; t < m->nt; t++)
        vol[t] = ed_tet_signed_volume(m->X, m->tet + 4 * t);
    int rc = 0;
    /* degenerate tets and vertices that no tet uses (a singular system);
     * against the median volume, which a misplaced vertex does not move */
    double vmed = ed_median_abs(vol, (size_t)m->nt);
    for (int t = 0; t < m->nt; t++) {
        if (!(fabs(vol[t]) > 1e-14 * vmed)) {
            long idx = t + m->index_base;
            rc = ed_errf(err, "%s:%d: tet %ld is degenerate (volume %.3g, median %.3g)", ele_path,
                         ed_tetgen_line_of(ele_path, idx), idx, vol[t], vmed);
            goto done;
        }
        if (fabs(vol[t]) > 1e12 * vmed) { /* no mesher grades sizes by 1e4 per length */
            rc = misplaced_vertex(m, t, vol[t] / vmed, node_path, err);
            goto done;
        }
    }
    char *used = calloc((size_t)m->nv, 1);
    if (used) {
        for (int i = 0; i < 4 * m->nt; i++)
            if (m->tet[i] >= 0 && m->tet[i] < m->nv)
                used[m->tet[i]] = 1;
        for (int v = 0; v < m->nv && !rc; v++)
            if (!used[v])
                rc = ed_errf(err,
                             "%s:%d: vertex %d is not used by any tet (the system would be "
                             "singular)",
                             node_path, ed_tetgen_line_of(node_path, v + m->index_base),
                             v + m->index_base);
        free(used);
        if (rc)
            goto done;
    }
    int neg = 0, first = -1;
    for (int t = 0; t < m->nt; t++)
        if (vol[t] < 0) {
            if (first < 0)
                first = t;
            neg++;
        }
    if (neg > 0 && neg < m->nt) {
        int bad = first;
        if (neg > m->nt / 2) /* the minority orientation is the inverted one */
            for (int t = 0; t < m->nt; t++)
                if (vol[t] > 0) {
                    bad = t;
                    break;
                }
        long idx = bad + m->index_base;
        rc = ed_errf(err, "%s:%d: tet %ld is inverted (%d of %d tets have the other orientation)",
                     ele_path, ed_tetgen_line_of(ele_path, idx), idx,
                     neg > m->nt / 2 ? m->nt - neg : neg, m->nt);
    }
done:
    free(vol);
    return rc;
}

static int load_problem_json(const char *path, ed_dataset *ds, json_t **out, ed_err *err)
{
    json_error_t je;
    FILE *f = ed_fopen_read(path, err);
    if (!f)
        return -1;
    json_t *root = json_loadf(f, 0, &je);
    fclose(f);
    if (!root)
        return ed_errf(err, "%s:%d: %s", path, je.line > 0 ? je.line : 1, je.text);
    *out = root;
    if (!json_is_object(root))
        return ed_errf(err, "%s:1: top level must be an object", path);
    const char *model = json_string_value(json_object_get(root, "model"));
    const char *param = json_string_value(json_object_get(root, "parameter"));
    const char *name = json_string_value(json_object_get(root, "name"));
    snprintf(ds->name, sizeof ds->name, "%s", name ? name : "dataset");
    if (!model || (strcmp(model, "neo-hookean") && strcmp(model, "mooney-rivlin")))
        return ed_errf(err, "%s:1: 'model' must be \"neo-hookean\" or \"mooney-rivlin\"", path);
    if (!param || (strcmp(param, "shear") && strcmp(param, "bulk")))
        return ed_errf(err, "%s:1: 'parameter' must be \"shear\" or \"bulk\"", path);
    ds->mat.model = strcmp(model, "mooney-rivlin") == 0 ? ED_MOONEY_RIVLIN : ED_NEOHOOKEAN;
    ds->mat.param = strcmp(param, "bulk") == 0 ? ED_PARAM_BULK : ED_PARAM_SHEAR;
    json_t *cst = json_object_get(root, "constants");
    if (cst && !json_is_object(cst))
        return ed_errf(err, "%s:1: 'constants' must be an object", path);
    if (cst && (json_nonneg(cst, "mu", &ds->mat.mu, path, err) ||
                json_nonneg(cst, "lambda", &ds->mat.lambda, path, err) ||
                json_nonneg(cst, "lambda_per_mu", &ds->mat.lambda_per_mu, path, err) ||
                json_nonneg(cst, "mu2", &ds->mat.mu2, path, err)))
        return -1;
    if (ds->mat.param == ED_PARAM_BULK && !(ds->mat.mu > 0))
        return ed_errf(err, "%s:1: a bulk-modulus problem needs constants.mu > 0", path);
    ed_material_finish(&ds->mat);
    json_t *g = json_object_get(root, "gravity");
    if (g) {
        if (!json_is_array(g) || json_array_size(g) != 3)
            return ed_errf(err, "%s:1: 'gravity' must be [gx, gy, gz]", path);
        for (int i = 0; i < 3; i++) {
            json_t *e = json_array_get(g, (size_t)i);
            if (!json_is_number(e))
                return ed_errf(err, "%s:1: 'gravity' must hold numbers", path);
            ds->gravity[i] = json_number_value(e);
        }
    }
    ds->density = 0;
    if (json_nonneg(root, "density", &ds->density, path, err))
        return -1;
    json_t *kr = json_object_get(root, "k_range");
    if (!kr || !json_is_array(kr) || json_array_size(kr) != 2 ||
        !json_is_number(json_array_get(kr, 0)) || !json_is_number(json_array_get(kr, 1)))
        return ed_errf(err, "%s:1: 'k_range' must be [k_min, k_max]", path);
    ds->kmin = json_number_value(json_array_get(kr, 0));
    ds->kmax = json_number_value(json_array_get(kr, 1));
    if (!(ds->kmin > 0 && ds->kmax > ds->kmin))
        return ed_errf(err, "%s:1: 'k_range' needs 0 < k_min < k_max", path);
    json_t *reg = json_object_get(root, "regularization");
    /* a negative weight would make the objective unbounded below */
    if (reg && (json_nonneg(reg, "tau1", &ds->reg.tau1, path, err) ||
                json_nonneg(reg, "tau2", &ds->reg.tau2, path, err) ||
                json_nonneg(reg, "tau3", &ds->reg.tau3, path, err)))
        return -1;
    ds->noise = -1; /* absent */
    if (json_nonneg(root, "noise", &ds->noise, path, err))
        return -1;
    json_t *u = json_object_get(root, "units");
    const char *ul = u ? json_string_value(json_object_get(u, "length")) : NULL;
    const char *us = u ? json_string_value(json_object_get(u, "stiffness")) : NULL;
    snprintf(ds->units_length, sizeof ds->units_length, "%s", ul ? ul : "");
    snprintf(ds->units_stiffness, sizeof ds->units_stiffness, "%s", us ? us : "");
    return 0;
}

int ed_dataset_load(const char *dir, ed_dataset *ds, ed_err *err)
{
    memset(ds, 0, sizeof *ds);
    if (!dir[0]) /* "" would read /problem.json */
        return ed_errf(err, "the dataset folder name is empty");
    snprintf(ds->dir, sizeof ds->dir, "%s", dir);
    char path[4200], p2[4200];
    json_t *root = NULL;
    snprintf(path, sizeof path, "%s/problem.json", dir);
    if (load_problem_json(path, ds, &root, err))
        goto fail;
    snprintf(path, sizeof path, "%s/mesh.node", dir);
    snprintf(p2, sizeof p2, "%s/mesh.ele", dir);
    if (ed_read_tetgen(path, p2, &ds->mesh, err))
        goto fail;
    if (check_orientation(&ds->mesh, path, p2, err))
        goto fail;
    int nflip = 0;
    if (ed_mesh_prepare(&ds->mesh, p2, &nflip, err))
        goto fail;
    /* initial k: a number or a file name relative to the dataset */
    ds->k0 = ed_calloc((size_t)ds->mesh.nt, sizeof(double), err);
    if (!ds->k0)
        goto fail;
    json_t *ki = json_object_get(root, "k_initial");
    snprintf(path, sizeof path, "%s/problem.json", dir);
    if (json_is_number(ki)) {
        double v = json_number_value(ki);
        if (!(v >= ds->kmin && v <= ds->kmax)) {
            ed_errf(err, "%s:1: 'k_initial' must lie in k_range [%g, %g], got %g", path, ds->kmin,
                    ds->kmax, v);
            goto fail;
        }
        for (int t = 0; t < ds->mesh.nt; t++)
            ds->k0[t] = v;
    } else if (json_is_string(ki)) {
        snprintf(p2, sizeof p2, "%s/%s", dir, json_string_value(ki));
        if (ed_read_k(p2, ds->mesh.nt, ds->k0, err))
            goto fail;
    } else {
        ed_errf(err, "%s:1: 'k_initial' must be a number or a file name", path);
        goto fail;
    }
    json_t *ns = json_object_get(root, "samples");
    if (!json_is_integer(ns) || json_integer_value(ns) < 1 || json_integer_value(ns) > 100000) {
        ed_errf(err, "%s:1: 'samples' must be a positive integer (the count of samples/NNN.txt)",
                path);
        goto fail;
    }
    ds->nsamples = (int)json_integer_value(ns);
    ds->samples = ed_calloc((size_t)ds->nsamples, sizeof(ed_sample), err);
    if (!ds->samples)
        goto fail;
    for (int j = 0; j < ds->nsamples; j++) {
        snprintf(p2, sizeof p2, "%s/samples/%03d.txt", dir, j);
        if (ed_sample_read(p2, &ds->mesh, &ds->samples[j], err))
            goto fail;
        ds->samples[j].index_base = ds->mesh.index_base;
    }
    json_decref(root);
    return 0;
fail:
    json_decref(root);
    ed_dataset_free(ds);
    return -1;
}

static int ensure_dir(const char *d, ed_err *err)
{
    if (mkdir(d, 0755) != 0 && errno != EEXIST)
        return ed_errf(err, "%s: cannot create directory: %s", d, strerror(errno));
    return 0;
}

int ed_dataset_write(const char *dir, const ed_dataset *ds, ed_err *err)
{
    char path[4200], p2[4200];
    if (ensure_dir(dir, err))
        return -1;
    snprintf(path, sizeof path, "%s/samples", dir);
    if (ensure_dir(path, err))
        return -1;
    snprintf(path, sizeof path, "%s/mesh.node", dir);
    snprintf(p2, sizeof p2, "%s/mesh.ele", dir);
    if (ed_write_tetgen(path, p2, &ds->mesh, err))
        return -1;
    for (int j = 0; j < ds->nsamples; j++) {
        ed_sample s = ds->samples[j];
        s.index_base = 1; /* ed_write_tetgen numbers from 1 */
        snprintf(path, sizeof path, "%s/samples/%03d.txt", dir, j);
        if (ed_sample_write(path, &s, err))
            return -1;
    }
    /* k0: a number when homogeneous, else k0.txt */
    int homog = 1;
    for (int t = 1; t < ds->mesh.nt; t++)
        if (ds->k0[t] != ds->k0[0])
            homog = 0;
    json_t *root = json_object();
    json_object_set_new(root, "format", json_string("edbench-dataset-1"));
    json_object_set_new(root, "name", json_string(ds->name));
    json_object_set_new(root, "model", json_string(ed_model_name(ds->mat.model)));
    json_object_set_new(root, "parameter", json_string(ed_param_name(ds->mat.param)));
    json_t *c = json_object();
    json_object_set_new(c, "mu", json_real(ds->mat.mu));
    json_object_set_new(c, "lambda", json_real(ds->mat.lambda));
    json_object_set_new(c, "lambda_per_mu", json_real(ds->mat.lambda_per_mu));
    json_object_set_new(c, "mu2", json_real(ds->mat.mu2));
    json_object_set_new(root, "constants", c);
    json_object_set_new(root, "gravity",
                        json_pack("[fff]", ds->gravity[0], ds->gravity[1], ds->gravity[2]));
    json_object_set_new(root, "density", json_real(ds->density));
    json_object_set_new(root, "k_range", json_pack("[ff]", ds->kmin, ds->kmax));
    if (homog) {
        json_object_set_new(root, "k_initial", json_real(ds->k0[0]));
    } else {
        snprintf(path, sizeof path, "%s/k0.txt", dir);
        if (ed_write_k(path, ds->mesh.nt, ds->k0, err)) {
            json_decref(root);
            return -1;
        }
        json_object_set_new(root, "k_initial", json_string("k0.txt"));
    }
    json_object_set_new(
        root, "regularization",
        json_pack("{sfsfsf}", "tau1", ds->reg.tau1, "tau2", ds->reg.tau2, "tau3", ds->reg.tau3));
    if (ds->noise >= 0)
        json_object_set_new(root, "noise", json_real(ds->noise));
    json_object_set_new(
        root, "units",
        json_pack("{ssss}", "length", ds->units_length, "stiffness", ds->units_stiffness));
    json_object_set_new(root, "samples", json_integer(ds->nsamples));
    snprintf(path, sizeof path, "%s/problem.json", dir);
    ed_atomic_file af;
    int rc = ed_atomic_open(&af, path, err);
    if (!rc) {
        char *txt = json_dumps(root, JSON_INDENT(2) | JSON_REAL_PRECISION(17));
        fputs(txt, af.f);
        fputc('\n', af.f);
        free(txt);
        rc = ed_atomic_commit(&af, err);
    }
    json_decref(root);
    return rc;
}

int ed_dataset_read_truth(const ed_dataset *ds, double *k_true, ed_err *err)
{
    char path[4200];
    snprintf(path, sizeof path, "%s/truth/k.txt", ds->dir);
    FILE *f = fopen(path, "r");
    if (!f)
        return 1;
    fclose(f);
    return ed_read_k(path, ds->mesh.nt, k_true, err) ? -1 : 0;
}

int ed_dataset_keep_samples(ed_dataset *ds, int rank, int size)
{
    int kept = 0;
    for (int j = 0; j < ds->nsamples; j++) {
        if (j % size == rank)
            ds->samples[kept++] = ds->samples[j];
        else
            ed_sample_free(&ds->samples[j]);
    }
    ds->nsamples = kept;
    return kept;
}
