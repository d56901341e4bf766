#include "objective.h"

#include <math.h>
#include <string.h>

double ed_misfit(const ed_sample *s, int nv, const double *x, double *r)
{
    if (r)
        memset(r, 0, sizeof(double) * 3 * (size_t)nv);
    double c = 0;
    for (int q = 0; q < s->nmarker; q++) {
        int v = s->marker_v[q];
        for (int i = 0; i < 3; i++) {
            double d = x[3 * v + i] - s->marker[3 * q + i];
            c += d * d;
            if (r)
                r[3 * v + i] += d;
        }
    }
    return 0.5 * c;
}

double ed_marker_rel_mismatch(const ed_sample *s, const double *x)
{
    double num = 0, den = 0;
    for (int q = 0; q < s->nmarker; q++)
        for (int i = 0; i < 3; i++) {
            double y = s->marker[3 * q + i], d = x[3 * s->marker_v[q] + i] - y;
            num += d * d;
            den += y * y;
        }
    return den > 0 ? sqrt(num / den) : sqrt(num);
}

double ed_rel_l2_dist(const double *a, const double *ref, int n, double *ref_norm)
{
    double num = 0, den = 0;
    for (int i = 0; i < n; i++) {
        double d = a[i] - ref[i];
        num += d * d;
        den += ref[i] * ref[i];
    }
    if (ref_norm)
        *ref_norm = sqrt(den);
    return den > 0 ? sqrt(num / den) : NAN;
}

/* R3's weight of face-adjacent pair p (eq. 17): the mean volume of its tets */
static double pair_weight(const ed_mesh *m, int p)
{
    return 0.5 * (m->vol[m->pairs[2 * p]] + m->vol[m->pairs[2 * p + 1]]);
}

double ed_regularizer(const ed_mesh *m, const ed_reg *reg, double kmin, double kmax,
                      const double *k, double *grad)
{
    double R1 = 0, R2 = 0, R3 = 0;
    for (int t = 0; t < m->nt; t++) {
        R1 += k[t] * k[t];
        double c = k[t] < kmin ? kmin : (k[t] > kmax ? kmax : k[t]);
        R2 += (c - k[t]) * (c - k[t]);
        if (grad)
            grad[t] += 2 * reg->tau1 * k[t] - 2 * reg->tau2 * (c - k[t]);
    }
    for (int p = 0; p < m->npairs; p++) {
        int a = m->pairs[2 * p], b = m->pairs[2 * p + 1];
        double w = pair_weight(m, p), d = k[a] - k[b];
        R3 += w * d * d;
        if (grad) {
            grad[a] += 2 * reg->tau3 * w * d;
            grad[b] -= 2 * reg->tau3 * w * d;
        }
    }
    return reg->tau1 * R1 + reg->tau2 * R2 + reg->tau3 * R3;
}

/* the curvature of R1 + R2 at one k: 2 tau1, plus 2 tau2 outside the bounds */
static double reg_local_curvature(const ed_reg *reg, double kmin, double kmax, double k)
{
    return 2 * reg->tau1 + (k < kmin || k > kmax ? 2 * reg->tau2 : 0);
}

void ed_regularizer_hvp(const ed_mesh *m, const ed_reg *reg, double kmin, double kmax,
                        const double *k, const double *v, double *out)
{
    for (int t = 0; t < m->nt; t++)
        out[t] = reg_local_curvature(reg, kmin, kmax, k[t]) * v[t];
    for (int p = 0; p < m->npairs; p++) {
        int a = m->pairs[2 * p], b = m->pairs[2 * p + 1];
        double d = 2 * reg->tau3 * pair_weight(m, p) * (v[a] - v[b]);
        out[a] += d;
        out[b] -= d;
    }
}

void ed_regularizer_hess_diag(const ed_mesh *m, const ed_reg *reg, double kmin, double kmax,
                              const double *k, double *diag)
{
    for (int t = 0; t < m->nt; t++)
        diag[t] = reg_local_curvature(reg, kmin, kmax, k[t]);
    for (int p = 0; p < m->npairs; p++) {
        int a = m->pairs[2 * p], b = m->pairs[2 * p + 1];
        double w = 2 * reg->tau3 * pair_weight(m, p);
        diag[a] += w;
        diag[b] += w;
    }
}
