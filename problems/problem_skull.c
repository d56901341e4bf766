/* The skull example (paper Table 2): a stiff skull under a soft tissue
 * layer, poked at one outer-surface spot per sample, held at its base.
 *
 *   image    CGAL's data/images/skull_2.9.inr: 64^3 floats, voxel
 *            3.94 x 3.94 x 3.65 mm, bone where the value exceeds 2.9
 *   mesh     a Kuhn lattice (6 tets per cell, gen_util.c) of isotropic
 *            spacing s: a cell is bone when the trilinear image value at its
 *            centre exceeds 2.9; tissue is every other cell within
 *            T = max(2.5 mean voxel sizes, s) of a bone cell centre (a ball
 *            dilation, about 9.6 mm); the largest 6-connected component of
 *            bone and tissue is kept (cavities are not filled). s is solved
 *            for so that 6 x cells is within 2% of the target (default
 *            130,000 tets; o->tets overrides), by a few secant steps on
 *            log(cells) against log(s).
 *   model    neo-Hookean, k = shear modulus, lambda = 4 mu (nu = 0.4)
 *   truth    tissue mu = 1 kPa, bone mu = 20 kPa
 *   k0       1 everywhere; range [0.1, 100]
 *   springs  the vertices in the lowest tenth of the height (z < zmin +
 *            0.1 H: jaw and base; the bottom layer alone lets the skull tip
 *            over) held at rest by springs of stiffness 1e3 * mu_tissue * s
 *   sample j one contact at a seeded random outer-surface vertex above the
 *            lowest quarter of the height, spread apart by best-candidate
 *            sampling; "outer" means a ray from the vertex along its outward
 *            normal leaves the grid without meeting the body (so not the
 *            cranial cavity or other pockets). The total force
 *            0.25 mu_tissue pi (7.5 mm)^2 = 44 mN (a pressure of a quarter of
 *            the tissue's shear modulus over a patch of radius 7.5 mm) is
 *            shared by the 8 nearest like-facing surface vertices
 *            (gen_util.c), along the inward normal. On the full lattice the
 *            contact moves 2-3 mm (about 1% of the size, a quarter of the
 *            tissue layer).
 *   markers  the surface vertices (or a seeded random subset of o->markers)
 *   units    length mm (as in the image), stiffness kPa, so forces are in
 *            mN (kPa mm^2); no gravity (density 1 declared). The mesh is
 *            centred on the origin; info's image_frame_offset maps it back
 *            (image position = mesh position + offset). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gen_util.h"
#include "log.h"
#include "mesh_io.h"
#include "problems.h"

#define SKULL_ISO 2.9f
#define SKULL_MU_TISSUE 1.0
#define SKULL_MU_BONE 20.0
#define SKULL_LAMBDA_PER_MU 4.0
#define SKULL_TARGET 130000
#define SKULL_PATCH 8
#define SKULL_TISSUE_VOXELS 2.5
/* Springs hold every vertex in the lowest tenth of the height (the jaw and
 * the base). Only the bottom layer (the tip of the chin, 13-37 vertices)
 * let the whole skull tip over under a contact: displacements of 20-46% of
 * the size and Newton failures on the 8,000-tet lattice; a tenth of the
 * height keeps them at 1-4% and Newton converges in 8-11 steps. */
#define SKULL_SUPPORT 0.1
/* Contact patch radius (mm) for the total force 0.25 mu_tissue pi a^2,
 * fixed so the load does not depend on the lattice spacing. */
#define SKULL_PATCH_RADIUS 7.5

static float sample_image(const ed_image *im, double x, double y, double z)
{
    double fx = x / im->vx, fy = y / im->vy, fz = z / im->vz;
    int i = (int)floor(fx), j = (int)floor(fy), k = (int)floor(fz);
    double ax = fx - i, ay = fy - j, az = fz - k;
    double v = 0;
    for (int c = 0; c < 8; c++) {
        int ii = i + (c & 1), jj = j + (c >> 1 & 1), kk = k + (c >> 2 & 1);
        if (ii < 0 || jj < 0 || kk < 0 || ii >= im->nx || jj >= im->ny || kk >= im->nz)
            continue; /* outside: background 0 */
        double w =
            ((c & 1) ? ax : 1 - ax) * ((c >> 1 & 1) ? ay : 1 - ay) * ((c >> 2 & 1) ? az : 1 - az);
        v += w * im->data[ii + (size_t)im->nx * (jj + (size_t)im->ny * kk)];
    }
    return (float)v;
}

typedef struct {
    int n[3];
    double origin[3], s, T;
    unsigned char *label; /* 0 empty, 1 tissue, 2 bone (largest component only) */
    size_t ncells;        /* selected */
    size_t nbone;
} skull_grid;

static void grid_free(skull_grid *g)
{
    free(g->label);
    g->label = NULL;
}

/* Builds the labelled grid at spacing s. */
static int build_grid(const ed_image *im, double s, skull_grid *g, ed_err *err)
{
    memset(g, 0, sizeof *g);
    double vmean = (im->vx + im->vy + im->vz) / 3;
    g->s = s;
    g->T = fmax(SKULL_TISSUE_VOXELS * vmean, s);
    double ext[3] = {(im->nx - 1) * im->vx, (im->ny - 1) * im->vy, (im->nz - 1) * im->vz};
    double pad = g->T + 2 * s;
    size_t total = 1;
    for (int d = 0; d < 3; d++) {
        g->origin[d] = -pad;
        g->n[d] = (int)ceil((ext[d] + 2 * pad) / s);
        total *= (size_t)g->n[d];
    }
    if (total > (size_t)200000000)
        return ed_errf(err, "skull: lattice spacing %.3g mm is too fine", s);
    unsigned char *bone = calloc(total, 1);
    g->label = calloc(total, 1);
    int *queue = NULL;
    int *comp = NULL;
    if (!bone || !g->label) {
        free(bone);
        grid_free(g);
        return ed_errf(err, "skull: out of memory for a %zu-cell grid", total);
    }
    int nx = g->n[0], ny = g->n[1], nz = g->n[2];
    for (int k = 0; k < nz; k++)
        for (int j = 0; j < ny; j++)
            for (int i = 0; i < nx; i++) {
                double x = g->origin[0] + (i + 0.5) * s, y = g->origin[1] + (j + 0.5) * s,
                       z = g->origin[2] + (k + 0.5) * s;
                bone[i + (size_t)nx * (j + (size_t)ny * k)] = sample_image(im, x, y, z) > SKULL_ISO;
            }
    /* Ball dilation of radius T (in cells). */
    double rc = g->T / s;
    int r = (int)floor(rc + 1e-9);
    for (int k = 0; k < nz; k++)
        for (int j = 0; j < ny; j++)
            for (int i = 0; i < nx; i++) {
                size_t c = i + (size_t)nx * (j + (size_t)ny * k);
                if (!bone[c])
                    continue;
                g->label[c] = 2;
                for (int dk = -r; dk <= r; dk++)
                    for (int dj = -r; dj <= r; dj++)
                        for (int di = -r; di <= r; di++) {
                            if (di * di + dj * dj + dk * dk > rc * rc + 1e-9)
                                continue;
                            int ii = i + di, jj = j + dj, kk = k + dk;
                            if (ii < 0 || jj < 0 || kk < 0 || ii >= nx || jj >= ny || kk >= nz)
                                continue;
                            size_t q = ii + (size_t)nx * (jj + (size_t)ny * kk);
                            if (!g->label[q])
                                g->label[q] = 1;
                        }
            }
    free(bone);
    /* Largest 6-connected component. */
    queue = malloc(sizeof *queue * total);
    comp = calloc(total, sizeof *comp);
    if (!queue || !comp) {
        free(queue);
        free(comp);
        grid_free(g);
        return ed_errf(err, "skull: out of memory");
    }
    int ncomp = 0, best = 0;
    size_t bestsize = 0;
    for (size_t c0 = 0; c0 < total; c0++) {
        if (!g->label[c0] || comp[c0])
            continue;
        ncomp++;
        size_t head = 0, tail = 0;
        queue[tail++] = (int)c0;
        comp[c0] = ncomp;
        while (head < tail) {
            size_t c = (size_t)queue[head++];
            int i = (int)(c % (size_t)nx), j = (int)(c / (size_t)nx % (size_t)ny),
                k = (int)(c / ((size_t)nx * ny));
            static const int nb[6][3] = {{1, 0, 0},  {-1, 0, 0}, {0, 1, 0},
                                         {0, -1, 0}, {0, 0, 1},  {0, 0, -1}};
            for (int q = 0; q < 6; q++) {
                int ii = i + nb[q][0], jj = j + nb[q][1], kk = k + nb[q][2];
                if (ii < 0 || jj < 0 || kk < 0 || ii >= nx || jj >= ny || kk >= nz)
                    continue;
                size_t cn = ii + (size_t)nx * (jj + (size_t)ny * kk);
                if (g->label[cn] && !comp[cn]) {
                    comp[cn] = ncomp;
                    queue[tail++] = (int)cn;
                }
            }
        }
        if (tail > bestsize) {
            bestsize = tail;
            best = ncomp;
        }
    }
    for (size_t c = 0; c < total; c++) {
        if (comp[c] != best)
            g->label[c] = 0;
        g->ncells += g->label[c] != 0;
        g->nbone += g->label[c] == 2;
    }
    free(queue);
    free(comp);
    return 0;
}

/* Solves for the spacing whose lattice has about target/6 cells. */
static int choose_grid(const ed_image *im, int target, int verbose, skull_grid *g, int *evals,
                       ed_err *err)
{
    double want = target / 6.0;
    double s = cbrt(im->vx * im->vy * im->vz);
    double ls_prev = 0, ln_prev = 0, slope = -2.5;
    skull_grid best = {0};
    double besterr = INFINITY;
    *evals = 0;
    for (int it = 0; it < 12; it++) {
        skull_grid cur;
        if (build_grid(im, s, &cur, err) != 0) {
            grid_free(&best);
            return -1;
        }
        (*evals)++;
        if (verbose)
            fprintf(stderr, "skull: spacing %.4g mm: %zu cells (%zu bone), %zu tets\n", s,
                    cur.ncells, cur.nbone, 6 * cur.ncells);
        double e = fabs(log((double)cur.ncells / want));
        if (e < besterr) {
            grid_free(&best);
            best = cur;
            besterr = e;
        } else {
            grid_free(&cur);
        }
        if (besterr < log(1.02))
            break;
        double ls = log(s), ln = log(fmax((double)cur.ncells, 1.0));
        if (it > 0 && fabs(ls - ls_prev) > 1e-6) {
            double sl = (ln - ln_prev) / (ls - ls_prev);
            if (sl < -0.5 && sl > -6)
                slope = sl;
        }
        ls_prev = ls;
        ln_prev = ln;
        s = exp(ls + (log(want) - ln) / slope);
    }
    *g = best;
    return 0;
}

int ed_problem_skull(const ed_gen_opts *o, ed_dataset *ds, double **k_true, char **info,
                     ed_err *err)
{
    memset(ds, 0, sizeof *ds);
    *k_true = NULL;
    *info = NULL;
    double t_start = ed_now();
    int target = o->tets > 0 ? o->tets : SKULL_TARGET;
    if (target < 1000 || target > 20000000)
        return ed_errf(err, "skull: --tets %d out of range [1000, 2e7]", target);
    int nsamples = o->samples > 0 ? o->samples : 168;
    double *kt = NULL, *nrm = NULL, *cdir = NULL;
    int *mv = NULL, *sv = NULL, *cand = NULL, *contact = NULL, *tcell = NULL;
    int nmv = 0;
    ed_gen_buf ib = {0};
    ed_image im = {0};
    skull_grid g = {0};
    ed_gen_cache cache;
    if (ed_gen_cache_open(o->cache_dir, &cache, err) != 0)
        return -1;
    char inr[4400];
    if (ed_gen_extract(&cache, "data/images/skull_2.9.inr", inr, sizeof inr, err) != 0 ||
        ed_read_inr(inr, &im, err) != 0)
        goto fail;

    int evals = 0;
    if (choose_grid(&im, target, o->verbose, &g, &evals, err) != 0)
        goto fail;
    double s = g.s;
    double hh[3] = {s, s, s};
    /* Centre the body on the origin (by a whole number of cells): the
     * rounding floor of the elastic forces grows with |x| / s, and in the
     * image frame (x up to 240 mm) it sat just above the Newton solver's
     * stagnation threshold. shift = image-frame position of the new origin. */
    double shift[3];
    {
        int cmin[3] = {g.n[0], g.n[1], g.n[2]}, cmax[3] = {-1, -1, -1};
        for (int k = 0; k < g.n[2]; k++)
            for (int j = 0; j < g.n[1]; j++)
                for (int i = 0; i < g.n[0]; i++) {
                    if (!g.label[i + (size_t)g.n[0] * (j + (size_t)g.n[1] * k)])
                        continue;
                    int q[3] = {i, j, k};
                    for (int d = 0; d < 3; d++) {
                        if (q[d] < cmin[d])
                            cmin[d] = q[d];
                        if (q[d] > cmax[d])
                            cmax[d] = q[d];
                    }
                }
        for (int d = 0; d < 3; d++) {
            int c = (cmin[d] + cmax[d] + 1) / 2;
            shift[d] = g.origin[d] + c * s;
            g.origin[d] = -c * s;
        }
    }
    if (ed_gen_lattice(g.n, g.origin, hh, g.label, &ds->mesh, &tcell, err) != 0)
        goto fail;
    ds->mesh.index_base = 1;
    if (ed_mesh_prepare(&ds->mesh, "skull", NULL, err) != 0)
        goto fail;
    ed_mesh *m = &ds->mesh;
    double mind, maxre;
    ed_mesh_quality(m, &mind, &maxre);

    snprintf(ds->name, sizeof ds->name, "skull");
    ds->mat.model = ED_NEOHOOKEAN;
    ds->mat.param = ED_PARAM_SHEAR;
    ds->mat.mu = 0;
    ds->mat.lambda = 0;
    ds->mat.lambda_per_mu = SKULL_LAMBDA_PER_MU;
    ds->mat.mu2 = 0;
    ed_material_finish(&ds->mat);

    kt = ed_calloc((size_t)m->nt, sizeof *kt, err);
    ds->k0 = ed_calloc((size_t)m->nt, sizeof *ds->k0, err);
    if (!kt || !ds->k0)
        goto fail;
    int nbone_tets = 0;
    for (int t = 0; t < m->nt; t++) {
        int bone = g.label[tcell[t]] == 2;
        kt[t] = bone ? SKULL_MU_BONE : SKULL_MU_TISSUE;
        nbone_tets += bone;
        ds->k0[t] = SKULL_MU_TISSUE;
    }

    double lo[3], hi[3];
    ed_gen_bounds(m, lo, hi);
    double ext[3] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
    if (ed_gen_vertex_normals(m, &nrm, err) != 0)
        goto fail;
    ed_rng rng;
    ed_rng_seed(&rng, o->seed, ED_STREAM_MARKERS);
    if (ed_gen_markers(m, o->markers, &rng, &mv, &nmv, err) != 0)
        goto fail;
    sv = ed_calloc((size_t)m->nv, sizeof *sv, err);
    cand = ed_calloc((size_t)m->nsurf, sizeof *cand, err);
    contact = ed_calloc((size_t)nsamples, sizeof *contact, err);
    cdir = ed_calloc(3 * (size_t)nsamples, sizeof *cdir, err);
    ds->samples = ed_calloc((size_t)nsamples, sizeof *ds->samples, err);
    if (!sv || !cand || !contact || !cdir || !ds->samples)
        goto fail;
    ds->nsamples = nsamples;
    int nsv = 0, ncand = 0;
    for (int v = 0; v < m->nv; v++)
        if (m->X[3 * (size_t)v + 2] < lo[2] + SKULL_SUPPORT * ext[2])
            sv[nsv++] = v;
    int nx = g.n[0], ny = g.n[1], nz = g.n[2];
    for (int i = 0; i < m->nsurf; i++) {
        int v = m->surf[i];
        const double *p = m->X + 3 * (size_t)v, *nv = nrm + 3 * (size_t)v;
        if (p[2] <= lo[2] + 0.25 * ext[2])
            continue;
        /* Outer: the ray p + t n, t >= s, leaves the grid without entering the body. */
        int outer = 1;
        for (double t = 0.75 * s;; t += 0.5 * s) {
            double q[3] = {p[0] + t * nv[0], p[1] + t * nv[1], p[2] + t * nv[2]};
            int ci = (int)floor((q[0] - g.origin[0]) / s),
                cj = (int)floor((q[1] - g.origin[1]) / s),
                ck = (int)floor((q[2] - g.origin[2]) / s);
            if (ci < 0 || cj < 0 || ck < 0 || ci >= nx || cj >= ny || ck >= nz)
                break;
            if (g.label[ci + (size_t)nx * (cj + (size_t)ny * ck)]) {
                outer = 0;
                break;
            }
        }
        if (outer)
            cand[ncand++] = v;
    }
    if (nsv < 3 || ncand < nsamples) {
        ed_errf(err, "skull: too few spring (%d) or contact (%d) vertices for %d samples", nsv,
                ncand, nsamples);
        goto fail;
    }
    double kspring = 1e3 * SKULL_MU_TISSUE * s;
    double a = SKULL_PATCH_RADIUS, fmag = 0.25 * SKULL_MU_TISSUE * 3.14159265358979323846 * a * a;
    ed_rng_seed(&rng, o->seed, ED_STREAM_CONTACTS);
    ed_gen_pick_spread(m, cand, ncand, nsamples, 10, &rng, contact);
    for (int j = 0; j < nsamples; j++) {
        ed_sample *sp = &ds->samples[j];
        if (ed_gen_sample_springs(sp, m, sv, nsv, kspring, err) != 0 ||
            ed_gen_sample_contact(sp, m, nrm, contact[j], SKULL_PATCH, fmag, cdir + 3 * j, NULL,
                                  err) != 0 ||
            ed_gen_sample_markers(sp, mv, nmv, err) != 0)
            goto fail;
    }

    ds->gravity[0] = ds->gravity[1] = ds->gravity[2] = 0;
    ds->density = 1;
    ds->kmin = 0.1;
    ds->kmax = 100;
    /* Regularization defaults, the rule of every generator (problem_cube.c):
     * tau1 = 0, tau2 = 1e3 L^2, tau3 = 1e-4 / L with L the largest extent (mm). */
    double Lb = fmax(ext[0], fmax(ext[1], ext[2]));
    ds->reg.tau1 = 0;
    ds->reg.tau2 = 1e3 * Lb * Lb;
    ds->reg.tau3 = 1e-4 / Lb;
    ds->noise = -1;
    snprintf(ds->units_length, sizeof ds->units_length, "mm");
    snprintf(ds->units_stiffness, sizeof ds->units_stiffness, "kPa");

    ed_gen_printf(&ib,
                  "{\"generator\": \"skull\", \"source\": \"%s:data/images/skull_2.9.inr\", "
                  "\"image\": {\"dims\": [%d, %d, %d], \"voxel\": [%g, %g, %g], \"iso\": %g}, "
                  "\"target_tets\": %d, \"spacing\": %.6g, \"grid\": [%d, %d, %d], "
                  "\"origin\": [%.6g, %.6g, %.6g], \"image_frame_offset\": [%.17g, %.17g, %.17g], "
                  "\"spacing_evaluations\": %d, "
                  "\"tissue_thickness\": %.6g, \"tets\": %d, \"vertices\": %d, "
                  "\"surface_vertices\": %d, \"outer_surface_vertices\": %d, \"bone_tets\": %d, "
                  "\"min_dihedral_deg\": %.6g, \"max_radius_edge\": %.6g, "
                  "\"bounds\": [[%.6g, %.6g, %.6g], [%.6g, %.6g, %.6g]], "
                  "\"mu_tissue\": %g, \"mu_bone\": %g, \"lambda_per_mu\": %g, \"springs\": %d, "
                  "\"spring_stiffness\": %.6g, \"spring_below_z\": %.6g, \"contact_force\": %.17g, "
                  "\"patch_radius\": %g, \"markers\": %d, "
                  "\"seed\": %lu, \"contacts\": [",
                  ed_gen_archive(), im.nx, im.ny, im.nz, im.vx, im.vy, im.vz, (double)SKULL_ISO,
                  target, s, g.n[0], g.n[1], g.n[2], g.origin[0], g.origin[1], g.origin[2],
                  shift[0], shift[1], shift[2], evals, g.T, m->nt, m->nv, m->nsurf, ncand,
                  nbone_tets, mind, maxre, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2],
                  SKULL_MU_TISSUE, SKULL_MU_BONE, SKULL_LAMBDA_PER_MU, nsv, kspring,
                  lo[2] + SKULL_SUPPORT * ext[2], fmag, a, nmv, o->seed);
    for (int j = 0; j < nsamples; j++)
        ed_gen_printf(&ib, "%s{\"sample\": %d, \"vertex\": %d, \"direction\": [%.6g, %.6g, %.6g]}",
                      j ? ", " : "", j, contact[j], cdir[3 * j], cdir[3 * j + 1], cdir[3 * j + 2]);
    /* timings go to the log, not to truth/: the same seed gives the same files */
    ed_gen_printf(&ib, "]}");
    ed_log(2, "skull: generator %.2f s", ed_now() - t_start);
    *info = ed_gen_buf_take(&ib, err);
    if (!*info)
        goto fail;
    if (o->verbose)
        fprintf(stderr,
                "skull: %d tets (%d bone), %d vertices, spacing %.3f mm, %d springs, %d outer "
                "contact candidates, %.2f s\n",
                m->nt, nbone_tets, m->nv, s, nsv, ncand, ed_now() - t_start);
    free(nrm);
    free(mv);
    free(sv);
    free(cand);
    free(contact);
    free(cdir);
    free(tcell);
    grid_free(&g);
    ed_image_free(&im);
    ed_gen_cache_close(&cache);
    *k_true = kt;
    return 0;
fail:
    free(ib.s);
    free(kt);
    free(nrm);
    free(mv);
    free(sv);
    free(cand);
    free(contact);
    free(cdir);
    free(tcell);
    grid_free(&g);
    ed_image_free(&im);
    ed_gen_cache_close(&cache);
    ed_gen_dataset_clear(ds);
    return -1;
}
