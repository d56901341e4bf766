#include "warm_start.h"

#include <math.h>

double ed_eta_linearized(const ed_system *sys, int j, const double *k, const double *x,
                         const double *xprev, double *d, double *hd, double *grad)
{
    int n = sys->n;
    double dd = 0;
    for (int i = 0; i < n; i++) {
        d[i] = x[i] - xprev[i];
        dd += d[i] * d[i];
    }
    if (dd == 0)
        return 0;
    double E = ed_system_energy(sys, j, k, x, grad);
    if (!isfinite(E))
        return 0;
    ed_system_hvp(sys, j, k, x, d, hd);
    double num = 0, den = 0;
    for (int i = 0; i < n; i++) {
        num -= hd[i] * grad[i];
        den += hd[i] * hd[i];
    }
    return den > 0 ? num / den : 0;
}

double ed_eta_adjoint(const double *r, const double *hl, int n)
{
    double num = 0, den = 0;
    for (int i = 0; i < n; i++) {
        num += r[i] * hl[i];
        den += hl[i] * hl[i];
    }
    double eta = den > 0 ? num / den : 0;
    return isfinite(eta) ? eta : 0;
}
