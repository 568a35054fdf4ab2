#define _POSIX_C_SOURCE 200809L
/*
 * bench_kernel.c — the benchmark problem of the core issue on aidnav's
 * filter layers (lkf + nav7), the same problem the peers solve
 * (bench_eigen_kernel.cpp, bench_filterpy.py):
 *   the 7-state model, 0.1 s epochs at constant velocity, a heading update
 *   every epoch, a position fix (2 rows, gated) every 10th epoch, forward
 *   filter writing one 300-byte record per epoch to the FILE storage
 *   backend, RTS pass with smoothed covariances over the file, then the
 *   smoothed records read forward in time order.
 * usage: bench_kernel EPOCHS STORAGE_FILE   -> one JSON line on stdout
 *        bench_kernel EPOCHS --memory       the same on the memory backend,
 *                                           a heap array faulted in before the
 *                                           clock: the computation alone
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

#include "aidnav_store_file.h"
#include "aidnav_store_mem.h"
#include "bench_util.h"
#include "lkf.h"
#include "nav7.h"

#define USER 20
typedef struct { nav7_const_t mc; nav7_cache_t cache; } model_t;

/* user bytes: float du[3], float dt */
static void enc(uint8_t *ub, const float du[3], float dt) { memcpy(ub, du, 12); memcpy(ub + 12, &dt, 4); memset(ub + 16, 0, 4); }
static int transition(void *ctx, const uint8_t *ub, lkf_sparse_t *F, double *Q, double *u)
{
    model_t *m = (model_t *)ctx; float f[4]; double du[3];
    memcpy(f, ub, 16); du[0] = f[0]; du[1] = f[1]; du[2] = f[2];
    nav7_transition(&m->mc, &m->cache, (double)f[3], du, 0.0, F, Q, u);
    return 0;
}


int main(int argc, char **argv)
{
    static aidnav_file_t fs; static aidnav_mem_t ms; static lkf_rts_t ws; static model_t m;
    nav7_params_t par; lkf_t kf; lkf_sparse_t F; lkf_row_t Hf[2], hh;
    double Q[LKF_NPACK(NAV7_N)], u[NAV7_N], x0[NAV7_N], P0[NAV7_N * NAV7_N];
    const double dt = 0.1, v = 2.0, psi = 0.7854, p0[2] = {0, 0}, sw[2] = {1.3, 1.3};
    const float duf[3] = {(float)(v * cos(psi) * dt), (float)(v * sin(psi) * dt), 0.0f};
    double sink = 0, t0, t1, t2, t3;
    long n, k, accepted = 0;
    int memory;
    void *mbuf = NULL;
    aidnav_file_header_t h = {0}; lkf_storage_t st; uint8_t ub[USER];
    if (argc == 2 && strcmp(argv[1], "--model") == 0) {
        /* the model matrices, for the Python peer (bench_filterpy.py) */
        double du[3] = {duf[0], duf[1], duf[2]};
        int i, e;
        nav7_params_default(&par); nav7_const_init(&m.mc, &par);
        nav7_transition(&m.mc, NULL, (double)(float)dt, du, 0.0, &F, Q, u);
        nav7_initial(&m.mc, p0, sw, psi, x0, P0);
        printf("{\"F\": [");
        for (e = 0; e < F.nnz; e++) printf("%s[%d, %d, %.17g]", e ? ", " : "", F.row[e], F.col[e], F.val[e]);
        printf("], \"Q\": [");
        for (i = 0; i < LKF_NPACK(NAV7_N); i++) printf("%s%.17g", i ? ", " : "", Q[i]);
        printf("], \"u\": [");
        for (i = 0; i < NAV7_N; i++) printf("%s%.17g", i ? ", " : "", u[i]);
        printf("], \"x0\": [");
        for (i = 0; i < NAV7_N; i++) printf("%s%.17g", i ? ", " : "", x0[i]);
        printf("], \"P0\": [");
        for (i = 0; i < NAV7_N * NAV7_N; i++) printf("%s%.17g", i ? ", " : "", P0[i]);
        printf("], \"r_heading\": %.17g, \"r_fix\": 1.69, \"psi\": %.17g, \"v\": %.17g, \"dt\": %.17g}\n",
               par.compass_white_sigma * par.compass_white_sigma, psi, v, dt);
        return 0;
    }
    if (argc != 3) { fprintf(stderr, "usage: bench_kernel EPOCHS STORAGE_FILE|--memory | bench_kernel --model\n"); return 2; }
    n = atol(argv[1]);
    memory = strcmp(argv[2], "--memory") == 0;
    nav7_params_default(&par); nav7_const_init(&m.mc, &par); nav7_cache_init(&m.cache);
    nav7_rows_fix(Hf); nav7_row_heading(&hh);
    nav7_initial(&m.mc, p0, sw, psi, x0, P0);
    lkf_init(&kf, NAV7_N, x0, P0);
    h.record_size = (uint32_t)lkf_record_size(NAV7_N, USER); h.n = NAV7_N; h.user_bytes = USER; h.config_hash = 1;
    if (memory) {
        /* faulted in before the clock starts: this run times the
         * computation alone (fresh pages would cost more than the file's
         * page cache: about 0.15 s of page faults per 1e6 records here) */
        const size_t bytes = (size_t)n * h.record_size;
        if (n < 1 || !(mbuf = malloc(bytes))) { fprintf(stderr, "bench_kernel: no memory for %ld records\n", n); return 1; }
        memset(mbuf, 0xA5, bytes);      /* (not 0: malloc + zeroing becomes an untouched calloc) */
        aidnav_mem_init(&ms, mbuf, bytes);
        st = aidnav_mem_storage(&ms);
    } else {
        if (aidnav_file_create(&fs, argv[2], &h) != 0) { fprintf(stderr, "%s\n", aidnav_file_error(&fs)); return 1; }
        st = aidnav_file_storage(&fs);
    }
    t0 = bench_now();
    enc(ub, (const float[3]){0, 0, 0}, 0.0f);
    for (k = 0; k < n; k++) {
        const double tt = (double)k * dt;
        if (k > 0) {
            double du[3] = {duf[0], duf[1], duf[2]};
            if (lkf_store(&kf, &st, (uint64_t)(k - 1), ub, USER) != LKF_OK) return 1;
            enc(ub, duf, (float)dt);
            nav7_transition(&m.mc, &m.cache, (double)(float)dt, du, 0.0, &F, Q, u);
            lkf_predict(&kf, &F, Q, u);
        }
        {   /* heading: z = psi + c_psi + w */
            const double z = psi + 0.0175 * bench_nrand();
            lkf_update_scalar(&kf, &hh, z, 0.0, par.compass_white_sigma * par.compass_white_sigma, NULL);
        }
        if (k % 10 == 0) {   /* fix: gate, then 2-row update */
            const double z[2] = {v * tt * cos(psi) + 1.5 * bench_nrand(), v * tt * sin(psi) + 1.5 * bench_nrand()};
            const double R[4] = {1.69, 0, 0, 1.69};
            double nis;
            if (lkf_innovation(&kf, 2, Hf, z, NULL, R, NULL, NULL, &nis) == LKF_OK && nis < 13.8155) {
                lkf_update(&kf, 2, Hf, z, NULL, R);
                accepted++;
            }
        }
    }
    lkf_store(&kf, &st, (uint64_t)(n - 1), ub, USER);
    t1 = bench_now();
    if (lkf_smooth(&ws, &st, NAV7_N, USER, (uint64_t)n, transition, &m) != LKF_OK) { fprintf(stderr, "smooth failed\n"); return 1; }
    t2 = bench_now();
    for (k = 0; k < n; k++) {
        double xs[NAV7_N], Ps[NAV7_N * NAV7_N];
        lkf_load(&st, NAV7_N, USER, (uint64_t)k, xs, Ps, NULL);
        sink += xs[0] + Ps[0];
    }
    t3 = bench_now();
    if (memory) free(mbuf);
    else if (aidnav_file_close(&fs) != 0) { fprintf(stderr, "%s\n", aidnav_file_error(&fs)); return 1; }
    printf("{\"epochs\": %ld, \"forward_s\": %.4f, \"smooth_s\": %.4f, \"read_s\": %.4f, \"epochs_per_s\": %.1f, "
           "\"storage_bytes_per_epoch\": %u, \"peak_rss_kb\": %ld, \"fixes_accepted\": %ld, \"sink\": %.6g}\n",
           n, t1 - t0, t2 - t1, t3 - t2, (double)n / (t3 - t0), h.record_size, bench_peak_rss_kb(), accepted, sink);
    return 0;
}
