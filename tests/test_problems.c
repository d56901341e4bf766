/* Problem generators (cube, teddy, skull) and the OFF / INRIMAGE readers.
 * The full-size teddy and skull are too slow for CI; run them by hand with
 *   test_problems full [CACHE_DIR]
 * which prints tet counts, mesh quality and times. */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "check.h"
#include "gen_util.h"
#include "log.h"
#include "mesh_io.h"
#include "problems.h"

char *mkdtemp(char *templ);

static char tmpdir[512];

static const char *tpath(const char *name)
{
    static char buf[4][1024];
    static int k;
    k = (k + 1) % 4;
    snprintf(buf[k], sizeof buf[k], "%s/%s", tmpdir, name);
    return buf[k];
}

static void write_file(const char *path, const void *data, size_t n)
{
    FILE *f = fopen(path, "wb");
    if (!f) {
        perror(path);
        exit(1);
    }
    fwrite(data, 1, n, f);
    fclose(f);
}

static void write_text(const char *path, const char *s)
{
    write_file(path, s, strlen(s));
}

/* A reader error must be one line that starts with the file's path. */
static int one_line_naming(const ed_err *e, const char *path)
{
    return strncmp(e->msg, path, strlen(path)) == 0 && !strchr(e->msg, '\n') &&
           strlen(e->msg) > strlen(path) + 2;
}

static void test_off(void)
{
    ed_err e;
    ed_surface s;
    const char *p = tpath("ok.off");
    write_text(p, "# a comment\nOFF 5 2 0 # counts on the header line\n"
                  "0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1 # trailing comment\n"
                  "\n4 0 1 2 3 255 0 0\n3 0 1 4\n");
    CHECK(ed_read_off(p, &s, &e) == 0, "%s", e.msg);
    CHECK(s.nv == 5 && s.nf == 3, "nv %d nf %d (quad fans into 2)", s.nv, s.nf);
    if (s.nf == 3) {
        int want[9] = {0, 1, 2, 0, 2, 3, 0, 1, 4};
        CHECK(memcmp(s.tri, want, sizeof want) == 0, "fan triangulation");
        CHECK(s.X[3 * 4 + 2] == 1.0, "vertex 4 z");
    }
    ed_surface_free(&s);

    p = tpath("ok2.off");
    write_text(p, "OFF\n3 1 3\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
    CHECK(ed_read_off(p, &s, &e) == 0 && s.nv == 3 && s.nf == 1, "counts on the second line");
    ed_surface_free(&s);

    struct {
        const char *name, *text, *what;
    } bad[] = {
        {"garbage.off", "PLY\n3 1 0\n", "not an OFF file"},
        {"empty.off", "", "empty file"},
        {"counts.off", "OFF\nthree 1 0\n", "counts"},
        {"truncv.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n", "expected 4 vertices, got 2"},
        {"truncf.off", "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "expected 2 faces, got 1"},
        {"badidx.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "out of range"},
        {"badcoord.off", "OFF\n3 1 0\n0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n", "coordinates"},
        {"twogon.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n", "vertex count"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        p = tpath(bad[i].name);
        write_text(p, bad[i].text);
        memset(&e, 0, sizeof e);
        int rc = ed_read_off(p, &s, &e);
        CHECK(rc == -1, "%s accepted", bad[i].name);
        CHECK(one_line_naming(&e, p) && strstr(e.msg, bad[i].what), "%s: message \"%s\"",
              bad[i].name, e.msg);
        CHECK(s.nv == 0 && s.X == NULL && s.tri == NULL, "%s: outputs zeroed", bad[i].name);
    }
    CHECK(ed_read_off(tpath("missing.off"), &s, &e) == -1 &&
              one_line_naming(&e, tpath("missing.off")),
          "missing file: %s", e.msg);
}

/* Builds an INRIMAGE-4 header block of 256 bytes. */
static size_t inr_header(char *buf, const char *keys)
{
    memset(buf, '\n', 256);
    int n = snprintf(buf, 256, "#INRIMAGE-4#{\n%s", keys);
    buf[n] = '\n';
    memcpy(buf + 256 - 4, "##}\n", 4);
    return 256;
}

static void test_inr(void)
{
    ed_err e;
    ed_image im;
    char file[1024];

    /* float, little endian, 2x2x2 */
    size_t h = inr_header(file, "XDIM=2\nYDIM=2\nZDIM=2\nVDIM=1\nTYPE=float\nPIXSIZE=32 bits\n"
                                "SCALE=2**0\nCPU=decm\nVX=0.5\nVY=1.5\nVZ=2\n");
    for (int i = 0; i < 8; i++) {
        float v = (float)i + 0.25f;
        unsigned char b[4];
        memcpy(b, &v, 4); /* the test host is little endian (x86-64, arm64) */
        memcpy(file + h + 4 * i, b, 4);
    }
    const char *p = tpath("f32.inr");
    write_file(p, file, h + 32);
    CHECK(ed_read_inr(p, &im, &e) == 0, "%s", e.msg);
    CHECK(im.nx == 2 && im.ny == 2 && im.nz == 2 && im.vx == 0.5 && im.vy == 1.5 && im.vz == 2,
          "dims/voxel");
    CHECK(im.data && im.data[5] == 5.25f && im.data[7] == 7.25f, "values");
    ed_image_free(&im);

    /* unsigned 16-bit big endian, 3x1x1 */
    h = inr_header(file, "XDIM=3\nYDIM=1\nZDIM=1\nTYPE=unsigned fixed\nPIXSIZE=16 bits\nCPU=sun\n");
    unsigned char be[6] = {0x01, 0x02, 0x00, 0xff, 0xff, 0xff};
    memcpy(file + h, be, 6);
    p = tpath("u16.inr");
    write_file(p, file, h + 6);
    CHECK(ed_read_inr(p, &im, &e) == 0, "%s", e.msg);
    CHECK(im.data && im.data[0] == 258.0f && im.data[1] == 255.0f && im.data[2] == 65535.0f,
          "u16 big endian");
    ed_image_free(&im);

    /* unsigned 8-bit, 64-bit float big endian */
    h = inr_header(file, "XDIM=2\nYDIM=1\nZDIM=1\nTYPE=unsigned fixed\nPIXSIZE=8 bits\n");
    file[h] = 7;
    file[h + 1] = (char)200;
    p = tpath("u8.inr");
    write_file(p, file, h + 2);
    CHECK(ed_read_inr(p, &im, &e) == 0 && im.data[0] == 7.0f && im.data[1] == 200.0f, "u8: %s",
          e.msg);
    ed_image_free(&im);
    h = inr_header(file, "XDIM=1\nYDIM=1\nZDIM=1\nTYPE=float\nPIXSIZE=64 bits\nCPU=sgi\n");
    unsigned char d[8] = {0x40, 0x09, 0x21, 0xfb, 0x54, 0x44, 0x2d, 0x18}; /* pi, big endian */
    memcpy(file + h, d, 8);
    p = tpath("f64.inr");
    write_file(p, file, h + 8);
    CHECK(ed_read_inr(p, &im, &e) == 0 && fabsf(im.data[0] - 3.14159265f) < 1e-6f, "f64: %s",
          e.msg);
    ed_image_free(&im);

    /* truncated voxel data */
    h = inr_header(file, "XDIM=2\nYDIM=2\nZDIM=2\nTYPE=float\nPIXSIZE=32 bits\nCPU=decm\n");
    p = tpath("trunc.inr");
    write_file(p, file, h + 20);
    CHECK(ed_read_inr(p, &im, &e) == -1, "truncated accepted");
    char want[1200];
    snprintf(want, sizeof want, "%s: truncated: expected 32 bytes of voxel data, got 20", p);
    CHECK(strcmp(e.msg, want) == 0, "message \"%s\"", e.msg);
    CHECK(im.data == NULL && im.nx == 0, "outputs zeroed");

    struct {
        const char *name, *keys, *what;
        int garbage;
    } bad[] = {
        {"garbage.inr", NULL, "not an INRIMAGE-4 file", 1},
        {"noend.inr", NULL, "truncated header", 2},
        {"noxdim.inr", "YDIM=2\nZDIM=2\nTYPE=float\nPIXSIZE=32 bits\nCPU=decm\n", "XDIM", 0},
        {"badtype.inr", "XDIM=1\nYDIM=1\nZDIM=1\nTYPE=complex\nPIXSIZE=32 bits\nCPU=decm\n", "TYPE",
         0},
        {"baddim.inr", "XDIM=-4\nYDIM=1\nZDIM=1\nTYPE=float\nPIXSIZE=32 bits\nCPU=decm\n", "XDIM",
         0},
        {"vdim.inr", "XDIM=1\nYDIM=1\nZDIM=1\nVDIM=3\nTYPE=float\nPIXSIZE=32 bits\nCPU=decm\n",
         "VDIM", 0},
        {"nokey.inr", "XDIM=1\nYDIM=1\nZDIM=1\nhello\n", "KEY=value", 0},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        size_t n;
        if (bad[i].garbage == 1) {
            memset(file, 'x', 300);
            n = 300;
        } else if (bad[i].garbage == 2) {
            n = (size_t)snprintf(file, sizeof file, "#INRIMAGE-4#{\nXDIM=1\n");
        } else {
            n = inr_header(file, bad[i].keys) + 8;
        }
        p = tpath(bad[i].name);
        write_file(p, file, n);
        memset(&e, 0, sizeof e);
        CHECK(ed_read_inr(p, &im, &e) == -1, "%s accepted", bad[i].name);
        CHECK(one_line_naming(&e, p) && strstr(e.msg, bad[i].what) &&
                  (bad[i].garbage != 0 || strstr(e.msg, p) == e.msg),
              "%s: message \"%s\"", bad[i].name, e.msg);
        /* header problems carry a line number: "path:N: ..." */
        CHECK(e.msg[strlen(p)] == ':' && e.msg[strlen(p) + 1] >= '1' && e.msg[strlen(p) + 1] <= '9',
              "%s: line number in \"%s\"", bad[i].name, e.msg);
        CHECK(im.data == NULL, "%s: outputs zeroed", bad[i].name);
    }
}

static double vol_sum(const ed_mesh *m)
{
    double s = 0;
    for (int t = 0; t < m->nt; t++)
        s += m->vol[t];
    return s;
}

static void free_all(ed_dataset *ds, double *kt, char *info)
{
    ed_dataset_free(ds);
    free(kt);
    free(info);
}

static void test_cube(void)
{
    ed_gen_opts o = {.res = 10, .seed = 1};
    ed_dataset ds;
    double *kt;
    char *info;
    ed_err e;
    CHECK(ed_problem_cube(&o, &ds, &kt, &info, &e) == 0, "cube: %s", e.msg);
    ed_mesh *m = &ds.mesh;
    CHECK(m->nt == 6000 && m->nv == 1331, "res 10: %d tets %d vertices", m->nt, m->nv);
    double vmin = INFINITY;
    for (int t = 0; t < m->nt; t++)
        vmin = fmin(vmin, ed_tet_signed_volume(m->X, m->tet + 4 * t));
    CHECK(vmin > 0, "all tets positively oriented (min volume %g)", vmin);
    CHECK_CLOSE(vol_sum(m), 1.0, 1e-12, "volume");
    CHECK(m->nsurf == 602, "surface vertices %d", m->nsurf);
    CHECK(ds.nsamples == 3, "samples %d", ds.nsamples);
    CHECK(ds.mat.param == ED_PARAM_BULK && ds.mat.model == ED_NEOHOOKEAN && ds.mat.mu == 1.0,
          "material");
    int nstiff = 0, bad_k = 0;
    for (int t = 0; t < m->nt; t++) {
        nstiff += kt[t] == 20.0;
        bad_k += !(kt[t] == 20.0 || kt[t] == 2.0) || ds.k0[t] != 2.0;
    }
    CHECK(nstiff == 4 * 4 * 4 * 6 && bad_k == 0, "stiff block: %d tets, %d bad", nstiff, bad_k);
    CHECK(ds.kmin == 0.2 && ds.kmax == 200 && ds.noise == -1 && ds.gravity[0] == 0 &&
              ds.gravity[1] == 0 && ds.gravity[2] == 0,
          "constants");
    for (int j = 0; j < ds.nsamples; j++) {
        ed_sample *s = &ds.samples[j];
        int a = j % 3, off = 0;
        CHECK(s->nspring == 121, "sample %d: %d springs", j, s->nspring);
        for (int i = 0; i < s->nspring; i++) {
            const double *x = m->X + 3 * s->spring_v[i];
            off += x[a] != 0.0 || memcmp(x, s->anchor + 3 * i, 3 * sizeof *x) != 0 ||
                   !(s->stiffness[i] > 0);
        }
        CHECK(off == 0, "sample %d: springs on the face x%d = 0 at rest (%d off)", j, a, off);
        double F[3] = {0, 0, 0};
        off = 0;
        for (int i = 0; i < s->nforce; i++) {
            for (int d = 0; d < 3; d++)
                F[d] += s->force[3 * i + d];
            off += m->X[3 * s->force_v[i] + a] != 1.0;
        }
        CHECK(s->nforce == 121 && off == 0, "sample %d: %d forces, %d off the face", j, s->nforce,
              off);
        CHECK_CLOSE(F[a], 0.3, 1e-12, "total pull");
        CHECK(fabs(F[(a + 1) % 3]) + fabs(F[(a + 2) % 3]) == 0, "pull along the axis only");
        CHECK(s->nmarker == m->nsurf && memcmp(s->marker_v, m->surf, sizeof(int) * 602) == 0,
              "sample %d: markers are the surface vertices", j);
        double mz = 0;
        for (int i = 0; i < 3 * s->nmarker; i++)
            mz += fabs(s->marker[i]);
        CHECK(mz == 0, "marker positions zero");
    }
    json_error_t je;
    json_t *ji = json_loads(info, 0, &je);
    CHECK(ji && json_integer_value(json_object_get(ji, "tets")) == 6000, "info JSON: %s",
          ji ? "" : je.text);
    json_decref(ji);
    free_all(&ds, kt, info);

    /* A marker subset: seeded, ascending, surface vertices only. */
    o.markers = 50;
    CHECK(ed_problem_cube(&o, &ds, &kt, &info, &e) == 0, "cube markers: %s", e.msg);
    int ok = ds.samples[0].nmarker == 50;
    for (int i = 0; ok && i < 50; i++) {
        int v = ds.samples[0].marker_v[i];
        ok = (i == 0 || v > ds.samples[0].marker_v[i - 1]);
        int on = 0;
        for (int q = 0; q < ds.mesh.nsurf; q++)
            on |= ds.mesh.surf[q] == v;
        ok &= on;
    }
    CHECK(ok, "50 ascending surface markers");
    free_all(&ds, kt, info);

    /* Default size: exactly the paper's 162,000 tets. */
    ed_gen_opts o2 = {.seed = 1};
    double t0 = ed_now();
    CHECK(ed_problem_cube(&o2, &ds, &kt, &info, &e) == 0, "cube 30: %s", e.msg);
    CHECK(ds.mesh.nt == 162000 && ds.mesh.nv == 29791 && ds.mesh.nsurf == 5402,
          "res 30: %d tets %d vertices %d surface", ds.mesh.nt, ds.mesh.nv, ds.mesh.nsurf);
    CHECK_CLOSE(vol_sum(&ds.mesh), 1.0, 1e-11, "volume 30");
    printf("cube 30: %d tets in %.2f s\n", ds.mesh.nt, ed_now() - t0);
    free_all(&ds, kt, info);
}

static int same_samples(const ed_dataset *a, const ed_dataset *b)
{
    if (a->nsamples != b->nsamples)
        return 0;
    for (int j = 0; j < a->nsamples; j++) {
        const ed_sample *s = &a->samples[j], *t = &b->samples[j];
        if (s->nforce != t->nforce || s->nspring != t->nspring || s->nmarker != t->nmarker)
            return 0;
        if (memcmp(s->force_v, t->force_v, sizeof(int) * s->nforce) ||
            memcmp(s->force, t->force, sizeof(double) * 3 * s->nforce) ||
            memcmp(s->spring_v, t->spring_v, sizeof(int) * s->nspring) ||
            memcmp(s->stiffness, t->stiffness, sizeof(double) * s->nspring) ||
            memcmp(s->marker_v, t->marker_v, sizeof(int) * s->nmarker))
            return 0;
    }
    return 1;
}

static void test_teddy(void)
{
    ed_gen_opts o = {.tets = 8000, .samples = 2, .seed = 7, .cache_dir = tpath("cache")};
    ed_dataset ds, ds2;
    double *kt, *kt2;
    char *info, *info2;
    ed_err e;
    double t0 = ed_now();
    if (ed_problem_teddy(&o, &ds, &kt, &info, &e) != 0) {
        CHECK(0, "teddy: %s", e.msg);
        return;
    }
    double t1 = ed_now();
    ed_mesh *m = &ds.mesh;
    CHECK(m->nt >= 6000 && m->nt <= 10000, "teddy --tets 8000: %d tets", m->nt);
    CHECK(ds.nsamples == 2, "samples");
    json_error_t je;
    json_t *ji = json_loads(info, 0, &je);
    CHECK(ji != NULL, "info JSON: %s", je.text);
    double mind = json_number_value(json_object_get(ji, "min_dihedral_deg"));
    double maxre = json_number_value(json_object_get(ji, "max_radius_edge"));
    CHECK(mind > 5, "min dihedral %g", mind);
    CHECK(maxre > 0 && isfinite(maxre), "max radius-edge %g", maxre);
    printf("teddy --tets 8000: %d tets, %d vertices, min dihedral %.2f, max radius-edge %.2f, "
           "%.2f s\n",
           m->nt, m->nv, mind, maxre, t1 - t0);
    json_t *candy = json_object_get(ji, "candy");
    double c[3], ax[3];
    for (int d = 0; d < 3; d++) {
        c[d] = json_number_value(json_array_get(json_object_get(candy, "center"), d));
        ax[d] = json_number_value(json_array_get(json_object_get(candy, "semi_axes"), d));
    }
    double le = json_number_value(json_object_get(ji, "mean_edge"));
    int ncandy = 0, mismatch = 0;
    double dmin = INFINITY;
    for (int t = 0; t < m->nt; t++) {
        double r = 0, cen[3] = {0, 0, 0};
        for (int k = 0; k < 4; k++)
            for (int d = 0; d < 3; d++)
                cen[d] += 0.25 * m->X[3 * m->tet[4 * t + k] + d];
        for (int d = 0; d < 3; d++)
            r += (cen[d] - c[d]) * (cen[d] - c[d]) / (ax[d] * ax[d]);
        int in = r < 1;
        mismatch += in != (kt[t] == 10.0) || !(kt[t] == 10.0 || kt[t] == 1.0) || ds.k0[t] != 1.0;
        if (kt[t] != 10.0)
            continue;
        ncandy++;
        for (int k = 0; k < 4; k++) {
            const double *p = m->X + 3 * m->tet[4 * t + k];
            for (int i = 0; i < m->nsurf; i++) {
                const double *q = m->X + 3 * m->surf[i];
                double dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
                dmin = fmin(dmin, sqrt(dx * dx + dy * dy + dz * dz));
            }
        }
    }
    CHECK(ncandy > 20, "candy tets %d", ncandy);
    CHECK(mismatch == 0, "%d tets disagree with the candy ellipsoid", mismatch);
    double clearance = json_number_value(json_object_get(candy, "clearance"));
    CHECK(clearance > 0 && dmin >= clearance, "candy vertex %.4g from the surface (< %.4g)", dmin,
          clearance);
    CHECK(dmin > le, "candy vertex %.4g from the surface, less than an edge (%.4g)", dmin, le);
    CHECK(ds.mat.param == ED_PARAM_SHEAR && ds.mat.lambda_per_mu == 4.0, "material");
    CHECK(ds.gravity[1] < 0 && ds.density > 0, "gravity");
    double ymin = INFINITY, ymax = -INFINITY;
    for (int v = 0; v < m->nv; v++) {
        ymin = fmin(ymin, m->X[3 * v + 1]);
        ymax = fmax(ymax, m->X[3 * v + 1]);
    }
    double fmag = json_number_value(json_object_get(ji, "contact_force"));
    for (int j = 0; j < ds.nsamples; j++) {
        ed_sample *s = &ds.samples[j];
        int off = 0;
        for (int i = 0; i < s->nspring; i++)
            off += m->X[3 * s->spring_v[i] + 1] >= ymin + 0.04 * (ymax - ymin);
        CHECK(s->nspring > 10 && off == 0, "sample %d: %d springs, %d above the feet", j,
              s->nspring, off);
        double F[3] = {0, 0, 0};
        for (int i = 0; i < s->nforce; i++)
            for (int d = 0; d < 3; d++)
                F[d] += s->force[3 * i + d];
        CHECK(s->nforce == 8, "sample %d: %d contact vertices", j, s->nforce);
        CHECK_CLOSE(sqrt(F[0] * F[0] + F[1] * F[1] + F[2] * F[2]), fmag, 1e-12, "contact force");
        CHECK(m->X[3 * s->force_v[0] + 1] > ymin + 0.25 * (ymax - ymin), "contact above the legs");
        CHECK(s->nmarker == m->nsurf, "markers = surface vertices");
    }
    json_decref(ji);

    /* The same seed again (now from the mesh cache): identical. */
    double t2 = ed_now();
    CHECK(ed_problem_teddy(&o, &ds2, &kt2, &info2, &e) == 0, "teddy again: %s", e.msg);
    printf("teddy --tets 8000 from the cache: %.2f s\n", ed_now() - t2);
    CHECK(ds2.mesh.nt == m->nt && ds2.mesh.nv == m->nv &&
              memcmp(ds2.mesh.X, m->X, sizeof(double) * 3 * m->nv) == 0 &&
              memcmp(ds2.mesh.tet, m->tet, sizeof(int) * 4 * m->nt) == 0,
          "same mesh");
    CHECK(memcmp(kt, kt2, sizeof(double) * m->nt) == 0, "same truth");
    CHECK(same_samples(&ds, &ds2), "same samples");
    CHECK(strcmp(info, info2) == 0, "same generator info (fresh mesh vs cached)");
    free_all(&ds2, kt2, info2);

    /* Another seed: other contact points. */
    o.seed = 8;
    CHECK(ed_problem_teddy(&o, &ds2, &kt2, &info2, &e) == 0, "teddy seed 8: %s", e.msg);
    CHECK(ds2.nsamples == 2 && ds2.samples[0].force_v[0] != ds.samples[0].force_v[0] &&
              ds2.samples[1].force_v[0] != ds.samples[1].force_v[0],
          "another seed moves the contacts");
    CHECK(memcmp(kt, kt2, sizeof(double) * m->nt) == 0, "the truth does not depend on the seed");
    free_all(&ds2, kt2, info2);
    free_all(&ds, kt, info);
}

static void test_skull(void)
{
    ed_gen_opts o = {.tets = 8000, .seed = 3}; /* cache_dir NULL: a temporary folder */
    ed_dataset ds;
    double *kt;
    char *info;
    ed_err e;
    double t0 = ed_now();
    if (ed_problem_skull(&o, &ds, &kt, &info, &e) != 0) {
        CHECK(0, "skull: %s", e.msg);
        return;
    }
    ed_mesh *m = &ds.mesh;
    printf("skull --tets 8000: %d tets, %d vertices, %.2f s\n", m->nt, m->nv, ed_now() - t0);
    CHECK(m->nt >= 6000 && m->nt <= 10000, "skull --tets 8000: %d tets", m->nt);
    CHECK(m->nt % 6 == 0, "six tets per cell");
    CHECK(ds.nsamples == 168, "default samples %d", ds.nsamples);
    double kb = INFINITY, ks = -INFINITY;
    int nbone = 0;
    for (int t = 0; t < m->nt; t++) {
        if (kt[t] > 1.5) {
            nbone++;
            kb = fmin(kb, kt[t]);
        } else {
            ks = fmax(ks, kt[t]);
        }
    }
    CHECK(nbone > 0 && nbone < m->nt, "bone tets %d of %d", nbone, m->nt);
    CHECK(kb >= 10 * ks, "bone %g vs tissue %g", kb, ks);
    double zmin = INFINITY, zmax = -INFINITY;
    for (int v = 0; v < m->nv; v++) {
        zmin = fmin(zmin, m->X[3 * v + 2]);
        zmax = fmax(zmax, m->X[3 * v + 2]);
    }
    int off = 0, nbottom = 0;
    for (int i = 0; i < ds.samples[0].nspring; i++) {
        double z = m->X[3 * ds.samples[0].spring_v[i] + 2];
        off += z >= zmin + 0.1 * (zmax - zmin);
        nbottom += z == zmin;
    }
    CHECK(ds.samples[0].nspring >= 20 && off == 0 && nbottom > 0,
          "%d springs in the lowest tenth (%d above, %d on the bottom layer)",
          ds.samples[0].nspring, off, nbottom);
    /* Contacts: outer surface, above the lowest quarter, inward. */
    int badc = 0;
    for (int j = 0; j < ds.nsamples; j++) {
        const ed_sample *s = &ds.samples[j];
        badc += s->nforce != 8 || m->X[3 * s->force_v[0] + 2] <= zmin + 0.25 * (zmax - zmin);
    }
    CHECK(badc == 0, "%d contacts off the rules", badc);
    CHECK(strcmp(ds.units_length, "mm") == 0, "units");

    /* Deterministic for a seed. */
    ed_dataset ds2;
    double *kt2;
    char *info2;
    CHECK(ed_problem_skull(&o, &ds2, &kt2, &info2, &e) == 0, "skull again: %s", e.msg);
    CHECK(ds2.mesh.nt == m->nt && memcmp(ds2.mesh.X, m->X, sizeof(double) * 3 * m->nv) == 0 &&
              memcmp(kt, kt2, sizeof(double) * m->nt) == 0 && same_samples(&ds, &ds2) &&
              strcmp(info, info2) == 0,
          "skull: same seed, same output");
    free_all(&ds2, kt2, info2);
    free_all(&ds, kt, info);
}

static void run_full(const char *cache)
{
    ed_gen_opts o = {.seed = 1, .cache_dir = cache, .verbose = 1};
    ed_dataset ds;
    double *kt;
    char *info;
    ed_err e;
    double t0 = ed_now();
    if (ed_problem_teddy(&o, &ds, &kt, &info, &e) != 0) {
        fprintf(stderr, "teddy: %s\n", e.msg);
    } else {
        printf("teddy: %.2f s\n%s\n", ed_now() - t0, info);
        free_all(&ds, kt, info);
    }
    t0 = ed_now();
    if (ed_problem_skull(&o, &ds, &kt, &info, &e) != 0) {
        fprintf(stderr, "skull: %s\n", e.msg);
    } else {
        printf("skull: %.2f s\n%s\n", ed_now() - t0, info);
        free_all(&ds, kt, info);
    }
}

static void remove_tree(const char *dir)
{
    char cmd[1200];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", dir);
}

int main(int argc, char **argv)
{
    if (argc > 1 && !strcmp(argv[1], "full")) {
        run_full(argc > 2 ? argv[2] : NULL);
        return 0;
    }
    const char *t = getenv("TMPDIR");
    snprintf(tmpdir, sizeof tmpdir, "%s/test_problems-XXXXXX", t && *t ? t : "/tmp");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    test_off();
    test_inr();
    test_cube();
    if (!ed_gen_file_exists(ed_gen_archive())) {
        printf("skipping teddy and skull: %s not found\n", ed_gen_archive());
    } else {
        test_teddy();
        test_skull();
    }
    remove_tree(tmpdir);
    return check_done();
}
