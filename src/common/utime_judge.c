/*
 * utime_judge.c — the plausibility rule of utime_judge.h (read its header
 * comment first: the rule is stated there once).
 */
#include "utime_judge.h"

#include <string.h>

int uj_init(uj_judge_t *j, const uj_config_t *cfg)
{
    memset(j, 0, sizeof *j);
    if (!(cfg->confirm >= 1 && cfg->confirm <= UJ_CONFIRM_MAX) || cfg->step_us <= 0 ||
        cfg->max_jump_us < cfg->step_us)
        return -1;
    j->cfg = *cfg;
    j->free_slots = ~UINT64_C(0);
    return 0;
}

static int multi_kind(uint32_t k) { return (k & (k - 1)) != 0; }

/* Does a follower at f support the candidate h (rule 2)? */
static int supports(const uj_judge_t *j, const uj_held_t *h, int64_t f)
{
    const int64_t d = uj_sub_sat(f, h->utime);
    if (d > j->cfg.max_jump_us) return 0;
    if (!j->have_clock) return d >= -j->cfg.max_jump_us;
    const int64_t jump = uj_sub_sat(h->utime, j->clock);
    return d >= -(jump / 2);
}

static int confirmed(const uj_judge_t *j, const uj_held_t *h)
{
    const int k = j->cfg.confirm;
    if (h->sup < k) return 0;
    return !multi_kind(j->kinds) || (h->sup_kinds & ~(1u << h->kind)) != 0 || h->sup >= 4 * k;
}

static void done(uj_judge_t *j, uj_result_t *r, int i, int verdict)
{
    const uj_held_t h = j->held[i];
    r->done[r->n].slot = h.slot;
    r->done[r->n].verdict = (uint8_t)verdict;
    r->n++;
    j->free_slots |= UINT64_C(1) << h.slot;
    memmove(&j->held[i], &j->held[i + 1], (size_t)(j->nheld - i - 1) * sizeof j->held[0]);
    j->nheld--;
    if (verdict == UJ_ACCEPT) j->accepted++;
    else j->refused[verdict]++;
}

/* Move the clock to an accepted utime t. */
static void advance(uj_judge_t *j, uj_result_t *r, int64_t t, int is_jump)
{
    if (!j->have_clock) {
        j->have_clock = 1;
        j->clock = t;
        r->clock_set = 1;
        return;
    }
    if (t <= j->clock) return;
    if (is_jump) {
        const int64_t d = uj_sub_sat(t, j->clock);
        j->jumps++;
        if (d > j->largest_jump_us) j->largest_jump_us = d;
        if (!r->jumped || d > r->jump_us) r->jump_us = d;
        r->jumped = 1;
    }
    j->clock = t;
}

/* Decide every held candidate that can be decided now (rules 2 and 3
 * against the present clock), until nothing changes. */
static void settle(uj_judge_t *j, uj_result_t *r)
{
    const int k = j->cfg.confirm;
    int changed = 1;
    while (changed) {
        changed = 0;
        for (int i = 0; i < j->nheld; i++) {
            const uj_held_t *h = &j->held[i];
            if (j->have_clock && h->utime < uj_sub_sat(j->clock, j->cfg.max_jump_us)) {
                done(j, r, i, UJ_PAST);
            } else if (j->have_clock && h->utime <= uj_add_sat(j->clock, j->cfg.step_us)) {
                advance(j, r, h->utime, 0);
                done(j, r, i, UJ_ACCEPT);
            } else if (confirmed(j, h)) {
                advance(j, r, h->utime, 1);
                done(j, r, i, UJ_ACCEPT);
            } else if (h->ref >= k || h->followers >= 5 * k) {
                done(j, r, i, UJ_AHEAD);
            } else {
                continue;
            }
            changed = 1;
            break;
        }
    }
}

static void result_clear(uj_result_t *r)
{
    r->verdict = UJ_ACCEPT;
    r->slot = -1;
    r->n = 0;
    r->clock_set = r->jumped = 0;
    r->jump_us = 0;
}

void uj_judge(uj_judge_t *j, int64_t t, int kind, uj_result_t *r)
{
    result_clear(r);
    if (t <= 0) {
        r->verdict = UJ_ZERO;
        j->refused[UJ_ZERO]++;
        return;
    }
    if (t < UJ_T_MIN || t >= UJ_T_MAX) {
        r->verdict = UJ_CALENDAR;
        j->refused[UJ_CALENDAR]++;
        return;
    }
    const uint32_t bit = 1u << (kind & 31);
    j->kinds |= bit;
    if (j->nheld > 0) {
        for (int i = 0; i < j->nheld; i++) {
            uj_held_t *h = &j->held[i];
            h->followers++;
            if (supports(j, h, t)) {
                h->sup++;
                h->sup_kinds |= bit;
            } else {
                h->ref++;
            }
        }
        settle(j, r);
    }
    if (j->have_clock && t < uj_sub_sat(j->clock, j->cfg.max_jump_us)) {
        r->verdict = UJ_PAST;
        j->refused[UJ_PAST]++;
        return;
    }
    if (j->have_clock && t <= uj_add_sat(j->clock, j->cfg.step_us)) {
        const int64_t before = j->clock;
        advance(j, r, t, 0);
        j->accepted++;
        r->verdict = UJ_ACCEPT;
        if (j->clock != before && j->nheld > 0) settle(j, r);
        return;
    }
    if (j->free_slots == 0 || j->nheld >= UJ_HOLD_MAX) {
        /* cannot happen (candidates are decided within 5K <= 60 followers) */
        r->verdict = UJ_AHEAD;
        j->refused[UJ_AHEAD]++;
        return;
    }
    int slot = 0;
    while (!(j->free_slots & (UINT64_C(1) << slot))) slot++;
    j->free_slots &= ~(UINT64_C(1) << slot);
    uj_held_t *h = &j->held[j->nheld++];
    memset(h, 0, sizeof *h);
    h->utime = t;
    h->kind = (uint8_t)(kind & 31);
    h->slot = (uint8_t)slot;
    r->verdict = UJ_HOLD;
    r->slot = slot;
}

void uj_finish(uj_judge_t *j, uj_result_t *r)
{
    result_clear(r);
    settle(j, r);
    while (j->nheld > 0) {
        int best = 0;
        for (int i = 1; i < j->nheld; i++)
            if ((int)j->held[i].sup - j->held[i].ref > (int)j->held[best].sup - j->held[best].ref)
                best = i;
        const uj_held_t *h = &j->held[best];
        if (h->sup >= h->ref &&
            (!j->have_clock || uj_sub_sat(h->utime, j->clock) <= j->cfg.max_jump_us)) {
            advance(j, r, h->utime, j->have_clock);
            done(j, r, best, UJ_ACCEPT);
        } else {
            done(j, r, best, UJ_AHEAD);
        }
        settle(j, r);
    }
}

uint64_t uj_refused_total(const uj_judge_t *j)
{
    uint64_t n = 0;
    for (int v = UJ_ZERO; v < UJ_NVERDICT; v++) n += j->refused[v];
    return n;
}

const char *uj_verdict_str(int v)
{
    switch (v) {
    case UJ_ACCEPT: return "accepted";
    case UJ_HOLD: return "held until confirmed";
    case UJ_ZERO: return "zero or negative";
    case UJ_CALENDAR: return "outside 1980..2100";
    case UJ_PAST: return "more than max_jump behind its stream";
    case UJ_AHEAD: return "ahead of its stream, not confirmed";
    default: return "?";
    }
}
