/* The teddy example (paper Table 2): a soft bear with a stiff "candy" hidden
 * in its belly, poked at one surface spot per sample, standing on stiffly
 * sprung feet under gravity.
 *
 *   surface  CGAL's data/meshes/bear.off (13,826 vertices, 27,648 triangles,
 *            about [-0.67,0.68] x [-0.73,0.94] x [-0.33,0.33], up = +y)
 *   mesh     Gmsh remesh of the discrete surface (ClassifySurfaces at 40
 *            degrees, CreateGeometry), uniform size h, Delaunay 3D with the
 *            default optimizer (Debian's Gmsh has no Netgen); h from the
 *            target tet count (default 49,000; o->tets overrides), corrected
 *            once if the first mesh misses by more than 10%. Cached as
 *            CACHE/teddy-gmsh-v1-tN.node/.ele.
 *   model    neo-Hookean, k = shear modulus mu, lambda = 4 mu (nu = 0.4)
 *   truth    mu = 1 kPa; 10 kPa inside the candy ellipsoid (tet centroids),
 *            centred at the body's centroid (in the belly, below the head),
 *            semi-axes shrunk from (0.16, 0.095, 0.21) x the bounding box
 *            until every vertex of every candy tet lies at least 6 cm from
 *            the nearest surface vertex (so the candy barely depends on
 *            the mesh resolution)
 *   k0       1 everywhere; range [0.1, 100]
 *   springs  surface vertices with y < ymin + 0.04 H held at rest by springs
 *            of stiffness 1e3 * mu_soft * mean edge length (a thousand times
 *            the elastic stiffness at a vertex, ~ mu h)
 *   gravity  (0, -9.81, 0) m/s^2; density rho = 0.02 mu_soft / (g H), so
 *            rho g H / mu = 0.02: a small but visible sag. With lengths in m
 *            and stiffness in kPa (kN/m^2), forces are in kN and rho in t/m^3
 *            (1.2 kg/m^3: not a physical bear, a chosen sag).
 *   sample j one contact at a seeded random surface vertex above the lowest
 *            quarter of the height and within 45 cm of the candy's centre
 *            (the torso), spread apart by best-candidate sampling
 *            (10 tries); the force 0.015 mu_soft L^2, L = 0.3 * width, is
 *            shared by the 8 nearest like-facing surface vertices with
 *            Gaussian weights, along the inward normal (gen_util.c)
 *   markers  the surface vertices (or a seeded random subset of o->markers) */
#ifndef EDBENCH_NO_GMSH
#include <gmshc.h>
#else
#define GMSH_API_VERSION "none (mesh from the cache)"
#endif
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gen_util.h"
#include "log.h"
#include "mesh_io.h"
#include "problems.h"

#define TEDDY_MU_SOFT 1.0
#define TEDDY_MU_CANDY 10.0
#define TEDDY_LAMBDA_PER_MU 4.0
#define TEDDY_TARGET 49000
#define TEDDY_PATCH 8
#define TEDDY_G 9.81
/* The candy's geometry does not depend on the mesh: its tets (centroid
 * inside the ellipsoid) keep every vertex this far (m) from the surface. */
#define TEDDY_CANDY_CLEARANCE 0.06
/* Contacts touch the torso, within this distance (m) of the candy's centre,
 * where the data can see the candy (the paper's Fig. 4 touches the body). */
#define TEDDY_CONTACT_RADIUS 0.45

/* Tets per unit volume times h^3, measured on the bear with this pipeline
 * (35,281 tets at size 0.0402 for a volume of 0.4797; DESIGN.md's 49,802 at
 * 0.04 came from merging an STL); a regular tet would give 6 sqrt(2) = 8.49. */
#define TEDDY_TETS_H3_PER_VOL 4.78

/* Gmsh 4.8 leaks its discrete-geometry objects at gmshFinalize (about
 * 0.8 MB per mesh, all inside libgmsh). In AddressSanitizer builds that
 * would fail every program that meshes the teddy, so LeakSanitizer is told
 * to ignore leaks allocated inside libgmsh. */
#if defined(__SANITIZE_ADDRESS__)
const char *__lsan_default_suppressions(void);
const char *__lsan_default_suppressions(void)
{
    return "leak:libgmsh.so\n";
}
#endif

static double surface_volume(const ed_surface *s)
{
    double v = 0;
    for (int t = 0; t < s->nf; t++) {
        const double *a = s->X + 3 * (size_t)s->tri[3 * t],
                     *b = s->X + 3 * (size_t)s->tri[3 * t + 1],
                     *c = s->X + 3 * (size_t)s->tri[3 * t + 2];
        v += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
              a[2] * (b[0] * c[1] - b[1] * c[0])) /
             6.0;
    }
    return fabs(v);
}

#ifndef EDBENCH_NO_GMSH
static int gmsh_fail(const char *what, int ierr, ed_err *err)
{
    char *msg = NULL;
    int ie2 = 0;
    gmshLoggerGetLastError(&msg, &ie2);
    ed_errf(err, "gmsh: %s failed (error %d)%s%s", what, ierr, msg && *msg ? ": " : "",
            msg ? msg : "");
    if (msg)
        gmshFree(msg);
    return -1;
}

#define GMSH_CHECK(what)                                                                           \
    do {                                                                                           \
        if (ierr) {                                                                                \
            gmsh_fail(what, ierr, err);                                                            \
            goto done;                                                                             \
        }                                                                                          \
    } while (0)

/* Remeshes the closed surface s into tets of uniform size h (fills nv, nt, X,
 * tet; vertices renumbered compactly in Gmsh node-tag order). */
static int gmsh_tetmesh(const ed_surface *s, double h, int verbose, ed_mesh *out, ed_err *err)
{
    memset(out, 0, sizeof *out);
    int rc = -1, ierr = 0;
    size_t *ntag = NULL, *etag = NULL, *enodes = NULL;
    size_t *gtags = NULL, ngtags = 0, *gen = NULL, ngen = 0, *gnodes = NULL, ngnodes = 0;
    double *gcoord = NULL, *gpar = NULL;
    size_t ngcoord = 0, ngpar = 0;
    int *dimTags = NULL;
    size_t ndimTags = 0;
    int *surf = NULL, *map = NULL;

    gmshInitialize(0, NULL, 0, &ierr);
    if (ierr)
        return ed_errf(err, "gmsh: initialization failed (error %d)", ierr);
    gmshOptionSetNumber("General.Terminal", verbose ? 1 : 0, &ierr);
    gmshOptionSetNumber("General.Verbosity", verbose ? 4 : 1, &ierr);
    /* One thread: the same mesh on every run. */
    gmshOptionSetNumber("General.NumThreads", 1, &ierr);
    gmshOptionSetNumber("Mesh.MaxNumThreads1D", 1, &ierr);
    gmshOptionSetNumber("Mesh.MaxNumThreads2D", 1, &ierr);
    gmshOptionSetNumber("Mesh.MaxNumThreads3D", 1, &ierr);
    ierr = 0;
    gmshModelAdd("teddy", &ierr);
    GMSH_CHECK("model add");

    /* The OFF surface as one discrete surface. */
    int stag = gmshModelAddDiscreteEntity(2, -1, NULL, 0, &ierr);
    GMSH_CHECK("add discrete surface");
    ntag = malloc(sizeof *ntag * (size_t)s->nv);
    etag = malloc(sizeof *etag * (size_t)s->nf);
    enodes = malloc(sizeof *enodes * 3 * (size_t)s->nf);
    if (!ntag || !etag || !enodes) {
        ed_errf(err, "teddy: out of memory");
        goto done;
    }
    for (int i = 0; i < s->nv; i++)
        ntag[i] = (size_t)i + 1;
    for (int f = 0; f < s->nf; f++) {
        etag[f] = (size_t)f + 1;
        for (int k = 0; k < 3; k++)
            enodes[3 * (size_t)f + k] = (size_t)s->tri[3 * f + k] + 1;
    }
    gmshModelMeshAddNodes(2, stag, ntag, (size_t)s->nv, s->X, 3 * (size_t)s->nv, NULL, 0, &ierr);
    GMSH_CHECK("add surface nodes");
    gmshModelMeshAddElementsByType(stag, 2, etag, (size_t)s->nf, enodes, 3 * (size_t)s->nf, &ierr);
    GMSH_CHECK("add surface triangles");

    const double pi = 3.14159265358979323846;
    gmshModelMeshClassifySurfaces(40 * pi / 180, 1, 1, pi, 1, &ierr);
    GMSH_CHECK("classifySurfaces");
    gmshModelMeshCreateGeometry(NULL, 0, &ierr);
    GMSH_CHECK("createGeometry");
    gmshModelGetEntities(&dimTags, &ndimTags, 2, &ierr);
    GMSH_CHECK("getEntities");
    size_t nsurf = ndimTags / 2;
    surf = malloc(sizeof *surf * (nsurf ? nsurf : 1));
    if (!surf) {
        ed_errf(err, "teddy: out of memory");
        goto done;
    }
    for (size_t i = 0; i < nsurf; i++)
        surf[i] = dimTags[2 * i + 1];
    int loop = gmshModelGeoAddSurfaceLoop(surf, nsurf, -1, &ierr);
    GMSH_CHECK("addSurfaceLoop");
    gmshModelGeoAddVolume(&loop, 1, -1, &ierr);
    GMSH_CHECK("addVolume");
    gmshModelGeoSynchronize(&ierr);
    GMSH_CHECK("synchronize");

    gmshOptionSetNumber("Mesh.MeshSizeMin", h, &ierr);
    gmshOptionSetNumber("Mesh.MeshSizeMax", h, &ierr);
    gmshOptionSetNumber("Mesh.MeshSizeFromPoints", 0, &ierr);
    gmshOptionSetNumber("Mesh.MeshSizeFromCurvature", 0, &ierr);
    gmshOptionSetNumber("Mesh.MeshSizeExtendFromBoundary", 0, &ierr);
    gmshOptionSetNumber("Mesh.Algorithm", 6, &ierr);   /* Frontal-Delaunay 2D */
    gmshOptionSetNumber("Mesh.Algorithm3D", 1, &ierr); /* Delaunay 3D */
    gmshOptionSetNumber("Mesh.Optimize", 1, &ierr);
    GMSH_CHECK("mesh options");
    gmshModelMeshGenerate(3, &ierr);
    GMSH_CHECK("mesh generate 3D");

    gmshModelMeshGetNodes(&gtags, &ngtags, &gcoord, &ngcoord, &gpar, &ngpar, -1, -1, 0, 0, &ierr);
    GMSH_CHECK("getNodes");
    gmshModelMeshGetElementsByType(4, &gen, &ngen, &gnodes, &ngnodes, -1, 0, 1, &ierr);
    GMSH_CHECK("getElementsByType(tet)");
    if (ngen == 0 || ngnodes != 4 * ngen) {
        ed_errf(err, "gmsh: the volume mesh has no tetrahedra");
        goto done;
    }
    size_t maxtag = 0;
    for (size_t i = 0; i < ngtags; i++)
        if (gtags[i] > maxtag)
            maxtag = gtags[i];
    /* map: node tag -> gmsh node index, then -> compact index. */
    map = malloc(sizeof *map * (maxtag + 1));
    int *used = calloc(maxtag + 1, sizeof *used);
    if (!map || !used) {
        free(used);
        ed_errf(err, "teddy: out of memory");
        goto done;
    }
    for (size_t i = 0; i <= maxtag; i++)
        map[i] = -1;
    for (size_t i = 0; i < ngtags; i++)
        map[gtags[i]] = (int)i;
    for (size_t i = 0; i < ngnodes; i++) {
        if (gnodes[i] > maxtag || map[gnodes[i]] < 0) {
            free(used);
            ed_errf(err, "gmsh: a tetrahedron references unknown node %zu", gnodes[i]);
            goto done;
        }
        used[gnodes[i]] = 1;
    }
    int nv = 0;
    for (size_t t = 0; t <= maxtag; t++)
        if (used[t])
            used[t] = ++nv; /* 1-based compact id */
    out->X = malloc(sizeof *out->X * 3 * (size_t)nv);
    out->tet = malloc(sizeof *out->tet * ngnodes);
    if (!out->X || !out->tet) {
        free(used);
        ed_errf(err, "teddy: out of memory");
        goto done;
    }
    for (size_t t = 0; t <= maxtag; t++)
        if (used[t])
            memcpy(out->X + 3 * (size_t)(used[t] - 1), gcoord + 3 * (size_t)map[t],
                   3 * sizeof(double));
    for (size_t i = 0; i < ngnodes; i++)
        out->tet[i] = used[gnodes[i]] - 1;
    free(used);
    out->nv = nv;
    out->nt = (int)ngen;
    rc = 0;
done:
    if (rc != 0)
        ed_mesh_free(out);
    free(ntag);
    free(etag);
    free(enodes);
    free(surf);
    free(map);
    if (gtags)
        gmshFree(gtags);
    if (gcoord)
        gmshFree(gcoord);
    if (gpar)
        gmshFree(gpar);
    if (gen)
        gmshFree(gen);
    if (gnodes)
        gmshFree(gnodes);
    if (dimTags)
        gmshFree(dimTags);
    gmshFinalize(&ierr);
    return rc;
}
#else
/* A build without Gmsh (EDBENCH_GMSH=OFF, e.g. for a GPU machine) reads
 * the teddy mesh from the cache only. */
static int gmsh_tetmesh(const ed_surface *s, double h, int verbose, ed_mesh *out, ed_err *err)
{
    (void)s;
    (void)h;
    (void)verbose;
    (void)out;
    return ed_errf(err, "teddy: this build has no Gmsh (EDBENCH_GMSH=OFF) and the mesh is not in "
                        "the cache; generate it once with a Gmsh build, same --tets and --cache");
}
#endif

/* The bear's tet mesh for a target count: from the cache, or by Gmsh (then
 * cached). *h_used gets the size (0 when read from the cache). */
static int teddy_mesh(const ed_gen_opts *o, const ed_gen_cache *cache, int target, ed_mesh *m,
                      double *h_used, int *from_cache, ed_err *err)
{
    char node[4400], ele[4400];
    snprintf(node, sizeof node, "%s/teddy-gmsh-v1-t%d.node", cache->dir, target);
    snprintf(ele, sizeof ele, "%s/teddy-gmsh-v1-t%d.ele", cache->dir, target);
    *h_used = 0;
    *from_cache = 0;
    if (ed_gen_file_exists(node) && ed_gen_file_exists(ele)) {
        if (ed_read_tetgen(node, ele, m, err) == 0) {
            *from_cache = 1;
            return 0;
        }
        if (o->verbose)
            fprintf(stderr, "teddy: ignoring the unreadable cache: %s\n", err->msg);
    }
    char off[4400];
    if (ed_gen_extract(cache, "data/meshes/bear.off", off, sizeof off, err) != 0)
        return -1;
    ed_surface s;
    if (ed_read_off(off, &s, err) != 0)
        return -1;
    double V = surface_volume(&s);
    double h = cbrt(TEDDY_TETS_H3_PER_VOL * V / target);
    for (int pass = 0; pass < 2; pass++) {
        double t0 = ed_now();
        if (gmsh_tetmesh(&s, h, o->verbose > 1, m, err) != 0) {
            ed_surface_free(&s);
            return -1;
        }
        double ratio = (double)m->nt / target;
        if (o->verbose)
            fprintf(stderr, "teddy: gmsh at size %.5g: %d tets, %d vertices (%.2f s)\n", h, m->nt,
                    m->nv, ed_now() - t0);
        if (pass == 1 || fabs(ratio - 1) <= 0.1)
            break;
        ed_mesh_free(m);
        h *= cbrt(ratio);
    }
    ed_surface_free(&s);
    *h_used = h;
    ed_err werr;
    if (ed_write_tetgen(node, ele, m, &werr) != 0 && o->verbose)
        fprintf(stderr, "teddy: cannot cache the mesh: %s\n", werr.msg);
    return 0;
}

int ed_problem_teddy(const ed_gen_opts *o, ed_dataset *ds, double **k_true, char **info,
                     ed_err *err)
{
    memset(ds, 0, sizeof *ds);
    *k_true = NULL;
    *info = NULL;
    double t_start = ed_now();
    int target = o->tets > 0 ? o->tets : TEDDY_TARGET;
    if (target < 500 || target > 5000000)
        return ed_errf(err, "teddy: --tets %d out of range [500, 5e6]", target);
    int nsamples = o->samples > 0 ? o->samples : 20;
    double *kt = NULL, *nrm = NULL, *dsurf = NULL;
    int *mv = NULL, *sv = NULL, *cand = NULL, *contact = NULL;
    double *cdir = NULL, *crad = NULL;
    int nmv = 0;
    ed_gen_buf ib = {0};
    ed_gen_cache cache;
    if (ed_gen_cache_open(o->cache_dir, &cache, err) != 0)
        return -1;

    double h_used = 0;
    int from_cache = 0;
    if (teddy_mesh(o, &cache, target, &ds->mesh, &h_used, &from_cache, err) != 0)
        goto fail;
    double t_mesh = ed_now() - t_start;
    ds->mesh.index_base = 1;
    int nflip = 0;
    if (ed_mesh_prepare(&ds->mesh, "teddy", &nflip, err) != 0)
        goto fail;
    ed_mesh *m = &ds->mesh;
    double mind, maxre;
    ed_mesh_quality(m, &mind, &maxre);

    snprintf(ds->name, sizeof ds->name, "teddy");
    ds->mat.model = ED_NEOHOOKEAN;
    ds->mat.param = ED_PARAM_SHEAR;
    ds->mat.mu = 0;
    ds->mat.lambda = 0;
    ds->mat.lambda_per_mu = TEDDY_LAMBDA_PER_MU;
    ds->mat.mu2 = 0;
    ed_material_finish(&ds->mat);

    double lo[3], hi[3];
    ed_gen_bounds(m, lo, hi);
    double ext[3] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
    double H = ext[1], width = ext[0];
    double le = ed_gen_mean_edge(m);

    /* ---- the candy ---- */
    double ctr[3] = {0, 0, 0}, vtot = 0;
    for (int t = 0; t < m->nt; t++)
        for (int k = 0; k < 4; k++)
            for (int d = 0; d < 3; d++)
                ctr[d] += 0.25 * m->vol[t] * m->X[3 * (size_t)m->tet[4 * t + k] + d];
    for (int t = 0; t < m->nt; t++)
        vtot += m->vol[t];
    for (int d = 0; d < 3; d++)
        ctr[d] /= vtot;
    dsurf = ed_calloc((size_t)m->nv, sizeof *dsurf, err);
    kt = ed_calloc((size_t)m->nt, sizeof *kt, err);
    ds->k0 = ed_calloc((size_t)m->nt, sizeof *ds->k0, err);
    if (!dsurf || !kt || !ds->k0)
        goto fail;
    for (int v = 0; v < m->nv; v++) {
        double best = INFINITY;
        const double *p = m->X + 3 * (size_t)v;
        for (int i = 0; i < m->nsurf; i++) {
            const double *q = m->X + 3 * (size_t)m->surf[i];
            double dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
            double d = dx * dx + dy * dy + dz * dz;
            if (d < best)
                best = d;
        }
        dsurf[v] = sqrt(best);
    }
    double ax[3] = {0.16 * ext[0], 0.095 * ext[1], 0.21 * ext[2]};
    int ncandy = 0, shrinks = 0;
    double candy_min_dist = INFINITY, candy_vol = 0;
    for (;; shrinks++) {
        int ok = 1;
        ncandy = 0;
        candy_min_dist = INFINITY;
        candy_vol = 0;
        for (int t = 0; t < m->nt; t++) {
            double c[3] = {0, 0, 0};
            for (int k = 0; k < 4; k++)
                for (int d = 0; d < 3; d++)
                    c[d] += 0.25 * m->X[3 * (size_t)m->tet[4 * t + k] + d];
            double r = 0;
            for (int d = 0; d < 3; d++)
                r += (c[d] - ctr[d]) * (c[d] - ctr[d]) / (ax[d] * ax[d]);
            int in = r < 1;
            kt[t] = in ? TEDDY_MU_CANDY : TEDDY_MU_SOFT;
            ds->k0[t] = TEDDY_MU_SOFT;
            if (!in)
                continue;
            ncandy++;
            candy_vol += m->vol[t];
            for (int k = 0; k < 4; k++) {
                double d = dsurf[m->tet[4 * t + k]];
                if (d < candy_min_dist)
                    candy_min_dist = d;
                if (d < TEDDY_CANDY_CLEARANCE)
                    ok = 0;
            }
        }
        if (ok || shrinks >= 60)
            break;
        for (int d = 0; d < 3; d++)
            ax[d] *= 0.95;
    }
    if (ncandy == 0 || candy_min_dist < TEDDY_CANDY_CLEARANCE) {
        ed_errf(err, "teddy: cannot place the candy %.3g inside the surface",
                TEDDY_CANDY_CLEARANCE);
        goto fail;
    }

    /* ---- samples ---- */
    if (ed_gen_vertex_normals(m, &nrm, err) != 0)
        goto fail;
    ed_rng rng;
    ed_rng_seed(&rng, o->seed, ED_STREAM_MARKERS);
    if (ed_gen_markers(m, o->markers, &rng, &mv, &nmv, err) != 0)
        goto fail;
    sv = ed_calloc((size_t)m->nsurf, sizeof *sv, err);
    cand = ed_calloc((size_t)m->nsurf, sizeof *cand, err);
    contact = ed_calloc((size_t)nsamples, sizeof *contact, err);
    cdir = ed_calloc(3 * (size_t)nsamples, sizeof *cdir, err);
    crad = ed_calloc((size_t)nsamples, sizeof *crad, err);
    ds->samples = ed_calloc((size_t)nsamples, sizeof *ds->samples, err);
    if (!sv || !cand || !contact || !cdir || !crad || !ds->samples)
        goto fail;
    ds->nsamples = nsamples;
    int nsv = 0, ncand = 0;
    for (int i = 0; i < m->nsurf; i++) {
        int v = m->surf[i];
        double y = m->X[3 * (size_t)v + 1];
        const double *p = m->X + 3 * (size_t)v;
        double dc = sqrt((p[0] - ctr[0]) * (p[0] - ctr[0]) + (p[1] - ctr[1]) * (p[1] - ctr[1]) +
                         (p[2] - ctr[2]) * (p[2] - ctr[2]));
        if (y < lo[1] + 0.04 * H)
            sv[nsv++] = v;
        else if (y > lo[1] + 0.25 * H && dc < TEDDY_CONTACT_RADIUS)
            cand[ncand++] = v;
    }
    if (nsv < 3 || ncand < nsamples) {
        ed_errf(err, "teddy: too few spring (%d) or contact (%d) vertices", nsv, ncand);
        goto fail;
    }
    double kspring = 1e3 * TEDDY_MU_SOFT * le;
    /* 0.015 mu L^2 (a tenth of the first estimate 0.15 mu L^2): measured with
     * the Newton solver on torso contacts, it moves the bear by 2-12% of its
     * height (median ~5%), converging in 8-11 steps; 0.15 mu L^2 folded the
     * bear over (up to 100% of its height) and some solves failed. */
    double L = 0.3 * width, fmag = 0.015 * TEDDY_MU_SOFT * L * L;
    ed_rng_seed(&rng, o->seed, ED_STREAM_CONTACTS);
    ed_gen_pick_spread(m, cand, ncand, nsamples, 10, &rng, contact);
    for (int j = 0; j < nsamples; j++) {
        ed_sample *s = &ds->samples[j];
        if (ed_gen_sample_springs(s, m, sv, nsv, kspring, err) != 0 ||
            ed_gen_sample_contact(s, m, nrm, contact[j], TEDDY_PATCH, fmag, cdir + 3 * j, crad + j,
                                  err) != 0 ||
            ed_gen_sample_markers(s, mv, nmv, err) != 0)
            goto fail;
    }

    ds->gravity[0] = 0;
    ds->gravity[1] = -TEDDY_G;
    ds->gravity[2] = 0;
    ds->density = 0.02 * TEDDY_MU_SOFT / (TEDDY_G * H);
    ds->kmin = 0.1;
    ds->kmax = 100;
    /* Regularization defaults, the rule of every generator (problem_cube.c):
     * tau1 = 0, tau2 = 1e3 L^2, tau3 = 1e-4 / L with L the largest extent. */
    double Lb = fmax(ext[0], fmax(ext[1], ext[2]));
    ds->reg.tau1 = 0;
    ds->reg.tau2 = 1e3 * Lb * Lb;
    ds->reg.tau3 = 1e-4 / Lb;
    ds->noise = -1;
    snprintf(ds->units_length, sizeof ds->units_length, "m");
    snprintf(ds->units_stiffness, sizeof ds->units_stiffness, "kPa");

    ed_gen_printf(&ib,
                  "{\"generator\": \"teddy\", \"source\": \"%s:data/meshes/bear.off\", "
                  "\"mesher\": \"gmsh %s\", \"target_tets\": %d, "
                  "\"tets\": %d, \"vertices\": %d, "
                  "\"surface_vertices\": %d, \"flipped\": %d, \"mean_edge\": %.6g, "
                  "\"min_dihedral_deg\": %.6g, \"max_radius_edge\": %.6g, "
                  "\"bounds\": [[%.6g, %.6g, %.6g], [%.6g, %.6g, %.6g]], "
                  "\"mu_soft\": %g, \"mu_candy\": %g, \"lambda_per_mu\": %g, "
                  "\"candy\": {\"center\": [%.6g, %.6g, %.6g], \"semi_axes\": [%.6g, %.6g, %.6g], "
                  "\"tets\": %d, \"volume\": %.6g, \"shrinks\": %d, "
                  "\"min_vertex_surface_distance\": %.6g, \"clearance\": %g}, "
                  "\"springs\": %d, \"spring_stiffness\": %.6g, \"gravity\": [0, %g, 0], "
                  "\"density\": %.6g, \"density_units\": \"t/m^3\", \"contact_force\": %.17g, "
                  "\"markers\": %d, \"seed\": %lu, \"contacts\": [",
                  ed_gen_archive(), GMSH_API_VERSION, target, m->nt, m->nv, m->nsurf, nflip, le,
                  mind, maxre, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2], TEDDY_MU_SOFT,
                  TEDDY_MU_CANDY, TEDDY_LAMBDA_PER_MU, ctr[0], ctr[1], ctr[2], ax[0], ax[1], ax[2],
                  ncandy, candy_vol, shrinks, candy_min_dist, TEDDY_CANDY_CLEARANCE, nsv, kspring,
                  -TEDDY_G, ds->density, fmag, nmv, o->seed);
    for (int j = 0; j < nsamples; j++) {
        const double *p = m->X + 3 * (size_t)contact[j];
        ed_gen_printf(&ib,
                      "%s{\"sample\": %d, \"vertex\": %d, \"position\": [%.6g, %.6g, %.6g], "
                      "\"direction\": [%.6g, %.6g, %.6g], \"patch_vertices\": %d, "
                      "\"patch_radius\": %.6g}",
                      j ? ", " : "", j, contact[j], p[0], p[1], p[2], cdir[3 * j], cdir[3 * j + 1],
                      cdir[3 * j + 2], ds->samples[j].nforce, crad[j]);
    }
    /* timings go to the log, not to truth/: the same seed gives the same files */
    ed_gen_printf(&ib, "]}");
    ed_log(1, "teddy: mesh %s (size %.4g) in %.2f s, generator %.2f s",
           from_cache ? "from the cache" : "by Gmsh", h_used, t_mesh, ed_now() - t_start);
    *info = ed_gen_buf_take(&ib, err);
    if (!*info)
        goto fail;
    if (o->verbose)
        fprintf(stderr,
                "teddy: %d tets, %d vertices, min dihedral %.2f deg, max radius-edge %.2f, "
                "%d candy tets, %.2f s\n",
                m->nt, m->nv, mind, maxre, ncandy, ed_now() - t_start);
    free(nrm);
    free(dsurf);
    free(mv);
    free(sv);
    free(cand);
    free(contact);
    free(cdir);
    free(crad);
    ed_gen_cache_close(&cache);
    *k_true = kt;
    return 0;
fail:
    free(ib.s);
    free(kt);
    free(nrm);
    free(dsurf);
    free(mv);
    free(sv);
    free(cand);
    free(contact);
    free(cdir);
    free(crad);
    ed_gen_cache_close(&cache);
    ed_gen_dataset_clear(ds);
    return -1;
}
