#include "material.h"

void ed_material_finish(ed_material *m)
{
    for (int i = 0; i < 3; i++)
        m->base[i] = m->dir[i] = 0;
    /* phi_0 carries mu/2 (or mu1/2), phi_1 lambda/2, phi_2 mu2/2 (material.h). */
    m->base[1] = 0.5 * m->lambda;
    if (m->model == ED_MOONEY_RIVLIN)
        m->base[2] = 0.5 * m->mu2;
    if (m->param == ED_PARAM_SHEAR) {
        m->dir[0] = 0.5;
        m->dir[1] = 0.5 * m->lambda_per_mu;
    } else {
        /* k is the bulk modulus kappa = lambda + 2 mu / 3 (small strain, for the
         * neo-Hookean part; the Mooney-Rivlin mu2 term adds its own share). */
        m->base[0] = 0.5 * m->mu;
        m->base[1] += -m->mu / 3.0;
        m->dir[1] = 0.5;
    }
    double f = m->mr_fraction;
    if (f != 0) {
        /* The small-strain shear modulus 2 (c_0 + c_2) and Lame lambda
         * 2 c_1 + 4 c_2 (docs/models.md) do not change; the map is linear in
         * the coefficients, so it applies to base and dir alike. */
        double *cs[2] = {m->base, m->dir};
        for (int i = 0; i < 2; i++) {
            double *c = cs[i], c0 = c[0];
            c[0] = (1 - f) * c0;
            c[2] += f * c0;
            c[1] -= 2 * f * c0;
        }
    }
}

const char *ed_model_name(int model)
{
    return model == ED_MOONEY_RIVLIN ? "mooney-rivlin" : "neo-hookean";
}

const char *ed_param_name(int param)
{
    return param == ED_PARAM_BULK ? "bulk" : "shear";
}
