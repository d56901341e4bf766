#include "mesh.h"

#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mesh_io.h"

/* Local vertex triples of the faces of a positively oriented tet, indexed by
 * the local vertex opposite the face, ordered so the normal points out. */
static const int face_local[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};

double ed_tet_signed_volume(const double *x, const int *tv)
{
    const double *p0 = x + 3 * (size_t)tv[0], *p1 = x + 3 * (size_t)tv[1];
    const double *p2 = x + 3 * (size_t)tv[2], *p3 = x + 3 * (size_t)tv[3];
    double a[3], b[3], c[3];
    for (int i = 0; i < 3; i++) {
        a[i] = p1[i] - p0[i];
        b[i] = p2[i] - p0[i];
        c[i] = p3[i] - p0[i];
    }
    double det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
                 a[2] * (b[0] * c[1] - b[1] * c[0]);
    return det / 6.0;
}

static void free_derived(ed_mesh *m)
{
    free(m->vol);
    free(m->Bm);
    free(m->vmass);
    free(m->pairs);
    free(m->surf);
    free(m->surf_tri);
    m->vol = m->Bm = m->vmass = NULL;
    m->pairs = m->surf = m->surf_tri = NULL;
    m->npairs = m->nsurf = m->nsurf_tri = 0;
}

void ed_mesh_free(ed_mesh *m)
{
    if (!m)
        return;
    free_derived(m);
    free(m->X);
    free(m->tet);
    memset(m, 0, sizeof *m);
}

typedef struct {
    int v[3]; /* sorted vertex indices */
    int tet;
    int local; /* local index of the opposite vertex */
} face_key;

static int cmp_face(const void *pa, const void *pb)
{
    const face_key *a = pa, *b = pb;
    for (int i = 0; i < 3; i++)
        if (a->v[i] != b->v[i])
            return a->v[i] < b->v[i] ? -1 : 1;
    if (a->tet != b->tet)
        return a->tet < b->tet ? -1 : 1;
    return (a->local > b->local) - (a->local < b->local);
}

static int cmp_pair(const void *pa, const void *pb)
{
    const int *a = pa, *b = pb;
    if (a[0] != b[0])
        return a[0] < b[0] ? -1 : 1;
    return (a[1] > b[1]) - (a[1] < b[1]);
}

static void sort3(int *v)
{
    int t;
    if (v[0] > v[1]) {
        t = v[0], v[0] = v[1], v[1] = t;
    }
    if (v[1] > v[2]) {
        t = v[1], v[1] = v[2], v[2] = t;
    }
    if (v[0] > v[1]) {
        t = v[0], v[0] = v[1], v[1] = t;
    }
}

/* Inverse of the 3x3 matrix whose columns are a, b, c; out row-major. */
static void inverse_cols(const double *a, const double *b, const double *c, double *out)
{
    /* D = [a b c]; D^-1 rows are (b x c, c x a, a x b) / det. */
    double bc[3] = {b[1] * c[2] - b[2] * c[1], b[2] * c[0] - b[0] * c[2],
                    b[0] * c[1] - b[1] * c[0]};
    double ca[3] = {c[1] * a[2] - c[2] * a[1], c[2] * a[0] - c[0] * a[2],
                    c[0] * a[1] - c[1] * a[0]};
    double ab[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                    a[0] * b[1] - a[1] * b[0]};
    double det = a[0] * bc[0] + a[1] * bc[1] + a[2] * bc[2];
    for (int j = 0; j < 3; j++) {
        out[0 + j] = bc[j] / det;
        out[3 + j] = ca[j] / det;
        out[6 + j] = ab[j] / det;
    }
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

double ed_median_abs(const double *v, size_t n)
{
    double *a = n ? malloc(sizeof(double) * n) : NULL;
    if (!a)
        return 0;
    for (size_t i = 0; i < n; i++)
        a[i] = fabs(v[i]);
    qsort(a, n, sizeof *a, cmp_double);
    double med = a[n / 2];
    free(a);
    return med;
}

/* ":LINE" of the .ele file src that defines tet idx, or "" when src is a
 * label or another file */
static const char *line_suffix(const char *src, long idx, char *buf, size_t n)
{
    size_t l = strlen(src);
    int line = l > 4 && strcmp(src + l - 4, ".ele") == 0 ? ed_tetgen_line_of(src, idx) : 0;
    if (line > 0)
        snprintf(buf, n, ":%d", line);
    else
        buf[0] = 0;
    return buf;
}

int ed_mesh_prepare(ed_mesh *m, const char *src, int *nflipped, ed_err *err)
{
    if (!src)
        src = "mesh";
    if (nflipped)
        *nflipped = 0;
    free_derived(m);
    if (m->nv < 1 || !m->X)
        return ed_errf(err, "%s: mesh has no vertices", src);
    if (m->nt < 1 || !m->tet)
        return ed_errf(err, "%s: mesh has no tetrahedra", src);
    if (m->nv > INT_MAX / 3 || m->nt > INT_MAX / 9)
        return ed_errf(err, "%s: mesh too large (%d vertices, %d tets)", src, m->nv, m->nt);
    size_t nv = (size_t)m->nv, nt = (size_t)m->nt;

    for (size_t i = 0; i < 3 * nv; i++)
        if (!isfinite(m->X[i]))
            return ed_errf(err, "%s: vertex %zu has a non-finite coordinate", src, i / 3);
    for (size_t t = 0; t < nt; t++)
        for (int k = 0; k < 4; k++) {
            int v = m->tet[4 * t + k];
            if (v < 0 || v >= m->nv)
                return ed_errf(err, "%s: tet %zu references vertex %d (mesh has %d vertices)", src,
                               t, v, m->nv);
        }

    char where[32];
    double *vol = ed_calloc(nt, sizeof *vol, err);
    double *Bm = ed_calloc(9 * nt, sizeof *Bm, err);
    double *vmass = ed_calloc(nv, sizeof *vmass, err);
    face_key *faces = ed_calloc(4 * nt, sizeof *faces, err);
    unsigned char *bnd = ed_calloc(4 * nt, 1, err);
    unsigned char *vsurf = ed_calloc(nv, 1, err);
    int *pairs = NULL, *surf = NULL, *surf_tri = NULL;
    int rc = -1;
    if (!vol || !Bm || !vmass || !faces || !bnd || !vsurf)
        goto done;

    for (size_t t = 0; t < nt; t++)
        vol[t] = ed_tet_signed_volume(m->X, m->tet + 4 * t);
    double med = ed_median_abs(vol, nt);
    for (size_t t = 0; t < nt; t++)
        if (!(fabs(vol[t]) > 1e-14 * med)) {
            ed_errf(err, "%s%s: tet %zu is degenerate (volume %.3g, median %.3g)", src,
                    line_suffix(src, (long)t + m->index_base, where, sizeof where),
                    t + (size_t)m->index_base, vol[t], med);
            goto done;
        }

    /* Faces: sort the keys so a shared face appears as two neighbours. */
    for (size_t t = 0; t < nt; t++)
        for (int k = 0; k < 4; k++) {
            face_key *f = &faces[4 * t + k];
            for (int i = 0; i < 3; i++)
                f->v[i] = m->tet[4 * t + face_local[k][i]];
            sort3(f->v);
            f->tet = (int)t;
            f->local = k;
        }
    qsort(faces, 4 * nt, sizeof *faces, cmp_face);
    size_t npairs = 0, nbnd = 0;
    for (size_t i = 0; i < 4 * nt;) {
        size_t j = i + 1;
        while (j < 4 * nt && memcmp(faces[j].v, faces[i].v, sizeof faces[i].v) == 0)
            j++;
        /* tets and vertices as numbered in the file, with its line if src is one */
        int b = m->index_base;
        if (j - i > 2) {
            ed_errf(err, "%s%s: face (%d %d %d) is shared by %zu tets (tets %d, %d, %d)", src,
                    line_suffix(src, faces[i + 2].tet + b, where, sizeof where), faces[i].v[0] + b,
                    faces[i].v[1] + b, faces[i].v[2] + b, j - i, faces[i].tet + b,
                    faces[i + 1].tet + b, faces[i + 2].tet + b);
            goto done;
        }
        if (j - i == 2) {
            if (faces[i].tet == faces[i + 1].tet) {
                ed_errf(err, "%s%s: tet %d has a repeated face", src,
                        line_suffix(src, faces[i].tet + b, where, sizeof where), faces[i].tet + b);
                goto done;
            }
            npairs++;
        } else {
            bnd[4 * (size_t)faces[i].tet + (size_t)faces[i].local] = 1;
            nbnd++;
        }
        i = j;
    }
    pairs = ed_calloc(2 * npairs, sizeof *pairs, err);
    surf_tri = ed_calloc(3 * nbnd, sizeof *surf_tri, err);
    if (!pairs || !surf_tri)
        goto done;
    size_t ip = 0;
    for (size_t i = 0; i + 1 < 4 * nt; i++)
        if (memcmp(faces[i + 1].v, faces[i].v, sizeof faces[i].v) == 0) {
            pairs[2 * ip] = faces[i].tet; /* sorted by tet within equal keys */
            pairs[2 * ip + 1] = faces[i + 1].tet;
            ip++;
            i++;
        }
    qsort(pairs, npairs, 2 * sizeof *pairs, cmp_pair);

    /* Orientation: swap the last two vertices of negative tets (their
     * faces opposite local vertices 2 and 3 swap with them). */
    int nflip = 0;
    for (size_t t = 0; t < nt; t++)
        if (vol[t] < 0) {
            int *tv = m->tet + 4 * t;
            int tmp = tv[2];
            tv[2] = tv[3];
            tv[3] = tmp;
            unsigned char b = bnd[4 * t + 2];
            bnd[4 * t + 2] = bnd[4 * t + 3];
            bnd[4 * t + 3] = b;
            vol[t] = -vol[t];
            nflip++;
        }

    for (size_t t = 0; t < nt; t++) {
        const int *tv = m->tet + 4 * t;
        const double *p0 = m->X + 3 * (size_t)tv[0];
        double e[3][3];
        for (int k = 0; k < 3; k++)
            for (int i = 0; i < 3; i++)
                e[k][i] = m->X[3 * (size_t)tv[k + 1] + i] - p0[i];
        inverse_cols(e[0], e[1], e[2], Bm + 9 * t);
        for (int k = 0; k < 4; k++)
            vmass[tv[k]] += vol[t] / 4.0;
    }

    size_t it = 0;
    for (size_t t = 0; t < nt; t++)
        for (int k = 0; k < 4; k++)
            if (bnd[4 * t + k]) {
                for (int i = 0; i < 3; i++) {
                    int v = m->tet[4 * t + face_local[k][i]];
                    surf_tri[3 * it + i] = v;
                    vsurf[v] = 1;
                }
                it++;
            }
    size_t nsurf = 0;
    for (size_t v = 0; v < nv; v++)
        nsurf += vsurf[v];
    surf = ed_calloc(nsurf, sizeof *surf, err);
    if (!surf)
        goto done;
    nsurf = 0;
    for (size_t v = 0; v < nv; v++)
        if (vsurf[v])
            surf[nsurf++] = (int)v;

    m->vol = vol;
    m->Bm = Bm;
    m->vmass = vmass;
    m->npairs = (int)npairs;
    m->pairs = pairs;
    m->nsurf = (int)nsurf;
    m->surf = surf;
    m->nsurf_tri = (int)nbnd;
    m->surf_tri = surf_tri;
    vol = Bm = vmass = NULL;
    pairs = surf = surf_tri = NULL;
    if (nflipped)
        *nflipped = nflip;
    rc = 0;
done:
    free(vol);
    free(Bm);
    free(vmass);
    free(faces);
    free(bnd);
    free(vsurf);
    free(pairs);
    free(surf);
    free(surf_tri);
    return rc;
}

static void sub3(const double *a, const double *b, double *out)
{
    out[0] = a[0] - b[0];
    out[1] = a[1] - b[1];
    out[2] = a[2] - b[2];
}

static void cross3(const double *a, const double *b, double *out)
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

void ed_mesh_quality(const ed_mesh *m, double *min_dihedral_deg, double *max_radius_edge)
{
    const double pi = 3.14159265358979323846;
    double min_dih = INFINITY, max_re = 0;
    for (size_t t = 0; t < (size_t)(m->nt > 0 ? m->nt : 0); t++) {
        const double *p[4];
        for (int k = 0; k < 4; k++)
            p[k] = m->X + 3 * (size_t)m->tet[4 * t + k];

        /* Outward normal of the face opposite each vertex. */
        double n[4][3];
        for (int k = 0; k < 4; k++) {
            const double *a = p[face_local[k][0]], *b = p[face_local[k][1]],
                         *c = p[face_local[k][2]];
            double ab[3], ac[3], ak[3];
            sub3(b, a, ab);
            sub3(c, a, ac);
            sub3(p[k], a, ak);
            cross3(ab, ac, n[k]);
            if (dot3(n[k], ak) > 0)
                for (int i = 0; i < 3; i++)
                    n[k][i] = -n[k][i];
        }
        /* The dihedral angle at edge (i,j) is pi minus the angle between the
         * outward normals of the two faces opposite the other vertices. */
        for (int k = 0; k < 4; k++)
            for (int l = k + 1; l < 4; l++) {
                double den = sqrt(dot3(n[k], n[k]) * dot3(n[l], n[l]));
                double c = den > 0 ? -dot3(n[k], n[l]) / den : 1.0;
                if (c > 1)
                    c = 1;
                if (c < -1)
                    c = -1;
                double ang = acos(c) * 180.0 / pi;
                if (ang < min_dih)
                    min_dih = ang;
            }

        double e[3][3], ee[3], cr[3][3];
        for (int k = 0; k < 3; k++) {
            sub3(p[k + 1], p[0], e[k]);
            ee[k] = dot3(e[k], e[k]);
        }
        cross3(e[1], e[2], cr[0]);
        cross3(e[2], e[0], cr[1]);
        cross3(e[0], e[1], cr[2]);
        double det = dot3(e[0], cr[0]);
        double cc[3];
        for (int i = 0; i < 3; i++)
            cc[i] = (ee[0] * cr[0][i] + ee[1] * cr[1][i] + ee[2] * cr[2][i]) / (2 * det);
        double R = sqrt(dot3(cc, cc));
        double lmin = INFINITY;
        for (int k = 0; k < 4; k++)
            for (int l = k + 1; l < 4; l++) {
                double d[3];
                sub3(p[l], p[k], d);
                double len = sqrt(dot3(d, d));
                if (len < lmin)
                    lmin = len;
            }
        double re = lmin > 0 && det != 0 ? R / lmin : INFINITY;
        if (re > max_re)
            max_re = re;
    }
    if (m->nt < 1)
        min_dih = 0;
    if (min_dihedral_deg)
        *min_dihedral_deg = min_dih;
    if (max_radius_edge)
        *max_radius_edge = max_re;
}
