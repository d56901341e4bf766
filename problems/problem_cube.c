/* The cube example (paper Table 2): a unit cube of neo-Hookean material whose
 * bulk modulus is the unknown, with a stiff block in the middle, stretched
 * along each axis in turn.
 *
 *   mesh     [0,1]^3, res^3 cells (default 30) x 6 Kuhn tets: 162,000 tets,
 *            29,791 vertices, 5,402 surface vertices
 *   model    neo-Hookean, k = bulk modulus kappa, mu = 1 kPa fixed
 *   truth    kappa = 2 (soft), 20 in the block [0.3,0.7]^3 (tet centroids)
 *   k0       2 everywhere (the soft value); range [0.2, 200]
 *   sample j stretches along axis a = j mod 3: the face x_a = 0 is held by
 *            springs at the rest positions, the face x_a = 1 pulled along +a
 *            by a total force 0.3 * mu * (face area 1), spread by lumped face
 *            area; about 10% stretch (E = 9 kappa mu / (3 kappa + mu) = 2.6).
 *   markers  the surface vertices (or a seeded random subset of o->markers)
 *   units    length m, stiffness kPa (forces kN); no gravity, density 1 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gen_util.h"
#include "problems.h"

#define CUBE_MU 1.0
#define CUBE_K_SOFT 2.0
#define CUBE_K_STIFF 20.0
#define CUBE_BLOCK_LO 0.3
#define CUBE_BLOCK_HI 0.7
#define CUBE_PULL 0.3 /* total force / (mu * face area) */

int ed_problem_cube(const ed_gen_opts *o, ed_dataset *ds, double **k_true, char **info, ed_err *err)
{
    memset(ds, 0, sizeof *ds);
    *k_true = NULL;
    *info = NULL;
    int res = o->res > 0 ? o->res : 30;
    if (res < 2 || res > 300)
        return ed_errf(err, "cube: --res %d out of range [2, 300]", res);
    int nsamples = o->samples > 0 ? o->samples : 3;
    double h = 1.0 / res;
    double *kt = NULL, *area = NULL;
    int *mv = NULL, *sv = NULL;
    int nmv = 0;
    ed_gen_buf ib = {0};

    int n[3] = {res, res, res};
    double origin[3] = {0, 0, 0}, hh[3] = {h, h, h};
    if (ed_gen_lattice(n, origin, hh, NULL, &ds->mesh, NULL, err) != 0)
        goto fail;
    /* Exact coordinates: i/res rather than i*h. */
    for (size_t i = 0; i < 3 * (size_t)ds->mesh.nv; i++)
        ds->mesh.X[i] = round(ds->mesh.X[i] * res) / res;
    ds->mesh.index_base = 1;
    if (ed_mesh_prepare(&ds->mesh, "cube", NULL, err) != 0)
        goto fail;
    ed_mesh *m = &ds->mesh;

    snprintf(ds->name, sizeof ds->name, "cube");
    ds->mat.model = ED_NEOHOOKEAN;
    ds->mat.param = ED_PARAM_BULK;
    ds->mat.mu = CUBE_MU;
    ds->mat.lambda = 0;
    ds->mat.lambda_per_mu = 0;
    ds->mat.mu2 = 0;
    ed_material_finish(&ds->mat);

    kt = ed_calloc((size_t)m->nt, sizeof *kt, err);
    ds->k0 = ed_calloc((size_t)m->nt, sizeof *ds->k0, err);
    if (!kt || !ds->k0)
        goto fail;
    int nstiff = 0;
    for (int t = 0; t < m->nt; t++) {
        double c[3] = {0, 0, 0};
        for (int k = 0; k < 4; k++)
            for (int d = 0; d < 3; d++)
                c[d] += 0.25 * m->X[3 * (size_t)m->tet[4 * t + k] + d];
        int in = 1;
        for (int d = 0; d < 3; d++)
            in &= c[d] > CUBE_BLOCK_LO && c[d] < CUBE_BLOCK_HI;
        kt[t] = in ? CUBE_K_STIFF : CUBE_K_SOFT;
        nstiff += in;
        ds->k0[t] = CUBE_K_SOFT;
    }

    ed_rng rng;
    ed_rng_seed(&rng, o->seed, ED_STREAM_MARKERS);
    if (ed_gen_markers(m, o->markers, &rng, &mv, &nmv, err) != 0)
        goto fail;

    /* Springs: stiffness 1e3 * mu * h, a thousand times the stiffness an
     * elastic cell adds to a vertex (~ mu * h), so the held face barely moves
     * and the springs act like a Dirichlet condition without one. */
    double kspring = 1e3 * CUBE_MU * h;
    double total = CUBE_PULL * CUBE_MU * 1.0;
    area = ed_calloc((size_t)m->nv, sizeof *area, err);
    sv = ed_calloc((size_t)m->nv, sizeof *sv, err);
    ds->samples = ed_calloc((size_t)nsamples, sizeof *ds->samples, err);
    if (!area || !sv || !ds->samples)
        goto fail;
    ds->nsamples = nsamples;
    int nspring_face = 0, npulled = 0;
    for (int j = 0; j < nsamples; j++) {
        ed_sample *s = &ds->samples[j];
        int a = j % 3;
        int ns = 0;
        for (int v = 0; v < m->nv; v++)
            if (m->X[3 * (size_t)v + a] < 0.5 * h)
                sv[ns++] = v;
        if (ed_gen_sample_springs(s, m, sv, ns, kspring, err) != 0)
            goto fail;
        nspring_face = ns;
        /* Lumped area of the face x_a = 1: a third of each boundary triangle. */
        memset(area, 0, sizeof *area * (size_t)m->nv);
        double atot = 0;
        for (int f = 0; f < m->nsurf_tri; f++) {
            const int *tv = m->surf_tri + 3 * f;
            int on = 1;
            for (int k = 0; k < 3; k++)
                on &= m->X[3 * (size_t)tv[k] + a] > 1 - 0.5 * h;
            if (!on)
                continue;
            const double *p = m->X + 3 * (size_t)tv[0], *q = m->X + 3 * (size_t)tv[1],
                         *r = m->X + 3 * (size_t)tv[2];
            double u[3] = {q[0] - p[0], q[1] - p[1], q[2] - p[2]};
            double w[3] = {r[0] - p[0], r[1] - p[1], r[2] - p[2]};
            double cr[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                            u[0] * w[1] - u[1] * w[0]};
            double ar = 0.5 * sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
            for (int k = 0; k < 3; k++)
                area[tv[k]] += ar / 3;
            atot += ar;
        }
        int nf = 0;
        for (int v = 0; v < m->nv; v++)
            nf += area[v] > 0;
        s->force_v = ed_calloc((size_t)nf, sizeof *s->force_v, err);
        s->force = ed_calloc(3 * (size_t)nf, sizeof *s->force, err);
        if (!s->force_v || !s->force)
            goto fail;
        s->nforce = nf;
        nf = 0;
        for (int v = 0; v < m->nv; v++)
            if (area[v] > 0) {
                s->force_v[nf] = v;
                s->force[3 * (size_t)nf + a] = total * area[v] / atot;
                nf++;
            }
        npulled = nf;
        if (ed_gen_sample_markers(s, mv, nmv, err) != 0)
            goto fail;
    }

    ds->gravity[0] = ds->gravity[1] = ds->gravity[2] = 0;
    ds->density = 1;
    ds->kmin = 0.2;
    ds->kmax = 200;
    /* Regularization defaults (model/objective.c), the same rule in every
     * generator: no Tikhonov term (tau1 = 0); a stiff range penalty
     * tau2 = 1e3 L^2; a light smoothness term tau3 = 1e-4 / L, with L the
     * largest extent of the body in the dataset's length unit (here 1). The
     * L factors keep R2 and R3 in proportion to the misfit (a length^2) when
     * the length unit changes. Runs override them on the command line. */
    ds->reg.tau1 = 0;
    ds->reg.tau2 = 1e3;
    ds->reg.tau3 = 1e-4;
    ds->noise = -1;
    snprintf(ds->units_length, sizeof ds->units_length, "m");
    snprintf(ds->units_stiffness, sizeof ds->units_stiffness, "kPa");

    double mind, maxre;
    ed_mesh_quality(m, &mind, &maxre);
    ed_gen_printf(&ib,
                  "{\"generator\": \"cube\", \"res\": %d, \"cell_size\": %.17g, \"tets\": %d, "
                  "\"vertices\": %d, \"surface_vertices\": %d, \"markers\": %d, "
                  "\"min_dihedral_deg\": %.6g, \"max_radius_edge\": %.6g, "
                  "\"mu\": %.17g, \"k_soft\": %.17g, \"k_stiff\": %.17g, "
                  "\"block\": {\"lo\": [%g, %g, %g], \"hi\": [%g, %g, %g], \"tets\": %d}, "
                  "\"samples\": %d, \"spring_stiffness\": %.17g, \"springs_per_sample\": %d, "
                  "\"pull_total_force\": %.17g, \"pulled_vertices\": %d, "
                  "\"sample_axis\": \"j mod 3 (0 = x)\", \"seed\": %lu}",
                  res, h, m->nt, m->nv, m->nsurf, nmv, mind, maxre, CUBE_MU, CUBE_K_SOFT,
                  CUBE_K_STIFF, CUBE_BLOCK_LO, CUBE_BLOCK_LO, CUBE_BLOCK_LO, CUBE_BLOCK_HI,
                  CUBE_BLOCK_HI, CUBE_BLOCK_HI, nstiff, nsamples, kspring, nspring_face, total,
                  npulled, o->seed);
    *info = ed_gen_buf_take(&ib, err);
    if (!*info)
        goto fail;
    free(area);
    free(sv);
    free(mv);
    *k_true = kt;
    return 0;
fail:
    free(ib.s);
    free(kt);
    free(area);
    free(sv);
    free(mv);
    ed_gen_dataset_clear(ds);
    return -1;
}
