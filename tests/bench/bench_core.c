#define _POSIX_C_SOURCE 200809L
/*
 * bench_core.c — the core benchmark problem of the core issue, run through
 * the public navigator API with the file storage backend:
 * 0.1 s epochs, per epoch one attitude, one DVL and one compass sample (a
 * heading update every epoch), a position fix every 10th epoch; constant
 * velocity; then aidnav_finish + aidnav_smooth (RTS with smoothed
 * covariances) with the solutions consumed by a callback.
 *
 * usage: bench_core EPOCHS STORAGE_FILE    prints one JSON line
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include "aidnav.h"
#include "aidnav_store_file.h"
#include "bench_util.h"

static double sink;
static int consume(void *ctx, const aidnav_solution_t *s) { (void)ctx; sink += s->north + s->sigma_north; return 0; }


int main(int argc, char **argv)
{
    static aidnav_t nav;
    static aidnav_file_t fs;
    aidnav_config_t cfg; aidnav_file_header_t h = {0}; lkf_storage_t st;
    long n, k; double t0, t1, t2; long size;
    const double lat0 = 1.1, lon0 = 0.18, RM = 6.36e6, RN = 6.39e6, v = 2.0, psi = 0.7854;
    if (argc != 3) { fprintf(stderr, "usage: bench_core EPOCHS STORAGE_FILE\n"); return 2; }
    n = atol(argv[1]);
    aidnav_config_default(&cfg);
    h.record_size = AIDNAV_RECORD_SIZE; h.n = NAV7_N; h.user_bytes = AIDNAV_USER_BYTES; h.config_hash = aidnav_config_hash(&cfg);
    if (aidnav_file_create(&fs, argv[2], &h) != 0) { fprintf(stderr, "%s\n", aidnav_file_error(&fs)); return 1; }
    st = aidnav_file_storage(&fs);
    aidnav_init(&nav, &cfg, &st);
    t0 = bench_now();
    for (k = 0; k < n; k++) {
        const int64_t ut = 1780300800000000LL + k * 100000LL;
        const double tt = (double)k * 0.1;
        aidnav_attitude_in_t a = {ut, 0.001 * bench_nrand(), 0.001 * bench_nrand(), {0, 0, 7e-5}};
        aidnav_dvl_in_t d = {ut, {v + 0.015 * bench_nrand(), 0.015 * bench_nrand(), 0.015 * bench_nrand()}, 1};
        aidnav_heading_in_t hd = {ut, psi + 0.0175 * bench_nrand()};
        aidnav_attitude(&nav, &a);
        aidnav_dvl(&nav, &d);
        aidnav_heading(&nav, &hd);
        if (k % 10 == 0) {
            aidnav_fix_in_t f = {ut, lat0 + (v * tt * cos(psi) + 1.5 * bench_nrand()) / RM,
                              lon0 + (v * tt * sin(psi) + 1.5 * bench_nrand()) / (RN * cos(lat0)), 100, 150, 0, 0};
            aidnav_fix(&nav, &f, NULL);
        }
    }
    aidnav_finish(&nav);
    t1 = bench_now();
    if (aidnav_smooth(&nav, consume, NULL) != AIDNAV_OK) { fprintf(stderr, "smooth failed: %s\n", aidnav_file_error(&fs)); return 1; }
    t2 = bench_now();
    aidnav_file_close(&fs);
    {
        FILE *f = fopen(argv[2], "rb"); fseek(f, 0, SEEK_END); size = ftell(f); fclose(f);
    }
    printf("{\"epochs\": %ld, \"records\": %llu, \"forward_s\": %.4f, \"smooth_s\": %.4f, \"epochs_per_s\": %.1f, "
           "\"storage_bytes\": %ld, \"storage_bytes_per_epoch\": %.2f, \"peak_rss_kb\": %ld, \"fixes_used\": %llu, \"sink\": %g}\n",
           n, (unsigned long long)aidnav_record_count(&nav), t1 - t0, t2 - t1, (double)n / (t2 - t0),
           size, (double)(size - (long)AIDNAV_FILE_HEADER_SIZE) / (double)n, bench_peak_rss_kb(),
           (unsigned long long)nav.count.fixes_used, sink);
    return 0;
}
