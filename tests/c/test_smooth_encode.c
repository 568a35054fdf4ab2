/*
 * test_smooth_encode.c — the direct encoder of aidnav.nav_t
 * (smooth_encode, src/smooth/smooth_encode.c) against lcm-gen's
 * aidnav_nav_t_encode: the same bytes on random messages (any bit pattern
 * in every double, NaN and infinities included, any kind and flags), and
 * the layout's size equal to lcm-gen's.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <cmocka.h>

#include "smooth_encode.h"

static uint64_t rng = 0x2545f4914f6cdd1dull;
static uint64_t next(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return rng;
}

static double any_double(void)
{
    uint64_t u = next();
    double d;
    switch (u & 7) {
    case 0: return NAN;
    case 1: return (u & 8) ? INFINITY : -INFINITY;
    case 2: return (u & 8) ? 0.0 : -0.0;
    case 3: return (double)(int64_t)next() * 1e-9;
    default: memcpy(&d, &u, 8); return d;   /* any bit pattern */
    }
}

static void test_layout_size(void **state)
{
    (void)state;
    assert_int_equal(smooth_encode_nav_layout_ok(), 1);
}

static void test_random_messages(void **state)
{
    (void)state;
    uint8_t a[512], b[512];
    for (int n = 0; n < 200000; n++) {
        aidnav_nav_t m;
        memset(&m, 0, sizeof m);
        m.utime = (int64_t)next();
        m.kind = (int8_t)next();
        double *f[17] = {&m.latitude_deg, &m.longitude_deg, &m.depth_m, &m.north_m, &m.east_m,
                         &m.origin_latitude_deg, &m.origin_longitude_deg, &m.roll_rad,
                         &m.pitch_rad, &m.heading_rad, &m.sigma_north_m, &m.sigma_east_m,
                         &m.sigma_heading_rad, &m.compass_error_rad, &m.gyro_error_rad_s,
                         &m.fix_error_north_m, &m.fix_error_east_m};
        for (int i = 0; i < 17; i++) *f[i] = any_double();
        m.flags = (int32_t)next();
        memset(a, 0xA5, sizeof a);
        memset(b, 0xA5, sizeof b);
        int na = smooth_encode_nav(a, &m);
        int nb = aidnav_nav_t_encode(b, 0, sizeof b, &m);
        assert_int_equal(na, nb);
        if (memcmp(a, b, sizeof a) != 0) fail_msg("message %d: bytes differ from lcm-gen's", n);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_layout_size),
        cmocka_unit_test(test_random_messages),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
