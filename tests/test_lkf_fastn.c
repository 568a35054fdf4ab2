#define _POSIX_C_SOURCE 200809L
/*
 * test_lkf_fastn.c — the unrolled path of lkf.c for n == LKF_FAST_N (7)
 * against the generic runtime-n path and against textbook dense formulas.
 *
 * The generic path for n = 7 comes from a second compilation of lib/lkf.c
 * with -DLKF_FAST_N=0 and the same core flags, its symbols renamed gen_*
 * (mk/lkf-fastn.mk), linked next to build/libaidnav.a.  The header promises
 * bit-identical results for the two paths: every filter state after every
 * call and every stored / smoothed record is compared byte for byte, on the
 * 7-state navigation model and on random dense models, and so is the status
 * of failing calls.  The dense reference (Gelb's RTS with explicit
 * inverses) checks the unrolled path's smoothed estimates at 1e-9.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "aidnav_store_mem.h"
#include "lkf.h"
#include "nav7.h"

/* the generic instantiation (same source, LKF_FAST_N = 0) */
lkf_status_t gen_lkf_init(lkf_t *kf, int n, const double *x0, const double *P0);
lkf_status_t gen_lkf_predict(lkf_t *kf, const lkf_sparse_t *F, const double *Q, const double *u);
lkf_status_t gen_lkf_update_scalar(lkf_t *kf, const lkf_row_t *h, double z, double d, double r,
                                   lkf_update_info_t *info);
lkf_status_t gen_lkf_innovation(const lkf_t *kf, int m, const lkf_row_t *H, const double *z,
                                const double *d, const double *R, double *nu, double *S, double *nis);
lkf_status_t gen_lkf_update(lkf_t *kf, int m, const lkf_row_t *H, const double *z, const double *d,
                            const double *R);
lkf_status_t gen_lkf_add_cov(lkf_t *kf, const double *Qpacked);
lkf_status_t gen_lkf_store(const lkf_t *kf, const lkf_storage_t *st, uint64_t k, const void *user,
                           size_t user_bytes);
lkf_status_t gen_lkf_load(const lkf_storage_t *st, int n, size_t user_bytes, uint64_t k, double *x,
                          double *P, void *user);
lkf_status_t gen_lkf_smooth(lkf_rts_t *ws, const lkf_storage_t *st, int n, size_t user_bytes,
                            uint64_t nrec, lkf_transition_fn transition, void *ctx);

#define N 7
#define UB 16
static uint64_t rs = 0x9E3779B97F4A7C15ull;
static double urand(void) { rs ^= rs << 13; rs ^= rs >> 7; rs ^= rs << 17; return (double)(rs >> 11) / 9007199254740992.0; }
static double nrand(void) { double u = urand() + 1e-300, v = urand(); return sqrt(-2 * log(u)) * cos(6.283185307179586 * v); }

/* ---- the 7-state navigation model, varying steps ---- */
typedef struct { nav7_const_t mc; } navctx_t;
static void enc(uint8_t *ub, double dt, const double du[3])
{
    memcpy(ub, &dt, 8); { float f[2] = {(float)du[0], (float)du[1]}; memcpy(ub + 8, f, 8); }
}
static int nav_transition(void *ctx, const uint8_t *ub, lkf_sparse_t *F, double *Q, double *u)
{
    navctx_t *c = (navctx_t *)ctx; double dt; float f[2]; double du[3];
    memcpy(&dt, ub, 8); memcpy(f, ub + 8, 8);
    du[0] = f[0]; du[1] = f[1]; du[2] = 1e-4 * f[0];
    nav7_transition(&c->mc, NULL, dt, du, dt > 0.3 ? dt : 0.0, F, Q, u);
    return 0;
}

static void nav7_fast_and_generic_paths_are_bit_identical(void **st)
{
    enum { K = 3000 };
    static uint8_t bufa[K * 400], bufb[K * 400];
    static lkf_rts_t wa, wb;
    static navctx_t cx;
    nav7_params_t par; lkf_t a, b; lkf_row_t Hf[2], hh;
    aidnav_mem_t ma, mb; lkf_storage_t sa, sb;
    double x0[N], P0[N * N], Q[LKF_NPACK(N)], u[N];
    const double p0[2] = {10, -5}, sw[2] = {1.3, 1.1};
    uint8_t ub[UB] = {0};
    int k, fixes = 0;
    double pos[2] = {10, -5};
    (void)st;
    nav7_params_default(&par); nav7_const_init(&cx.mc, &par);
    nav7_rows_fix(Hf); nav7_row_heading(&hh);
    nav7_initial(&cx.mc, p0, sw, 0.3, x0, P0);
    assert_int_equal(lkf_init(&a, N, x0, P0), LKF_OK);
    assert_int_equal(gen_lkf_init(&b, N, x0, P0), LKF_OK);
    aidnav_mem_init(&ma, bufa, sizeof bufa); sa = aidnav_mem_storage(&ma);
    aidnav_mem_init(&mb, bufb, sizeof bufb); sb = aidnav_mem_storage(&mb);
    for (k = 0; k < K; k++) {
        if (k > 0) {
            lkf_sparse_t F; double du[3], dt = (k % 97 == 0) ? 2.5 : 0.05 + 0.1 * urand();
            assert_int_equal(lkf_store(&a, &sa, (uint64_t)(k - 1), ub, UB), LKF_OK);
            assert_int_equal(gen_lkf_store(&b, &sb, (uint64_t)(k - 1), ub, UB), LKF_OK);
            du[0] = 2.0 * dt * cos(0.001 * k); du[1] = 2.0 * dt * sin(0.001 * k); du[2] = 0.0;
            enc(ub, dt, du);
            pos[0] += du[0]; pos[1] += du[1];
            nav_transition(&cx, ub, &F, Q, u);
            assert_int_equal(lkf_predict(&a, &F, Q, u), LKF_OK);
            assert_int_equal(gen_lkf_predict(&b, &F, Q, u), LKF_OK);
            assert_memory_equal(&a, &b, sizeof a);
        }
        {
            const double z = 0.3 + 0.02 * nrand();
            lkf_update_info_t ia, ib;
            assert_int_equal(lkf_update_scalar(&a, &hh, z, 0.0, 3e-4, &ia), LKF_OK);
            assert_int_equal(gen_lkf_update_scalar(&b, &hh, z, 0.0, 3e-4, &ib), LKF_OK);
            assert_memory_equal(&ia, &ib, sizeof ia);
            assert_memory_equal(&a, &b, sizeof a);
        }
        if (k % 10 == 0) {
            /* correlated R on every other fix: the whitened path */
            const double z[2] = {pos[0] + 1.5 * nrand(), pos[1] + 1.5 * nrand()};
            const double R[4] = {1.69, (k % 20) ? 0.4 : 0.0, (k % 20) ? 0.4 : 0.0, 2.25};
            double nua[2], nub[2], Sa[4], Sb[4], nisa, nisb;
            assert_int_equal(lkf_innovation(&a, 2, Hf, z, NULL, R, nua, Sa, &nisa), LKF_OK);
            assert_int_equal(gen_lkf_innovation(&b, 2, Hf, z, NULL, R, nub, Sb, &nisb), LKF_OK);
            assert_memory_equal(nua, nub, sizeof nua);
            assert_memory_equal(Sa, Sb, sizeof Sa);
            assert_memory_equal(&nisa, &nisb, sizeof nisa);
            if (nisa < 13.8) {
                assert_int_equal(lkf_update(&a, 2, Hf, z, NULL, R), LKF_OK);
                assert_int_equal(gen_lkf_update(&b, 2, Hf, z, NULL, R), LKF_OK);
                fixes++;
            } else {
                double add[LKF_NPACK(N)] = {0};
                add[0] = add[N] = 4.0;   /* inflate p_N, p_E */
                assert_int_equal(lkf_add_cov(&a, add), LKF_OK);
                assert_int_equal(gen_lkf_add_cov(&b, add), LKF_OK);
            }
            assert_memory_equal(&a, &b, sizeof a);
        }
    }
    assert_true(fixes > K / 20 && fixes < K / 10);   /* both branches taken */
    assert_int_equal(lkf_store(&a, &sa, K - 1, ub, UB), LKF_OK);
    assert_int_equal(gen_lkf_store(&b, &sb, K - 1, ub, UB), LKF_OK);
    assert_memory_equal(bufa, bufb, (size_t)K * lkf_record_size(N, UB));
    assert_int_equal(lkf_smooth(&wa, &sa, N, UB, K, nav_transition, &cx), LKF_OK);
    assert_int_equal(gen_lkf_smooth(&wb, &sb, N, UB, K, nav_transition, &cx), LKF_OK);
    assert_memory_equal(bufa, bufb, (size_t)K * lkf_record_size(N, UB));
    for (k = 0; k < K; k += 7) {
        double xa[N], xb[N], Pa[N * N], Pb[N * N]; uint8_t ua[UB], ubb[UB];
        assert_int_equal(lkf_load(&sa, N, UB, (uint64_t)k, xa, Pa, ua), LKF_OK);
        assert_int_equal(gen_lkf_load(&sb, N, UB, (uint64_t)k, xb, Pb, ubb), LKF_OK);
        assert_memory_equal(xa, xb, sizeof xa);
        assert_memory_equal(Pa, Pb, sizeof Pa);
        assert_memory_equal(ua, ubb, sizeof ua);
    }
}

/* ---- random dense models against the textbook RTS ---- */
#define DK 60
typedef struct { double F[DK][N][N], Q[DK][N][N], u[DK][N]; } dense_t;
static dense_t dm;

static void to_sparse(const double F[N][N], lkf_sparse_t *S)
{
    int i, j;
    S->nnz = 0;
    for (i = 0; i < N; i++) for (j = 0; j < N; j++) if (F[i][j] != 0.0) lkf_sparse_add(S, i, j, F[i][j]);
}
static void to_packed(const double Q[N][N], double *q)
{
    int i, j, c = 0;
    for (i = 0; i < N; i++) for (j = i; j < N; j++) q[c++] = Q[i][j];
}
static int dense_transition(void *ctx, const uint8_t *ub, lkf_sparse_t *F, double *Q, double *u)
{
    uint32_t k; int i;
    (void)ctx;
    memcpy(&k, ub, 4);
    if (k >= DK) return -1;
    to_sparse((const double (*)[N])dm.F[k], F);
    to_packed((const double (*)[N])dm.Q[k], Q);
    for (i = 0; i < N; i++) u[i] = dm.u[k][i];
    return 0;
}
/* Gauss-Jordan inverse of an SPD matrix (reference only) */
static void inv7(const double A[N][N], double X[N][N])
{
    double M[N][2 * N]; int i, j, k;
    for (i = 0; i < N; i++) for (j = 0; j < N; j++) { M[i][j] = A[i][j]; M[i][N + j] = i == j; }
    for (k = 0; k < N; k++) {
        const double p = M[k][k];
        for (j = 0; j < 2 * N; j++) M[k][j] /= p;
        for (i = 0; i < N; i++) if (i != k) { const double f = M[i][k]; for (j = 0; j < 2 * N; j++) M[i][j] -= f * M[k][j]; }
    }
    for (i = 0; i < N; i++) for (j = 0; j < N; j++) X[i][j] = M[i][N + j];
}

static void dense_models_fast_generic_and_textbook_agree(void **st)
{
    static uint8_t bufa[DK * 400], bufb[DK * 400];
    static lkf_rts_t wa, wb;
    static double xf[DK][N], Pf[DK][N][N], xs[DK][N], Ps[DK][N][N];
    lkf_t a, b; aidnav_mem_t ma, mb; lkf_storage_t sa, sb;
    double x0[N], P0[N * N];
    int trial, k, i, j, m;
    (void)st;
    for (trial = 0; trial < 5; trial++) {
        for (i = 0; i < N; i++) { x0[i] = nrand(); for (j = 0; j < N; j++) P0[i * N + j] = (i == j) * (1.0 + urand()); }
        for (k = 0; k < DK; k++) {
            double L[N][N] = {{0}};
            for (i = 0; i < N; i++) for (j = 0; j < N; j++) {
                /* dense on even trials, a diagonal + 30 % couplings on odd ones */
                const int keep = (trial % 2 == 0) || i == j || urand() < 0.3;
                dm.F[k][i][j] = keep ? (i == j ? 0.95 : 0.15 * nrand()) : 0.0;
                L[i][j] = (j <= i) ? 0.3 * nrand() + (i == j) * 0.5 : 0.0;
            }
            for (i = 0; i < N; i++) { dm.u[k][i] = 0.1 * nrand();
                for (j = 0; j < N; j++) { double s = 0; for (m = 0; m < N; m++) s += L[i][m] * L[j][m]; dm.Q[k][i][j] = s; } }
        }
        assert_int_equal(lkf_init(&a, N, x0, P0), LKF_OK);
        assert_int_equal(gen_lkf_init(&b, N, x0, P0), LKF_OK);
        aidnav_mem_init(&ma, bufa, sizeof bufa); sa = aidnav_mem_storage(&ma);
        aidnav_mem_init(&mb, bufb, sizeof bufb); sb = aidnav_mem_storage(&mb);
        for (k = 0; k < DK; k++) {
            uint32_t kk = (uint32_t)k; lkf_row_t h = {0};
            if (k > 0) {
                lkf_sparse_t F; double q[LKF_NPACK(N)];
                to_sparse((const double (*)[N])dm.F[k], &F); to_packed((const double (*)[N])dm.Q[k], q);
                assert_int_equal(lkf_predict(&a, &F, q, dm.u[k]), LKF_OK);
                assert_int_equal(gen_lkf_predict(&b, &F, q, dm.u[k]), LKF_OK);
            }
            lkf_row_add(&h, k % N, 1.0); lkf_row_add(&h, (k + 3) % N, -0.5);
            {
                const double z = nrand();
                assert_int_equal(lkf_update_scalar(&a, &h, z, 0.1, 0.5, NULL), LKF_OK);
                assert_int_equal(gen_lkf_update_scalar(&b, &h, z, 0.1, 0.5, NULL), LKF_OK);
            }
            assert_memory_equal(&a, &b, sizeof a);
            for (i = 0; i < N; i++) { xf[k][i] = a.x[i]; for (j = 0; j < N; j++) Pf[k][i][j] = a.P[i][j]; }
            assert_int_equal(lkf_store(&a, &sa, (uint64_t)k, &kk, 4), LKF_OK);
            assert_int_equal(gen_lkf_store(&b, &sb, (uint64_t)k, &kk, 4), LKF_OK);
        }
        assert_int_equal(lkf_smooth(&wa, &sa, N, 4, DK, dense_transition, NULL), LKF_OK);
        assert_int_equal(gen_lkf_smooth(&wb, &sb, N, 4, DK, dense_transition, NULL), LKF_OK);
        assert_memory_equal(bufa, bufb, (size_t)DK * lkf_record_size(N, 4));
        /* textbook: C = Pf F' Pp^-1, xs = xf + C (xs1 - xp), Ps = Pf + C (Ps1 - Pp) C' */
        memcpy(xs[DK - 1], xf[DK - 1], sizeof xs[0]); memcpy(Ps[DK - 1], Pf[DK - 1], sizeof Ps[0]);
        for (k = DK - 2; k >= 0; k--) {
            double (*F)[N] = dm.F[k + 1], FP[N][N], Pp[N][N], Pi[N][N], C[N][N], xp[N], D[N][N], CD[N][N];
            for (i = 0; i < N; i++) { xp[i] = dm.u[k + 1][i]; for (j = 0; j < N; j++) xp[i] += F[i][j] * xf[k][j]; }
            for (i = 0; i < N; i++) for (j = 0; j < N; j++) { double s = 0; for (m = 0; m < N; m++) s += F[i][m] * Pf[k][m][j]; FP[i][j] = s; }
            for (i = 0; i < N; i++) for (j = 0; j < N; j++) { double s = dm.Q[k + 1][i][j]; for (m = 0; m < N; m++) s += FP[i][m] * F[j][m]; Pp[i][j] = s; }
            inv7((const double (*)[N])Pp, Pi);
            for (i = 0; i < N; i++) for (j = 0; j < N; j++) { double s = 0; for (m = 0; m < N; m++) s += FP[m][i] * Pi[m][j]; C[i][j] = s; }
            for (i = 0; i < N; i++) { double s = xf[k][i]; for (m = 0; m < N; m++) s += C[i][m] * (xs[k + 1][m] - xp[m]); xs[k][i] = s; }
            for (i = 0; i < N; i++) for (j = 0; j < N; j++) D[i][j] = Ps[k + 1][i][j] - Pp[i][j];
            for (i = 0; i < N; i++) for (j = 0; j < N; j++) { double s = 0; for (m = 0; m < N; m++) s += C[i][m] * D[m][j]; CD[i][j] = s; }
            for (i = 0; i < N; i++) for (j = 0; j < N; j++) { double s = Pf[k][i][j]; for (m = 0; m < N; m++) s += CD[i][m] * C[j][m]; Ps[k][i][j] = s; }
        }
        for (k = 0; k < DK; k++) {
            double x[N], P[N * N], scale = 0;
            assert_int_equal(lkf_load(&sa, N, 4, (uint64_t)k, x, P, NULL), LKF_OK);
            for (i = 0; i < N; i++) scale = fmax(scale, Ps[k][i][i]);
            for (i = 0; i < N; i++) {
                assert_true(fabs(x[i] - xs[k][i]) <= 1e-9 * (1.0 + fabs(xs[k][i])));
                for (j = 0; j < N; j++) {
                    assert_true(fabs(P[i * N + j] - Ps[k][i][j]) <= 1e-9 * scale);
                    assert_true(P[i * N + j] == P[j * N + i]);
                }
            }
        }
    }
}

/* Failures: same status from both paths and the filter left byte-identical. */
static int bad_q_transition(void *ctx, const uint8_t *ub, lkf_sparse_t *F, double *Q, double *u)
{
    int i;
    (void)ctx; (void)ub; (void)u;
    for (i = 0; i < N; i++) lkf_sparse_add(F, i, i, 1.0);
    Q[0] = -1e6;                 /* P_p not positive definite */
    return 0;
}

/* Valid transitions, then on call `bad_at` a NaN in F (same sparsity
 * pattern) or, on call `bad_at` + 100, a row index out of range. */
typedef struct { int calls, bad_at, kind; } badctx_t;
static int bad_f_transition(void *ctx, const uint8_t *ub, lkf_sparse_t *F, double *Q, double *u)
{
    badctx_t *c = (badctx_t *)ctx;
    int i;
    (void)ub; (void)u;
    for (i = 0; i < N; i++) lkf_sparse_add(F, i, i, 0.99);
    lkf_sparse_add(F, 0, 4, 0.1);
    for (i = 0; i < LKF_NPACK(N); i++) Q[i] = 0.0;
    Q[0] = 0.01;
    if (++c->calls == c->bad_at) {
        if (c->kind == 0) F->val[5] = NAN;
        else F->row[5] = N;
    }
    return 0;
}

static void failures_agree_between_paths(void **st)
{
    static uint8_t bufa[8 * 400], bufb[8 * 400];
    static lkf_rts_t wa, wb;
    lkf_t a, b, a0; aidnav_mem_t ma, mb; lkf_storage_t sa, sb;
    double x0[N] = {0}, P0[N * N] = {0}, Q[LKF_NPACK(N)] = {0};
    lkf_sparse_t F = {0}; lkf_row_t h = {0};
    int i;
    (void)st;
    for (i = 0; i < N; i++) P0[i * N + i] = 1.0 + i;
    lkf_init(&a, N, x0, P0); gen_lkf_init(&b, N, x0, P0); a0 = a;
    lkf_sparse_add(&F, 0, 0, 1.0); F.row[0] = N;   /* index out of range */
    F.nnz = 1;
    assert_int_equal(lkf_predict(&a, &F, Q, NULL), LKF_E_ARG);
    assert_int_equal(gen_lkf_predict(&b, &F, Q, NULL), LKF_E_ARG);
    F.row[0] = 0; F.val[0] = NAN;
    assert_int_equal(lkf_predict(&a, &F, Q, NULL), LKF_E_NONFINITE);
    assert_int_equal(gen_lkf_predict(&b, &F, Q, NULL), LKF_E_NONFINITE);
    F.val[0] = 1.0; Q[3] = INFINITY;
    assert_int_equal(lkf_predict(&a, &F, Q, NULL), LKF_E_NONFINITE);
    assert_int_equal(gen_lkf_predict(&b, &F, Q, NULL), LKF_E_NONFINITE);
    lkf_row_add(&h, 6, 1.0);
    assert_int_equal(lkf_update_scalar(&a, &h, NAN, 0.0, 1.0, NULL), LKF_E_NONFINITE);
    assert_int_equal(gen_lkf_update_scalar(&b, &h, NAN, 0.0, 1.0, NULL), LKF_E_NONFINITE);
    assert_memory_equal(&a, &a0, sizeof a);
    assert_memory_equal(&b, &a0, sizeof b);
    aidnav_mem_init(&ma, bufa, sizeof bufa); sa = aidnav_mem_storage(&ma);
    aidnav_mem_init(&mb, bufb, sizeof bufb); sb = aidnav_mem_storage(&mb);
    for (i = 0; i < 8; i++) { lkf_store(&a, &sa, (uint64_t)i, NULL, 4); gen_lkf_store(&b, &sb, (uint64_t)i, NULL, 4); }
    assert_int_equal(lkf_smooth(&wa, &sa, N, 4, 8, bad_q_transition, NULL), LKF_E_NOT_PD);
    assert_int_equal(gen_lkf_smooth(&wb, &sb, N, 4, 8, bad_q_transition, NULL), LKF_E_NOT_PD);
    assert_memory_equal(bufa, bufb, sizeof bufa);
    {
        int kind;
        for (kind = 0; kind < 2; kind++) {
            badctx_t ca = {0, 4, 0}, cb = {0, 4, 0}, ok = {0, 1000, 0};   /* call 4 fails */
            ca.kind = cb.kind = kind;
            assert_int_equal(lkf_smooth(&wa, &sa, N, 4, 8, bad_f_transition, &ca), LKF_E_CALLBACK);
            assert_int_equal(gen_lkf_smooth(&wb, &sb, N, 4, 8, bad_f_transition, &cb), LKF_E_CALLBACK);
            assert_int_equal(ca.calls, 4);
            assert_int_equal(cb.calls, 4);
            assert_memory_equal(bufa, bufb, sizeof bufa);
            assert_int_equal(lkf_smooth(&wa, &sa, N, 4, 8, bad_f_transition, &ok), LKF_OK);
            assert_int_equal(ok.calls, 7);
            ok.calls = 0;
            assert_int_equal(gen_lkf_smooth(&wb, &sb, N, 4, 8, bad_f_transition, &ok), LKF_OK);
            assert_memory_equal(bufa, bufb, sizeof bufa);
        }
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(nav7_fast_and_generic_paths_are_bit_identical),
        cmocka_unit_test(dense_models_fast_generic_and_textbook_agree),
        cmocka_unit_test(failures_agree_between_paths),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
