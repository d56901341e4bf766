#include "gen_util.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#ifndef EDBENCH_CGAL_DATA
#define EDBENCH_CGAL_DATA "/usr/share/doc/libcgal-dev/data.tar.gz"
#endif

extern char **environ;
char *mkdtemp(char *templ); /* POSIX 2008; not declared by every libc under _POSIX_C_SOURCE */

/* ---- cache -------------------------------------------------------------- */

static int mkdir_p(const char *dir, ed_err *err)
{
    char tmp[4096];
    size_t n = strlen(dir);
    if (n == 0 || n >= sizeof tmp)
        return ed_errf(err, "%s: bad cache folder name", dir);
    memcpy(tmp, dir, n + 1);
    for (size_t i = 1; i <= n; i++) {
        if (tmp[i] == '/' || tmp[i] == '\0') {
            char c = tmp[i];
            tmp[i] = '\0';
            if (mkdir(tmp, 0777) != 0 && errno != EEXIST)
                return ed_errf(err, "%s: cannot create folder: %s", tmp, strerror(errno));
            tmp[i] = c;
        }
    }
    struct stat st;
    if (stat(dir, &st) != 0 || !S_ISDIR(st.st_mode))
        return ed_errf(err, "%s: not a folder", dir);
    return 0;
}

int ed_gen_cache_open(const char *dir, ed_gen_cache *c, ed_err *err)
{
    memset(c, 0, sizeof *c);
    if (dir && *dir) {
        if (strlen(dir) >= sizeof c->dir - 256)
            return ed_errf(err, "%s: cache folder name too long", dir);
        if (mkdir_p(dir, err) != 0)
            return -1;
        snprintf(c->dir, sizeof c->dir, "%s", dir);
        return 0;
    }
    const char *t = getenv("TMPDIR");
    if (!t || !*t || strlen(t) > 1024)
        t = "/tmp";
    snprintf(c->dir, sizeof c->dir, "%s/edbench-cache-XXXXXX", t);
    if (!mkdtemp(c->dir))
        return ed_errf(err, "%s: cannot create a temporary cache folder: %s", c->dir,
                       strerror(errno));
    c->temp = 1;
    return 0;
}

/* Removes the plain files in dir (not recursive) and dir itself. */
static void remove_flat(const char *dir)
{
    DIR *d = opendir(dir);
    if (d) {
        struct dirent *e;
        char p[4400];
        while ((e = readdir(d))) {
            if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
                continue;
            snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
            if (unlink(p) != 0)
                rmdir(p);
        }
        closedir(d);
    }
    rmdir(dir);
}

void ed_gen_cache_close(ed_gen_cache *c)
{
    if (c->temp && c->dir[0])
        remove_flat(c->dir);
    memset(c, 0, sizeof *c);
}

const char *ed_gen_archive(void)
{
    const char *a = getenv("EDBENCH_CGAL_DATA");
    return a && *a ? a : EDBENCH_CGAL_DATA;
}

int ed_gen_file_exists(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode) && st.st_size > 0;
}

int ed_gen_extract(const ed_gen_cache *c, const char *member, char *path, size_t pathsz,
                   ed_err *err)
{
    const char *base = strrchr(member, '/');
    base = base ? base + 1 : member;
    if ((size_t)snprintf(path, pathsz, "%s/%s", c->dir, base) >= pathsz)
        return ed_errf(err, "%s/%s: path too long", c->dir, base);
    if (ed_gen_file_exists(path))
        return 0;
    const char *archive = ed_gen_archive();
    if (!ed_gen_file_exists(archive))
        return ed_errf(err,
                       "%s: mesh archive not found (install libcgal-demo, or set "
                       "EDBENCH_CGAL_DATA)",
                       archive);

    char tmpdir[4200];
    snprintf(tmpdir, sizeof tmpdir, "%s/.extract-XXXXXX", c->dir);
    if (!mkdtemp(tmpdir))
        return ed_errf(err, "%s: cannot create a temporary folder: %s", tmpdir, strerror(errno));
    char logp[4300], outp[4400];
    snprintf(logp, sizeof logp, "%s/tar.log", tmpdir);
    snprintf(outp, sizeof outp, "%s/%s", tmpdir, member);

    int rc = -1;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 2, logp, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    char *argv[] = {"tar", "-xzf", (char *)archive, "-C", tmpdir, (char *)member, NULL};
    pid_t pid;
    int e = posix_spawnp(&pid, "tar", &fa, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    if (e != 0) {
        ed_errf(err, "%s: cannot run tar to extract %s: %s", archive, member, strerror(e));
        goto done;
    }
    int status;
    while (waitpid(pid, &status, 0) < 0) {
        if (errno != EINTR) {
            ed_errf(err, "%s: waiting for tar: %s", archive, strerror(errno));
            goto done;
        }
    }
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0 || !ed_gen_file_exists(outp)) {
        char line[512] = "";
        FILE *lf = fopen(logp, "r");
        if (lf) {
            if (!fgets(line, sizeof line, lf))
                line[0] = '\0';
            fclose(lf);
        }
        line[strcspn(line, "\n")] = '\0';
        ed_errf(err, "%s: extracting %s failed%s%s", archive, member, line[0] ? ": " : "", line);
        goto done;
    }
    if (rename(outp, path) != 0) {
        ed_errf(err, "%s: cannot move the extracted file into place: %s", path, strerror(errno));
        goto done;
    }
    rc = 0;
done:
    /* Clean the private folder: the log, and whatever tar left. */
    unlink(logp);
    if (rc != 0)
        unlink(outp);
    {
        /* The member's parent folders inside tmpdir, deepest first. */
        char p[4400];
        snprintf(p, sizeof p, "%s/%s", tmpdir, member);
        for (char *s = strrchr(p, '/'); s && s > p + strlen(tmpdir); s = strrchr(p, '/')) {
            *s = '\0';
            rmdir(p);
        }
    }
    rmdir(tmpdir);
    return rc;
}

/* ---- meshes ------------------------------------------------------------- */

int ed_gen_lattice(const int n[3], const double origin[3], const double h[3],
                   const unsigned char *mask, ed_mesh *m, int **tet_cell, ed_err *err)
{
    memset(m, 0, sizeof *m);
    if (tet_cell)
        *tet_cell = NULL;
    size_t n0 = (size_t)n[0], n1 = (size_t)n[1], n2 = (size_t)n[2];
    size_t ncell = n0 * n1 * n2;
    size_t v0 = n0 + 1, v1 = n1 + 1, v2 = n2 + 1, nvg = v0 * v1 * v2;
    size_t nc = 0;
    for (size_t c = 0; c < ncell; c++)
        nc += !mask || mask[c];
    if (nc == 0)
        return ed_errf(err, "lattice: no cells selected");
    if (nc * 6 > (size_t)0x7fffffff || nvg > (size_t)0x7fffffff)
        return ed_errf(err, "lattice: too many cells (%zu)", nc);
    int *vid = malloc(sizeof *vid * nvg);
    if (!vid)
        return ed_errf(err, "lattice: out of memory");
    for (size_t i = 0; i < nvg; i++)
        vid[i] = -1;
    for (size_t k = 0; k < n2; k++)
        for (size_t j = 0; j < n1; j++)
            for (size_t i = 0; i < n0; i++) {
                if (mask && !mask[i + n0 * (j + n1 * k)])
                    continue;
                for (int b = 0; b < 8; b++)
                    vid[(i + (b & 1)) + v0 * ((j + (b >> 1 & 1)) + v1 * (k + (b >> 2 & 1)))] = 0;
            }
    int nv = 0;
    for (size_t i = 0; i < nvg; i++)
        if (vid[i] == 0)
            vid[i] = nv++;
    m->X = malloc(sizeof *m->X * 3 * (size_t)nv);
    m->tet = malloc(sizeof *m->tet * 4 * 6 * nc);
    int *tc = tet_cell ? malloc(sizeof *tc * 6 * nc) : NULL;
    if (!m->X || !m->tet || (tet_cell && !tc)) {
        free(vid);
        free(tc);
        ed_mesh_free(m);
        return ed_errf(err, "lattice: out of memory for %zu cells", nc);
    }
    for (size_t k = 0; k < v2; k++)
        for (size_t j = 0; j < v1; j++)
            for (size_t i = 0; i < v0; i++) {
                int id = vid[i + v0 * (j + v1 * k)];
                if (id < 0)
                    continue;
                m->X[3 * (size_t)id] = origin[0] + h[0] * (double)i;
                m->X[3 * (size_t)id + 1] = origin[1] + h[1] * (double)j;
                m->X[3 * (size_t)id + 2] = origin[2] + h[2] * (double)k;
            }
    /* The six axis orders; odd ones get their last two corners swapped so
     * every tet has positive volume. */
    static const int perm[6][3] = {{0, 1, 2}, {1, 2, 0}, {2, 0, 1},
                                   {0, 2, 1}, {2, 1, 0}, {1, 0, 2}};
    size_t t = 0;
    for (size_t k = 0; k < n2; k++)
        for (size_t j = 0; j < n1; j++)
            for (size_t i = 0; i < n0; i++) {
                size_t c = i + n0 * (j + n1 * k);
                if (mask && !mask[c])
                    continue;
                int corner[8];
                for (int b = 0; b < 8; b++)
                    corner[b] =
                        vid[(i + (b & 1)) + v0 * ((j + (b >> 1 & 1)) + v1 * (k + (b >> 2 & 1)))];
                for (int p = 0; p < 6; p++) {
                    int b1 = 1 << perm[p][0], b2 = b1 | 1 << perm[p][1];
                    int *tv = m->tet + 4 * t;
                    tv[0] = corner[0];
                    tv[1] = corner[b1];
                    if (p < 3) {
                        tv[2] = corner[b2];
                        tv[3] = corner[7];
                    } else {
                        tv[2] = corner[7];
                        tv[3] = corner[b2];
                    }
                    if (tc)
                        tc[t] = (int)c;
                    t++;
                }
            }
    free(vid);
    m->nv = nv;
    m->nt = (int)t;
    if (tet_cell)
        *tet_cell = tc;
    return 0;
}

double ed_gen_mean_edge(const ed_mesh *m)
{
    static const int e[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
    double sum = 0;
    for (size_t t = 0; t < (size_t)m->nt; t++)
        for (int k = 0; k < 6; k++) {
            const double *a = m->X + 3 * (size_t)m->tet[4 * t + e[k][0]];
            const double *b = m->X + 3 * (size_t)m->tet[4 * t + e[k][1]];
            double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
            sum += sqrt(dx * dx + dy * dy + dz * dz);
        }
    return m->nt > 0 ? sum / (6.0 * m->nt) : 0;
}

void ed_gen_bounds(const ed_mesh *m, double lo[3], double hi[3])
{
    for (int c = 0; c < 3; c++) {
        lo[c] = INFINITY;
        hi[c] = -INFINITY;
    }
    for (size_t i = 0; i < (size_t)m->nv; i++)
        for (int c = 0; c < 3; c++) {
            double x = m->X[3 * i + c];
            if (x < lo[c])
                lo[c] = x;
            if (x > hi[c])
                hi[c] = x;
        }
}

int ed_gen_vertex_normals(const ed_mesh *m, double **nrm, ed_err *err)
{
    double *n = ed_calloc(3 * (size_t)m->nv, sizeof *n, err);
    if (!n)
        return -1;
    for (size_t f = 0; f < (size_t)m->nsurf_tri; f++) {
        const int *tv = m->surf_tri + 3 * f;
        const double *a = m->X + 3 * (size_t)tv[0], *b = m->X + 3 * (size_t)tv[1],
                     *c = m->X + 3 * (size_t)tv[2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double cr[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                        u[0] * w[1] - u[1] * w[0]}; /* 2 * area * normal */
        for (int k = 0; k < 3; k++)
            for (int d = 0; d < 3; d++)
                n[3 * (size_t)tv[k] + d] += cr[d];
    }
    for (size_t i = 0; i < (size_t)m->nv; i++) {
        double *p = n + 3 * i;
        double l = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        if (l > 0)
            for (int d = 0; d < 3; d++)
                p[d] /= l;
    }
    *nrm = n;
    return 0;
}

static int cmp_int(const void *a, const void *b)
{
    int x = *(const int *)a, y = *(const int *)b;
    return (x > y) - (x < y);
}

int ed_gen_markers(const ed_mesh *m, int want, ed_rng *rng, int **mv, int *n, ed_err *err)
{
    *mv = NULL;
    *n = 0;
    int ns = m->nsurf;
    if (want > ns)
        return ed_errf(err, "--markers %d: the mesh has only %d surface vertices", want, ns);
    int *v = ed_calloc((size_t)ns, sizeof *v, err);
    if (!v)
        return -1;
    memcpy(v, m->surf, sizeof *v * (size_t)ns);
    int count = ns;
    if (want > 0 && want < ns) {
        ed_rng_shuffle_int(rng, v, ns);
        count = want;
        qsort(v, (size_t)count, sizeof *v, cmp_int);
    }
    *mv = v;
    *n = count;
    return 0;
}

static double dist2(const double *a, const double *b)
{
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    return dx * dx + dy * dy + dz * dz;
}

void ed_gen_pick_spread(const ed_mesh *m, const int *cand, int ncand, int n, int tries, ed_rng *rng,
                        int *out)
{
    for (int i = 0; i < n; i++) {
        int best = -1;
        double bestd = -1;
        int ntry = i == 0 ? 1 : tries;
        for (int t = 0; t < ntry; t++) {
            int c = cand[ed_rng_below(rng, (uint64_t)ncand)];
            double dmin = INFINITY;
            for (int j = 0; j < i; j++) {
                double d = dist2(m->X + 3 * (size_t)c, m->X + 3 * (size_t)out[j]);
                if (d < dmin)
                    dmin = d;
            }
            if (dmin > bestd) {
                bestd = dmin;
                best = c;
            }
        }
        if (bestd == 0) { /* a repeat: take the first candidate not yet used */
            for (int k = 0; k < ncand; k++) {
                int used = 0;
                for (int j = 0; j < i && !used; j++)
                    used = out[j] == cand[k];
                if (!used) {
                    best = cand[k];
                    break;
                }
            }
        }
        out[i] = best;
    }
}

/* ---- samples ------------------------------------------------------------ */

int ed_gen_sample_markers(ed_sample *s, const int *mv, int n, ed_err *err)
{
    s->marker_v = ed_calloc((size_t)n, sizeof *s->marker_v, err);
    s->marker = ed_calloc(3 * (size_t)n, sizeof *s->marker, err);
    if (!s->marker_v || !s->marker)
        return -1;
    memcpy(s->marker_v, mv, sizeof *mv * (size_t)n);
    s->nmarker = n;
    return 0;
}

int ed_gen_sample_springs(ed_sample *s, const ed_mesh *m, const int *v, int n, double stiffness,
                          ed_err *err)
{
    s->spring_v = ed_calloc((size_t)n, sizeof *s->spring_v, err);
    s->anchor = ed_calloc(3 * (size_t)n, sizeof *s->anchor, err);
    s->stiffness = ed_calloc((size_t)n, sizeof *s->stiffness, err);
    if (!s->spring_v || !s->anchor || !s->stiffness)
        return -1;
    for (int i = 0; i < n; i++) {
        s->spring_v[i] = v[i];
        memcpy(s->anchor + 3 * (size_t)i, m->X + 3 * (size_t)v[i], 3 * sizeof(double));
        s->stiffness[i] = stiffness;
    }
    s->nspring = n;
    return 0;
}

int ed_gen_sample_contact(ed_sample *s, const ed_mesh *m, const double *nrm, int v, int npatch,
                          double total, double dir[3], double *radius, ed_err *err)
{
    if (npatch < 1)
        npatch = 1;
    int *pv = ed_calloc((size_t)npatch, sizeof *pv, err);
    double *pd = ed_calloc((size_t)npatch, sizeof *pd, err);
    if (!pv || !pd) {
        free(pv);
        free(pd);
        return -1;
    }
    const double *xv = m->X + 3 * (size_t)v, *nv = nrm + 3 * (size_t)v;
    int np = 0;
    for (int i = 0; i < m->nsurf; i++) {
        int u = m->surf[i];
        const double *nu = nrm + 3 * (size_t)u;
        if (u != v && nu[0] * nv[0] + nu[1] * nv[1] + nu[2] * nv[2] <= 0)
            continue;
        double d = dist2(m->X + 3 * (size_t)u, xv);
        if (np == npatch && d >= pd[np - 1])
            continue;
        int j = np < npatch ? np++ : np - 1;
        while (j > 0 && pd[j - 1] > d) {
            pd[j] = pd[j - 1];
            pv[j] = pv[j - 1];
            j--;
        }
        pd[j] = d;
        pv[j] = u;
    }
    double r = sqrt(pd[np - 1]);
    double sigma = r > 0 ? 0.5 * r : 1.0;
    double w[64], wsum = 0, nd[3] = {0, 0, 0};
    if (np > 64)
        np = 64;
    for (int i = 0; i < np; i++) {
        w[i] = exp(-pd[i] / (2 * sigma * sigma));
        wsum += w[i];
        for (int d = 0; d < 3; d++)
            nd[d] -= w[i] * nrm[3 * (size_t)pv[i] + d];
    }
    double l = sqrt(nd[0] * nd[0] + nd[1] * nd[1] + nd[2] * nd[2]);
    if (!(l > 0)) {
        free(pv);
        free(pd);
        return ed_errf(err, "contact at vertex %d: no surface normal", v);
    }
    for (int d = 0; d < 3; d++)
        nd[d] /= l;
    int n0 = s->nforce;
    int *fv = realloc(s->force_v, sizeof *fv * (size_t)(n0 + np));
    if (fv)
        s->force_v = fv;
    double *f = realloc(s->force, sizeof *f * 3 * (size_t)(n0 + np));
    if (f)
        s->force = f;
    if (!fv || !f) {
        free(pv);
        free(pd);
        return ed_errf(err, "out of memory for contact forces");
    }
    for (int i = 0; i < np; i++) {
        s->force_v[n0 + i] = pv[i];
        for (int d = 0; d < 3; d++)
            s->force[3 * (size_t)(n0 + i) + d] = total * w[i] / wsum * nd[d];
    }
    s->nforce = n0 + np;
    if (dir)
        memcpy(dir, nd, sizeof nd);
    if (radius)
        *radius = r;
    free(pv);
    free(pd);
    return 0;
}

void ed_gen_dataset_clear(ed_dataset *ds)
{
    if (ds->samples)
        for (int j = 0; j < ds->nsamples; j++) {
            ed_sample *s = &ds->samples[j];
            free(s->force_v);
            free(s->force);
            free(s->spring_v);
            free(s->anchor);
            free(s->stiffness);
            free(s->marker_v);
            free(s->marker);
        }
    free(ds->samples);
    free(ds->k0);
    ed_mesh_free(&ds->mesh);
    memset(ds, 0, sizeof *ds);
}

/* ---- text --------------------------------------------------------------- */

void ed_gen_printf(ed_gen_buf *b, const char *fmt, ...)
{
    if (b->oom)
        return;
    for (;;) {
        va_list ap;
        va_start(ap, fmt);
        size_t room = b->cap - b->len;
        int k = vsnprintf(b->s ? b->s + b->len : NULL, b->s ? room : 0, fmt, ap);
        va_end(ap);
        if (k < 0) {
            b->oom = 1;
            return;
        }
        if (b->s && (size_t)k < room) {
            b->len += (size_t)k;
            return;
        }
        size_t cap = b->cap ? b->cap : 256;
        while (cap < b->len + (size_t)k + 1)
            cap *= 2;
        char *ns = realloc(b->s, cap);
        if (!ns) {
            b->oom = 1;
            return;
        }
        b->s = ns;
        b->cap = cap;
    }
}

char *ed_gen_buf_take(ed_gen_buf *b, ed_err *err)
{
    if (b->oom || !b->s) {
        free(b->s);
        memset(b, 0, sizeof *b);
        ed_errf(err, "out of memory writing the generator info");
        return NULL;
    }
    char *s = b->s;
    memset(b, 0, sizeof *b);
    return s;
}
