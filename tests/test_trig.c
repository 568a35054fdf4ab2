/*
 * test_trig.c — the core's own sine and cosine (lib/aidnav_trig.c, issue
 * 14): the accuracy bound aidnav_trig.h states (error below 1 ulp for
 * |x| <= AIDNAV_TRIG_MAX) against the x87 long double sinl/cosl of glibc
 * (64-bit significand: about 2^-11 ulp of a double), over 2.6 million
 * arguments: the core's range, the whole exact range, the doubles nearest
 * to multiples of pi/2 (where the reduction cancels), tiny arguments; and
 * the special values.  Prints the measured maximum error, the share
 * correctly rounded and how often the result differs from glibc's sin/cos.
 * Needs a long double wider than double (skipped elsewhere, e.g. on the M7).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>

#include "aidnav_trig.h"

typedef struct {
    double max_err, max_at;
    long n, correctly_rounded, differs_from_libm;
} stats_t;

static uint64_t rng = 0x9E3779B97F4A7C15ull;
static double uniform(double a, double b)
{
    rng ^= rng >> 12; rng ^= rng << 25; rng ^= rng >> 27;
    return a + (b - a) * ((double)((rng * 2685821657736338717ull) >> 11) / 9007199254740992.0);
}

/* error of y against the exact value ref, in ulps of the double nearest ref */
static double ulp_error(double y, long double ref)
{
    const double r = (double)ref;
    const double ulp = nextafter(fabs(r), INFINITY) - fabs(r);
    if (r == 0.0) return y == 0.0 ? 0.0 : INFINITY;
    return (double)(fabsl((long double)y - ref) / (long double)ulp);
}

static void check(stats_t *st, double x)
{
    double s, c, e;
    long double rs, rc;
    aidnav_sincos(x, &s, &c);
    rs = sinl((long double)x);
    rc = cosl((long double)x);
    e = ulp_error(s, rs);
    if (e > st->max_err) { st->max_err = e; st->max_at = x; }
    e = ulp_error(c, rc);
    if (e > st->max_err) { st->max_err = e; st->max_at = x; }
    st->n += 2;
    st->correctly_rounded += (s == (double)rs) + (c == (double)rc);
    st->differs_from_libm += (s != sin(x)) + (c != cos(x));
}

static void report(const char *what, const stats_t *st)
{
    print_message("    %-34s %8ld values: max error %.3f ulp (at x = %.17g), %.3f %% correctly "
                  "rounded, %.3f %% differ from glibc\n", what, st->n, st->max_err, st->max_at,
                  100.0 * (double)st->correctly_rounded / (double)st->n,
                  100.0 * (double)st->differs_from_libm / (double)st->n);
    assert_true(st->max_err < 1.0);
}

static void sin_and_cos_are_within_one_ulp_over_the_exact_range(void **state)
{
    stats_t st;
    long i;
    int j;
    (void)state;
    if (LDBL_MANT_DIG < 64) skip();

    st = (stats_t){0};
    for (i = 0; i < 600000; i++) check(&st, uniform(-0.7853981633974483, 0.7853981633974483));
    report("|x| <= pi/4 (no reduction)", &st);

    st = (stats_t){0};
    for (i = 0; i < 600000; i++) check(&st, uniform(-4.0 * 3.141592653589793, 4.0 * 3.141592653589793));
    report("|x| <= 4 pi (the core's angles)", &st);

    st = (stats_t){0};
    for (i = 0; i < 150000; i++) check(&st, uniform(-AIDNAV_TRIG_MAX, AIDNAV_TRIG_MAX));
    report("|x| <= AIDNAV_TRIG_MAX", &st);

    /* the doubles nearest k pi/2 and their neighbours: r cancels to ~1e-17
     * and below, the reduction's hard case */
    st = (stats_t){0};
    for (i = 1; i <= 1048576; i += (i < 4096 ? 1 : 61)) {
        const long double kp = (long double)i * 1.57079632679489661923132169163975144L;
        double x = (double)kp;
        for (j = 0; j < 4; j++) {
            check(&st, x);
            check(&st, -x);
            x = nextafter(x, INFINITY);
        }
    }
    report("nearest doubles to k pi/2, k <= 2^20", &st);

    st = (stats_t){0};
    for (i = 0; i < 100000; i++) {
        const double x = ldexp(uniform(1.0, 2.0), (int)uniform(-1074.0, -4.0));
        check(&st, i & 1 ? x : -x);
    }
    report("tiny: 2^-1074 <= |x| < 2^-3", &st);
}

static void special_values(void **state)
{
    double s, c;
    (void)state;
    aidnav_sincos(0.0, &s, &c);
    assert_true(s == 0.0 && !signbit(s) && c == 1.0);
    aidnav_sincos(-0.0, &s, &c);
    assert_true(s == 0.0 && signbit(s) && c == 1.0);
    aidnav_sincos(INFINITY, &s, &c);
    assert_true(isnan(s) && isnan(c));
    aidnav_sincos(-INFINITY, &s, &c);
    assert_true(isnan(s) && isnan(c));
    aidnav_sincos(NAN, &s, &c);
    assert_true(isnan(s) && isnan(c));
    aidnav_sincos(0x1p-1074, &s, &c);
    assert_true(s == 0x1p-1074 && c == 1.0);
    /* beyond the exact range: finite, in [-1, 1], either output optional */
    aidnav_sincos(1e300, &s, NULL);
    assert_true(s >= -1.0 && s <= 1.0);
    aidnav_sincos(-1e22, NULL, &c);
    assert_true(c >= -1.0 && c <= 1.0);
    aidnav_sincos(1.0, NULL, NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(sin_and_cos_are_within_one_ulp_over_the_exact_range),
        cmocka_unit_test(special_values),
    };
    return cmocka_run_group_tests_name("trig", tests, NULL, NULL);
}
