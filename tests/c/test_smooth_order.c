/*
 * test_smooth_order.c — the merge's reorder buffer (tools/smooth_merge.c:
 * the in-order run, the heap, the slots) against the order it must give:
 * every sample of a log written in arrival order comes out sorted by
 * (utime, kind, arrival), on streams that are in order, jittered back by
 * up to 5 s (inside the 30 s window), with bursts of equal utimes of every
 * kind, and dense enough (1 kHz) that more samples are held than the run
 * holds (SMOOTH_RUN_CAP), so the heap takes the rest.  Built with the
 * sanitizers.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <cmocka.h>

#include "smooth.h"
#include "aidnav_attitude_t.h"
#include "aidnav_depth_t.h"
#include "aidnav_dvl_t.h"
#include "aidnav_heading_t.h"
#include "aidnav_position_fix_t.h"

#define T0 (INT64_C(1780300800) * 1000000)
#define NMAX 60000

typedef struct { int64_t utime; int kind; uint32_t arrival; } ref_t;

static ref_t ref[NMAX];
static smooth_merge_t M;
static uint64_t rng = 0x2545f4914f6cdd1dull;
static uint64_t next(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return rng;
}

static void put_be(uint8_t *p, uint64_t v, int n)
{
    for (int i = n - 1; i >= 0; i--, v >>= 8) p[i] = (uint8_t)v;
}

static void write_event(FILE *f, uint64_t num, const char *ch, const uint8_t *d, int n)
{
    uint8_t h[LCMLOG_HEADER];
    size_t cl = strlen(ch);
    put_be(h, LCMLOG_SYNC, 4);
    put_be(h + 4, num, 8);
    put_be(h + 12, 0, 8);
    put_be(h + 20, cl, 4);
    put_be(h + 24, (uint64_t)n, 4);
    assert_true(fwrite(h, sizeof h, 1, f) == 1 && fwrite(ch, cl, 1, f) == 1 &&
                fwrite(d, (size_t)n, 1, f) == 1);
}

static int encode(int kind, int64_t t, uint8_t *buf)
{
    switch (kind) {
    case SK_ATTITUDE: { aidnav_attitude_t m = {t, 0.01, 0.02, {0, 0, 0}}; return aidnav_attitude_t_encode(buf, 0, 128, &m); }
    case SK_DEPTH: { aidnav_depth_t m = {t, 10.0}; return aidnav_depth_t_encode(buf, 0, 128, &m); }
    case SK_DVL: { aidnav_dvl_t m = {t, {1, 0, 0}, 1}; return aidnav_dvl_t_encode(buf, 0, 128, &m); }
    case SK_HEADING: { aidnav_heading_t m = {t, 1.0}; return aidnav_heading_t_encode(buf, 0, 128, &m); }
    default: { aidnav_position_fix_t m = {t, 45, -120, 10, 100, 1, 1}; return aidnav_position_fix_t_encode(buf, 0, 128, &m); }
    }
}

static int ref_cmp(const void *a, const void *b)
{
    const ref_t *x = a, *y = b;
    if (x->utime != y->utime) return x->utime < y->utime ? -1 : 1;
    if (x->kind != y->kind) return x->kind < y->kind ? -1 : 1;
    return x->arrival < y->arrival ? -1 : x->arrival > y->arrival;
}

/* n samples dt_us apart; jitter_pct of them moved back by up to 5 s; each
 * burst_pct a burst of every kind at one utime (in a random kind order). */
static void check_order(int n, int64_t dt_us, int jitter_pct, int burst_pct)
{
    char path[] = "/tmp/test_smooth_order_XXXXXX";
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    FILE *f = fdopen(fd, "wb");
    assert_non_null(f);
    uint8_t buf[128];
    int64_t t = T0;
    int i = 0;
    while (i < n) {
        t += dt_us;
        int burst = (int)(next() % 100) < burst_pct;
        for (int b = 0; b < (burst ? SK_N : 1) && i < n; b++, i++) {
            int kind = (int)(next() % SK_N);
            int64_t u = t;
            if (!burst && (int)(next() % 100) < jitter_pct) u -= (int64_t)(next() % 5000000);
            ref[i] = (ref_t){u, kind, (uint32_t)i};
            write_event(f, (uint64_t)i, smooth_kind_channel[kind], buf, encode(kind, u, buf));
        }
    }
    assert_int_equal(fclose(f), 0);
    const char *paths[1] = {path};
    assert_int_equal(smooth_merge_open(&M, 1, paths, NULL, 30.0), 0);
    smooth_sample_t s;
    int got = 0, r;
    uint32_t max_held = 0;
    qsort(ref, (size_t)n, sizeof ref[0], ref_cmp);
    while ((r = smooth_merge_next(&M, &s)) == 1) {
        assert_true(got < n);
        if (M.heap_n > max_held) max_held = M.heap_n;
        if (s.utime != ref[got].utime || s.kind != ref[got].kind || s.seq != ref[got].arrival) {
            fprintf(stderr, "sample %d: utime %lld kind %d seq %llu, want %lld %d %u\n", got,
                    (long long)s.utime, s.kind, (unsigned long long)s.seq,
                    (long long)ref[got].utime, ref[got].kind, ref[got].arrival);
            fail();
        }
        got++;
    }
    assert_int_equal(r, 0);
    assert_int_equal(got, n);
    assert_int_equal(M.heap_n, 0);
    assert_true(M.heap_full == 0 && M.corrupt_spans == 0);
    for (int k = 0; k < SK_N; k++) assert_true(M.late[k] == 0 && M.implausible[k] == 0);
    fprintf(stderr, "%d samples, at most %u held (run %u)\n", n, max_held, SMOOTH_RUN_CAP);
    smooth_merge_close(&M);
    unlink(path);
}

static void test_in_order(void **st) { (void)st; check_order(20000, 20000, 0, 0); }
static void test_jitter(void **st) { (void)st; check_order(20000, 20000, 10, 0); }
static void test_bursts(void **st) { (void)st; check_order(20000, 20000, 5, 30); }
static void test_run_full(void **st)
{
    (void)st;
    /* 1 kHz: 30 000 samples within the window, more than the run holds */
    check_order(NMAX, 1000, 3, 5);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_in_order),
        cmocka_unit_test(test_jitter),
        cmocka_unit_test(test_bursts),
        cmocka_unit_test(test_run_full),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
