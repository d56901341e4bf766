/* Elastic material as a per-tet energy that is affine in the parameter k:
 *   Psi(F; k) = sum_i (base[i] + k * dir[i]) * phi_i(F)
 * with the three basis energies (I1, I2 invariants of C = F^T F, J = det F)
 *   phi_0 = I1 - 3 - 2 ln J
 *   phi_1 = (ln J)^2
 *   phi_2 = I2 - 3 - 4 ln J
 * Compressible neo-Hookean: Psi = mu/2 (I1-3) - mu ln J + lambda/2 (ln J)^2
 *   -> coefficients (mu/2, lambda/2, 0).
 * Compressible Mooney-Rivlin (docs/models.md):
 *   Psi = mu1/2 (I1-3-2 ln J) + mu2/2 (I2-3-4 ln J) + lambda/2 (ln J)^2
 *   -> (mu1/2, lambda/2, mu2/2); small-strain shear modulus mu1 + mu2 (docs/models.md).
 * Every basis energy is zero with zero stress at F = I. */
#ifndef ED_MATERIAL_H
#define ED_MATERIAL_H

enum ed_model { ED_NEOHOOKEAN = 0, ED_MOONEY_RIVLIN = 1 };
enum ed_param { ED_PARAM_SHEAR = 0, ED_PARAM_BULK = 1 };

typedef struct {
    int model; /* enum ed_model */
    int param; /* enum ed_param: which modulus k is */
    /* Fixed constants (those not being the parameter). */
    double mu;            /* shear modulus (NH) or mu1 (MR) when param is bulk */
    double lambda;        /* Lame lambda added to every tet */
    double lambda_per_mu; /* lambda grows by this times k when param is shear */
    double mu2;           /* Mooney-Rivlin second shear modulus (fixed) */
    /* The fraction in [0, 1) of the I1 (phi_0) coefficient moved into an I2
     * term at the same small-strain moduli (the mooney effect,
     * docs/effects.md): c_0 -> (1-f) c_0, c_2 -> c_2 + f c_0,
     * c_1 -> c_1 - 2 f c_0. 0 (the default) leaves the material unchanged. */
    double mr_fraction;
    /* Derived: coefficients base + k * dir. */
    double base[3];
    double dir[3];
} ed_material;

/* Fills base and dir from the constants. */
void ed_material_finish(ed_material *mat);

const char *ed_model_name(int model);
const char *ed_param_name(int param);

#endif
