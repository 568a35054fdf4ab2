/*
 * test_carry.c — the float rounding residue of the DR increments is carried
 * into the next step (docs/MODEL.md §5; issue 14).
 *
 * Each record stores the step's DR increment rounded to float32, and the
 * navigator carries the rounding residue t - (double)(float)t into the next
 * step, so that the sum of the stored increments tracks p_DR within one
 * float rounding of a single increment.  GCC 12.2's SLP vectorizer compiled
 * the north/east pair of that residue to x - x (`subpd %xmm0,%xmm0`): the
 * carry was always 0 on the x86-64 host, the M7 computed it as written, and
 * no test noticed.  This test recomputes the carry sequence exactly from the
 * navigator's own dead reckoning and requires every record's increment to
 * equal the carried reference bit for bit.
 *
 * With second_order = 0 the scale of the increment is exactly 1, so the
 * core's t = (p_DR(t_k) - p_DR(t_{k-1})) * 1 + carry is one rounding of
 * (difference + carry) with or without FMA contraction, and the reference
 * below computes the same numbers.  It is built into every variant of the
 * core the project makes (test-core, test-core-san, test-core-variants).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "aidnav.h"
#include "aidnav_store_mem.h"
#include "testmission.h"

#define CMAXREC 4000
static uint8_t CBUF[(size_t)AIDNAV_RECORD_SIZE * CMAXREC];
static aidnav_t CNAV;
static double DRN[CMAXREC], DRE[CMAXREC];   /* p_DR at each record's step */
static long n_seen, bad_order;

/* After every sample: a new record (a step) was opened -> p_DR at its time. */
static void at_sample(void *ctx, const aidnav_t *nav, const tm_event_t *ev)
{
    aidnav_deadreckon_t dr;
    const uint64_t steps = aidnav_counters(nav)->steps;
    (void)ctx;
    if (ev->status != AIDNAV_OK || !nav->initialised || (long)steps == n_seen) return;
    if ((long)steps != n_seen + 1 || steps > CMAXREC) { bad_order++; n_seen = (long)steps; return; }
    if (aidnav_deadreckon(nav, &dr) != AIDNAV_OK) { bad_order++; return; }
    DRN[steps - 1] = dr.north;
    DRE[steps - 1] = dr.east;
    n_seen = (long)steps;
}

/* The record's user bytes: float du[3] then the dt word (aidnav.h). */
static void record_user(const lkf_storage_t *st, uint64_t k, float du[3], int64_t *dt_us)
{
    uint8_t ub[AIDNAV_USER_BYTES];
    uint64_t w;
    assert_int_equal(lkf_load(st, NAV7_N, AIDNAV_USER_BYTES, k, NULL, NULL, ub), LKF_OK);
    memcpy(du, ub, 3 * sizeof(float));
    memcpy(&w, ub + 12, 8);
    *dt_us = (int64_t)(w & (((uint64_t)1 << 40) - 1));
}

/* One float rounding of t and its residue.  The float passes through a
 * volatile object so that no compiler can fold (double)(float)t back to t
 * here (the bug this file tests for), whatever the test's own flags. */
static double round_carry(double t, float *f)
{
    volatile float v = (float)t;
    *f = v;
    return t - (double)*f;
}

static void the_float_rounding_residue_is_carried_into_the_next_step(void **state)
{
    tm_config_t tc;
    aidnav_config_t cfg;
    aidnav_mem_t m;
    lkf_storage_t st;
    uint64_t k, nrec;
    long mismatches = 0, first_bad = -1, zero_carry = 0;
    double carry[2] = {0.0, 0.0}, sum[2] = {0.0, 0.0}, drift, drift_max = 0.0, inc_max = 0.0;
    (void)state;

    tm_config_default(&tc);
    tc.duration = 300.0;          /* 3000 heading steps, a 45 degree turn in it */
    tc.turn_start = 100.0;
    aidnav_config_default(&cfg);
    cfg.second_order = 0;         /* scale exactly 1 (see the top) */
    aidnav_mem_init(&m, CBUF, sizeof CBUF);
    st = aidnav_mem_storage(&m);
    n_seen = 0; bad_order = 0;
    assert_int_equal(aidnav_init(&CNAV, &cfg, &st), AIDNAV_OK);
    assert_int_equal(tm_run(&tc, &CNAV, at_sample, NULL), 0);
    assert_int_equal(aidnav_finish(&CNAV), AIDNAV_OK);
    nrec = aidnav_record_count(&CNAV);
    assert_int_equal(bad_order, 0);
    assert_int_equal((long)nrec, n_seen);
    assert_true(nrec > 2000);

    for (k = 1; k < nrec; k++) {
        float du[3], ref[2];
        int64_t dt_us;
        int i;
        record_user(&st, k, du, &dt_us);
        assert_true(dt_us > 0);   /* no inflation records in this mission */
        for (i = 0; i < 2; i++) {
            const double d = i == 0 ? DRN[k] - DRN[k - 1] : DRE[k] - DRE[k - 1];
            const double t = d + carry[i];
            carry[i] = round_carry(t, &ref[i]);
            if (carry[i] == 0.0) zero_carry++;
            if (fabs(d) > inc_max) inc_max = fabs(d);
            sum[i] += (double)du[i];
        }
        if (memcmp(du, ref, sizeof ref) != 0) {
            if (first_bad < 0) {
                first_bad = (long)k;
                print_message("record %lu: north/east increment %a %a, carried reference %a %a\n",
                              (unsigned long)k, (double)du[0], (double)du[1],
                              (double)ref[0], (double)ref[1]);
            }
            mismatches++;
        }
        drift = fabs(sum[0] - (DRN[k] - DRN[0]));
        if (fabs(sum[1] - (DRE[k] - DRE[0])) > drift) drift = fabs(sum[1] - (DRE[k] - DRE[0]));
        if (drift > drift_max) drift_max = drift;
    }
    print_message("    %lu steps: %ld of %lu increments differ from the carried reference; "
                  "stored sums vs p_DR: max %.3g m (one float rounding of the largest "
                  "increment %.3g m is %.3g m); %ld of %lu residues are 0\n",
                  (unsigned long)(nrec - 1), mismatches, (unsigned long)(nrec - 1),
                  drift_max, inc_max, inc_max * 0x1p-24, zero_carry, (unsigned long)(2 * (nrec - 1)));
    /* the mission's increments are far from float-exact: residues are rarely 0 */
    assert_true(zero_carry < (long)(nrec - 1) / 10);
    assert_int_equal(mismatches, 0);
    /* the consequence MODEL.md §5 states: the sums track p_DR within one float
     * rounding of an increment (plus the double roundings of the sums) */
    assert_true(drift_max <= inc_max * 0x1p-24 + 1e-9);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(the_float_rounding_residue_is_carried_into_the_next_step),
    };
    return cmocka_run_group_tests_name("carry", tests, NULL, NULL);
}
