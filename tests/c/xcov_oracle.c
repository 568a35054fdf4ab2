/*
 * xcov_oracle.c — test helper of tests/python/test_crosscov.py: a linear-
 * Gaussian system from stdin through lkf (forward filter, then
 * lkf_smooth_hook), carrying M = P_s(b) back to every earlier step a
 * (M <- G_k M), printed for the Python side to compare with the blocks of
 * the inverse of the batch information matrix (numpy, dense).
 *
 * stdin (whitespace-separated numbers):
 *   n N m mapped nb  b_1 .. b_nb
 *   x0 (n)  P0 (n x n)
 *   for k = 1 .. N-1:  F_k (n x n)  Q_k (n x n)
 *   for k = 0 .. N-1:  H_k (m x n)  r_k (m, diagonal R)  z_k (m)
 * mapped: 1 the memory backend (lkf_storage_t.map), 0 plain read/write.
 * stdout:
 *   identical I          1: the smoothed records are byte-identical to
 *                        those of lkf_smooth without a hook
 *   calls C order O      hook calls, 1 when they came in step order N-1..0
 *   xs k  (n numbers)    smoothed estimates
 *   ps k  (n x n)        P_s(k) as the hook gave it
 *   cc a b (n x n)       the carry G_a .. G_{b-1} P_s(b), row-major
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "aidnav_store_mem.h"
#include "lkf.h"

#define NSTEP 128
#define NB 8

static int n, N, m, nb, bsel[NB];
static double Fk[NSTEP][LKF_NMAX][LKF_NMAX], Qk[NSTEP][LKF_NPACK(LKF_NMAX)];
static double M[NB][LKF_NMAX][LKF_NMAX];   /* the carries */
static int active[NB];
static int calls, order_ok = 1;
static uint64_t next_k;
static double PS[NSTEP][LKF_NMAX][LKF_NMAX];
static double CC[NB][NSTEP][LKF_NMAX][LKF_NMAX];

static double rd(void)
{
    double v;
    if (scanf("%lf", &v) != 1) {
        fprintf(stderr, "xcov_oracle: short input\n");
        exit(2);
    }
    return v;
}

static int transition(void *ctx, const uint8_t *user, lkf_sparse_t *F, double *Q, double *u)
{
    uint32_t k;
    int i, j;
    (void)ctx; (void)u;
    memcpy(&k, user, 4);
    if (k < 1 || (int)k >= N) return 1;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++)
            if (lkf_sparse_add(F, i, j, Fk[k][i][j]) != LKF_OK) return 1;
    memcpy(Q, Qk[k], 8u * (size_t)LKF_NPACK(n));
    return 0;
}

static int hook(void *ctx, uint64_t k, const uint8_t *user, const double *G, const double *Ps)
{
    double T[LKF_NMAX][LKF_NMAX];
    uint32_t ku;
    int b, i, j, l;
    (void)ctx;
    memcpy(&ku, user, 4);
    if (k != next_k || (ku != (uint32_t)k && k > 0)) order_ok = 0;
    next_k = k - 1;
    calls++;
    if ((G == NULL) != (k == (uint64_t)N - 1)) order_ok = 0;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) PS[k][i][j] = Ps[i * LKF_NMAX + j];
    for (b = 0; b < nb; b++) {
        if (active[b]) {                 /* M <- G_k M */
            for (i = 0; i < n; i++)
                for (j = 0; j < n; j++) {
                    double s = 0.0;
                    for (l = 0; l < n; l++) s += G[i * LKF_NMAX + l] * M[b][l][j];
                    T[i][j] = s;
                }
            memcpy(M[b], T, sizeof T);
        } else if ((uint64_t)bsel[b] == k) {
            active[b] = 1;               /* the pair with itself: P_s(b) */
            for (i = 0; i < n; i++)
                for (j = 0; j < n; j++) M[b][i][j] = Ps[i * LKF_NMAX + j];
        }
        if (active[b]) memcpy(CC[b][k], M[b], sizeof M[b]);
    }
    return 0;
}

/* plain read/write storage (no map) on a static array */
static uint8_t plain[NSTEP][LKF_RECORD_MAX];
static int plain_write(void *ctx, uint64_t k, const uint8_t *rec, size_t size)
{
    (void)ctx;
    if (k >= NSTEP) return 1;
    memcpy(plain[k], rec, size);
    return 0;
}
static int plain_read(void *ctx, uint64_t k, uint8_t *rec, size_t size)
{
    (void)ctx;
    if (k >= NSTEP) return 1;
    memcpy(rec, plain[k], size);
    return 0;
}

int main(void)
{
    static uint8_t buf[NSTEP * LKF_RECORD_MAX], copy[NSTEP * LKF_RECORD_MAX];
    static lkf_rts_t ws;
    double x0[LKF_NMAX], P0[LKF_NMAX * LKF_NMAX];
    static double H[NSTEP][LKF_MMAX][LKF_NMAX], r[NSTEP][LKF_MMAX], z[NSTEP][LKF_MMAX];
    aidnav_mem_t mem;
    lkf_storage_t st;
    lkf_t kf;
    int mapped, i, j, k, q;
    lkf_status_t s;
    size_t size;

    n = (int)rd(); N = (int)rd(); m = (int)rd(); mapped = (int)rd(); nb = (int)rd();
    if (n < 1 || n > LKF_NMAX || N < 2 || N > NSTEP || m < 1 || m > LKF_MMAX || nb > NB) return 2;
    for (i = 0; i < nb; i++) bsel[i] = (int)rd();
    for (i = 0; i < n; i++) x0[i] = rd();
    for (i = 0; i < n * n; i++) P0[i] = rd();
    for (k = 1; k < N; k++) {
        double Qd[LKF_NMAX][LKF_NMAX];
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) Fk[k][i][j] = rd();
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) Qd[i][j] = rd();
        for (i = 0, q = 0; i < n; i++)
            for (j = i; j < n; j++) Qk[k][q++] = Qd[i][j];
    }
    for (k = 0; k < N; k++) {
        for (i = 0; i < m; i++)
            for (j = 0; j < n; j++) H[k][i][j] = rd();
        for (i = 0; i < m; i++) r[k][i] = rd();
        for (i = 0; i < m; i++) z[k][i] = rd();
    }
    size = lkf_record_size(n, 4);
    aidnav_mem_init(&mem, buf, sizeof buf);
    if (mapped) {
        st = aidnav_mem_storage(&mem);
    } else {
        memset(&st, 0, sizeof st);
        st.read = plain_read;
        st.write = plain_write;
    }
    if ((s = lkf_init(&kf, n, x0, P0)) != LKF_OK) goto bad;
    for (k = 0; k < N; k++) {
        uint32_t ku = (uint32_t)k;
        if (k > 0) {
            lkf_sparse_t F;
            memset(&F, 0, sizeof F);
            for (i = 0; i < n; i++)
                for (j = 0; j < n; j++) lkf_sparse_add(&F, i, j, Fk[k][i][j]);
            if ((s = lkf_predict(&kf, &F, Qk[k], NULL)) != LKF_OK) goto bad;
        }
        for (i = 0; i < m; i++) {
            lkf_row_t h;
            memset(&h, 0, sizeof h);
            for (j = 0; j < n; j++) lkf_row_add(&h, j, H[k][i][j]);
            if ((s = lkf_update_scalar(&kf, &h, z[k][i], 0.0, r[k][i], NULL)) != LKF_OK) goto bad;
        }
        if ((s = lkf_store(&kf, &st, (uint64_t)k, &ku, 4)) != LKF_OK) goto bad;
    }
    /* the filtered records, kept for the pass without a hook */
    if (mapped) memcpy(copy, buf, (size_t)N * size);
    else for (k = 0; k < N; k++) memcpy(copy + (size_t)k * size, plain[k], size);

    next_k = (uint64_t)N - 1;
    if ((s = lkf_smooth_hook(&ws, &st, n, 4, (uint64_t)N, transition, NULL, hook, NULL)) != LKF_OK)
        goto bad;
    {
        /* the same records smoothed without a hook (memory backend) */
        static uint8_t buf2[NSTEP * LKF_RECORD_MAX];
        aidnav_mem_t m2;
        lkf_storage_t st2;
        int same = 1;
        memcpy(buf2, copy, (size_t)N * size);
        aidnav_mem_init(&m2, buf2, sizeof buf2);
        m2.record_size = size;
        m2.count = (uint64_t)N;
        st2 = aidnav_mem_storage(&m2);
        if ((s = lkf_smooth(&ws, &st2, n, 4, (uint64_t)N, transition, NULL)) != LKF_OK) goto bad;
        for (k = 0; k < N; k++)
            if (memcmp(buf2 + (size_t)k * size, mapped ? buf + (size_t)k * size : plain[k], size))
                same = 0;
        printf("identical %d\n", same);
    }
    printf("calls %d order %d\n", calls, order_ok);
    for (k = 0; k < N; k++) {
        double x[LKF_NMAX];
        if ((s = lkf_load(&st, n, 4, (uint64_t)k, x, NULL, NULL)) != LKF_OK) goto bad;
        printf("xs %d", k);
        for (i = 0; i < n; i++) printf(" %.17g", x[i]);
        printf("\nps %d", k);
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) printf(" %.17g", PS[k][i][j]);
        printf("\n");
    }
    for (i = 0; i < nb; i++)
        for (k = 0; k <= bsel[i]; k++) {
            int a, c;
            printf("cc %d %d", k, bsel[i]);
            for (a = 0; a < n; a++)
                for (c = 0; c < n; c++) printf(" %.17g", CC[i][k][a][c]);
            printf("\n");
        }
    return 0;
bad:
    fprintf(stderr, "xcov_oracle: %s\n", lkf_status_str(s));
    return 1;
}
