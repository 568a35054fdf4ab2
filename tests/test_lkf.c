#define _POSIX_C_SOURCE 200809L
/*
 * test_lkf.c — the generic linear KF + RTS layer on its own (no 7-state
 * model): closed-form cases, RTS against a batch weighted least-squares
 * solution, smoothed <= filtered, last smoothed == last filtered, sparse and
 * whitened updates against dense formulas, memory vs file storage.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "aidnav_store_file.h"
#include "aidnav_store_mem.h"
#include "lkf.h"

static double rel(double a, double b) { return fabs(a - b) / fmax(1e-300, fmax(fabs(a), fabs(b))); }

static uint64_t rs = 88172645463325252ull;
static double urand(void) { rs ^= rs << 13; rs ^= rs >> 7; rs ^= rs << 17; return (double)(rs >> 11) / 9007199254740992.0; }
static double nrand(void) { double u = urand() + 1e-300, v = urand(); return sqrt(-2 * log(u)) * cos(6.283185307179586 * v); }

static void one_scalar_update_matches_closed_form(void **st)
{
    /* x ~ N(0, p0), z = x + v, v ~ N(0, r): x+ = p0 z / (p0 + r), P+ = p0 r / (p0 + r) */
    lkf_t kf; lkf_row_t h = {0}; lkf_update_info_t info;
    double x0 = 0, P0 = 4.0, z = 3.0, r = 1.0;
    (void)st;
    assert_int_equal(lkf_init(&kf, 1, &x0, &P0), LKF_OK);
    lkf_row_add(&h, 0, 1.0);
    assert_int_equal(lkf_update_scalar(&kf, &h, z, 0.0, r, &info), LKF_OK);
    assert_true(rel(kf.x[0], 4.0 * 3.0 / 5.0) < 1e-15);
    assert_true(rel(kf.P[0][0], 4.0 / 5.0) < 1e-15);
    assert_true(rel(info.innovation_var, 5.0) < 1e-15);
    assert_true(rel(info.test_ratio, 9.0 / 5.0) < 1e-15);
}

static void random_walk_reaches_its_riccati_steady_state(void **st)
{
    /* x_k = x_{k-1} + w (q), z = x + v (r): steady-state prior variance
     * p solves p = p r / (p + r) + q  ->  p = (q + sqrt(q^2 + 4 q r)) / 2 */
    lkf_t kf; lkf_row_t h = {0}; lkf_sparse_t F = {0};
    double x0 = 0, P0 = 100.0, q = 0.3, r = 2.0, pss;
    int k;
    (void)st;
    lkf_init(&kf, 1, &x0, &P0);
    lkf_sparse_add(&F, 0, 0, 1.0);
    lkf_row_add(&h, 0, 1.0);
    for (k = 0; k < 200; k++) {
        lkf_predict(&kf, &F, &q, NULL);
        lkf_update_scalar(&kf, &h, 1.0, 0.0, r, NULL);
    }
    lkf_predict(&kf, &F, &q, NULL);
    pss = (q + sqrt(q * q + 4 * q * r)) / 2;
    assert_true(rel(kf.P[0][0], pss) < 1e-12);
}

/* ---- a random linear Gaussian problem, filtered, smoothed and solved in
 * batch (information form) ------------------------------------------------ */
#define BN 3
#define BK 25
typedef struct { double F[BN][BN], Q[BN][BN], u[BK][BN]; double H[2][BN], R[2]; double z[BK][2]; double x0[BN], P0[BN][BN]; } prob_t;

static void make_problem(prob_t *p)
{
    int i, j, k;
    memset(p, 0, sizeof *p);
    for (i = 0; i < BN; i++) for (j = 0; j < BN; j++) p->F[i][j] = (i == j ? 0.9 : 0.0) + 0.2 * nrand() * (j > i);
    for (i = 0; i < BN; i++) { p->Q[i][i] = 0.1 + urand(); p->P0[i][i] = 1.0 + urand(); p->x0[i] = nrand(); }
    p->Q[0][1] = p->Q[1][0] = 0.05;
    p->P0[1][2] = p->P0[2][1] = 0.2;
    p->H[0][0] = 1.0; p->H[0][2] = 0.5; p->H[1][1] = 1.0; p->H[1][2] = -0.3;
    p->R[0] = 0.5; p->R[1] = 0.8;
    for (k = 0; k < BK; k++) for (i = 0; i < BN; i++) p->u[k][i] = 0.1 * nrand();
    for (k = 0; k < BK; k++) { p->z[k][0] = nrand(); p->z[k][1] = nrand(); }
}

static void problem_F(const prob_t *p, lkf_sparse_t *F)
{
    int i, j;
    memset(F, 0, sizeof *F);
    for (i = 0; i < BN; i++) for (j = 0; j < BN; j++) if (p->F[i][j] != 0.0) lkf_sparse_add(F, i, j, p->F[i][j]);
}
static void problem_Q(const prob_t *p, double *Qp) { int i, j, q = 0; for (i = 0; i < BN; i++) for (j = i; j < BN; j++) Qp[q++] = p->Q[i][j]; }

/* user bytes: the step index, so the callback knows u_k */
typedef struct { const prob_t *p; } cbctx_t;
static int transition_cb(void *ctx, const uint8_t *user, lkf_sparse_t *F, double *Q, double *u)
{
    const prob_t *p = ((cbctx_t *)ctx)->p;
    uint32_t k; int i;
    memcpy(&k, user, 4);
    problem_F(p, F); problem_Q(p, Q);
    for (i = 0; i < BN; i++) u[i] = p->u[k][i];
    return 0;
}

static void run_forward(const prob_t *p, const lkf_storage_t *s, double xf[BK][BN], double Pf[BK][BN][BN])
{
    lkf_t kf; lkf_sparse_t F; lkf_row_t H[2] = {{0}, {0}};
    double Qp[LKF_NPACK(BN)], R[4] = {p->R[0], 0, 0, p->R[1]};
    int i, j, k;
    for (i = 0; i < 2; i++) for (j = 0; j < BN; j++) if (p->H[i][j] != 0) lkf_row_add(&H[i], j, p->H[i][j]);
    problem_F(p, &F); problem_Q(p, Qp);
    assert_int_equal(lkf_init(&kf, BN, p->x0, &p->P0[0][0]), LKF_OK);
    for (k = 0; k < BK; k++) {
        uint32_t kk = (uint32_t)k;
        if (k > 0) assert_int_equal(lkf_predict(&kf, &F, Qp, p->u[k]), LKF_OK);
        assert_int_equal(lkf_update(&kf, 2, H, p->z[k], NULL, R), LKF_OK);
        /* record k: x_f(k), P_f(k), user = k (the transition into k) */
        assert_int_equal(lkf_store(&kf, s, (uint64_t)k, &kk, 4), LKF_OK);
        for (i = 0; i < BN; i++) { xf[k][i] = kf.x[i]; for (j = 0; j < BN; j++) Pf[k][i][j] = kf.P[i][j]; }
    }
}

/* Dense SPD solve helpers for the batch oracle (n <= 75). */
#define BM (BN * BK)
static int chol(double *A, int n)
{
    int i, j, k;
    for (j = 0; j < n; j++) {
        double d = A[j * n + j];
        for (k = 0; k < j; k++) d -= A[j * n + k] * A[j * n + k];
        if (d <= 0) return -1;
        d = sqrt(d); A[j * n + j] = d;
        for (i = j + 1; i < n; i++) { double a = A[i * n + j]; for (k = 0; k < j; k++) a -= A[i * n + k] * A[j * n + k]; A[i * n + j] = a / d; }
    }
    return 0;
}
static void chol_solve(const double *L, int n, double *b)
{
    int i, k;
    for (i = 0; i < n; i++) { double a = b[i]; for (k = 0; k < i; k++) a -= L[i * n + k] * b[k]; b[i] = a / L[i * n + i]; }
    for (i = n; i-- > 0;) { double a = b[i]; for (k = i + 1; k < n; k++) a -= L[k * n + i] * b[k]; b[i] = a / L[i * n + i]; }
}
static void inv3(const double M[BN][BN], double W[BN][BN])
{
    double L[BN * BN], e[BN]; int i, j;
    for (i = 0; i < BN; i++) for (j = 0; j < BN; j++) L[i * BN + j] = M[i][j];
    chol(L, BN);
    for (j = 0; j < BN; j++) { for (i = 0; i < BN; i++) e[i] = i == j; chol_solve(L, BN, e); for (i = 0; i < BN; i++) W[i][j] = e[i]; }
}
/* A += G' W G, b += G' W y for a residual block G X - y of m rows */
static void add_block(double *A, double *b, const double *G, const double *y, const double *W, int m)
{
    int i, j, r, c;
    for (r = 0; r < m; r++) for (c = 0; c < m; c++) {
        const double w = W[r * m + c];
        if (w == 0) continue;
        for (i = 0; i < BM; i++) { if (G[r * BM + i] == 0) continue;
            b[i] += G[r * BM + i] * w * y[c];
            for (j = 0; j < BM; j++) A[i * BM + j] += G[r * BM + i] * w * G[c * BM + j]; }
    }
}

static void rts_equals_batch_least_squares(void **st)
{
    static prob_t p; static uint8_t buf[64 * 1024];
    static double A[BM * BM], b[BM], G[BN * BM], y[BN], Ainv_col[BM];
    static double xf[BK][BN], Pf[BK][BN][BN];
    static lkf_rts_t ws;
    aidnav_mem_t m; lkf_storage_t s; cbctx_t cx; double W[BN][BN], Wr[4];
    int seed, i, j, k;
    (void)st;
    for (seed = 0; seed < 5; seed++) {
        make_problem(&p);
        aidnav_mem_init(&m, buf, sizeof buf); s = aidnav_mem_storage(&m);
        run_forward(&p, &s, xf, Pf);
        cx.p = &p;
        assert_int_equal(lkf_smooth(&ws, &s, BN, 4, BK, transition_cb, &cx), LKF_OK);
        /* batch: prior on x0, process residuals, measurements */
        memset(A, 0, sizeof A); memset(b, 0, sizeof b);
        memset(G, 0, sizeof G); for (i = 0; i < BN; i++) { G[i * BM + i] = 1; y[i] = p.x0[i]; }
        inv3(p.P0, W); add_block(A, b, G, y, &W[0][0], BN);
        inv3(p.Q, W);
        for (k = 1; k < BK; k++) {
            memset(G, 0, sizeof G);
            for (i = 0; i < BN; i++) { G[i * BM + k * BN + i] = 1; for (j = 0; j < BN; j++) G[i * BM + (k - 1) * BN + j] = -p.F[i][j]; y[i] = p.u[k][i]; }
            add_block(A, b, G, y, &W[0][0], BN);
        }
        Wr[0] = 1 / p.R[0]; Wr[1] = Wr[2] = 0; Wr[3] = 1 / p.R[1];
        for (k = 0; k < BK; k++) {
            memset(G, 0, 2 * BM * sizeof(double));
            for (i = 0; i < 2; i++) for (j = 0; j < BN; j++) G[i * BM + k * BN + j] = p.H[i][j];
            add_block(A, b, G, p.z[k], Wr, 2);
        }
        assert_int_equal(chol(A, BM), 0);
        chol_solve(A, BM, b);
        for (k = 0; k < BK; k++) {
            double xs[BN], Ps[BN * BN];
            assert_int_equal(lkf_load(&s, BN, 4, (uint64_t)k, xs, Ps, NULL), LKF_OK);
            for (i = 0; i < BN; i++) assert_true(fabs(xs[i] - b[k * BN + i]) <= 1e-9 * fmax(1.0, fabs(b[k * BN + i])));
            /* covariance block = columns of A^-1 */
            for (j = 0; j < BN; j++) {
                memset(Ainv_col, 0, sizeof Ainv_col); Ainv_col[k * BN + j] = 1;
                chol_solve(A, BM, Ainv_col);
                for (i = 0; i < BN; i++) assert_true(rel(Ps[i * BN + j], Ainv_col[k * BN + i]) < 1e-9 || fabs(Ps[i * BN + j] - Ainv_col[k * BN + i]) < 1e-12);
            }
            /* smoothed <= filtered: Pf - Ps positive semi-definite */
            {
                double D[BN * BN]; for (i = 0; i < BN * BN; i++) D[i] = Pf[k][i / BN][i % BN] - Ps[i] + (i % (BN + 1) == 0 ? 1e-12 : 0);
                assert_int_equal(chol(D, BN), 0);
            }
            if (k == BK - 1) for (i = 0; i < BN; i++) assert_true(xs[i] == xf[k][i]);
        }
    }
}

static void correlated_R_update_equals_dense_joint_update(void **st)
{
    /* K = P H' (H P H' + R)^-1, P+ = (I - K H) P, computed densely */
    lkf_t kf; lkf_row_t H[2] = {{0}, {0}};
    double x0[3] = {1, 2, 3}, P0[9] = {2, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 1.0};
    double Hd[2][3] = {{1, 0, 0.5}, {0, 1, -1}}, R[4] = {0.5, 0.2, 0.2, 0.4}, z[2] = {0.7, -0.4};
    double S[2][2], Si[2][2], PHt[3][2], K[3][2], nu[2], x[3], P[3][3], det;
    int i, j, k;
    (void)st;
    for (i = 0; i < 2; i++) for (j = 0; j < 3; j++) if (Hd[i][j] != 0) lkf_row_add(&H[i], j, Hd[i][j]);
    lkf_init(&kf, 3, x0, P0);
    assert_int_equal(lkf_update(&kf, 2, H, z, NULL, R), LKF_OK);
    for (i = 0; i < 3; i++) for (j = 0; j < 2; j++) { PHt[i][j] = 0; for (k = 0; k < 3; k++) PHt[i][j] += P0[i * 3 + k] * Hd[j][k]; }
    for (i = 0; i < 2; i++) for (j = 0; j < 2; j++) { S[i][j] = R[i * 2 + j]; for (k = 0; k < 3; k++) S[i][j] += Hd[i][k] * PHt[k][j]; }
    det = S[0][0] * S[1][1] - S[0][1] * S[1][0];
    Si[0][0] = S[1][1] / det; Si[1][1] = S[0][0] / det; Si[0][1] = -S[0][1] / det; Si[1][0] = -S[1][0] / det;
    for (i = 0; i < 3; i++) for (j = 0; j < 2; j++) K[i][j] = PHt[i][0] * Si[0][j] + PHt[i][1] * Si[1][j];
    for (i = 0; i < 2; i++) { nu[i] = z[i]; for (k = 0; k < 3; k++) nu[i] -= Hd[i][k] * x0[k]; }
    for (i = 0; i < 3; i++) x[i] = x0[i] + K[i][0] * nu[0] + K[i][1] * nu[1];
    for (i = 0; i < 3; i++) for (j = 0; j < 3; j++) { P[i][j] = P0[i * 3 + j]; for (k = 0; k < 2; k++) P[i][j] -= K[i][k] * PHt[j][k]; }
    for (i = 0; i < 3; i++) { assert_true(fabs(kf.x[i] - x[i]) < 1e-13); for (j = 0; j < 3; j++) { assert_true(fabs(kf.P[i][j] - P[i][j]) < 1e-13); assert_true(kf.P[i][j] == kf.P[j][i]); } }
}

static void sparse_predict_equals_dense_products(void **st)
{
    lkf_t kf; lkf_sparse_t F = {0};
    double x0[4] = {1, -2, 0.5, 3}, P0[16], Fd[4][4] = {{1, 0.1, 0, 0}, {0, 0.9, 0, 0.2}, {0, 0, 1, 0}, {0.3, 0, 0, 0.7}};
    double Q[10] = {0.1, 0.01, 0, 0, 0.2, 0, 0.02, 0.3, 0, 0.4}, u[4] = {0.1, 0.2, 0.3, 0.4}, FP[4][4], Pn, Qf[4][4];
    int i, j, k, q = 0;
    (void)st;
    for (i = 0; i < 4; i++) for (j = 0; j < 4; j++) P0[i * 4 + j] = (i == j ? 2.0 : 0.3 / (1 + i + j));
    for (i = 0; i < 4; i++) for (j = i; j < 4; j++) { Qf[i][j] = Qf[j][i] = Q[q++]; }
    for (i = 0; i < 4; i++) for (j = 0; j < 4; j++) if (Fd[i][j] != 0) lkf_sparse_add(&F, i, j, Fd[i][j]);
    lkf_init(&kf, 4, x0, P0);
    assert_int_equal(lkf_predict(&kf, &F, Q, u), LKF_OK);
    for (i = 0; i < 4; i++) for (j = 0; j < 4; j++) { FP[i][j] = 0; for (k = 0; k < 4; k++) FP[i][j] += Fd[i][k] * P0[k * 4 + j]; }
    for (i = 0; i < 4; i++) {
        double xn = u[i]; for (k = 0; k < 4; k++) xn += Fd[i][k] * x0[k];
        assert_true(fabs(kf.x[i] - xn) < 1e-14);
        for (j = 0; j < 4; j++) { Pn = Qf[i][j]; for (k = 0; k < 4; k++) Pn += FP[i][k] * Fd[j][k]; assert_true(fabs(kf.P[i][j] - Pn) < 1e-14); }
    }
}

/* Every dimension 1..LKF_NMAX, Q in a heap block of exactly NPACK(n)
 * doubles (AddressSanitizer, in make test, fails any read past it): the
 * sparse F P F' + Q equals the dense products and is exactly symmetric;
 * lkf_predict_ws gives lkf_predict's bytes. */
static void sparse_predict_equals_dense_products_for_every_dimension(void **st)
{
    int n, i, j, k;
    (void)st;
    for (n = 1; n <= LKF_NMAX; n++) {
        lkf_t kf, kf2; lkf_sparse_t F = {0};
        double G[LKF_NMAX][LKF_NMAX];
        double x0[LKF_NMAX], P0[LKF_NMAX * LKF_NMAX], Fd[LKF_NMAX][LKF_NMAX] = {{0}}, u[LKF_NMAX];
        double A[LKF_NMAX][LKF_NMAX], FP[LKF_NMAX][LKF_NMAX], Qf[LKF_NMAX][LKF_NMAX];
        double *Q = malloc(sizeof(double) * (size_t)LKF_NPACK(n));
        int q = 0;
        assert_non_null(Q);
        for (i = 0; i < n; i++) {
            x0[i] = nrand(); u[i] = nrand();
            for (j = 0; j < n; j++) A[i][j] = nrand();
            Fd[i][i] = 1.0 + 0.1 * nrand();
            if (i + 2 < n) Fd[i][i + 2] = 0.3 * nrand();      /* couplings both ways */
            if (i >= 1) Fd[i][i - 1] = 0.2 * nrand();
        }
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) {
                double a = i == j ? 1.0 : 0.0;
                for (k = 0; k < n; k++) a += A[i][k] * A[j][k];
                P0[i * n + j] = a;
            }
        for (i = 0; i < n; i++) for (j = i; j < n; j++) { Q[q] = (i == j ? 0.5 : 0.05) * (1 + urand()); Qf[i][j] = Qf[j][i] = Q[q]; q++; }
        for (i = 0; i < n; i++) for (j = 0; j < n; j++) if (Fd[i][j] != 0) assert_int_equal(lkf_sparse_add(&F, i, j, Fd[i][j]), LKF_OK);
        assert_int_equal(lkf_init(&kf, n, x0, P0), LKF_OK);
        kf2 = kf;
        assert_int_equal(lkf_predict(&kf, &F, Q, u), LKF_OK);
        /* the caller's workspace (left dirty: NaN bytes) gives the same bytes */
        memset(G, 0xff, sizeof G);
        assert_int_equal(lkf_predict_ws(&kf2, &F, Q, u, G), LKF_OK);
        assert_memory_equal(&kf2, &kf, sizeof kf);
        for (i = 0; i < n; i++) for (j = 0; j < n; j++) { FP[i][j] = 0; for (k = 0; k < n; k++) FP[i][j] += Fd[i][k] * P0[k * n + j]; }
        for (i = 0; i < n; i++) {
            double xn = u[i];
            for (k = 0; k < n; k++) xn += Fd[i][k] * x0[k];
            assert_true(rel(kf.x[i], xn) < 1e-13);
            for (j = 0; j < n; j++) {
                double Pn = Qf[i][j];
                for (k = 0; k < n; k++) Pn += FP[i][k] * Fd[j][k];
                assert_true(fabs(kf.P[i][j] - Pn) < 1e-12 * (1 + fabs(Pn)));
                assert_true(kf.P[i][j] == kf.P[j][i]);
            }
        }
        free(Q);
    }
}

static void failed_calls_leave_the_filter_byte_identical(void **st)
{
    lkf_t kf, before; lkf_row_t h = {0}; lkf_sparse_t F = {0};
    double x0[2] = {0, 0}, P0[4] = {1, 0, 0, 1}, Q[3] = {0, 0, 0}, bad = NAN, z[2] = {0, INFINITY}, R[4] = {1, 0, 0, 1};
    lkf_row_t H[2] = {{0}, {0}};
    (void)st;
    lkf_init(&kf, 2, x0, P0);
    lkf_row_add(&h, 0, 1.0); lkf_row_add(&H[0], 0, 1.0); lkf_row_add(&H[1], 1, 1.0);
    lkf_sparse_add(&F, 0, 0, 1.0); lkf_sparse_add(&F, 1, 1, 1.0);
    memcpy(&before, &kf, sizeof kf);
    assert_int_equal(lkf_update_scalar(&kf, &h, bad, 0.0, 1.0, NULL), LKF_E_NONFINITE);
    assert_int_equal(lkf_update_scalar(&kf, &h, 1.0, 0.0, 0.0, NULL), LKF_E_ARG);
    assert_int_equal(lkf_update(&kf, 2, H, z, NULL, R), LKF_E_NONFINITE);
    Q[1] = NAN;
    assert_int_equal(lkf_predict(&kf, &F, Q, NULL), LKF_E_NONFINITE);
    assert_memory_equal(&kf, &before, sizeof kf);
}

/* Memory and file backends give bit-identical smoothed records. */
static void memory_and_file_backends_are_bit_identical(void **st)
{
    static prob_t p; static uint8_t buf[64 * 1024]; static lkf_rts_t ws; static aidnav_file_t fs;
    static double xf[BK][BN], Pf[BK][BN][BN];
    char path[] = "/tmp/aidnav-test-lkf-XXXXXX";
    aidnav_mem_t m; lkf_storage_t sm, sf; aidnav_file_header_t hdr; cbctx_t cx = {&p};
    int fd, k;
    (void)st;
    make_problem(&p);
    aidnav_mem_init(&m, buf, sizeof buf); sm = aidnav_mem_storage(&m);
    run_forward(&p, &sm, xf, Pf);
    assert_int_equal(lkf_smooth(&ws, &sm, BN, 4, BK, transition_cb, &cx), LKF_OK);
    fd = mkstemp(path); assert_true(fd >= 0); close(fd);
    memset(&hdr, 0, sizeof hdr);
    hdr.record_size = (uint32_t)lkf_record_size(BN, 4); hdr.n = BN; hdr.user_bytes = 4; hdr.config_hash = 42;
    assert_int_equal(aidnav_file_create(&fs, path, &hdr), 0);
    sf = aidnav_file_storage(&fs);
    run_forward(&p, &sf, xf, Pf);
    assert_int_equal(aidnav_file_close(&fs), 0);
    assert_int_equal(aidnav_file_open(&fs, path, &hdr), 0);
    sf = aidnav_file_storage(&fs);
    assert_int_equal(lkf_smooth(&ws, &sf, BN, 4, BK, transition_cb, &cx), LKF_OK);
    for (k = 0; k < BK; k++) {
        uint8_t a[LKF_RECORD_MAX], b[LKF_RECORD_MAX];
        assert_int_equal(sm.read(sm.ctx, (uint64_t)k, a, hdr.record_size), 0);
        assert_int_equal(sf.read(sf.ctx, (uint64_t)k, b, hdr.record_size), 0);
        assert_memory_equal(a, b, hdr.record_size);
    }
    assert_int_equal(aidnav_file_close(&fs), 0);
    unlink(path);
}

/*
 * The three ways records travel give bit-identical results over a mission
 * that spans several file blocks: the memory storage mapped in place
 * (lkf_storage_t.map), the same storage through read/write only (a copy
 * per record), and the file storage (two block buffers, mapped in place),
 * whose backward pass reads up to LKF_RTS_LANES records ahead of its
 * rewrites across block boundaries.  n = 7 with 20 user bytes: records are
 * unpacked where they lie (the n = 3 test above takes the copy path).
 * Missions of LKF_RTS_LANES consecutive lengths: the lanes fall on the
 * block boundaries at every offset, so some step's lanes straddle one
 * (a single length can miss them all: 3 lanes and 1 MiB blocks of 3 495
 * records did).
 */
#define LN 7
#define LU 20
#define LK 12001                         /* several file blocks (asserted below) */
static double LF[LN][LN], LQ[LN][LN];
static int long_transition(void *ctx, const uint8_t *user, lkf_sparse_t *F, double *Q, double *u)
{
    uint32_t k; int i, j, q = 0;
    (void)ctx;
    memcpy(&k, user, 4);
    for (i = 0; i < LN; i++) for (j = 0; j < LN; j++) if (LF[i][j] != 0.0) lkf_sparse_add(F, i, j, LF[i][j]);
    for (i = 0; i < LN; i++) for (j = i; j < LN; j++) Q[q++] = LQ[i][j];
    for (i = 0; i < LN; i++) u[i] = 1e-3 * (double)(k % 7) * (double)(i + 1);
    return 0;
}
static void long_forward(const lkf_storage_t *s, int nrec)
{
    lkf_t kf; lkf_sparse_t F; lkf_row_t H[2] = {{0}, {0}};
    double Q[LKF_NPACK(LN)], u[LN], x0[LN] = {0}, P0[LN * LN] = {0};
    const double R[4] = {0.5, 0.1, 0.1, 0.7};
    uint8_t ub[LU] = {0};
    int i, k;
    for (i = 0; i < LN; i++) P0[i * LN + i] = 1.0 + 0.1 * i;
    lkf_row_add(&H[0], 0, 1.0); lkf_row_add(&H[0], 5, 1.0);
    lkf_row_add(&H[1], 1, 1.0); lkf_row_add(&H[1], 6, 1.0);
    assert_int_equal(lkf_init(&kf, LN, x0, P0), LKF_OK);
    for (k = 0; k < nrec; k++) {
        const uint32_t kk = (uint32_t)k;
        const double z[2] = {sin(0.01 * k), cos(0.013 * k)};
        memcpy(ub, &kk, 4);
        if (k > 0) {
            memset(&F, 0, sizeof F); memset(u, 0, sizeof u);
            long_transition(NULL, ub, &F, Q, u);
            assert_int_equal(lkf_predict(&kf, &F, Q, u), LKF_OK);
        }
        if (k % 3 == 0) assert_int_equal(lkf_update(&kf, 2, H, z, NULL, R), LKF_OK);
        assert_int_equal(lkf_store(&kf, s, (uint64_t)k, ub, LU), LKF_OK);
    }
}

static void mapped_copied_and_file_records_over(int nrec)
{
    static uint8_t bufa[(LK + LKF_RTS_LANES) * 300], bufb[(LK + LKF_RTS_LANES) * 300];
    static lkf_rts_t ws; static aidnav_file_t fs;
    char path[] = "/tmp/aidnav-test-lkf-XXXXXX";
    aidnav_mem_t ma, mb; lkf_storage_t sa, sb, sf; aidnav_file_header_t hdr;
    const size_t rs = lkf_record_size(LN, LU);
    int fd, i, j, k;
    assert_int_equal(rs, 300);
    for (i = 0; i < LN; i++) {
        LF[i][i] = 0.999 - 0.01 * i;
        LQ[i][i] = 1e-3 * (1.0 + i);
        if (i + 2 < LN) LF[i][i + 2] = 0.05;
        for (j = i + 1; j < LN; j++) LQ[i][j] = LQ[j][i] = 1e-5 * (double)(i + j);
    }
    aidnav_mem_init(&ma, bufa, sizeof bufa); sa = aidnav_mem_storage(&ma);
    aidnav_mem_init(&mb, bufb, sizeof bufb); sb = aidnav_mem_storage(&mb);
    assert_non_null(sa.map);
    sb.map = NULL;                       /* every record through read/write */
    long_forward(&sa, nrec);
    long_forward(&sb, nrec);
    assert_memory_equal(bufa, bufb, (size_t)nrec * rs);
    assert_int_equal(lkf_smooth(&ws, &sa, LN, LU, (uint64_t)nrec, long_transition, NULL), LKF_OK);
    assert_int_equal(lkf_smooth(&ws, &sb, LN, LU, (uint64_t)nrec, long_transition, NULL), LKF_OK);
    assert_memory_equal(bufa, bufb, (size_t)nrec * rs);
    fd = mkstemp(path); assert_true(fd >= 0); close(fd);
    memset(&hdr, 0, sizeof hdr);
    hdr.record_size = (uint32_t)rs; hdr.n = LN; hdr.user_bytes = LU; hdr.config_hash = 7;
    assert_true((size_t)nrec * rs > 3 * AIDNAV_FILE_BLOCK);
    assert_int_equal(aidnav_file_create(&fs, path, &hdr), 0);
    sf = aidnav_file_storage(&fs);
    long_forward(&sf, nrec);
    assert_int_equal(aidnav_file_close(&fs), 0);
    assert_int_equal(aidnav_file_open(&fs, path, &hdr), 0);
    sf = aidnav_file_storage(&fs);
    assert_int_equal(lkf_smooth(&ws, &sf, LN, LU, (uint64_t)nrec, long_transition, NULL), LKF_OK);
    assert_int_equal(aidnav_file_close(&fs), 0);
    assert_int_equal(aidnav_file_open(&fs, path, &hdr), 0);
    sf = aidnav_file_storage(&fs);
    for (k = 0; k < nrec; k++) {
        double xa[LN], Pa[LN * LN], xb[LN], Pb[LN * LN];
        uint8_t ua[LU], ub[LU];
        assert_int_equal(lkf_load(&sa, LN, LU, (uint64_t)k, xa, Pa, ua), LKF_OK);
        assert_int_equal(lkf_load(&sf, LN, LU, (uint64_t)k, xb, Pb, ub), LKF_OK);
        assert_memory_equal(xa, xb, sizeof xa);
        assert_memory_equal(Pa, Pb, sizeof Pa);
        assert_memory_equal(ua, ub, sizeof ua);
    }
    /* the smoothed records differ from the filtered ones (the pass ran) */
    {
        double x0[LN], P0[LN * LN];
        assert_int_equal(lkf_load(&sa, LN, LU, 0, x0, P0, NULL), LKF_OK);
        aidnav_mem_init(&mb, bufb, sizeof bufb); sb = aidnav_mem_storage(&mb);
        long_forward(&sb, nrec);
        assert_memory_not_equal(bufa, bufb, rs);
    }
    assert_int_equal(aidnav_file_close(&fs), 0);
    unlink(path);
}
static void mapped_copied_and_file_records_are_bit_identical_over_file_blocks(void **st)
{
    int nrec;
    (void)st;
    for (nrec = LK; nrec < LK + LKF_RTS_LANES; nrec++) mapped_copied_and_file_records_over(nrec);
}

/* A storage whose map fails: lkf_store and lkf_load report it. */
static uint8_t *no_map(void *ctx, uint64_t k, size_t size, int mode) { (void)ctx; (void)k; (void)size; (void)mode; return NULL; }
static void failing_map_is_a_storage_failure(void **st)
{
    static uint8_t buf[4096];
    static lkf_rts_t ws;
    aidnav_mem_t m; lkf_storage_t s; lkf_t kf, before;
    double x0[2] = {0, 0}, P0[4] = {1, 0, 0, 1}, x[2];
    (void)st;
    aidnav_mem_init(&m, buf, sizeof buf); s = aidnav_mem_storage(&m);
    lkf_init(&kf, 2, x0, P0);
    assert_int_equal(lkf_store(&kf, &s, 0, NULL, 0), LKF_OK);
    s.map = no_map;
    memcpy(&before, &kf, sizeof kf);
    assert_int_equal(lkf_store(&kf, &s, 1, NULL, 0), LKF_E_STORAGE);
    assert_memory_equal(&kf, &before, sizeof kf);
    assert_int_equal(lkf_load(&s, 2, 0, 0, x, NULL, NULL), LKF_E_STORAGE);
    assert_int_equal(lkf_smooth(&ws, &s, 2, 0, 1, long_transition, NULL), LKF_E_STORAGE);
}

/*
 * The file storage's caller I/O (aidnav_file_io_t).  A hook that defers
 * its writes as a writer thread would: up to DQ blocks queued (copies),
 * the oldest written when a newer one comes, and its barrier writes only
 * the queued ones that overlap the range the store is about to read (so a
 * store that read a range without its barrier, or asked for the wrong
 * range, would read stale records).  fail_at: that write (1-based) fails
 * after it was accepted, reported from the next call as an asynchronous
 * error is.
 */
#define DQ 2
typedef struct {
    int n;
    uint64_t off[DQ];
    size_t len[DQ];
    uint8_t buf[DQ][AIDNAV_FILE_BLOCK];
    int writes, barriers, waited, fail_at, failed;
    uint64_t fail_off;
} defer_t;
static defer_t D;

/* (with the FILE, in the calling thread: portable to the M7 build's newlib;
 * the store seeks before each of its own reads and writes) */
static void defer_apply(defer_t *d, FILE *f, int i)
{
    assert_int_equal(fseek(f, (long)d->off[i], SEEK_SET), 0);
    assert_int_equal(fwrite(d->buf[i], 1, d->len[i], f), d->len[i]);
    for (; i + 1 < d->n; i++) {
        d->off[i] = d->off[i + 1];
        d->len[i] = d->len[i + 1];
        memcpy(d->buf[i], d->buf[i + 1], d->len[i]);
    }
    d->n--;
}
static int defer_err(const defer_t *d, aidnav_file_ioerr_t *e)
{
    e->offset = d->fail_off;
    e->errnum = ENOSPC;
    return -1;
}
static int defer_write(void *ctx, FILE *f, const void *buf, size_t len, uint64_t off, aidnav_file_ioerr_t *e)
{
    defer_t *d = ctx;
    d->writes++;
    if (d->failed) return defer_err(d, e);
    if (d->writes == d->fail_at) {       /* accepted; it fails "later" */
        d->failed = 1;
        d->fail_off = off;
        return 0;
    }
    assert_true(len <= AIDNAV_FILE_BLOCK);
    if (d->n == DQ) defer_apply(d, f, 0);
    d->off[d->n] = off;
    d->len[d->n] = len;
    memcpy(d->buf[d->n], buf, len);
    d->n++;
    return 0;
}
static int defer_barrier(void *ctx, FILE *f, uint64_t off, uint64_t len, aidnav_file_ioerr_t *e)
{
    defer_t *d = ctx;
    const uint64_t end = len > UINT64_MAX - off ? UINT64_MAX : off + len;
    int i = 0;
    d->barriers++;
    while (i < d->n)
        if (d->off[i] < end && off < d->off[i] + d->len[i]) {
            defer_apply(d, f, i);
            d->waited++;
        } else {
            i++;
        }
    return d->failed ? defer_err(d, e) : 0;
}
static aidnav_file_io_t defer_io(int fail_at)
{
    aidnav_file_io_t io;
    memset(&D, 0, sizeof D);
    D.fail_at = fail_at;
    io.ctx = &D;
    io.write = defer_write;
    io.barrier = defer_barrier;
    return io;
}

/* Two files of the same bytes: their length (64 KiB at a time: the M7 build's RAM). */
static long same_files(const char *pa, const char *pb)
{
    static uint8_t a[65536], b[65536];
    FILE *fa = fopen(pa, "rb"), *fb = fopen(pb, "rb");
    long total = 0;
    size_t na, nb;
    assert_non_null(fa);
    assert_non_null(fb);
    do {
        na = fread(a, 1, sizeof a, fa);
        nb = fread(b, 1, sizeof b, fb);
        assert_int_equal(na, nb);
        assert_memory_equal(a, b, na);
        total += (long)na;
    } while (na == sizeof a);
    fclose(fa);
    fclose(fb);
    return total;
}

/* Forward, RTS and a time-ordered read through one open file, with the
 * writes deferred: the same smoothed records as the memory storage, and a
 * file of the same bytes as the one the store writes itself (stdio). */
static void deferred_writes_give_the_same_records_and_the_same_file(void **st)
{
    enum { NREC = 8000 };                /* five blocks: two buffered, DQ queued, more */
    static uint8_t bufa[(NREC + LKF_RTS_LANES) * 300];
    static lkf_rts_t ws; static aidnav_file_t fs;
    char pa[] = "/tmp/aidnav-test-io-XXXXXX", pb[] = "/tmp/aidnav-test-io-XXXXXX";
    const size_t rs = lkf_record_size(LN, LU);
    aidnav_mem_t ma; lkf_storage_t sa, sf; aidnav_file_header_t hdr;
    int fd, k, hooked;
    (void)st;
    for (k = 0; k < LN; k++) {           /* the model of the test above */
        int j;
        memset(LF[k], 0, sizeof LF[k]);
        LF[k][k] = 0.999 - 0.01 * k;
        LQ[k][k] = 1e-3 * (1.0 + k);
        if (k + 2 < LN) LF[k][k + 2] = 0.05;
        for (j = k + 1; j < LN; j++) LQ[k][j] = LQ[j][k] = 1e-5 * (double)(k + j);
    }
    aidnav_mem_init(&ma, bufa, sizeof bufa); sa = aidnav_mem_storage(&ma);
    long_forward(&sa, NREC);
    assert_int_equal(lkf_smooth(&ws, &sa, LN, LU, NREC, long_transition, NULL), LKF_OK);
    memset(&hdr, 0, sizeof hdr);
    hdr.record_size = (uint32_t)rs; hdr.n = LN; hdr.user_bytes = LU; hdr.config_hash = 9;
    for (hooked = 0; hooked < 2; hooked++) {
        char *path = hooked ? pb : pa;
        const aidnav_file_io_t io = defer_io(0);
        fd = mkstemp(path); assert_true(fd >= 0); close(fd);
        assert_int_equal(aidnav_file_create(&fs, path, &hdr), 0);
        if (hooked) aidnav_file_set_io(&fs, &io);
        sf = aidnav_file_storage(&fs);
        long_forward(&sf, NREC);
        assert_int_equal(lkf_smooth(&ws, &sf, LN, LU, NREC, long_transition, NULL), LKF_OK);
        for (k = 0; k < NREC; k++) {
            double xa[LN], Pa[LN * LN], xb[LN], Pb[LN * LN];
            assert_int_equal(lkf_load(&sa, LN, LU, (uint64_t)k, xa, Pa, NULL), LKF_OK);
            assert_int_equal(lkf_load(&sf, LN, LU, (uint64_t)k, xb, Pb, NULL), LKF_OK);
            assert_memory_equal(xa, xb, sizeof xa);
            assert_memory_equal(Pa, Pb, sizeof Pa);
        }
        assert_int_equal(aidnav_file_close(&fs), 0);
    }
    /* the hook took every block write; its barrier had to complete queued
     * writes before reads (the RTS pass and the time-ordered read), and
     * left nothing queued at close */
    assert_true(D.writes >= (int)(((size_t)NREC * rs + AIDNAV_FILE_BLOCK - 1) / AIDNAV_FILE_BLOCK));
    assert_true(D.waited > 0);
    assert_true(D.barriers > D.waited);
    assert_int_equal(D.n, 0);
    assert_int_equal(same_files(pa, pb), (long)(AIDNAV_FILE_HEADER_SIZE + (size_t)NREC * rs));
    /* and it reopens as any storage file (stdio again) */
    assert_int_equal(aidnav_file_open(&fs, pb, &hdr), 0);
    assert_null(fs.io.write);
    assert_int_equal(aidnav_file_close(&fs), 0);
    unlink(pa);
    unlink(pb);
}

static void expect_error(const aidnav_file_t *fs, const char *want)
{
    if (strcmp(aidnav_file_error(fs), want) != 0)
        fail_msg("error \"%s\", expected \"%s\"", aidnav_file_error(fs), want);
}

/* A deferred write that fails: the next store call that writes back or
 * reads a block fails, or the close (its barrier); the error names the
 * file, the first record of the block and the reason. */
static void a_failed_deferred_write_is_a_storage_error_naming_the_file_and_record(void **st)
{
    static aidnav_file_t fs;
    static uint8_t rec[LKF_RECORD_MAX];
    char path[] = "/tmp/aidnav-test-io-XXXXXX", want[200];
    aidnav_file_header_t hdr;
    lkf_storage_t sf;
    const uint32_t rsz = 300;
    const uint64_t per = AIDNAV_FILE_BLOCK / rsz;
    uint64_t k;
    int fd;
    aidnav_file_io_t io;
    (void)st;
    memset(&hdr, 0, sizeof hdr);
    hdr.record_size = rsz; hdr.n = LN; hdr.user_bytes = LU; hdr.config_hash = 5;
    fd = mkstemp(path); assert_true(fd >= 0); close(fd);
    /* the second block's write fails: accepted when block 3 evicts it, the
     * error at the next write-back (block 4's first record evicts block 2) */
    io = defer_io(2);
    assert_int_equal(aidnav_file_create(&fs, path, &hdr), 0);
    aidnav_file_set_io(&fs, &io);
    sf = aidnav_file_storage(&fs);
    for (k = 0; k < 4 * per; k++) {
        memset(rec, (int)(k & 0xff), rsz);
        assert_int_equal(sf.write(sf.ctx, k, rec, rsz), 0);
    }
    assert_int_equal(D.writes, 2);
    assert_int_equal(sf.write(sf.ctx, 4 * per, rec, rsz), -1);
    snprintf(want, sizeof want, "%s: write failed at record %llu: %s", path,
             (unsigned long long)per, strerror(ENOSPC));
    expect_error(&fs, want);
    /* a read that loads a block fails alike (its barrier) */
    assert_int_equal(sf.read(sf.ctx, 0, rec, rsz), -1);
    expect_error(&fs, want);
    assert_int_equal(aidnav_file_close(&fs), -1);
    expect_error(&fs, want);
    assert_null(fs.f);
    /* the last block's write fails: only the barrier at close can say so */
    io = defer_io(2);
    assert_int_equal(aidnav_file_create(&fs, path, &hdr), 0);
    aidnav_file_set_io(&fs, &io);
    sf = aidnav_file_storage(&fs);
    for (k = 0; k < per + per / 2; k++) assert_int_equal(sf.write(sf.ctx, k, rec, rsz), 0);
    assert_int_equal(D.writes, 0);
    assert_int_equal(aidnav_file_close(&fs), -1);
    assert_int_equal(D.writes, 2);
    expect_error(&fs, want);
    unlink(path);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(one_scalar_update_matches_closed_form),
        cmocka_unit_test(random_walk_reaches_its_riccati_steady_state),
        cmocka_unit_test(rts_equals_batch_least_squares),
        cmocka_unit_test(correlated_R_update_equals_dense_joint_update),
        cmocka_unit_test(sparse_predict_equals_dense_products),
        cmocka_unit_test(sparse_predict_equals_dense_products_for_every_dimension),
        cmocka_unit_test(failed_calls_leave_the_filter_byte_identical),
        cmocka_unit_test(memory_and_file_backends_are_bit_identical),
        cmocka_unit_test(mapped_copied_and_file_records_are_bit_identical_over_file_blocks),
        cmocka_unit_test(failing_map_is_a_storage_failure),
        cmocka_unit_test(deferred_writes_give_the_same_records_and_the_same_file),
        cmocka_unit_test(a_failed_deferred_write_is_a_storage_error_naming_the_file_and_record),
    };
    return cmocka_run_group_tests_name("lkf", tests, NULL, NULL);
}
