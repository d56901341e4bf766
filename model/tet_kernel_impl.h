/* Instantiated by tet_kernel.h with ED_REAL and ED_FN defined; no include guard. */

/* F from the 4 vertex positions xs[12] and Bm[9]. */
ED_HD void ED_FN(ed_k_deformation)(const ED_REAL *xs, const ED_REAL *Bm, ED_REAL *F)
{
    ED_REAL Ds[9];
    for (int i = 0; i < 3; i++)
        for (int c = 0; c < 3; c++)
            Ds[3 * i + c] = xs[3 * (c + 1) + i] - xs[i];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            F[3 * i + j] =
                Ds[3 * i + 0] * Bm[0 + j] + Ds[3 * i + 1] * Bm[3 + j] + Ds[3 * i + 2] * Bm[6 + j];
}

/* The same F from the 4 vertex displacements us[12] (u = x - X, so that
 * Ds = Dm + Du and F = I + Du Bm). The GPU stores displacements: in float,
 * a stored position is rounded to eps |x| and its edge vectors to eps |x|
 * too, whereas Du is rounded to eps |u|, which is far smaller where the
 * mesh is far from its origin or deforms little. */
ED_HD void ED_FN(ed_k_deformation_disp)(const ED_REAL *us, const ED_REAL *Bm, ED_REAL *F)
{
    ED_FN(ed_k_deformation)(us, Bm, F);
    F[0] += 1;
    F[4] += 1;
    F[8] += 1;
}

/* dF for vertex displacements dxs[12] (same map as F, linear). */
ED_HD void ED_FN(ed_k_ddeformation)(const ED_REAL *dxs, const ED_REAL *Bm, ED_REAL *dF)
{
    ED_FN(ed_k_deformation)(dxs, Bm, dF);
}

ED_HD ED_REAL ED_FN(ed_k_det3)(const ED_REAL *F)
{
    return F[0] * (F[4] * F[8] - F[5] * F[7]) - F[1] * (F[3] * F[8] - F[5] * F[6]) +
           F[2] * (F[3] * F[7] - F[4] * F[6]);
}

/* F^-T given J = det F. */
ED_HD void ED_FN(ed_k_inv_transpose)(const ED_REAL *F, ED_REAL J, ED_REAL *FiT)
{
    ED_REAL inv = (ED_REAL)1 / J;
    /* cofactor matrix / J = F^-T */
    FiT[0] = (F[4] * F[8] - F[5] * F[7]) * inv;
    FiT[1] = (F[5] * F[6] - F[3] * F[8]) * inv;
    FiT[2] = (F[3] * F[7] - F[4] * F[6]) * inv;
    FiT[3] = (F[2] * F[7] - F[1] * F[8]) * inv;
    FiT[4] = (F[0] * F[8] - F[2] * F[6]) * inv;
    FiT[5] = (F[1] * F[6] - F[0] * F[7]) * inv;
    FiT[6] = (F[1] * F[5] - F[2] * F[4]) * inv;
    FiT[7] = (F[2] * F[3] - F[0] * F[5]) * inv;
    FiT[8] = (F[0] * F[4] - F[1] * F[3]) * inv;
}

/* The three basis energies phi[3]; returns 0, or -1 when J <= 0. */
/* C = F^T F and its invariants I1 = tr C (= |F|^2) and
 * I2 = (I1^2 - tr C^2) / 2. */
ED_HD void ED_FN(ed_k_cauchy_green)(const ED_REAL *F, ED_REAL *C, ED_REAL *I1, ED_REAL *I2)
{
    ED_REAL i1 = 0, trC2 = 0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            ED_REAL s = 0;
            for (int r = 0; r < 3; r++)
                s += F[3 * r + i] * F[3 * r + j];
            C[3 * i + j] = s;
        }
    for (int i = 0; i < 9; i++) {
        i1 += F[i] * F[i];
        trC2 += C[i] * C[i];
    }
    *I1 = i1;
    *I2 = (ED_REAL)0.5 * (i1 * i1 - trC2);
}

ED_HD int ED_FN(ed_k_basis_energy)(const ED_REAL *F, ED_REAL *phi)
{
    ED_REAL J = ED_FN(ed_k_det3)(F);
    if (!(J > 0))
        return -1;
    ED_REAL lnJ = log(J), C[9], I1, I2;
    ED_FN(ed_k_cauchy_green)(F, C, &I1, &I2);
    phi[0] = I1 - 3 - 2 * lnJ;
    phi[1] = lnJ * lnJ;
    phi[2] = I2 - 3 - 4 * lnJ;
    return 0;
}

/* First Piola-Kirchhoff stress P = dPsi/dF for coefficients c[3].
 * Returns Psi, or +inf when J <= 0. */
ED_HD ED_REAL ED_FN(ed_k_pk1)(const ED_REAL *c, const ED_REAL *F, ED_REAL *P)
{
    ED_REAL J = ED_FN(ed_k_det3)(F);
    if (!(J > 0)) {
        for (int i = 0; i < 9; i++)
            P[i] = 0;
        return (ED_REAL)INFINITY;
    }
    ED_REAL lnJ = log(J), FiT[9], C[9], FC[9], I1, I2;
    ED_FN(ed_k_inv_transpose)(F, J, FiT);
    ED_FN(ed_k_cauchy_green)(F, C, &I1, &I2);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            ED_REAL s = 0;
            for (int r = 0; r < 3; r++)
                s += F[3 * i + r] * C[3 * r + j];
            FC[3 * i + j] = s;
        }
    /* P0 = 2F - 2F^-T; P1 = 2 lnJ F^-T; P2 = 2(I1 F - F C) - 4 F^-T */
    for (int i = 0; i < 9; i++)
        P[i] = c[0] * (2 * F[i] - 2 * FiT[i]) + c[1] * (2 * lnJ * FiT[i]) +
               c[2] * (2 * (I1 * F[i] - FC[i]) - 4 * FiT[i]);
    return c[0] * (I1 - 3 - 2 * lnJ) + c[1] * lnJ * lnJ + c[2] * (I2 - 3 - 4 * lnJ);
}

/* Differential of P in direction dF (requires J > 0). */
ED_HD void ED_FN(ed_k_dpk1)(const ED_REAL *c, const ED_REAL *F, const ED_REAL *dF, ED_REAL *dP)
{
    ED_REAL J = ED_FN(ed_k_det3)(F);
    ED_REAL lnJ = log(J), FiT[9], W[9], T[9], C[9], dC[9], I1 = 0, dI1 = 0, dlnJ = 0;
    ED_FN(ed_k_inv_transpose)(F, J, FiT);
    /* W = F^-T dF^T F^-T */
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            ED_REAL s = 0;
            for (int r = 0; r < 3; r++)
                s += FiT[3 * i + r] * dF[3 * j + r];
            T[3 * i + j] = s; /* F^-T dF^T */
        }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            ED_REAL s = 0;
            for (int r = 0; r < 3; r++)
                s += T[3 * i + r] * FiT[3 * r + j];
            W[3 * i + j] = s;
        }
    for (int i = 0; i < 9; i++) {
        I1 += F[i] * F[i];
        dI1 += 2 * F[i] * dF[i];
        dlnJ += FiT[i] * dF[i];
    }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            ED_REAL s = 0, ds = 0;
            for (int r = 0; r < 3; r++) {
                s += F[3 * r + i] * F[3 * r + j];
                ds += dF[3 * r + i] * F[3 * r + j] + F[3 * r + i] * dF[3 * r + j];
            }
            C[3 * i + j] = s;
            dC[3 * i + j] = ds;
        }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            ED_REAL dFC = 0, FdC = 0;
            for (int r = 0; r < 3; r++) {
                dFC += dF[3 * i + r] * C[3 * r + j];
                FdC += F[3 * i + r] * dC[3 * r + j];
            }
            int m = 3 * i + j;
            dP[m] = c[0] * (2 * dF[m] + 2 * W[m]) + c[1] * (2 * dlnJ * FiT[m] - 2 * lnJ * W[m]) +
                    c[2] * (2 * (dI1 * F[m] + I1 * dF[m] - dFC - FdC) + 4 * W[m]);
        }
}

/* Gradient of the tet energy vol*Psi w.r.t. the 4 vertices, out[12], from a
 * stress P: out_a = vol * P * beta_a^T. */
ED_HD void ED_FN(ed_k_scatter_stress)(const ED_REAL *P, const ED_REAL *Bm, ED_REAL vol,
                                      ED_REAL *out)
{
    for (int i = 0; i < 3; i++) {
        ED_REAL s0 = 0;
        for (int a = 1; a < 4; a++) {
            ED_REAL s =
                vol * (P[3 * i + 0] * Bm[3 * (a - 1) + 0] + P[3 * i + 1] * Bm[3 * (a - 1) + 1] +
                       P[3 * i + 2] * Bm[3 * (a - 1) + 2]);
            out[3 * a + i] = s;
            s0 += s;
        }
        out[i] = -s0;
    }
}

/* Energy vol*Psi and its gradient grad[12] (not the force: force = -grad).
 * Returns +inf for an inverted tet (grad zeroed). */
ED_HD ED_REAL ED_FN(ed_k_energy_grad_at)(const ED_REAL *c, const ED_REAL *F, const ED_REAL *Bm,
                                         ED_REAL vol, ED_REAL *grad)
{
    ED_REAL P[9];
    ED_REAL psi = ED_FN(ed_k_pk1)(c, F, P);
    ED_FN(ed_k_scatter_stress)(P, Bm, vol, grad);
    return vol * psi;
}
ED_HD ED_REAL ED_FN(ed_k_energy_grad)(const ED_REAL *c, const ED_REAL *Bm, ED_REAL vol,
                                      const ED_REAL *xs, ED_REAL *grad)
{
    ED_REAL F[9];
    ED_FN(ed_k_deformation)(xs, Bm, F);
    return ED_FN(ed_k_energy_grad_at)(c, F, Bm, vol, grad);
}

/* Hessian-vector product of the tet energy: out[12] = H_t dxs (at F, or at
 * the positions xs). */
ED_HD void ED_FN(ed_k_hvp_at)(const ED_REAL *c, const ED_REAL *F, const ED_REAL *Bm, ED_REAL vol,
                              const ED_REAL *dxs, ED_REAL *out)
{
    ED_REAL dF[9], dP[9];
    ED_FN(ed_k_ddeformation)(dxs, Bm, dF);
    ED_FN(ed_k_dpk1)(c, F, dF, dP);
    ED_FN(ed_k_scatter_stress)(dP, Bm, vol, out);
}
ED_HD void ED_FN(ed_k_hvp)(const ED_REAL *c, const ED_REAL *Bm, ED_REAL vol, const ED_REAL *xs,
                           const ED_REAL *dxs, ED_REAL *out)
{
    ED_REAL F[9];
    ED_FN(ed_k_deformation)(xs, Bm, F);
    ED_FN(ed_k_hvp_at)(c, F, Bm, vol, dxs, out);
}

/* dP/dF as a 9x9 matrix A (A[m][n] = dP_m / dF_n). */
ED_HD void ED_FN(ed_k_stress_jacobian)(const ED_REAL *c, const ED_REAL *F, ED_REAL *A)
{
    for (int n = 0; n < 9; n++) {
        ED_REAL dF[9], dP[9];
        for (int i = 0; i < 9; i++)
            dF[i] = (i == n) ? 1 : 0;
        ED_FN(ed_k_dpk1)(c, F, dF, dP);
        for (int m = 0; m < 9; m++)
            A[9 * m + n] = dP[m];
    }
    /* symmetrize away rounding (A is a Hessian of Psi) */
    for (int m = 0; m < 9; m++)
        for (int n = m + 1; n < 9; n++) {
            ED_REAL s = (ED_REAL)0.5 * (A[9 * m + n] + A[9 * n + m]);
            A[9 * m + n] = A[9 * n + m] = s;
        }
}

/* Clamps the negative eigenvalues of the symmetric 9x9 A to zero (cyclic
 * Jacobi), so that the element Hessian built from it is positive semi-definite. */
ED_HD void ED_FN(ed_k_project_psd9)(ED_REAL *A)
{
    ED_REAL V[81];
    for (int i = 0; i < 81; i++)
        V[i] = (i % 10 == 0) ? 1 : 0;
    for (int sweep = 0; sweep < 30; sweep++) {
        ED_REAL off = 0, diag = 0;
        for (int p = 0; p < 9; p++) {
            diag += A[10 * p] * A[10 * p];
            for (int q = p + 1; q < 9; q++)
                off += A[9 * p + q] * A[9 * p + q];
        }
        if (off <= (ED_REAL)1e-30 * diag || off == 0)
            break;
        for (int p = 0; p < 9; p++)
            for (int q = p + 1; q < 9; q++) {
                ED_REAL apq = A[9 * p + q];
                if (apq == 0)
                    continue;
                ED_REAL theta = (A[9 * q + q] - A[9 * p + p]) / (2 * apq);
                ED_REAL t = (theta >= 0 ? 1 : -1) / (fabs(theta) + sqrt(theta * theta + 1));
                ED_REAL cs = 1 / sqrt(t * t + 1), sn = t * cs;
                for (int k = 0; k < 9; k++) {
                    ED_REAL akp = A[9 * k + p], akq = A[9 * k + q];
                    A[9 * k + p] = cs * akp - sn * akq;
                    A[9 * k + q] = sn * akp + cs * akq;
                }
                for (int k = 0; k < 9; k++) {
                    ED_REAL apk = A[9 * p + k], aqk = A[9 * q + k];
                    A[9 * p + k] = cs * apk - sn * aqk;
                    A[9 * q + k] = sn * apk + cs * aqk;
                }
                for (int k = 0; k < 9; k++) {
                    ED_REAL vkp = V[9 * k + p], vkq = V[9 * k + q];
                    V[9 * k + p] = cs * vkp - sn * vkq;
                    V[9 * k + q] = sn * vkp + cs * vkq;
                }
            }
    }
    ED_REAL lam[9];
    for (int p = 0; p < 9; p++)
        lam[p] = A[10 * p] > 0 ? A[10 * p] : 0;
    for (int m = 0; m < 9; m++)
        for (int n = 0; n < 9; n++) {
            ED_REAL s = 0;
            for (int p = 0; p < 9; p++)
                s += V[9 * m + p] * lam[p] * V[9 * n + p];
            A[9 * m + n] = s;
        }
}

/* The rows beta_a (a = 0..3) of the 4x3 gradient operator: beta_a = Bm row
 * a-1 for a >= 1, beta_0 = -(sum of the rows); dF_ij = sum_a dx_a,i beta_a,j. */
ED_HD void ED_FN(ed_k_gradient_operator)(const ED_REAL *Bm, ED_REAL *beta)
{
    for (int j = 0; j < 3; j++) {
        beta[j] = -(Bm[j] + Bm[3 + j] + Bm[6 + j]);
        for (int a = 1; a < 4; a++)
            beta[3 * a + j] = Bm[3 * (a - 1) + j];
    }
}

/* Element Hessian H[144] (row-major, index 3a+i by 3b+k) of vol*Psi.
 * project != 0 clamps it to positive semi-definite. Requires J > 0. */
ED_HD void ED_FN(ed_k_hessian)(const ED_REAL *c, const ED_REAL *Bm, ED_REAL vol, const ED_REAL *xs,
                               int project, ED_REAL *H)
{
    ED_REAL F[9], A[81], beta[12];
    ED_FN(ed_k_deformation)(xs, Bm, F);
    ED_FN(ed_k_stress_jacobian)(c, F, A);
    if (project)
        ED_FN(ed_k_project_psd9)(A);
    ED_FN(ed_k_gradient_operator)(Bm, beta);
    /* H[(a,i),(b,k)] = vol * sum_jl beta_a,j A[(i,j),(k,l)] beta_b,l */
    for (int a = 0; a < 4; a++)
        for (int i = 0; i < 3; i++)
            for (int b = 0; b < 4; b++)
                for (int k = 0; k < 3; k++) {
                    ED_REAL s = 0;
                    for (int j = 0; j < 3; j++) {
                        ED_REAL t = 0;
                        for (int l = 0; l < 3; l++)
                            t += A[9 * (3 * i + j) + 3 * k + l] * beta[3 * b + l];
                        s += beta[3 * a + j] * t;
                    }
                    H[12 * (3 * a + i) + 3 * b + k] = vol * s;
                }
}

/* 3x3 diagonal blocks of the element Hessian, D[4][9] (for block Jacobi). */
ED_HD void ED_FN(ed_k_hessian_diag_blocks_at)(const ED_REAL *c, const ED_REAL *F, const ED_REAL *Bm,
                                              ED_REAL vol, int project, ED_REAL *D)
{
    ED_REAL A[81], beta[12];
    ED_FN(ed_k_stress_jacobian)(c, F, A);
    if (project)
        ED_FN(ed_k_project_psd9)(A);
    ED_FN(ed_k_gradient_operator)(Bm, beta);
    for (int a = 0; a < 4; a++)
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++) {
                ED_REAL s = 0;
                for (int j = 0; j < 3; j++)
                    for (int l = 0; l < 3; l++)
                        s += beta[3 * a + j] * A[9 * (3 * i + j) + 3 * k + l] * beta[3 * a + l];
                D[9 * a + 3 * i + k] = vol * s;
            }
}
ED_HD void ED_FN(ed_k_hessian_diag_blocks)(const ED_REAL *c, const ED_REAL *Bm, ED_REAL vol,
                                           const ED_REAL *xs, int project, ED_REAL *D)
{
    ED_REAL F[9];
    ED_FN(ed_k_deformation)(xs, Bm, F);
    ED_FN(ed_k_hessian_diag_blocks_at)(c, F, Bm, vol, project, D);
}
