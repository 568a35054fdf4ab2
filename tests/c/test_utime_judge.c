/*
 * test_utime_judge.c — unit tests of the time-stamp judge (src/common/utime_judge.c)
 * on synthetic streams shaped like the simulator's vehicle log (ATTITUDE
 * 50 Hz, HEADING 10 Hz, DVL 5 Hz, DEPTH 1 Hz, POSITION_FIX 1 Hz logged 3 s
 * after its utime): clean, one bad stamp, bad first stamps, bursts, real
 * gaps, far past, a sparse one-kind stream, random garbage; and the
 * saturated arithmetic at the int64 extremes (built with UBSan).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "utime_judge.h"

#define S 1000000LL
#define T0 (INT64_C(1780300800) * S)     /* 2026-06-01T08:00:00Z */
#define NMAX 40000

enum { ATT, DEP, DVL, HDG, FIX };

typedef struct {
    int64_t t[NMAX];
    int kind[NMAX];
    int n;
} stream_t;

/* `seconds` of the vehicle stream from t0, in arrival order. */
static void vehicle(stream_t *s, int64_t t0, int seconds)
{
    for (int64_t us = 0; us < seconds * S; us += 20000) {
        const int64_t t = t0 + us;
        s->t[s->n] = t, s->kind[s->n++] = ATT;
        if (us % 100000 == 0) s->t[s->n] = t, s->kind[s->n++] = HDG;
        if (us % 200000 == 0) s->t[s->n] = t, s->kind[s->n++] = DVL;
        if (us % S == 0) s->t[s->n] = t, s->kind[s->n++] = DEP;
        if (us % S == 0 && us >= 3 * S) s->t[s->n] = t - 3 * S, s->kind[s->n++] = FIX;
    }
}

static void insert(stream_t *s, int at, int64_t t, int kind)
{
    memmove(&s->t[at + 1], &s->t[at], (size_t)(s->n - at) * sizeof s->t[0]);
    memmove(&s->kind[at + 1], &s->kind[at], (size_t)(s->n - at) * sizeof s->kind[0]);
    s->t[at] = t;
    s->kind[at] = kind;
    s->n++;
}

typedef struct {
    uint64_t accepted, refused[UJ_NVERDICT];
    int64_t accepted_max;
    int max_held;
    uint8_t got[NMAX];             /* per input index: 1 accepted, 2 refused */
    int slot_of[UJ_HOLD_MAX];      /* input index held in each slot */
} run_t;

static void handle(run_t *o, const uj_result_t *r, int idx)
{
    for (int i = 0; i < r->n; i++) {
        const int k = o->slot_of[r->done[i].slot];
        assert_int_equal(o->got[k], 0);
        if (r->done[i].verdict == UJ_ACCEPT) o->got[k] = 1, o->accepted++;
        else o->got[k] = 2, o->refused[r->done[i].verdict]++;
    }
    if (idx < 0) return;
    if (r->verdict == UJ_HOLD) o->slot_of[r->slot] = idx;
    else if (r->verdict == UJ_ACCEPT) o->got[idx] = 1, o->accepted++;
    else o->got[idx] = 2, o->refused[r->verdict]++;
}

static void run(const stream_t *s, uj_judge_t *j, run_t *o)
{
    uj_result_t r;
    memset(o, 0, sizeof *o);
    o->accepted_max = INT64_MIN;
    for (int i = 0; i < s->n; i++) {
        uj_judge(j, s->t[i], s->kind[i], &r);
        handle(o, &r, i);
        if (j->nheld > o->max_held) o->max_held = j->nheld;
    }
    uj_finish(j, &r);
    handle(o, &r, -1);
    assert_int_equal(j->nheld, 0);
    for (int i = 0; i < s->n; i++) {
        assert_true(o->got[i] == 1 || o->got[i] == 2);   /* every sample decided once */
        if (o->got[i] == 1 && s->t[i] > o->accepted_max) o->accepted_max = s->t[i];
    }
}

static uj_judge_t J;
static stream_t ST;
static run_t R;

static void judge_default(void)
{
    const uj_config_t c = {10 * S, 600 * S, 4};
    assert_int_equal(uj_init(&J, &c), 0);
}

static uint64_t refused_total(const run_t *o)
{
    uint64_t n = 0;
    for (int v = UJ_ZERO; v < UJ_NVERDICT; v++) n += o->refused[v];
    return n;
}

static void clean_stream_should_be_accepted_whole(void **state)
{
    (void)state;
    memset(&ST, 0, sizeof ST);
    vehicle(&ST, T0, 120);
    judge_default();
    run(&ST, &J, &R);
    assert_int_equal(R.accepted, ST.n);
    assert_int_equal(J.jumps, 0);
    assert_true(R.max_held <= 8);            /* only the first few, until agreement */
}

static void one_stamp_30_days_ahead_should_be_refused_alone(void **state)
{
    (void)state;
    memset(&ST, 0, sizeof ST);
    vehicle(&ST, T0, 120);
    const int at = ST.n / 2;
    insert(&ST, at, ST.t[at] + 30 * 86400 * S, ATT);
    judge_default();
    run(&ST, &J, &R);
    assert_int_equal(refused_total(&R), 1);
    assert_int_equal(R.refused[UJ_AHEAD], 1);
    assert_int_equal(R.got[at], 2);
    assert_int_equal(J.jumps, 0);
    assert_true(J.clock < T0 + 121 * S);
}

static void stamp_599_s_ahead_should_be_refused_alone(void **state)
{
    (void)state;
    memset(&ST, 0, sizeof ST);
    vehicle(&ST, T0, 60);
    const int at = ST.n / 3;
    insert(&ST, at, ST.t[at] + 599 * S, HDG);
    judge_default();
    run(&ST, &J, &R);
    assert_int_equal(refused_total(&R), 1);
    assert_int_equal(R.got[at], 2);
}

static void bad_first_stamps_should_not_set_the_clock(void **state)
{
    (void)state;
    const int64_t bad[] = {INT64_MAX, INT64_MIN, 0, -1, 1, T0 + 30 * 86400 * S, T0 - 400 * 86400 * S,
                           UJ_T_MAX, UJ_T_MIN - 1};
    const int want[] = {UJ_CALENDAR, UJ_ZERO, UJ_ZERO, UJ_ZERO, UJ_CALENDAR, UJ_AHEAD, UJ_AHEAD,
                        UJ_CALENDAR, UJ_CALENDAR};
    for (size_t b = 0; b < sizeof bad / sizeof bad[0]; b++) {
        memset(&ST, 0, sizeof ST);
        vehicle(&ST, T0, 30);
        insert(&ST, 0, bad[b], FIX);
        judge_default();
        run(&ST, &J, &R);
        assert_int_equal(refused_total(&R), 1);
        assert_int_equal(R.refused[want[b]], 1);
        assert_int_equal(R.got[0], 2);
        assert_int_equal(R.accepted, ST.n - 1);
        assert_true(R.accepted_max < T0 + 31 * S);
    }
}

static void burst_on_one_channel_should_be_refused_whole(void **state)
{
    (void)state;
    memset(&ST, 0, sizeof ST);
    vehicle(&ST, T0, 60);
    /* ten consecutive ATTITUDE samples from the middle on, 30 days ahead */
    int n = 0;
    for (int i = ST.n / 2; i < ST.n && n < 10; i++)
        if (ST.kind[i] == ATT) {
            ST.t[i] += 30 * 86400 * S;
            n++;
        }
    judge_default();
    run(&ST, &J, &R);
    assert_int_equal(R.refused[UJ_AHEAD], 10);
    assert_int_equal(refused_total(&R), 10);
    assert_int_equal(J.jumps, 0);
}

static void real_gaps_should_pass_as_confirmed_jumps(void **state)
{
    (void)state;
    const int64_t gaps[] = {300 * S, 86400 * S, 13 * 86400 * S, 40 * 86400 * S};
    for (size_t g = 0; g < sizeof gaps / sizeof gaps[0]; g++) {
        memset(&ST, 0, sizeof ST);
        vehicle(&ST, T0, 60);
        const int n0 = ST.n;
        vehicle(&ST, T0 + 60 * S + gaps[g], 60);
        /* the last three fixes before the gap reach the log after it */
        for (int f = 0; f < 3; f++) insert(&ST, n0 + 100 + 70 * f, T0 + (57 + f) * S, FIX);
        judge_default();
        run(&ST, &J, &R);
        /* the three fixes logged after the gap with a utime before it are
         * more than max_jump behind once the gap is confirmed (300 s: not) */
        const uint64_t behind = gaps[g] > 600 * S ? 3 : 0;
        assert_int_equal(R.refused[UJ_PAST], behind);
        assert_int_equal(refused_total(&R), behind);
        assert_int_equal(J.jumps, 1);
        assert_true(J.largest_jump_us >= gaps[g] && J.largest_jump_us <= gaps[g] + 4 * S);
        assert_true(R.max_held <= 21);
    }
}

static void far_past_stamp_should_be_refused_without_moving_the_clock(void **state)
{
    (void)state;
    memset(&ST, 0, sizeof ST);
    vehicle(&ST, T0, 60);
    const int at = ST.n / 2;
    insert(&ST, at, ST.t[at] - 86400 * S, DVL);
    insert(&ST, at + 10, ST.t[at + 10] - 100 * S, DVL);   /* behind, within max_jump: not ours */
    judge_default();
    run(&ST, &J, &R);
    assert_int_equal(R.refused[UJ_PAST], 1);
    assert_int_equal(refused_total(&R), 1);
    assert_int_equal(R.got[at + 10], 1);
}

static void sparse_one_kind_stream_should_be_accepted_to_its_end(void **state)
{
    (void)state;
    memset(&ST, 0, sizeof ST);
    for (int i = 0; i < 40; i++) ST.t[ST.n] = T0 + i * 45 * S, ST.kind[ST.n++] = FIX;
    judge_default();
    run(&ST, &J, &R);
    assert_int_equal(R.accepted, 40);
    assert_true(R.max_held <= 5);
    /* and a lone last stamp far ahead of a short stream is refused */
    memset(&ST, 0, sizeof ST);
    for (int i = 0; i < 3; i++) ST.t[ST.n] = T0 + i * S, ST.kind[ST.n++] = FIX;
    ST.t[ST.n] = T0 + 30 * 86400 * S, ST.kind[ST.n++] = FIX;
    judge_default();
    run(&ST, &J, &R);
    assert_int_equal(R.accepted, 3);
    assert_int_equal(R.refused[UJ_AHEAD], 1);
}

static void random_garbage_should_stay_bounded_and_lose_no_good_sample(void **state)
{
    (void)state;
    uint64_t x = 88172645463325252ull;
    memset(&ST, 0, sizeof ST);
    vehicle(&ST, T0, 200);
    int bad = 0;
    for (int i = 100; i < ST.n && ST.n < NMAX - 1; i += 97) {
        x ^= x << 13, x ^= x >> 7, x ^= x << 17;
        insert(&ST, i, (int64_t)x, (int)(x % 5));
        bad++;
    }
    judge_default();
    run(&ST, &J, &R);
    assert_true(R.max_held <= 5 * 4 + 1);
    assert_true(refused_total(&R) <= (uint64_t)bad);
    assert_true(R.accepted >= (uint64_t)(ST.n - bad));
    assert_true(J.clock <= T0 + 200 * S);
}

static void saturated_arithmetic_should_never_overflow(void **state)
{
    (void)state;
    assert_true(uj_sub_sat(INT64_MAX, INT64_MIN) == INT64_MAX);
    assert_true(uj_sub_sat(INT64_MIN, INT64_MAX) == INT64_MIN);
    assert_true(uj_sub_sat(INT64_MIN, 1) == INT64_MIN);
    assert_true(uj_sub_sat(INT64_MAX, -1) == INT64_MAX);
    assert_true(uj_sub_sat(-5, 7) == -12);
    assert_true(uj_sub_sat(0, INT64_MIN) == INT64_MAX);
    assert_true(uj_add_sat(INT64_MAX, 1) == INT64_MAX);
    assert_true(uj_add_sat(INT64_MIN, -1) == INT64_MIN);
    assert_true(uj_add_sat(INT64_MAX, INT64_MIN) == -1);
    assert_true(uj_add_sat(3, -9) == -6);
    const uj_config_t bad = {0, 600 * S, 4}, bad2 = {10 * S, 600 * S, 13};
    assert_int_equal(uj_init(&J, &bad), -1);
    assert_int_equal(uj_init(&J, &bad2), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(clean_stream_should_be_accepted_whole),
        cmocka_unit_test(one_stamp_30_days_ahead_should_be_refused_alone),
        cmocka_unit_test(stamp_599_s_ahead_should_be_refused_alone),
        cmocka_unit_test(bad_first_stamps_should_not_set_the_clock),
        cmocka_unit_test(burst_on_one_channel_should_be_refused_whole),
        cmocka_unit_test(real_gaps_should_pass_as_confirmed_jumps),
        cmocka_unit_test(far_past_stamp_should_be_refused_without_moving_the_clock),
        cmocka_unit_test(sparse_one_kind_stream_should_be_accepted_to_its_end),
        cmocka_unit_test(random_garbage_should_stay_bounded_and_lose_no_good_sample),
        cmocka_unit_test(saturated_arithmetic_should_never_overflow),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
