/*
 * utime_judge.h — is a sample's time stamp plausible?  One rule, one
 * implementation, used by aidnav-smooth's merge (one judge per input log,
 * src/common/smooth_merge.c) and by aidnav-navd (one judge for all it receives,
 * src/navd/aidnav_navd.c).  docs/NAVD.md, "Time stamps", states it for users.
 *
 * Why: a stream's clock (the merge's frontier of a log, navd's message
 * clock "now") decides what is late.  Taken from single samples, one bad
 * stamp moves it: 30 days ahead and the rest of the log is "late"; 0 as the
 * first stamp and everything after is "ahead".  Here no single sample moves
 * a clock by more than `step`: a larger move needs the samples after it.
 *
 * The rule.  A stream's clock c is the largest utime accepted from it
 * (none at the start).  Each sample of utime t and kind k (any small
 * integer < 32; the SK_* kinds) is, in this order:
 *   1. refused at once as ZERO when t <= 0 (a clock not set), as CALENDAR
 *      when t is outside [1980-01-01, 2100-01-01) UTC (garbage, INT64
 *      extremes, an overflowed offset).  Such a sample counts for nothing.
 *   2. a follower of every held candidate (3.): it *supports* a candidate
 *      of utime h when it lies on the candidate's side of the jump —
 *      f >= h - (h - c)/2 and f <= h + max_jump (no clock yet:
 *      |f - h| <= max_jump) — else it *refutes* it.  A candidate is
 *      confirmed when it has K supporters (K = `confirm`) and among them a
 *      kind other than its own (not needed in a stream of one kind, nor
 *      once it has 4K supporters): the clock moves to h (a confirmed jump,
 *      counted) and every held candidate is judged again against the new
 *      clock.  It is refused as AHEAD when it has K refuters, or 5K
 *      followers without being confirmed.
 *   3. against the clock: refused at once as PAST when t < c - max_jump
 *      (nothing moves); accepted at once when t <= c + step (c = max(c, t);
 *      the caller's own late / out-of-order rules then apply); otherwise
 *      (t > c + step, or no clock yet) held as a candidate: the caller keeps
 *      the sample in the slot it is given until a later call decides it.
 * At the end of the stream (uj_finish) each candidate still held, best
 * supported first, is accepted when it has at least as many supporters as
 * refuters and lies within max_jump of the clock (or there is no clock),
 * else refused as AHEAD.  A real logging gap (every channel moves forward
 * together: 300 s, a day, 13 days) is confirmed within a few samples; one
 * bad stamp, or a burst of bad stamps on one channel while the others go
 * on, is refused by itself.
 *
 * Bounds: a candidate is decided within 5K followers, so at most 5K + 1
 * samples are held (UJ_HOLD_MAX = 64, K <= UJ_CONFIRM_MAX = 12); every call
 * is O(held^2) at worst, O(1) when nothing is held (the normal case).
 * All utime arithmetic saturates (uj_sub_sat, uj_add_sat): no int64
 * overflow for any input.  No heap, no I/O; not thread-safe.
 */
#ifndef AIDNAV_UTIME_JUDGE_H
#define AIDNAV_UTIME_JUDGE_H

#include <stdint.h>

#define UJ_HOLD_MAX 64
#define UJ_CONFIRM_MAX 12
#define UJ_T_MIN INT64_C(315532800000000)    /* 1980-01-01T00:00:00Z, us */
#define UJ_T_MAX INT64_C(4102444800000000)   /* 2100-01-01T00:00:00Z, us */

/* Verdicts (UJ_ACCEPT = 0; the refusals index uj_judge_t.refused). */
enum { UJ_ACCEPT = 0, UJ_HOLD, UJ_ZERO, UJ_CALENDAR, UJ_PAST, UJ_AHEAD, UJ_NVERDICT };

typedef struct {
    int64_t step_us;               /* us: a larger advance of the clock needs confirmation */
    int64_t max_jump_us;           /* us: further behind the clock: refused */
    int confirm;                   /* K, 1..UJ_CONFIRM_MAX */
} uj_config_t;

typedef struct {
    int64_t utime;                 /* us */
    uint32_t sup_kinds;            /* kinds among the supporters */
    uint16_t sup, ref, followers;
    uint8_t kind, slot;
} uj_held_t;

typedef struct {
    uj_config_t cfg;
    int have_clock;
    int64_t clock;                 /* us: largest accepted utime */
    uint32_t kinds;                /* kinds of the plausible samples seen */
    int nheld;
    uj_held_t held[UJ_HOLD_MAX];   /* candidates in arrival order */
    uint64_t free_slots;           /* bit i: slot i free */
    /* counters */
    uint64_t accepted;
    uint64_t refused[UJ_NVERDICT]; /* by verdict UJ_ZERO..UJ_AHEAD */
    uint64_t jumps;                /* confirmed forward jumps of the clock */
    int64_t largest_jump_us;       /* the largest of them */
} uj_judge_t;

/* What one call decided.  The caller handles done[0..n) first (held
 * samples, in arrival order: UJ_ACCEPT = use it now, else refused with that
 * reason; the slot is free again), then the sample of this call (verdict;
 * UJ_HOLD: keep it in `slot`). */
typedef struct {
    int verdict;
    int slot;
    int n;
    struct {
        uint8_t slot, verdict;
    } done[UJ_HOLD_MAX];
    int clock_set;                 /* 1: the clock was set for the first time */
    int jumped;                    /* 1: a confirmed jump moved the clock */
    int64_t jump_us;               /* the largest confirmed in this call */
} uj_result_t;

/* Defaults and checks: 0, or -1 when out of range (confirm 1..12,
 * 0 < step_us <= max_jump_us). */
int uj_init(uj_judge_t *j, const uj_config_t *cfg);
/* Judge one sample of utime t and kind (0..31). */
void uj_judge(uj_judge_t *j, int64_t t, int kind, uj_result_t *r);
/* End of the stream: decide every held candidate (r->verdict unused). */
void uj_finish(uj_judge_t *j, uj_result_t *r);
/* Total refused (all reasons). */
uint64_t uj_refused_total(const uj_judge_t *j);
/* "zero or negative", "outside 1980..2100", ... */
const char *uj_verdict_str(int verdict);

/* a - b and a + b, saturated to [INT64_MIN, INT64_MAX]: never overflow. */
static inline int64_t uj_sub_sat(int64_t a, int64_t b)
{
    if (b < 0 ? a > INT64_MAX + b : a < INT64_MIN + b) return a > b ? INT64_MAX : INT64_MIN;
    return a - b;
}

static inline int64_t uj_add_sat(int64_t a, int64_t b)
{
    if (b > 0 ? a > INT64_MAX - b : a < INT64_MIN - b) return b > 0 ? INT64_MAX : INT64_MIN;
    return a + b;
}

#endif /* AIDNAV_UTIME_JUDGE_H */
