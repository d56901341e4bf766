/* Second differential of the first Piola-Kirchhoff stress, for the exact
 * Hessian of the SQP Lagrangian (solvers/sqp_hessian.c): the constraint of
 * sample j is grad_x E_j, so d^2(lambda . grad_x E_j)/dx^2 contracts the
 * third derivative of the energy with lambda.
 *
 * Same conventions as tet_kernel.h (row-major 3x3, F = Ds Bm, beta_a the
 * rows of the 4x3 gradient operator, Psi = sum_i c[i] phi_i). With
 * A = F^-T, W(H) = A H^T A (so dA[H] = -W(H)) and <X,Y> = sum X_ij Y_ij,
 * the first differentials (ed_k_dpk1) are
 *   dP0[H] = 2H + 2W(H)
 *   dP1[H] = 2<A,H> A - 2 lnJ W(H)
 *   dP2[H] = 2(2<F,H> F + I1 H - H C - F dC[H]) + 4W(H),  dC[H] = H^T F + F^T H
 * and differentiating once more in direction G (dW[H,G] = -(A G^T W(H) + A H^T W(G)),
 * d<A,H>[G] = -<W(G),H>, d(dC[H])[G] = H^T G + G^T H):
 *   d2P0[H,G] = 2 dW[H,G]
 *   d2P1[H,G] = -2<W(G),H> A - 2<A,H> W(G) - 2<A,G> W(H) - 2 lnJ dW[H,G]
 *   d2P2[H,G] = 2(2<H,G> F + 2<F,H> G + 2<F,G> H - H dC[G] - G dC[H]
 *                 - F (H^T G + G^T H)) + 4 dW[H,G]
 * d2P[H,G] is symmetric in H and G, and <d2P[H,G], L> = D^3 Psi[H,G,L] is
 * symmetric in all three arguments.
 *
 * This header instantiates its functions for double (and, under CUDA, also
 * for float with the suffix _f), like tet_kernel.h: the function bodies are
 * in the ED_TET_KERNEL_D2_BODY part below, included once per type. */
#ifndef ED_TET_KERNEL_D2_BODY

#ifndef ED_TET_KERNEL_D2_H
#define ED_TET_KERNEL_D2_H

#include "tet_kernel.h"

#define ED_TET_KERNEL_D2_BODY
#define ED_REAL double
#define ED_FN(name) name
#include "tet_kernel_d2.h"
#undef ED_REAL
#undef ED_FN
#ifdef __CUDACC__
#define ED_REAL float
#define ED_FN(name) name##_f
#include "tet_kernel_d2.h"
#undef ED_REAL
#undef ED_FN
#endif
#undef ED_TET_KERNEL_D2_BODY

#endif /* ED_TET_KERNEL_D2_H */

#else /* ED_TET_KERNEL_D2_BODY: instantiated with ED_REAL and ED_FN */

/* out = X Y (3x3 row-major). */
ED_HD void ED_FN(ed_k_mul3)(const ED_REAL *X, const ED_REAL *Y, ED_REAL *out)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            out[3 * i + j] =
                X[3 * i + 0] * Y[0 + j] + X[3 * i + 1] * Y[3 + j] + X[3 * i + 2] * Y[6 + j];
}

/* out = X Y^T */
ED_HD void ED_FN(ed_k_mul3_bt)(const ED_REAL *X, const ED_REAL *Y, ED_REAL *out)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            out[3 * i + j] = X[3 * i + 0] * Y[3 * j + 0] + X[3 * i + 1] * Y[3 * j + 1] +
                             X[3 * i + 2] * Y[3 * j + 2];
}

/* out = X^T Y */
ED_HD void ED_FN(ed_k_mul3_at)(const ED_REAL *X, const ED_REAL *Y, ED_REAL *out)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            out[3 * i + j] = X[0 + i] * Y[0 + j] + X[3 + i] * Y[3 + j] + X[6 + i] * Y[6 + j];
}

/* Second differential of P: out = d2P(F)[H, G] for coefficients c[3].
 * Requires J = det F > 0. */
ED_HD void ED_FN(ed_k_d2pk1)(const ED_REAL *c, const ED_REAL *F, const ED_REAL *H, const ED_REAL *G,
                             ED_REAL *out)
{
    ED_REAL J = ED_FN(ed_k_det3)(F);
    ED_REAL lnJ = log(J), A[9], T[9], WH[9], WG[9], dW[9], U[9];
    ED_FN(ed_k_inv_transpose)(F, J, A);
    /* W(H) = A H^T A, W(G) = A G^T A */
    ED_FN(ed_k_mul3_bt)(A, H, T);
    ED_FN(ed_k_mul3)(T, A, WH);
    ED_FN(ed_k_mul3_bt)(A, G, T);
    ED_FN(ed_k_mul3)(T, A, WG);
    /* dW = -(A G^T W(H) + A H^T W(G)); T still holds A G^T */
    ED_FN(ed_k_mul3)(T, WH, dW);
    ED_FN(ed_k_mul3_bt)(A, H, T);
    ED_FN(ed_k_mul3)(T, WG, U);
    for (int i = 0; i < 9; i++)
        dW[i] = -(dW[i] + U[i]);
    ED_REAL aH = 0, aG = 0, wgH = 0, hg = 0, fH = 0, fG = 0;
    for (int i = 0; i < 9; i++) {
        aH += A[i] * H[i];
        aG += A[i] * G[i];
        wgH += WG[i] * H[i];
        hg += H[i] * G[i];
        fH += F[i] * H[i];
        fG += F[i] * G[i];
    }
    /* the Mooney-Rivlin part only when c[2] != 0 */
    ED_REAL p2[9];
    for (int i = 0; i < 9; i++)
        p2[i] = 0;
    if (c[2] != 0) {
        ED_REAL dCH[9], dCG[9], d2C[9], X[9], Y[9];
        ED_FN(ed_k_mul3_at)(H, F, X);
        ED_FN(ed_k_mul3_at)(F, H, Y);
        for (int i = 0; i < 9; i++)
            dCH[i] = X[i] + Y[i];
        ED_FN(ed_k_mul3_at)(G, F, X);
        ED_FN(ed_k_mul3_at)(F, G, Y);
        for (int i = 0; i < 9; i++)
            dCG[i] = X[i] + Y[i];
        ED_FN(ed_k_mul3_at)(H, G, X);
        ED_FN(ed_k_mul3_at)(G, H, Y);
        for (int i = 0; i < 9; i++)
            d2C[i] = X[i] + Y[i];
        ED_REAL HdCG[9], GdCH[9], Fd2C[9];
        ED_FN(ed_k_mul3)(H, dCG, HdCG);
        ED_FN(ed_k_mul3)(G, dCH, GdCH);
        ED_FN(ed_k_mul3)(F, d2C, Fd2C);
        for (int i = 0; i < 9; i++)
            p2[i] =
                2 * (2 * hg * F[i] + 2 * fH * G[i] + 2 * fG * H[i] - HdCG[i] - GdCH[i] - Fd2C[i]) +
                4 * dW[i];
    }
    for (int i = 0; i < 9; i++)
        out[i] = c[0] * (2 * dW[i]) +
                 c[1] * (-2 * wgH * A[i] - 2 * aH * WG[i] - 2 * aG * WH[i] - 2 * lnJ * dW[i]) +
                 c[2] * p2[i];
}

/* T[81] with T[9m+n] = (d2P[e_n, L])_m = D^3 Psi[e_m, e_n, L]: the
 * derivative of the stress Jacobian (ed_k_stress_jacobian) in direction L.
 * Symmetric. Requires J > 0. */
ED_HD void ED_FN(ed_k_stress_jacobian_dir)(const ED_REAL *c, const ED_REAL *F, const ED_REAL *L,
                                           ED_REAL *T)
{
    for (int n = 0; n < 9; n++) {
        ED_REAL E[9], d[9];
        for (int i = 0; i < 9; i++)
            E[i] = (i == n) ? 1 : 0;
        ED_FN(ed_k_d2pk1)(c, F, E, L, d);
        for (int m = 0; m < 9; m++)
            T[9 * m + n] = d[m];
    }
    for (int m = 0; m < 9; m++)
        for (int n = m + 1; n < 9; n++) {
            ED_REAL s = (ED_REAL)0.5 * (T[9 * m + n] + T[9 * n + m]);
            T[9 * m + n] = T[9 * n + m] = s;
        }
}

/* H[144] (row-major, index 3a+i by 3b+k): the Hessian with respect to the
 * vertex positions xs of lam . grad(vol Psi)(xs), i.e. of
 * vol <P(F(xs)), dF(lam)>: the third derivative of the tet energy
 * contracted with lam[12]. Requires J > 0. */
ED_HD void ED_FN(ed_k_hessian_lam)(const ED_REAL *c, const ED_REAL *Bm, ED_REAL vol,
                                   const ED_REAL *xs, const ED_REAL *lam, ED_REAL *H)
{
    ED_REAL F[9], L[9], T[81], beta[12];
    ED_FN(ed_k_deformation)(xs, Bm, F);
    ED_FN(ed_k_ddeformation)(lam, Bm, L);
    ED_FN(ed_k_stress_jacobian_dir)(c, F, L, T);
    ED_FN(ed_k_gradient_operator)(Bm, beta);
    for (int a = 0; a < 4; a++)
        for (int i = 0; i < 3; i++)
            for (int b = 0; b < 4; b++)
                for (int k = 0; k < 3; k++) {
                    ED_REAL s = 0;
                    for (int j = 0; j < 3; j++) {
                        ED_REAL t = 0;
                        for (int l = 0; l < 3; l++)
                            t += T[9 * (3 * i + j) + 3 * k + l] * beta[3 * b + l];
                        s += beta[3 * a + j] * t;
                    }
                    H[12 * (3 * a + i) + 3 * b + k] = vol * s;
                }
}

#endif /* ED_TET_KERNEL_D2_BODY */
