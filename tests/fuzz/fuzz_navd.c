/*
 * fuzz_navd.c — navd's message handling: every event of an arbitrary LCM
 * log goes through the decoding aidnav-navd's on_message does
 * (src/navd/aidnav_navd.c: fingerprint, fixed size, smooth_decode, the max-jump
 * refusal, now = newest message utime) into src/navd/navd_core.c (navd_push,
 * navd_advance, navd_solution_at on the output grid), then navd_close.
 * on_message itself is static and bound to LCM (lcm_recv_buf_t, publish),
 * so its few lines of decoding are restated here; everything after them is
 * navd's own code.  Input: byte 0 = lag (s, mod 8), byte 1 = grid rate (Hz,
 * 1 + mod 10), then the log.  No records directory (no files).
 *
 * Invariants:
 *  - the ring stays sorted by (utime, kind, arrival) and within capacity;
 *    the fed cutoff never goes back; messages[] counts every push;
 *  - lagged epochs come in increasing utime;
 *  - a published real-time solution is finite;
 *  - when nothing was dropped late and the ring never overflowed, the lagged
 *    epochs are bit for bit those of a reference navigator fed the same
 *    samples sorted by (utime, kind, arrival) (the forward pass of
 *    aidnav-smooth: src/navd/navd_core.c's header), and refuse as many samples.
 */
#include <inttypes.h>
#include <math.h>

#include "fuzz_common.h"
#include "navd.h"

#define MAXS 8192

static navd_t D;
static aidnav_t REF;
static lcmlog_t LG;
static navd_sample_t pushed[MAXS];
static int npushed;
static aidnav_solution_t ep[MAXS], ref_ep[MAXS];
static int nep, nref;

static void on_epoch(void *ctx, const navd_side_t *sd)
{
    (void)ctx;
    if (nep > 0)
        FUZZ_CHECK(sd->filt.utime > ep[nep - 1].utime, "lagged epoch at %" PRId64 " after %"
                   PRId64, sd->filt.utime, ep[nep - 1].utime);
    if (nep < MAXS) ep[nep] = sd->filt;
    nep++;
}

static int w_discard(void *c, uint64_t k, const uint8_t *r, size_t n)
{
    (void)c; (void)k; (void)r; (void)n;
    return 0;
}

static int r_none(void *c, uint64_t k, uint8_t *r, size_t n)
{
    (void)c; (void)k; (void)r; (void)n;
    return -1;
}

static int before(const navd_sample_t *a, const navd_sample_t *b)
{
    if (a->utime != b->utime) return a->utime < b->utime;
    if (a->kind != b->kind) return a->kind < b->kind;
    return a->seq < b->seq;
}

static int cmp_s(const void *x, const void *y)
{
    const navd_sample_t *a = x, *b = y;
    return before(a, b) ? -1 : before(b, a) ? 1 : 0;
}

static aidnav_status_t feed(aidnav_t *nav, const navd_sample_t *s)
{
    aidnav_fix_result_t res;
    switch (s->kind) {
    case SK_ATTITUDE: return aidnav_attitude(nav, &s->u.att);
    case SK_DEPTH: return aidnav_depth(nav, &s->u.depth);
    case SK_DVL: return aidnav_dvl(nav, &s->u.dvl);
    case SK_HEADING: return aidnav_heading(nav, &s->u.heading);
    default: return aidnav_fix(nav, &s->u.fix, &res);
    }
}

/* Bit-for-bit equality, field by field (no padding compared). */
static int same_bits(const aidnav_solution_t *a, const aidnav_solution_t *b)
{
#define F(x) (memcmp(&a->x, &b->x, sizeof a->x) == 0)
    return F(utime) && F(north) && F(east) && F(latitude) && F(longitude) && F(heading) &&
           F(sigma_north) && F(sigma_east) && F(cov_north_east) && F(sigma_heading) &&
           F(compass_error) && F(gyro_error) && F(fix_error_north) && F(fix_error_east) &&
           F(sigma_compass_error) && F(flags);
#undef F
}

static void check_ring(const navd_t *d)
{
    FUZZ_CHECK(d->ring_n <= NAVD_RING_CAP, "ring over capacity");
    for (uint32_t i = 1; i < d->ring_n; i++) {
        const navd_sample_t *a = &d->ring[(d->ring_head + i - 1) % NAVD_RING_CAP];
        const navd_sample_t *b = &d->ring[(d->ring_head + i) % NAVD_RING_CAP];
        FUZZ_CHECK(before(a, b), "ring not sorted at %u", i);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 2) return 0;
    double lag_s = data[0] % 8;
    int64_t grid_us = 1000000 / (1 + data[1] % 10);
    char path[64];
    fuzz_memfd(0, data + 2, size - 2, path);
    aidnav_config_t cfg;
    aidnav_config_default(&cfg);
    FUZZ_CHECK(navd_open(&D, &cfg, lag_s, NULL, 0) == 0, "navd_open: %s", D.err);
    D.on_epoch = on_epoch;
    npushed = nep = nref = 0;
    FUZZ_CHECK(lcmlog_open(&LG, path, NULL, NULL) == 0, "open: %s", LG.err);

    int have_tmsg = 0, have_grid = 0;
    int64_t t_msg = 0, now = 0, next_grid = 0, last_cutoff = INT64_MIN;
    uint64_t pushes = 0;
    lcmlog_event_t ev;
    while (lcmlog_next(&LG, &ev) == 1) {
        int k;
        for (k = 0; k < SK_N; k++)
            if (strcmp(ev.channel, smooth_kind_channel[k]) == 0) break;
        if (k == SK_N || !ev.data) continue;
        /* on_message's checks */
        if (ev.data_len < 8 || fuzz_be64(ev.data) != smooth_kind_hash(k)) continue;
        smooth_raw_t raw;
        if ((int)ev.data_len != smooth_kind_size(k) ||
            smooth_decode(k, ev.data, (int)ev.data_len, &raw) != (int)ev.data_len) continue;
        /* aidnav_navd.c:325 computes (double)(raw.utime - a->now): a signed
         * overflow for utimes far apart (UBSan, found here); restated
         * without it, so the fuzzer reaches past it */
        if (have_tmsg && ((double)raw.utime - (double)now) * 1e-6 > 600.0) continue;
        navd_sample_t s;
        memset(&s, 0, sizeof s);
        s.utime = raw.utime;
        s.kind = (uint8_t)k;
        smooth_sample_from_raw(&s.u, k, &raw, raw.utime);   /* navd's own conversion */
        uint64_t late_before = 0;
        for (int i = 0; i < SK_N; i++) late_before += D.count.late[i];
        s.seq = D.seq;                  /* what navd_push assigns */
        navd_push(&D, &s);
        pushes++;
        uint64_t late_after = 0;
        for (int i = 0; i < SK_N; i++) late_after += D.count.late[i];
        if (late_after == late_before && npushed < MAXS) pushed[npushed++] = s;
        check_ring(&D);
        if (!have_tmsg || raw.utime > t_msg) t_msg = raw.utime;
        if (!have_tmsg || t_msg > now) now = t_msg;
        have_tmsg = 1;
        navd_advance(&D, now);
        FUZZ_CHECK(D.have_cutoff && D.cutoff >= last_cutoff, "cutoff went back");
        last_cutoff = D.cutoff;
        /* publish_due */
        if (!have_grid) {
            next_grid = (now / grid_us + 1) * grid_us;
            have_grid = 1;
        }
        if (now - next_grid > 100 * grid_us) next_grid = (now / grid_us) * grid_us;
        while (next_grid <= now) {
            aidnav_solution_t sol;
            aidnav_deadreckon_t dr;
            int64_t newest = 0;
            if (navd_solution_at(&D, next_grid, &sol, &dr, &newest) == 0)
                FUZZ_CHECK(isfinite(sol.north) && isfinite(sol.east) && isfinite(sol.heading) &&
                           isfinite(sol.sigma_north) && isfinite(sol.sigma_east) &&
                           isfinite(sol.latitude) && isfinite(sol.longitude),
                           "real-time solution at %" PRId64 " not finite", next_grid);
            next_grid += grid_us;
        }
    }
    lcmlog_close(&LG);
    uint64_t msgs = 0, late = 0;
    for (int i = 0; i < SK_N; i++) msgs += D.count.messages[i], late += D.count.late[i];
    FUZZ_CHECK(msgs == pushes, "messages %" PRIu64 " != pushes %" PRIu64, msgs, pushes);
    navd_close(&D);
    FUZZ_CHECK(D.ring_n == 0, "ring not drained at close");
    if (late || D.count.overflow || npushed >= MAXS || nep >= MAXS) return 0;

    /* reference forward pass */
    qsort(pushed, (size_t)npushed, sizeof pushed[0], cmp_s);
    lkf_storage_t st = {NULL, w_discard, r_none, NULL};
    FUZZ_CHECK(aidnav_init(&REF, &cfg, &st) == AIDNAV_OK, "reference init");
    uint64_t steps = 0, refused = 0;
    for (int i = 0; i < npushed; i++) {
        aidnav_status_t r = feed(&REF, &pushed[i]);
        if (r == AIDNAV_E_NOT_INIT) continue;
        if (r != AIDNAV_OK) {
            refused++;
            continue;
        }
        uint64_t n = aidnav_record_count(&REF);
        if (n > steps) {
            aidnav_solution(&REF, &ref_ep[nref++]);
            steps = n;
        } else if (nref > 0 && pushed[i].utime == ref_ep[nref - 1].utime) {
            aidnav_solution(&REF, &ref_ep[nref - 1]);
        }
    }
    FUZZ_CHECK(refused == D.count.refused, "navd refused %" PRIu64 ", the forward pass %" PRIu64,
               D.count.refused, refused);
    FUZZ_CHECK(nep == nref, "navd made %d lagged epochs, the forward pass %d", nep, nref);
    for (int i = 0; i < nep; i++)
        FUZZ_CHECK(same_bits(&ep[i], &ref_ep[i]),
                   "lagged epoch %d (utime %" PRId64 ") differs from the forward pass", i,
                   ep[i].utime);
    return 0;
}
