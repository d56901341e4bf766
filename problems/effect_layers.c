/* generate --effect layers: a stiffness variation that the model library
 * does not contain, for testing that the diagnosis calls what it cannot
 * explain unexplained (docs/effects.md, "Outside the library").
 *
 * The markers are solved at k_true * (1 + A sin(2 pi (c . d) / w)), with c
 * the tet centroid, d a seeded unit direction and w four mean surface edge
 * lengths: stripes two cells thick, too fine for the smoothness term of
 * the regularization (R3, eq. 17) to follow, and a laminate's anisotropic
 * response that no isotropic k reproduces. truth/k.txt keeps k_true. */
#include <math.h>

#include "effects.h"
#include "rng.h"

#define LAYERS_STREAM 0x4c41594552ULL /* "LAYER" */

int ed_layers_check_value(double a, ed_err *err)
{
    if (!isnan(a) && !(a >= 0 && a < 1))
        return ed_errf(err, "effect layers: VALUE (the amplitude) must be in [0, 1), got %g", a);
    return 0;
}

void ed_layers_stiffness(const ed_mesh *m, const double *k_true, double amplitude,
                         unsigned long seed, double *k_out, double *dir, double *wavelength)
{
    ed_rng rng;
    ed_rng_seed(&rng, seed, LAYERS_STREAM);
    double d[3], n = 0;
    do {
        n = 0;
        for (int c = 0; c < 3; c++) {
            d[c] = ed_rng_normal(&rng);
            n += d[c] * d[c];
        }
    } while (n < 1e-6);
    n = sqrt(n);
    for (int c = 0; c < 3; c++)
        dir[c] = d[c] / n;
    double w = 4 * ed_mesh_mean_surface_edge(m);
    *wavelength = w;
    for (int t = 0; t < m->nt; t++) {
        double s = 0;
        for (int c = 0; c < 3; c++) {
            double p = 0;
            for (int a = 0; a < 4; a++)
                p += 0.25 * m->X[3 * (size_t)m->tet[4 * (size_t)t + a] + c];
            s += p * dir[c];
        }
        k_out[t] = k_true[t] * (1 + amplitude * sin(2 * 3.14159265358979323846 * s / w));
    }
}
