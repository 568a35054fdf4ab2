/*
 * test_smooth_decode.c — the direct decoder of the input messages
 * (smooth_decode, tools/smooth_decode.c) against the lcm-gen decoders it
 * replaced (smooth_decode_lcmgen): the same return value and the same
 * values bit for bit on random messages of every kind (right and wrong
 * fingerprints, every length from empty to longer than the type, any
 * bottom_lock byte, NaN and infinite payloads), on messages the lcm-gen
 * encoders wrote, and the layout's sizes equal to lcm-gen's.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "smooth_decode.h"
#include "aidnav_dvl_t.h"
#include "aidnav_position_fix_t.h"

static uint64_t rng = 0x9e3779b97f4a7c15ull;
static uint64_t next(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return rng;
}

/* Both decoders on the same bytes; the outputs start from the same garbage. */
static void same(int k, const uint8_t *buf, int len)
{
    smooth_raw_t a, b;
    memset(&a, 0xA5, sizeof a);
    memset(&b, 0xA5, sizeof b);
    int ra = smooth_decode(k, buf, len, &a);
    int rb = smooth_decode_lcmgen(k, buf, len, &b);
    if ((ra < 0) != (rb < 0) || (ra >= 0 && ra != rb)) {
        fprintf(stderr, "kind %d len %d: direct %d, lcm-gen %d\n", k, len, ra, rb);
        fail();
    }
    assert_memory_equal(&a, &b, sizeof a);
}

static void test_layout(void **st)
{
    (void)st;
    assert_int_equal(smooth_decode_layout_ok(), 1);
}

static void test_random(void **st)
{
    (void)st;
    uint8_t buf[128];
    for (int it = 0; it < 200000; it++) {
        int k = (int)(next() % SK_N);
        int size = smooth_kind_size(k);
        int len = (int)(next() % (uint64_t)(size + 9));
        for (int i = 0; i < (int)sizeof buf; i++) buf[i] = (uint8_t)next();
        if (next() % 4 != 0) {           /* mostly the right fingerprint */
            uint64_t h = (uint64_t)smooth_kind_hash(k);
            if (next() % 8 == 0) h ^= 1ull << (next() % 64);
            for (int i = 0; i < 8; i++) buf[i] = (uint8_t)(h >> (56 - 8 * i));
        }
        if (next() % 8 == 0)             /* NaN / infinity payloads */
            for (int i = 16; i + 8 <= size; i += 8) {
                uint64_t u = next() % 2 ? 0x7ff0000000000000ull : 0xfff8000000000001ull;
                for (int j = 0; j < 8; j++) buf[i + j] = (uint8_t)(u >> (56 - 8 * j));
            }
        same(k, buf, len);
    }
    same(-1, buf, 64);
    same(SK_N, buf, 64);
}

static void test_encoded(void **st)
{
    (void)st;
    uint8_t buf[128];
    aidnav_dvl_t d = {1780300800123456LL, {0.5, -1e-300, 3.0}, 1};
    int n = aidnav_dvl_t_encode(buf, 0, sizeof buf, &d);
    assert_int_equal(n, smooth_kind_size(SK_DVL));
    same(SK_DVL, buf, n);
    smooth_raw_t r;
    assert_int_equal(smooth_decode(SK_DVL, buf, n, &r), n);
    assert_true(r.utime == d.utime && r.v[0] == 0.5 && r.v[1] == -1e-300 && r.v[2] == 3.0 && r.flag == 1);
    aidnav_position_fix_t f = {-5, 45.5, -120.25, 100.0, 2000.0, 1.5, 2.5};
    n = aidnav_position_fix_t_encode(buf, 0, sizeof buf, &f);
    same(SK_FIX, buf, n);
    assert_int_equal(smooth_decode(SK_FIX, buf, n, &r), n);
    assert_true(r.utime == -5 && r.v[0] == 45.5 && r.v[1] == -120.25 && r.v[5] == 2.5);
    /* as a dvl_t it has the wrong fingerprint */
    assert_true(smooth_decode(SK_DVL, buf, n, &r) < 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_layout),
        cmocka_unit_test(test_random),
        cmocka_unit_test(test_encoded),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
