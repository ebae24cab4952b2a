/*
 * tcmpc.c -- one sample of seed 000's attitude TCMPC (re-linearise, discretise, condense, Hildreth) in C.
 *
 * The same arithmetic as the reference in plant_sitl/onboard/inner_loops/tcmpc_model.py and
 * TcmpcAttitudeLoop.qp (eq 1, 4-7, 10-13 of the TCMPC paper; the module docstrings give the equations and the
 * [paper] / [reading] / [chosen] marks), without numpy's per-call overhead: the test checks both give the same
 * QP answer, the bench times it. cfg (doubles, see TCMPC_CFG_* below):
 *   Ixx Iyy Izz L Jr kx ky kz tau Ts Np Nc Ny rbar[3] umax[3] dumax[3] ymax[5]
 * x, dx: 6 or 9 states (9 when tau > 0: the applied efforts). Output: the Nc*3 moves in z (z[0..2] is applied).
 * Hildreth runs on the two-sided rows (hildreth_qp_pairs), sweep order +row, -row per constraint.
 * Returns Hildreth's sweep count (0: unconstrained optimum feasible) or -1 (E not positive definite).
 */
#include <math.h>
#include <string.h>

int hildreth_qp_pairs(int n, int mu, const double *E, const double *F, const double *Mu, const double *gp,
                      const double *gm, int max_iter, double tol, double *lambda, double *x, int *converged,
                      double *work);

#define NXMAX 9

static void matmul(int n, int k, int m, const double *a, const double *b, double *c) {
    for (int i = 0; i < n; i++)
        for (int j = 0; j < m; j++) {
            double v = 0.0;
            for (int t = 0; t < k; t++) v += a[i * k + t] * b[t * m + j];
            c[i * m + j] = v;
        }
}

int tcmpc_sample_size(int nx, int np, int nc, int ny) {
    int n = 3 * nc, mu = 2 * n + 5 * ny;
    int own = (np + 1) * nx * nx + (np + 1) * nx * 3 + n * n + n + mu * n + 2 * mu;
    return own + n * n + n * mu + mu * mu + 5 * mu + n;
}

int tcmpc_sample(const double *cfg, const double *x, const double *dx, double omega_r, const double *ref,
                 const double *u_prev, int max_iter, double tol, double *lambda, double *z, int *converged,
                 double *work) {
    const double ixx = cfg[0], iyy = cfg[1], izz = cfg[2], arm = cfg[3], jr = cfg[4], tau = cfg[8], ts = cfg[9];
    const int np = (int)cfg[10], nc = (int)cfg[11], ny = (int)cfg[12];
    const double *rbar = cfg + 13, *umax = cfg + 16, *dumax = cfg + 19, *ymax = cfg + 22;
    const int nx = tau > 0.0 ? 9 : 6, n = 3 * nc, mu = 2 * n + 5 * ny;
    double A[NXMAX * NXMAX] = {0}, B[NXMAX * 3] = {0};
    /* eq 1 / 5 Jacobian at (p, q, r, Omega_r) */
    const double p = x[1], q = x[3], r = x[5];
    const double a1 = (iyy - izz) / ixx, a2 = jr / ixx, a3 = (izz - ixx) / iyy, a4 = jr / iyy, a5 = (ixx - iyy) / izz;
    const double gains[3] = {arm / ixx, arm / iyy, 1.0 / izz};
    A[0 * nx + 1] = A[2 * nx + 3] = A[4 * nx + 5] = 1.0;
    A[1 * nx + 1] = -cfg[5] / ixx; A[1 * nx + 3] = a1 * r + a2 * omega_r; A[1 * nx + 5] = a1 * q;
    A[3 * nx + 1] = a3 * r - a4 * omega_r; A[3 * nx + 3] = -cfg[6] / iyy; A[3 * nx + 5] = a3 * p;
    A[5 * nx + 1] = a5 * q; A[5 * nx + 3] = a5 * p; A[5 * nx + 5] = -cfg[7] / izz;
    for (int i = 0; i < 3; i++) {
        int row = 1 + 2 * i;
        if (nx == 6) { B[row * 3 + i] = gains[i]; continue; }
        A[row * nx + 6 + i] = gains[i];
        A[(6 + i) * nx + 6 + i] = -1.0 / tau;
        B[(6 + i) * 3 + i] = 1.0 / tau;
    }
    /* ZOH: Taylor 6 on Ts/4 (Horner on the top block row), squared twice */
    double h = ts / 4.0, xa[NXMAX * NXMAX], xb[NXMAX * 3], ta[NXMAX * NXMAX], tb[NXMAX * 3];
    for (int i = 0; i < nx * nx; i++) xa[i] = (i % (nx + 1)) == 0 ? 1.0 : 0.0;
    memset(xb, 0, sizeof xb);
    for (int k = 6; k >= 1; k--) {
        matmul(nx, nx, nx, A, xa, ta);
        matmul(nx, nx, 3, A, xb, tb);
        for (int i = 0; i < nx * nx; i++) xa[i] = ((i % (nx + 1)) == 0 ? 1.0 : 0.0) + h * ta[i] / k;
        for (int i = 0; i < nx * 3; i++) xb[i] = (h * tb[i] + h * B[i]) / k;
    }
    for (int s = 0; s < 2; s++) {
        matmul(nx, nx, nx, xa, xa, ta);
        matmul(nx, nx, 3, xa, xb, tb);
        for (int i = 0; i < nx * 3; i++) xb[i] += tb[i];
        memcpy(xa, ta, sizeof(double) * nx * nx);
    }
    /* T_k = I + Ad + ... + Ad^(k-1), k = 0..Np (T_0 = I as in the reference), G_k = T_(k-1) Bd */
    double *T = work, *G = T + (np + 1) * nx * nx, *E = G + (np + 1) * nx * 3, *F = E + n * n;
    double *M = F + n, *gp = M + mu * n, *gm = gp + mu, *hw = gm + mu;
    for (int i = 0; i < nx * nx; i++) T[i] = (i % (nx + 1)) == 0 ? 1.0 : 0.0;
    for (int k = 0; k < np; k++) {
        double *tk = T + k * nx * nx, *tn = tk + nx * nx;
        matmul(nx, nx, nx, xa, tk, tn);
        for (int i = 0; i < nx; i++) tn[i * nx + i] += 1.0;
    }
    memset(G, 0, sizeof(double) * nx * 3);
    for (int k = 1; k <= np; k++) matmul(nx, nx, 3, T + (k - 1) * nx * nx, xb, G + k * nx * 3);
    /* one predicted row: state st at step i (1..Np): its Phi row into out[n], its free response returned */
#define PHI_ROW(i, st, out)                                                                          \
    do {                                                                                             \
        for (int l = 0; l < nc; l++)                                                                 \
            for (int j = 0; j < 3; j++) (out)[l * 3 + j] = (i) - l >= 1 ? G[((i) - l) * nx * 3 + (st) * 3 + j] : 0.0; \
    } while (0)
    memset(E, 0, sizeof(double) * n * n);
    memset(F, 0, sizeof(double) * n);
    static const int tracked[3] = {0, 2, 4}, constrained[5] = {0, 1, 2, 3, 5};
    double row[64];
    for (int i = 1; i <= np; i++) {
        const double *t1 = T + i * nx * nx;
        for (int c = 0; c < 3; c++) {
            int st = tracked[c];
            double fr = x[st] - dx[st];
            for (int k = 0; k < nx; k++) fr += t1[st * nx + k] * dx[k];
            double err = ref[c] - fr;
            PHI_ROW(i, st, row);
            for (int a = 0; a < n; a++) {
                if (row[a] == 0.0) continue;
                F[a] -= row[a] * err;
                for (int b = 0; b < n; b++) E[a * n + b] += row[a] * row[b];
            }
        }
    }
    for (int a = 0; a < n; a++) E[a * n + a] += rbar[a % 3];
    /* two-sided rows -gm <= Mu z <= gp, Mu = [I; C; Phi_c] (Hildreth's M interleaves +Mu_i, -Mu_i) */
    memset(M, 0, sizeof(double) * mu * n);
    for (int a = 0; a < n; a++) {
        M[a * n + a] = 1.0;
        gp[a] = gm[a] = dumax[a % 3];
        for (int b = a % 3; b <= a; b += 3) M[(n + a) * n + b] = 1.0;
        gp[n + a] = umax[a % 3] - u_prev[a % 3];
        gm[n + a] = umax[a % 3] + u_prev[a % 3];
    }
    for (int i = 1; i <= ny; i++) {
        const double *t1 = T + i * nx * nx;
        for (int c = 0; c < 5; c++) {
            int st = constrained[c];
            double fr = x[st] - dx[st];
            for (int k = 0; k < nx; k++) fr += t1[st * nx + k] * dx[k];
            int rp = 2 * n + (i - 1) * 5 + c;
            PHI_ROW(i, st, M + rp * n);
            gp[rp] = ymax[c] - fr;
            gm[rp] = ymax[c] + fr;
        }
    }
#undef PHI_ROW
    return hildreth_qp_pairs(n, mu, E, F, M, gp, gm, max_iter, tol, lambda, z, converged, hw);
}
