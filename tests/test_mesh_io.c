/* Mesh preparation, quality, and the TetGen / MEDIT / VTK file formats,
 * including malformed input. */
#include "check.h"
#include "mesh.h"
#include "mesh_io.h"

#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char tmpdir[256];

static const char *fpath(const char *name)
{
    static char buf[8][512];
    static int next;
    char *p = buf[next++ % 8];
    snprintf(p, sizeof buf[0], "%s/%s", tmpdir, name);
    return p;
}

static const char *write_file(const char *name, const char *text)
{
    const char *p = fpath(name);
    FILE *f = fopen(p, "w");
    if (!f) {
        fprintf(stderr, "cannot write %s\n", p);
        exit(1);
    }
    fputs(text, f);
    fclose(f);
    return p;
}

static void remove_all(void)
{
    DIR *d = opendir(tmpdir);
    if (!d)
        return;
    struct dirent *e;
    while ((e = readdir(d)))
        if (strcmp(e->d_name, ".") && strcmp(e->d_name, ".."))
            remove(fpath(e->d_name));
    closedir(d);
    rmdir(tmpdir);
}

static int count_tmp_files(void)
{
    int n = 0;
    DIR *d = opendir(tmpdir);
    struct dirent *e;
    while (d && (e = readdir(d)))
        if (strstr(e->d_name, ".tmp."))
            n++;
    if (d)
        closedir(d);
    return n;
}

static int mesh_is_zero(const ed_mesh *m)
{
    return m->nv == 0 && m->nt == 0 && m->index_base == 0 && !m->X && !m->tet && !m->vol &&
           !m->Bm && !m->vmass && !m->pairs && !m->surf && !m->surf_tri;
}

/* The error must be one line naming the file and, if line > 0, ":line:". */
static void check_err(const ed_err *err, const char *path, int line, const char *what)
{
    CHECK(strstr(err->msg, path) != NULL, "%s: message lacks the file name: %s", what, err->msg);
    if (line > 0) {
        char tag[32];
        snprintf(tag, sizeof tag, "%s:%d:", path, line);
        CHECK(strstr(err->msg, tag) != NULL, "%s: message lacks '%s': %s", what, tag, err->msg);
    }
    CHECK(strchr(err->msg, '\n') == NULL, "%s: message has a newline: %s", what, err->msg);
}

/* Unit cube, vertex x + 2y + 4z, split into 6 tets around the diagonal 0-7
 * (half of them negatively oriented). */
static void make_cube(ed_mesh *m)
{
    memset(m, 0, sizeof *m);
    m->nv = 8;
    m->nt = 6;
    m->X = calloc(24, sizeof *m->X);
    m->tet = calloc(24, sizeof *m->tet);
    for (int v = 0; v < 8; v++) {
        m->X[3 * v] = v & 1;
        m->X[3 * v + 1] = (v >> 1) & 1;
        m->X[3 * v + 2] = (v >> 2) & 1;
    }
    static const int perm[6][3] = {{0, 1, 2}, {1, 2, 0}, {2, 0, 1},
                                   {1, 0, 2}, {0, 2, 1}, {2, 1, 0}};
    for (int t = 0; t < 6; t++) {
        int a = 1 << perm[t][0], b = 1 << perm[t][1];
        m->tet[4 * t] = 0;
        m->tet[4 * t + 1] = a;
        m->tet[4 * t + 2] = a | b;
        m->tet[4 * t + 3] = 7;
    }
}

static void test_cube(void)
{
    ed_mesh m;
    ed_err err = {{0}};
    make_cube(&m);
    int nflip = -1;
    int rc = ed_mesh_prepare(&m, "cube", &nflip, &err);
    CHECK(rc == 0, "prepare: %s", err.msg);
    if (rc != 0) {
        ed_mesh_free(&m);
        return;
    }
    CHECK(nflip == 3, "flipped %d", nflip);
    double vsum = 0, msum = 0;
    for (int t = 0; t < m.nt; t++) {
        CHECK_CLOSE(m.vol[t], 1.0 / 6, 1e-14, "tet volume");
        CHECK(ed_tet_signed_volume(m.X, m.tet + 4 * t) > 0, "tet %d not positive", t);
        vsum += m.vol[t];
        /* Bm * Dm = I */
        const int *tv = m.tet + 4 * t;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                double s = 0;
                for (int k = 0; k < 3; k++)
                    s += m.Bm[9 * t + 3 * i + k] * (m.X[3 * tv[j + 1] + k] - m.X[3 * tv[0] + k]);
                CHECK(fabs(s - (i == j)) < 1e-14, "Bm*Dm[%d][%d] = %g", i, j, s);
            }
    }
    for (int v = 0; v < m.nv; v++)
        msum += m.vmass[v];
    CHECK_CLOSE(vsum, 1.0, 1e-14, "total volume");
    CHECK_CLOSE(msum, 1.0, 1e-14, "total lumped volume");
    CHECK_CLOSE(m.vmass[0], 6 * (1.0 / 24), 1e-14, "vmass at the diagonal end");
    CHECK_CLOSE(m.vmass[1], 2 * (1.0 / 24), 1e-14, "vmass at a corner");
    CHECK(m.nsurf_tri == 12, "surface triangles %d", m.nsurf_tri);
    CHECK(m.nsurf == 8, "surface vertices %d", m.nsurf);
    for (int i = 0; i < m.nsurf; i++)
        CHECK(m.surf[i] == i, "surf[%d] = %d", i, m.surf[i]);
    CHECK(m.npairs == 6, "pairs %d", m.npairs);
    for (int p = 0; p < m.npairs; p++) {
        int a = m.pairs[2 * p], b = m.pairs[2 * p + 1], shared = 0;
        CHECK(a < b && a >= 0 && b < m.nt, "pair %d = (%d, %d)", p, a, b);
        for (int i = 0; i < 4; i++)
            for (int j = 0; j < 4; j++)
                shared += m.tet[4 * a + i] == m.tet[4 * b + j];
        CHECK(shared == 3, "pair %d shares %d vertices", p, shared);
    }
    /* Outward: each normal points away from the centre; the divergence
     * theorem gives the volume back. */
    double div = 0;
    for (int f = 0; f < m.nsurf_tri; f++) {
        const double *p0 = m.X + 3 * m.surf_tri[3 * f], *p1 = m.X + 3 * m.surf_tri[3 * f + 1],
                     *p2 = m.X + 3 * m.surf_tri[3 * f + 2];
        double a[3], b[3], n[3], c[3];
        for (int i = 0; i < 3; i++) {
            a[i] = p1[i] - p0[i];
            b[i] = p2[i] - p0[i];
            c[i] = (p0[i] + p1[i] + p2[i]) / 3;
        }
        n[0] = a[1] * b[2] - a[2] * b[1];
        n[1] = a[2] * b[0] - a[0] * b[2];
        n[2] = a[0] * b[1] - a[1] * b[0];
        double d = 0;
        for (int i = 0; i < 3; i++) {
            d += n[i] * (c[i] - 0.5);
            div += c[i] * n[i] / 2 / 3;
        }
        CHECK(d > 0, "surface triangle %d points inward", f);
    }
    CHECK_CLOSE(div, 1.0, 1e-14, "divergence volume");

    double dih, re;
    ed_mesh_quality(&m, &dih, &re);
    CHECK_CLOSE(dih, 45.0, 1e-12, "cube tets min dihedral");
    CHECK_CLOSE(re, sqrt(3.0) / 2, 1e-12, "cube tets radius-edge");

    /* Preparing again recomputes (no leak, same result). */
    rc = ed_mesh_prepare(&m, "cube", &nflip, &err);
    CHECK(rc == 0 && nflip == 0 && m.npairs == 6 && m.nsurf_tri == 12, "re-prepare: %s", err.msg);
    ed_mesh_free(&m);
    CHECK(mesh_is_zero(&m), "free leaves zero");
    ed_mesh_free(&m); /* safe on a zeroed struct */
}

static void test_flip_and_quality(void)
{
    ed_mesh m = {0};
    ed_err err = {{0}};
    m.nv = 4;
    m.nt = 1;
    m.X = calloc(12, sizeof *m.X);
    m.tet = calloc(4, sizeof *m.tet);
    static const double reg[12] = {1, 1, 1, 1, -1, -1, -1, 1, -1, -1, -1, 1};
    memcpy(m.X, reg, sizeof reg);
    int order[4] = {0, 1, 2, 3};
    memcpy(m.tet, order, sizeof order);
    double v0 = ed_tet_signed_volume(m.X, m.tet);
    CHECK(v0 != 0, "regular tet volume %g", v0);
    if (v0 > 0) { /* make it negative */
        m.tet[1] = 2;
        m.tet[2] = 1;
    }
    int nflip = -1;
    CHECK(ed_mesh_prepare(&m, "reg", &nflip, &err) == 0, "prepare: %s", err.msg);
    CHECK(nflip == 1, "flipped %d", nflip);
    CHECK_CLOSE(ed_tet_signed_volume(m.X, m.tet), 8.0 / 3, 1e-14, "flipped volume");
    CHECK_CLOSE(m.vol[0], 8.0 / 3, 1e-14, "stored volume");
    CHECK(m.nsurf_tri == 4 && m.nsurf == 4 && m.npairs == 0,
          "single tet: %d tris %d verts %d pairs", m.nsurf_tri, m.nsurf, m.npairs);
    double dih, re;
    ed_mesh_quality(&m, &dih, &re);
    CHECK_CLOSE(dih, acos(1.0 / 3) * 180 / 3.14159265358979323846, 1e-12, "regular dihedral");
    CHECK_CLOSE(dih, 70.528779365509308, 1e-12, "regular dihedral (deg)");
    CHECK_CLOSE(re, sqrt(6.0) / 4, 1e-12, "regular radius-edge");
    ed_mesh_free(&m);
}

static void test_prepare_errors(void)
{
    ed_err err = {{0}};
    ed_mesh m;
    make_cube(&m);
    m.tet[5] = 8;
    CHECK(ed_mesh_prepare(&m, "src.node", NULL, &err) == -1, "out of range accepted");
    CHECK(strstr(err.msg, "src.node") && strstr(err.msg, "tet 1"), "range msg: %s", err.msg);
    CHECK(!m.vol && !m.pairs, "outputs set on error");
    m.tet[5] = 1;
    m.X[4] = NAN;
    CHECK(ed_mesh_prepare(&m, "src.node", NULL, &err) == -1, "NaN accepted");
    CHECK(strstr(err.msg, "vertex 1"), "NaN msg: %s", err.msg);
    m.X[4] = 0;
    /* Duplicate tet: a face shared by more than two. */
    m.tet[4] = m.tet[0], m.tet[5] = m.tet[1], m.tet[6] = m.tet[2], m.tet[7] = m.tet[3];
    CHECK(ed_mesh_prepare(&m, "src.node", NULL, &err) == -1, "non-manifold accepted");
    CHECK(strstr(err.msg, "shared by"), "non-manifold msg: %s", err.msg);
    ed_mesh_free(&m);
}

static int same_mesh(const ed_mesh *a, const ed_mesh *b)
{
    return a->nv == b->nv && a->nt == b->nt &&
           memcmp(a->X, b->X, 3 * (size_t)a->nv * sizeof *a->X) == 0 &&
           memcmp(a->tet, b->tet, 4 * (size_t)a->nt * sizeof *a->tet) == 0;
}

static void test_tetgen_roundtrip(void)
{
    ed_mesh m, r;
    ed_err err = {{0}};
    make_cube(&m);
    m.X[0] = 0.1;
    m.X[1] = 1.0 / 3;
    m.X[2] = -0.0;
    m.X[3] = 1e-300;
    m.X[4] = -123456.789e10;
    m.X[5] = 0x1.fffffffffffffp-1;
    const char *node = fpath("rt.node"), *ele = fpath("rt.ele");
    CHECK(ed_write_tetgen(node, ele, &m, &err) == 0, "write: %s", err.msg);
    CHECK(count_tmp_files() == 0, "temporary files left");
    CHECK(ed_read_tetgen(node, ele, &r, &err) == 0, "read back: %s", err.msg);
    CHECK(same_mesh(&m, &r), "round trip differs");
    CHECK(r.index_base == 1, "written base %d", r.index_base);
    CHECK(signbit(r.X[2]), "-0 lost");
    ed_mesh_free(&r);
    ed_mesh_free(&m);

    /* 0-based, comments, blank lines, attributes, markers, 10-node tets. */
    const char *n0 = write_file("z.node", "# a comment\n\n4 3 1 1  # header\n"
                                          "0 0 0 0 5.5 1\n"
                                          "1 1 0 0 5.5 0\n"
                                          "  \n"
                                          "2 0 1 0 5.5 0 # trailing comment\n"
                                          "3 0 0 1 5.5 -1\n"
                                          "# Generated by tetgen\n");
    const char *e0 = write_file("z.ele", "1 10 1\n0 0 1 2 3 0 1 2 3 0 1 7.0\n");
    CHECK(ed_read_tetgen(n0, e0, &r, &err) == 0, "0-based read: %s", err.msg);
    static const int want_tet[4] = {0, 1, 2, 3};
    CHECK(r.nv == 4 && r.nt == 1 && r.X && r.tet && memcmp(r.tet, want_tet, sizeof want_tet) == 0,
          "0-based content");
    CHECK(r.X && r.X[3] == 1 && r.X[7] == 1 && r.X[11] == 1, "0-based coordinates");
    CHECK(r.index_base == 0, "0-based base %d", r.index_base);
    CHECK(ed_mesh_prepare(&r, n0, NULL, &err) == 0, "prepare: %s", err.msg);
    ed_mesh_free(&r);

    /* 1-based without the optional header fields. */
    const char *n1 = write_file("o.node", "4 3\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n");
    const char *e1 = write_file("o.ele", "1 4\n1 4 3 2 1\n");
    CHECK(ed_read_tetgen(n1, e1, &r, &err) == 0, "1-based read: %s", err.msg);
    static const int want1[4] = {3, 2, 1, 0};
    CHECK(r.nt == 1 && r.tet && memcmp(r.tet, want1, sizeof want1) == 0, "1-based content");
    CHECK(r.index_base == 1, "1-based base %d", r.index_base);
    ed_mesh_free(&r);
}

static void test_medit(void)
{
    ed_mesh m;
    ed_err err = {{0}};
    const char *p = write_file("cube.mesh", "MeshVersionFormatted 2\n"
                                            "# comment\n"
                                            "Dimension\n3\n\n"
                                            "Vertices\n5\n"
                                            "0 0 0 1\n1 0 0 1\n0 1 0 1\n"
                                            "0 0 1 1\n2.5 -1e-3 4 7\n"
                                            "Edges 2\n1 2 0\n2 3 0\n"
                                            "Triangles\n2\n1 2 3 4\n1 2 4 4\n"
                                            "Corners 1 5\n"
                                            "Identifier \"a quoted name\"\n"
                                            "Tetrahedra\n2\n1 2 3 4 0\n2 3 4 5 3\n"
                                            "RequiredVertices 0\n"
                                            "End\n");
    CHECK(ed_read_medit(p, &m, &err) == 0, "medit: %s", err.msg);
    CHECK(m.nv == 5 && m.nt == 2 && m.index_base == 1, "medit counts %d %d", m.nv, m.nt);
    if (m.nv == 5 && m.nt == 2) {
        static const int want[8] = {0, 1, 2, 3, 1, 2, 3, 4};
        CHECK(memcmp(m.tet, want, sizeof want) == 0, "medit tets");
        CHECK(m.X[12] == 2.5 && m.X[13] == -1e-3 && m.X[14] == 4, "medit coords");
        CHECK(m.X[3] == 1 && m.X[7] == 1 && m.X[11] == 1, "medit coords");
    }
    ed_mesh_free(&m);
}

static int read_lines(const char *path, char ***lines)
{
    FILE *f = fopen(path, "r");
    int n = 0, cap = 0;
    char buf[1024];
    *lines = NULL;
    while (f && fgets(buf, sizeof buf, f)) {
        buf[strcspn(buf, "\n")] = 0;
        if (n == cap) {
            cap = cap ? 2 * cap : 64;
            *lines = realloc(*lines, (size_t)cap * sizeof **lines);
        }
        (*lines)[n++] = strdup(buf);
    }
    if (f)
        fclose(f);
    return n;
}

static int find_line(char **lines, int n, const char *s)
{
    for (int i = 0; i < n; i++)
        if (strcmp(lines[i], s) == 0)
            return i;
    return -1;
}

static void test_vtk(void)
{
    ed_mesh m;
    ed_err err = {{0}};
    make_cube(&m);
    double k[6] = {1, 2, 3, 4, 5, 6.5}, u[24];
    for (int i = 0; i < 24; i++)
        u[i] = 0.25 * i;
    ed_vtk_field cf[1] = {{"k", 1, k}};
    ed_vtk_field pf[2] = {{"u", 3, u}, {"speed", 1, u}};
    const char *p = fpath("out.vtk");
    CHECK(ed_write_vtk(p, &m, NULL, cf, 1, pf, 2, &err) == 0, "vtk: %s", err.msg);
    CHECK(count_tmp_files() == 0, "temporary files left");
    char **l;
    int n = read_lines(p, &l);
    CHECK(n > 4 && strcmp(l[0], "# vtk DataFile Version 3.0") == 0, "vtk version line");
    CHECK(n > 4 && strcmp(l[2], "ASCII") == 0, "vtk ASCII");
    CHECK(n > 4 && strcmp(l[3], "DATASET UNSTRUCTURED_GRID") == 0, "vtk dataset");
    int ip = find_line(l, n, "POINTS 8 double"), ic = find_line(l, n, "CELLS 6 30"),
        it = find_line(l, n, "CELL_TYPES 6"), icd = find_line(l, n, "CELL_DATA 6"),
        is = find_line(l, n, "SCALARS k double 1"), ipd = find_line(l, n, "POINT_DATA 8"),
        iv = find_line(l, n, "VECTORS u double"), is2 = find_line(l, n, "SCALARS speed double 1");
    CHECK(ip == 4 && ic == ip + 9 && it == ic + 7 && icd == it + 7, "vtk layout %d %d %d %d", ip,
          ic, it, icd);
    CHECK(is == icd + 1 && ipd == is + 8 && iv == ipd + 1 && is2 == iv + 9,
          "vtk fields %d %d %d %d", is, ipd, iv, is2);
    CHECK(n == is2 + 2 + 8, "vtk line count %d", n);
    if (ic > 0 && it > 0 && is > 0 && iv > 0) {
        CHECK(strcmp(l[ic + 1], "4 0 1 3 7") == 0, "first cell '%s'", l[ic + 1]);
        CHECK(strcmp(l[it + 1], "10") == 0, "cell type '%s'", l[it + 1]);
        CHECK(strcmp(l[is + 2 + 5], "6.5") == 0, "last k '%s'", l[is + 2 + 5]);
        CHECK(strcmp(l[iv + 2], "0.75 1 1.25") == 0, "second u '%s'", l[iv + 2]);
    }
    for (int i = 0; i < n; i++)
        free(l[i]);
    free(l);

    ed_vtk_field bad[1] = {{"b", 2, k}};
    CHECK(ed_write_vtk(p, &m, NULL, bad, 1, NULL, 0, &err) == -1, "2-component field accepted");
    ed_mesh_free(&m);
}

/* Each malformed pair must fail with a located one-line message and zeroed output. */
static void expect_tetgen_fail(const char *node_text, const char *ele_text, int bad_is_ele,
                               int line, const char *what)
{
    const char *n = write_file("bad.node", node_text), *e = write_file("bad.ele", ele_text);
    ed_mesh m;
    memset(&m, 0xff, sizeof m);
    ed_err err = {{0}};
    CHECK(ed_read_tetgen(n, e, &m, &err) == -1, "%s: accepted", what);
    CHECK(mesh_is_zero(&m), "%s: output not zeroed", what);
    check_err(&err, bad_is_ele ? e : n, line, what);
    ed_mesh_free(&m);
}

static void expect_medit_fail(const char *text, int line, const char *what)
{
    const char *p = write_file("bad.mesh", text);
    ed_mesh m;
    memset(&m, 0xff, sizeof m);
    ed_err err = {{0}};
    CHECK(ed_read_medit(p, &m, &err) == -1, "%s: accepted", what);
    CHECK(mesh_is_zero(&m), "%s: output not zeroed", what);
    check_err(&err, p, line, what);
}

static const char *good_node = "4 3 0 0\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n";
static const char *good_ele = "1 4 0\n1 1 2 3 4\n";

static void test_malformed(void)
{
    expect_tetgen_fail("5 3 0 0\n1 0 0 0\n2 1 0 0\n3 0 1 0\n", good_ele, 0, 4, "truncated node");
    expect_tetgen_fail("4 3 0 0\n1 0 0 0\n2 1 zz 0\n3 0 1 0\n4 0 0 1\n", good_ele, 0, 3,
                       "garbage token");
    expect_tetgen_fail("4 3 0 0\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1x\n", good_ele, 0, 5,
                       "number with trailing garbage");
    expect_tetgen_fail("4 3 0 0\n1 0 0 0\n2 1 0 0\n\n3 0 nan 0\n4 0 0 1\n", good_ele, 0, 5,
                       "NaN coordinate");
    expect_tetgen_fail("4 3 0 0\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1e999\n", good_ele, 0, 5,
                       "infinite coordinate");
    expect_tetgen_fail(good_node, "1 4 0\n1 1 2 3 5\n", 1, 2, "ele index out of range");
    expect_tetgen_fail(good_node, "1 4 0\n1 0 1 2 3\n", 1, 2, "ele index 0 in 1-based mesh");
    expect_tetgen_fail(good_node, "2 4 0\n1 1 2 3 4\n2 1 2 3\n", 1, 3, "ele too few columns");
    expect_tetgen_fail(good_node, "1 4 0\n# nothing\n", 1, 2, "truncated ele");
    expect_tetgen_fail("", good_ele, 0, 1, "empty node file");
    expect_tetgen_fail(good_node, "", 1, 1, "empty ele file");
    expect_tetgen_fail("4 2 0 0\n1 0 0\n2 1 0\n3 0 1\n4 1 1\n", good_ele, 0, 1, "2D node file");
    expect_tetgen_fail("4 3 0 0\n2 0 0 0\n3 1 0 0\n4 0 1 0\n5 0 0 1\n", good_ele, 0, 2,
                       "first index 2");
    expect_tetgen_fail("4 3 0 0\n1 0 0 0\n2 1 0 0\n4 0 1 0\n5 0 0 1\n", good_ele, 0, 4,
                       "index gap");
    expect_tetgen_fail("4 3 0 0\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n5 1 1 1\n", good_ele, 0, 6,
                       "extra node");
    expect_tetgen_fail("-4 3 0 0\n", good_ele, 0, 1, "negative count");
    expect_tetgen_fail("99999999999999999999 3 0 0\n", good_ele, 0, 1, "huge count");
    expect_tetgen_fail("2000000 3 0 0\n1 0 0 0\n", good_ele, 0, 2, "big count, short file");
    expect_tetgen_fail(good_node, "1 4 0\n1 1 2 3 4 9\n", 1, 2, "ele too many columns");
    expect_tetgen_fail(good_node, "1 5 0\n1 1 2 3 4 4\n", 1, 1, "5-node elements");
    {
        const char *n = write_file("x.node", good_node);
        ed_mesh m;
        ed_err err = {{0}};
        CHECK(ed_read_tetgen(n, fpath("missing.ele"), &m, &err) == -1 && mesh_is_zero(&m),
              "missing ele accepted");
        CHECK(strstr(err.msg, "missing.ele") != NULL, "missing msg: %s", err.msg);
    }

    /* Degenerate tet: four coplanar vertices. */
    {
        const char *n = write_file("flat.node", "4 3 0 0\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 1 1 0\n");
        const char *e = write_file("flat.ele", good_ele);
        ed_mesh m;
        ed_err err = {{0}};
        CHECK(ed_read_tetgen(n, e, &m, &err) == 0, "flat read: %s", err.msg);
        CHECK(ed_mesh_prepare(&m, n, NULL, &err) == -1, "degenerate accepted");
        check_err(&err, n, 0, "degenerate");
        /* tets are numbered as in the file (1-based here) */
        CHECK(strstr(err.msg, "tet 1 is degenerate") != NULL, "degenerate msg: %s", err.msg);
        CHECK(!m.vol && !m.Bm && !m.pairs && !m.surf, "derived arrays left on error");
        ed_mesh_free(&m);
    }
    /* One tiny tet among normal ones. */
    {
        const char *n = write_file("tiny.node", "5 3 0 0\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n"
                                                "5 0.5 0.5 1e-16\n");
        const char *e = write_file("tiny.ele", "2 4 0\n1 1 2 3 4\n2 1 2 3 5\n");
        ed_mesh m;
        ed_err err = {{0}};
        CHECK(ed_read_tetgen(n, e, &m, &err) == 0, "tiny read: %s", err.msg);
        CHECK(ed_mesh_prepare(&m, n, NULL, &err) == -1, "tiny tet accepted");
        CHECK(strstr(err.msg, "tet 2 is degenerate") != NULL, "tiny msg: %s", err.msg);
        ed_mesh_free(&m);
    }

    expect_medit_fail("MeshVersionFormatted 1\nDimension 3\nVertices\n0.5 0 0 1\n1 0 0 1\nEnd\n", 4,
                      "medit missing Vertices count");
    expect_medit_fail("MeshVersionFormatted 1\nDimension 3\nVertices\n", 3,
                      "medit Vertices count at EOF");
    expect_medit_fail("", 1, "medit empty file");
    expect_medit_fail("MeshVersionFormatted 1\nDimension 3\nVertices 2\n0 0 0 1\n1 0 0\n", 5,
                      "medit truncated vertices");
    expect_medit_fail("MeshVersionFormatted 1\nDimension 3\nVertices 1\n0 0 0 1\n"
                      "Tetrahedra 1\n1 1 1 2 0\nEnd\n",
                      6, "medit index out of range");
    expect_medit_fail("MeshVersionFormatted 1\nDimension 3\nVertices 1\n0 inf 0 1\n", 4,
                      "medit non-finite");
    expect_medit_fail("MeshVersionFormatted 1\nDimension 3\nFoo 3\n", 3, "medit unknown keyword");
    expect_medit_fail("MeshVersionFormatted 1\nDimension 2\n", 2, "medit 2D");
    expect_medit_fail("MeshVersionFormatted 1\nDimension 3\nVertices 1\n0 0 0 1\nTriangles 5\n"
                      "1 1 1 0\n",
                      6, "medit truncated skipped section");
    expect_medit_fail("MeshVersionFormatted 1\nDimension 3\nVertices 1\n0 0 0 1\nEnd\n", 5,
                      "medit no Tetrahedra");
    expect_medit_fail("4 3 0 0\n1 0 0 0\n", 1, "medit given a node file");
}

int main(void)
{
    snprintf(tmpdir, sizeof tmpdir, "/tmp/edbench_mesh_io_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    test_cube();
    test_flip_and_quality();
    test_prepare_errors();
    test_tetgen_roundtrip();
    test_medit();
    test_vtk();
    test_malformed();
    remove_all();
    return check_done();
}
