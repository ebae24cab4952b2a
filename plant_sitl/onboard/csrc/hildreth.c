/*
 * hildreth.c -- Hildreth's quadratic programming procedure (C. Hildreth, "A quadratic programming procedure",
 * Naval Research Logistics Quarterly 4 (1957) 79-85), in the form seed 000 (TCMPC paper, section III, ref. [41])
 * uses and L. Wang, "Model Predictive Control System Design and Implementation Using MATLAB" (Springer 2009,
 * section 2.4) writes out:
 *
 *   minimise 1/2 x' E x + x' F   subject to   M x <= gamma            (seed 000 eq 10)
 *
 *   x_unc = -E^-1 F; if M x_unc <= gamma it is the answer (no constraint active, 0 iterations). Otherwise the dual
 *   min_{lambda >= 0} 1/2 lambda' P lambda + lambda' K,  P = M E^-1 M',  K = gamma - M x_unc,
 *   is solved by coordinate ascent (Gauss-Seidel sweeps, no matrix inversion beyond E's factor):
 *   lambda_i <- max(0, -(K_i + sum_{j != i} P_ij lambda_j) / P_ii), newest lambda_j used as soon as computed,
 *   and x = x_unc - E^-1 M' lambda.
 *
 * Stops after max_iter sweeps, or earlier when tol > 0 and |lambda_new - lambda_old|^2 < tol (Wang's test). With
 * tol <= 0 exactly max_iter sweeps run (the paper's fixed n = 10 of Table 4). lambda holds the start on entry
 * (zeros = cold, the previous answer = warm) and the last iterate on exit. Constraint rows whose P_ii is ~0 (a row
 * of zeros) are skipped. E is factorised here (Cholesky); a non-positive-definite E returns -1.
 *
 * Workspace: n*n + n*m + m*m + 2*m + n doubles. Returns the number of sweeps (0: the unconstrained optimum is
 * feasible), or -1. *converged = 1 when the tolerance test passed (or no sweep was needed).
 */
#include <math.h>

static int cholesky(int n, const double *a, double *l) {
    for (int i = 0; i < n * n; i++) l[i] = 0.0;
    for (int j = 0; j < n; j++) {
        double d = a[j * n + j];
        for (int k = 0; k < j; k++) d -= l[j * n + k] * l[j * n + k];
        if (!(d > 0.0)) return -1;
        double s = sqrt(d);
        l[j * n + j] = s;
        for (int i = j + 1; i < n; i++) {
            double v = a[i * n + j];
            for (int k = 0; k < j; k++) v -= l[i * n + k] * l[j * n + k];
            l[i * n + j] = v / s;
        }
    }
    return 0;
}

/* solve L L' y = b in place */
static void chol_solve(int n, const double *l, double *b) {
    for (int i = 0; i < n; i++) {
        double v = b[i];
        for (int k = 0; k < i; k++) v -= l[i * n + k] * b[k];
        b[i] = v / l[i * n + i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double v = b[i];
        for (int k = i + 1; k < n; k++) v -= l[k * n + i] * b[k];
        b[i] = v / l[i * n + i];
    }
}

int hildreth_qp(int n, int m, const double *E, const double *F, const double *M, const double *gamma,
                int max_iter, double tol, double *lambda, double *x, int *converged, double *work) {
    double *l = work;                 /* n*n Cholesky factor of E */
    double *emt = l + n * n;          /* n*m: column j = E^-1 M_j' (stored column-major: emt[j*n + i]) */
    double *p = emt + n * m;          /* m*m dual Hessian */
    double *k = p + m * m;            /* m */
    double *prev = k + m;             /* m */
    double *xu = prev + m;            /* n */
    *converged = 0;
    if (cholesky(n, E, l) != 0) return -1;
    for (int i = 0; i < n; i++) xu[i] = -F[i];
    chol_solve(n, l, xu);
    int feasible = 1;
    for (int r = 0; r < m; r++) {
        double v = 0.0;
        for (int i = 0; i < n; i++) v += M[r * n + i] * xu[i];
        k[r] = gamma[r] - v;
        if (k[r] < 0.0) feasible = 0;
    }
    if (feasible) {
        for (int i = 0; i < n; i++) x[i] = xu[i];
        for (int r = 0; r < m; r++) lambda[r] = 0.0;
        *converged = 1;
        return 0;
    }
    for (int j = 0; j < m; j++) {
        double *c = emt + j * n;
        for (int i = 0; i < n; i++) c[i] = M[j * n + i];
        chol_solve(n, l, c);
    }
    for (int r = 0; r < m; r++) {
        const double *mr = M + r * n;
        for (int j = r; j < m; j++) {
            const double *c = emt + j * n;
            double v = 0.0;
            for (int i = 0; i < n; i++) v += mr[i] * c[i];
            p[r * m + j] = v;
            p[j * m + r] = v;
        }
    }
    int it = 0;
    while (it < max_iter) {
        double change = 0.0;
        for (int r = 0; r < m; r++) prev[r] = lambda[r];
        for (int r = 0; r < m; r++) {
            double prr = p[r * m + r];
            if (!(prr > 1e-14)) { lambda[r] = 0.0; continue; }
            const double *pr = p + r * m;
            double w = k[r];
            for (int j = 0; j < m; j++) w += pr[j] * lambda[j];
            w -= prr * lambda[r];
            double v = -w / prr;
            lambda[r] = v > 0.0 ? v : 0.0;
        }
        it++;
        for (int r = 0; r < m; r++) change += (lambda[r] - prev[r]) * (lambda[r] - prev[r]);
        if (tol > 0.0 && change < tol) { *converged = 1; break; }
    }
    for (int i = 0; i < n; i++) {
        double v = xu[i];
        for (int j = 0; j < m; j++) v -= emt[j * n + i] * lambda[j];
        x[i] = v;
    }
    return it;
}

/*
 * The same method on two-sided rows -gm_i <= Mu_i x <= gp_i (the TCMPC's: moves, efforts, outputs), i.e. on
 * M = [+Mu_0; -Mu_0; +Mu_1; -Mu_1; ...], gamma = [gp_0; gm_0; gp_1; gm_1; ...] in that sweep order. Then
 * P_rs = s_r s_s Pu_ij with Pu = Mu E^-1 Mu' and s = +-1, so the sums over the 2 mu rows are sums over the mu
 * unique rows of mu_j = lambda+_j - lambda-_j: exactly Hildreth's iterates (tested equal to hildreth_qp on the
 * interleaved M) at a quarter of the work for P and half per sweep. lambda is interleaved (+, -), 2 mu entries.
 * Workspace: n*n + n*mu + mu*mu + 5*mu + n doubles.
 */
int hildreth_qp_pairs(int n, int mu, const double *E, const double *F, const double *Mu, const double *gp,
                      const double *gm, int max_iter, double tol, double *lambda, double *x, int *converged,
                      double *work) {
    double *l = work, *emt = l + n * n, *p = emt + n * mu, *kp = p + mu * mu, *km = kp + mu, *mv = km + mu;
    double *prev = mv + mu, *xu = prev + 2 * mu;
    *converged = 0;
    if (cholesky(n, E, l) != 0) return -1;
    for (int i = 0; i < n; i++) xu[i] = -F[i];
    chol_solve(n, l, xu);
    int feasible = 1;
    for (int r = 0; r < mu; r++) {
        double v = 0.0;
        for (int i = 0; i < n; i++) v += Mu[r * n + i] * xu[i];
        kp[r] = gp[r] - v;
        km[r] = gm[r] + v;
        if (kp[r] < 0.0 || km[r] < 0.0) feasible = 0;
    }
    if (feasible) {
        for (int i = 0; i < n; i++) x[i] = xu[i];
        for (int r = 0; r < 2 * mu; r++) lambda[r] = 0.0;
        *converged = 1;
        return 0;
    }
    for (int j = 0; j < mu; j++) {
        double *c = emt + j * n;
        for (int i = 0; i < n; i++) c[i] = Mu[j * n + i];
        chol_solve(n, l, c);
    }
    for (int r = 0; r < mu; r++) {
        const double *mr = Mu + r * n;
        for (int j = r; j < mu; j++) {
            const double *c = emt + j * n;
            double v = 0.0;
            for (int i = 0; i < n; i++) v += mr[i] * c[i];
            p[r * mu + j] = v;
            p[j * mu + r] = v;
        }
    }
    for (int j = 0; j < mu; j++) mv[j] = lambda[2 * j] - lambda[2 * j + 1];
    int it = 0;
    while (it < max_iter) {
        for (int r = 0; r < 2 * mu; r++) prev[r] = lambda[r];
        for (int i = 0; i < mu; i++) {
            double pii = p[i * mu + i];
            if (!(pii > 1e-14)) { mv[i] -= lambda[2 * i] - lambda[2 * i + 1]; lambda[2 * i] = lambda[2 * i + 1] = 0.0; continue; }
            const double *pr = p + i * mu;
            double s = 0.0;
            for (int j = 0; j < mu; j++) s += pr[j] * mv[j];
            double w = kp[i] + s - pii * lambda[2 * i];
            double v = -w / pii;
            v = v > 0.0 ? v : 0.0;
            double d = v - lambda[2 * i];
            lambda[2 * i] = v;
            mv[i] += d;
            s += pii * d;
            w = km[i] - s - pii * lambda[2 * i + 1];
            v = -w / pii;
            v = v > 0.0 ? v : 0.0;
            d = v - lambda[2 * i + 1];
            lambda[2 * i + 1] = v;
            mv[i] -= d;
        }
        it++;
        double change = 0.0;
        for (int r = 0; r < 2 * mu; r++) change += (lambda[r] - prev[r]) * (lambda[r] - prev[r]);
        if (tol > 0.0 && change < tol) { *converged = 1; break; }
    }
    for (int i = 0; i < n; i++) {
        double v = xu[i];
        for (int j = 0; j < mu; j++) v -= emt[j * n + i] * mv[j];
        x[i] = v;
    }
    return it;
}
