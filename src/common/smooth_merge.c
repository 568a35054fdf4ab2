/*
 * smooth_merge.c — merge any number of LCM logs into one stream of samples
 * in time-of-validity order, with a bounded reorder buffer.
 *
 * Why a reorder buffer: a log is written in order of *reception*, but the
 * navigator needs samples in order of *validity* (utime).  Position fixes
 * reach the vessel's log seconds after their acoustic reply, and a channel's
 * utimes may step back.  Samples wait in a min-heap keyed by (utime, kind,
 * arrival) until no log can still deliver an earlier one: a sample leaves
 * when its utime <= min over the unfinished logs of (newest utime read from
 * that log) - window.  The log read next is always the unfinished one whose
 * newest utime is smallest, so the logs advance together and the heap holds
 * about window x total sample rate entries (30 s x 67 Hz = 2000), never more
 * than SMOOTH_HEAP_CAP.  A sample later than that (utime below one already
 * handed out) is dropped and counted: the navigator cannot go back in time.
 *
 * Time stamps: every sample is judged against its own log before anything
 * moves (src/common/utime_judge.h states the rule): zero, negative, outside
 * 1980..2100, more than max_jump behind the log, or ahead of it by more
 * than `step` without the log's next samples confirming the jump: refused
 * and counted as implausible by itself; the log's frontier, its channels'
 * last utimes and the reorder window do not move.  A confirmed jump (a
 * logging gap: every channel moves) passes through to the navigator.
 *
 * Ties: at equal utime the order is attitude, depth, DVL, heading, fix
 * (held values first, then the samples that make a filter step), then
 * arrival — so the result does not depend on how the sensors are split over
 * logs (tested bit for bit).
 *
 * Decoding: a message on a contract input channel must carry its type's
 * fingerprint (the first 8 bytes, lcm-gen's hash); another fingerprint is
 * refused and counted as "another message type" (a log written with other
 * .lcm definitions must not be misread); the right fingerprint with a data
 * length that does not fit the fixed-size type is a corrupt length field:
 * the reader resynchronises inside it (lcmlog_reject).
 */
#include "smooth.h"

#include <inttypes.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "smooth_decode.h"

#define DEG (M_PI / 180.0)

#define CH_ATT "ATTITUDE"
#define CH_DEP "DEPTH"
#define CH_DVL "DVL"
#define CH_HDG "HEADING"
#define CH_FIX "POSITION_FIX"
const char *const smooth_kind_channel[SK_N] = {CH_ATT, CH_DEP, CH_DVL, CH_HDG, CH_FIX};
static const char *const output_channels[] = {"NAV_TRUTH", "NAV_DEADRECKON", "NAV_FILTERED",
                                              "NAV_SMOOTHED"};

static int64_t be64(const uint8_t *p)
{
    uint64_t v;
    memcpy(&v, p, 8);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    v = __builtin_bswap64(v);
#elif !(defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__)
    v = 0;
    for (int i = 0; i < 8; i++) v = (v << 8) | p[i];
#endif
    return (int64_t)v;
}

/* A per-event message: to stderr, or whole to m->say (smooth.h). */
static void merge_say(smooth_merge_t *m, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void merge_say(smooth_merge_t *m, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    if (!m->say) {
        vfprintf(stderr, fmt, ap);
    } else {
        char line[4096];
        vsnprintf(line, sizeof line, fmt, ap);
        m->say(m->say_ctx, line);
    }
    va_end(ap);
}

static void on_bad(void *ctx, const char *path, uint64_t off, uint64_t len, const char *why)
{
    smooth_merge_t *m = ctx;
    m->corrupt_spans++;
    m->corrupt_bytes += len;
    if (!m->quiet_errors)
        merge_say(m, "%s: byte %" PRIu64 ": %s; skipped %" PRIu64 " bytes\n", path, off,
                why, len);
}

/* ---- the reorder buffer, ordered by (utime, kind, seq) ----
 *
 * Samples stay in slot[] while held; only their 16-byte keys move.  A key
 * not before the newest key of the run (the common case: a log is mostly in
 * time order) is appended to the run, a FIFO that is sorted by
 * construction (SMOOTH_RUN_CAP keys, 256 kB: a full run sends the next
 * keys to the heap); any other key goes to a binary min-heap.  The next sample
 * out is the smaller of the run's head and the heap's top.  The order is
 * total (seq is unique), so the samples leave in exactly the order a single
 * heap of samples gives. */

static inline int key_before(const smooth_key_t *a, const smooth_key_t *b)
{
    return a->utime != b->utime ? a->utime < b->utime : a->ks < b->ks;
}

static void held_push(smooth_merge_t *m, const smooth_sample_t *s)
{
    uint32_t sl = m->free_slot[--m->nfree];
    m->slot[sl] = *s;
    smooth_key_t k = {s->utime, (uint64_t)s->kind << 61 | s->seq << 17 | sl};
    m->heap_n++;
    if (m->run_n == 0 ||
        (m->run_n < SMOOTH_RUN_CAP &&
         !key_before(&k, &m->run[(m->run_head + m->run_n - 1) & (SMOOTH_RUN_CAP - 1)]))) {
        m->run[(m->run_head + m->run_n++) & (SMOOTH_RUN_CAP - 1)] = k;
        return;
    }
    uint32_t i = m->hp_n++;
    while (i > 0) {
        uint32_t p = (i - 1) / 2;
        if (!key_before(&k, &m->heap[p])) break;
        m->heap[i] = m->heap[p];
        i = p;
    }
    m->heap[i] = k;
}

/* The smallest key held (heap_n > 0). */
static const smooth_key_t *held_min(const smooth_merge_t *m)
{
    const smooth_key_t *r = m->run_n ? &m->run[m->run_head] : NULL;
    if (m->hp_n && (!r || key_before(&m->heap[0], r))) return &m->heap[0];
    return r;
}

static void held_pop(smooth_merge_t *m, smooth_sample_t *out)
{
    smooth_key_t top;
    const smooth_key_t *r = m->run_n ? &m->run[m->run_head] : NULL;
    if (r && !(m->hp_n && key_before(&m->heap[0], r))) {
        top = *r;
        m->run_head = (m->run_head + 1) & (SMOOTH_RUN_CAP - 1);
        m->run_n--;
    } else {
        top = m->heap[0];
        smooth_key_t last = m->heap[--m->hp_n];
        uint32_t i = 0, n = m->hp_n;
        for (;;) {
            uint32_t c = 2 * i + 1;
            if (c >= n) break;
            if (c + 1 < n && key_before(&m->heap[c + 1], &m->heap[c])) c++;
            if (!key_before(&m->heap[c], &last)) break;
            m->heap[i] = m->heap[c];
            i = c;
        }
        if (n > 0) m->heap[i] = last;
    }
    uint32_t sl = (uint32_t)(top.ks & (SMOOTH_HEAP_CAP - 1));
    *out = m->slot[sl];
    m->free_slot[m->nfree++] = sl;
    m->heap_n--;
#if defined(__GNUC__)
    /* the next one out is most likely the run's head: written a reorder
     * window ago, out of the cache by now; fetched while the navigator
     * works on this one */
    if (m->run_n) {
        const char *nx = (const char *)&m->slot[m->run[m->run_head].ks & (SMOOTH_HEAP_CAP - 1)];
        __builtin_prefetch(nx);
        __builtin_prefetch(nx + sizeof(smooth_sample_t) - 1);
    }
#endif
}

int smooth_merge_open(smooth_merge_t *m, int nlogs, const char *const *paths,
                      const int64_t *offset_us, double window_s)
{
    memset(m, 0, sizeof *m);
    if (nlogs < 1 || nlogs > SMOOTH_MAX_LOGS) {
        snprintf(m->err, sizeof m->err, "between 1 and %d logs, not %d", SMOOTH_MAX_LOGS, nlogs);
        return -1;
    }
    m->slot = malloc(sizeof(smooth_sample_t) * SMOOTH_HEAP_CAP);
    m->run = malloc(sizeof(smooth_key_t) * SMOOTH_RUN_CAP);
    m->heap = malloc(sizeof(smooth_key_t) * SMOOTH_HEAP_CAP);
    m->free_slot = malloc(sizeof(uint32_t) * SMOOTH_HEAP_CAP);
    if (!m->slot || !m->run || !m->heap || !m->free_slot) {
        snprintf(m->err, sizeof m->err, "out of memory for the reorder buffer");
        return -1;
    }
    /* slots handed out from 0 up, the most recently freed first (few pages touched) */
    for (uint32_t i = 0; i < SMOOTH_HEAP_CAP; i++) m->free_slot[i] = SMOOTH_HEAP_CAP - 1u - i;
    m->nfree = SMOOTH_HEAP_CAP;
    m->window_us = (int64_t)llround(window_s * 1e6);
    for (int k = 0; k < SK_N; k++) {
        m->kind_size[k] = smooth_kind_size(k);
        m->kind_hash[k] = smooth_kind_hash(k);
    }
    for (int i = 0; i < nlogs; i++) {
        m->log[i] = malloc(sizeof(lcmlog_t));
        if (!m->log[i]) {
            snprintf(m->err, sizeof m->err, "out of memory for log %s", paths[i]);
            return -1;
        }
        m->nlogs = i + 1;
        if (lcmlog_open(m->log[i], paths[i], on_bad, m) != 0) {
            snprintf(m->err, sizeof m->err, "%s", m->log[i]->err);
            return -1;
        }
        if (m->log[i]->size == 0) {
            snprintf(m->err, sizeof m->err, "%s: empty file (0 bytes), not an LCM log", paths[i]);
            return -1;
        }
        m->path[i] = paths[i];
        m->offset_us[i] = offset_us ? offset_us[i] : 0;
        m->frontier[i] = INT64_MIN;
        uj_config_t jc = {(int64_t)(SMOOTH_UJ_STEP_S * 1e6), (int64_t)(SMOOTH_UJ_MAX_JUMP_S * 1e6),
                          SMOOTH_UJ_CONFIRM};
        uj_init(&m->judge[i], &jc);
        for (int k = 0; k < SK_N; k++) m->last_utime[i][k] = INT64_MIN;
        if (m->log[i]->size != UINT64_MAX) m->total_bytes += m->log[i]->size;
    }
    return 0;
}

/* (name: len bytes and its NUL; the table's names are NUL-padded buffers
 * of LCMLOG_CHANNEL_MAX + 1 >= len + 1 bytes) */
static void count_channel(smooth_merge_t *m, const char *name, uint32_t len, int *hint)
{
    if (hint && *hint) {
        m->chan[*hint - 1].count++;
        return;
    }
    for (int i = 0; i < m->nchan; i++)
        if (m->chan[i].name[0] == name[0] && memcmp(m->chan[i].name, name, len + 1u) == 0) {
            m->chan[i].count++;
            if (hint) *hint = i + 1;
            return;
        }
    if (m->nchan < SMOOTH_MAX_CHANNELS) {
        snprintf(m->chan[m->nchan].name, sizeof m->chan[0].name, "%s", name);
        m->chan[m->nchan++].count = 1;
        if (hint) *hint = m->nchan;
    } else {
        m->chan_other++;
    }
}

/* The input kind of a channel name (len bytes), SK_N for none.  The names'
 * lengths differ (a duplicate case would not compile): one fixed-size
 * compare. */
static int kind_of_channel(const char *ch, uint32_t len)
{
    switch (len) {
#define KIND(name, kind) case sizeof name - 1: return memcmp(ch, name, sizeof name - 1) == 0 ? kind : SK_N
    KIND(CH_ATT, SK_ATTITUDE);
    KIND(CH_DEP, SK_DEPTH);
    KIND(CH_DVL, SK_DVL);
    KIND(CH_HDG, SK_HEADING);
    KIND(CH_FIX, SK_FIX);
#undef KIND
    default: return SK_N;
    }
}

/* Decode one event into *s: 1 sample, 0 nothing (ignored, refused, counted). */
static int decode_event(smooth_merge_t *m, int li, const lcmlog_event_t *ev, smooth_sample_t *s)
{
    const int k = kind_of_channel(ev->channel, ev->channel_len);
    if (k == SK_N) {
        size_t j;
        for (j = 0; j < sizeof output_channels / sizeof output_channels[0]; j++)
            if (strcmp(ev->channel, output_channels[j]) == 0) break;
        count_channel(m, ev->channel, ev->channel_len,
                      j < sizeof output_channels / sizeof output_channels[0] ? &m->output_chan[j] : NULL);
        if (j < sizeof output_channels / sizeof output_channels[0]) m->ignored_events++;
        else m->unknown_events++;
        if (!ev->data) m->large_events++;
        return 0;
    }
    int need = m->kind_size[k];
    int64_t want = m->kind_hash[k];
    if (!ev->data) {
        /* over LCMLOG_LOAD_MAX, not loaded: cannot be this fixed-size type;
         * refused like any wrong length, the reader resynchronises inside */
        char why[LCMLOG_REASON_MAX];
        snprintf(why, sizeof why, "corrupt data length %u on %.160s (%s is %d bytes; over the"
                 " %u-byte load limit, not read)", ev->data_len, ev->channel,
                 smooth_kind_type(k), need, LCMLOG_LOAD_MAX);
        m->bad_length[k]++;
        lcmlog_reject(m->log[li], why);
        return 0;
    }
    if (ev->data_len < 8 || be64(ev->data) != want) {
        m->wrong_type[k]++;
        if (!m->wrong_type_reported[li][k] && !m->quiet_errors) {
            char got[40] = "none (shorter than 8 bytes)";
            if (ev->data_len >= 8)
                snprintf(got, sizeof got, "0x%016" PRIx64, (uint64_t)be64(ev->data));
            merge_say(m, "%s: byte %" PRIu64 ": event %" PRId64 " on %s has fingerprint %s,"
                    " not %s's 0x%016" PRIx64 ": written with another message type; refused"
                    " (further ones on this channel are only counted)\n",
                    m->path[li], ev->offset, ev->eventnum, ev->channel, got, smooth_kind_type(k),
                    (uint64_t)want);
        }
        m->wrong_type_reported[li][k] = 1;
        return 0;
    }
    if ((int)ev->data_len != need) {
        char why[LCMLOG_REASON_MAX];
        snprintf(why, sizeof why, "corrupt data length %u on %s (%s is %d bytes)",
                 ev->data_len, ev->channel, smooth_kind_type(k), need);
        m->bad_length[k]++;
        lcmlog_reject(m->log[li], why);
        return 0;
    }
    count_channel(m, ev->channel, ev->channel_len, &m->kind_chan[k]);
    smooth_raw_t raw;
    int r = smooth_decode(k, ev->data, (int)ev->data_len, &raw);
    if (r != (int)ev->data_len) {     /* cannot happen after the checks above */
        m->bad_length[k]++;
        return 0;
    }
    s->utime = uj_add_sat(raw.utime, m->offset_us[li]);   /* saturated: judged implausible */
    smooth_sample_from_raw(&s->u, k, &raw, s->utime);
    s->kind = (uint8_t)k;
    s->log = (uint16_t)li;
    s->offset = ev->offset;
    s->seq = m->seq++;
    return 1;
}

void smooth_sample_from_raw(smooth_sample_u *u, int kind, const smooth_raw_t *raw, int64_t utime)
{
    memset(u, 0, sizeof *u);
    switch (kind) {
    case SK_ATTITUDE:
        u->att.utime = utime;
        u->att.roll = raw->v[0];
        u->att.pitch = raw->v[1];
        for (int i = 0; i < 3; i++) u->att.rate[i] = raw->v[2 + i];
        break;
    case SK_DEPTH:
        u->depth.utime = utime;
        u->depth.depth = raw->v[0];
        break;
    case SK_DVL:
        u->dvl.utime = utime;
        for (int i = 0; i < 3; i++) u->dvl.velocity[i] = raw->v[i];
        u->dvl.bottom_lock = raw->flag;
        break;
    case SK_HEADING:
        u->heading.utime = utime;
        u->heading.heading = raw->v[0];
        break;
    default:
        u->fix.utime = utime;
        u->fix.latitude = raw->v[0] * DEG;
        u->fix.longitude = raw->v[1] * DEG;
        u->fix.depth = raw->v[2];
        u->fix.slant_range = raw->v[3];
        u->fix.sigma_north = raw->v[4];
        u->fix.sigma_east = raw->v[5];
        break;
    }
}

/* Hand out the heap's minimum, or drop it when it is later than allowed. */
static int emit(smooth_merge_t *m, smooth_sample_t *s)
{
    held_pop(m, s);
    m->have_out = 1;
    m->last_out = s->utime;
    m->last_out_kind = s->kind;
    m->used[s->kind]++;
    return 1;
}

int smooth_merge_set_judge(smooth_merge_t *m, double step_s, double max_jump_s, int confirm)
{
    uj_config_t jc;
    if (!(step_s > 0.0 && step_s <= max_jump_s && max_jump_s <= 1e9)) {
        snprintf(m->err, sizeof m->err, "time-stamp judge: want 0 < step (%g s) <= max_jump "
                 "(%g s) <= 1e9 s", step_s, max_jump_s);
        return -1;
    }
    jc.step_us = (int64_t)llround(step_s * 1e6);
    jc.max_jump_us = (int64_t)llround(max_jump_s * 1e6);
    jc.confirm = confirm;
    for (int i = 0; i < m->nlogs; i++)
        if (uj_init(&m->judge[i], &jc) != 0) {
            snprintf(m->err, sizeof m->err, "time-stamp judge: confirm wants 1..%d samples, "
                     "not %d", UJ_CONFIRM_MAX, confirm);
            return -1;
        }
    return 0;
}

/* A sample the judge refused: counted, the first few said. */
static void refuse(smooth_merge_t *m, int li, const smooth_sample_t *s, int verdict)
{
    m->implausible[s->kind]++;
    if (m->quiet_errors || m->implausible_reported >= 5) return;
    m->implausible_reported++;
    merge_say(m, "%s: byte %" PRIu64 ": %s sample at utime %" PRId64 ": implausible time "
            "stamp (%s); refused%s\n", m->path[li], s->offset, smooth_kind_channel[s->kind],
            s->utime, uj_verdict_str(verdict),
            m->implausible_reported == 5 ? " (further ones only counted)" : "");
}

/* A sample the judge accepted: into the reorder buffer (or late). */
static void take(smooth_merge_t *m, int li, const smooth_sample_t *s)
{
    if (s->utime < m->last_utime[li][s->kind]) m->out_of_order[s->kind]++;
    else m->last_utime[li][s->kind] = s->utime;
    if (s->utime > m->frontier[li]) m->frontier[li] = s->utime;
    /* later than what was handed out in the (utime, kind) order: a sample
     * of a lower kind at the last utime counts as late too, so the output
     * never depends on how the sensors are split over logs */
    if (m->have_out && (s->utime < m->last_out ||
                        (s->utime == m->last_out && s->kind < m->last_out_kind))) {
        m->late[s->kind]++;
        if (!m->quiet_errors && m->late[s->kind] <= 3)
            merge_say(m, "%s: byte %" PRIu64 ": %s sample at utime %" PRId64
                    " arrived more than the reorder window (%.1f s) late; dropped%s\n",
                    m->path[li], s->offset, smooth_kind_channel[s->kind], s->utime,
                    (double)m->window_us * 1e-6,
                    m->late[s->kind] == 3 ? " (further ones only counted)" : "");
        return;
    }
    held_push(m, s);
}

/* The held samples a judge call decided, in arrival order. */
static void decided(smooth_merge_t *m, int li, const uj_result_t *r)
{
    for (int i = 0; i < r->n; i++) {
        const smooth_sample_t *h = &m->held[li][r->done[i].slot];
        if (r->done[i].verdict == UJ_ACCEPT) take(m, li, h);
        else refuse(m, li, h, r->done[i].verdict);
    }
}

int smooth_merge_next(smooth_merge_t *m, smooth_sample_t *out)
{
    for (;;) {
        /* the unfinished log with the oldest frontier */
        int li = -1;
        int64_t low = INT64_MAX;
        for (int i = 0; i < m->nlogs; i++)
            if (!m->done[i] && (li < 0 || m->frontier[i] < low)) {
                li = i;
                low = m->frontier[i];
            }
        if (m->heap_n > 0) {
            if (li < 0) return emit(m, out);
            if (held_min(m)->utime <= uj_sub_sat(low, m->window_us)) return emit(m, out);
            /* room for one event and every held sample it may release */
            if (m->heap_n >= SMOOTH_HEAP_CAP - UJ_HOLD_MAX - 1) {
                m->heap_full++;
                return emit(m, out);
            }
        } else if (li < 0) {
            return 0;
        }
        lcmlog_event_t ev;
        int r = lcmlog_next(m->log[li], &ev);
        if (r < 0) {
            snprintf(m->err, sizeof m->err, "%s", m->log[li]->err);
            return -1;
        }
        uj_result_t jr;
        if (r == 0) {
            uj_finish(&m->judge[li], &jr);
            decided(m, li, &jr);
            m->done[li] = 1;
            continue;
        }
        smooth_sample_t s;
        if (m->seq >= SMOOTH_SEQ_MAX) {     /* 1.7e13 samples: not in this universe's logs */
            snprintf(m->err, sizeof m->err, "%s: byte %" PRIu64 ": more than %llu samples, the "
                     "reorder buffer's sequence numbers are exhausted", m->path[li], ev.offset,
                     (unsigned long long)SMOOTH_SEQ_MAX);
            return -1;
        }
        if (!decode_event(m, li, &ev, &s)) continue;
        uj_judge(&m->judge[li], s.utime, s.kind, &jr);
        decided(m, li, &jr);
        if (jr.verdict == UJ_HOLD) m->held[li][jr.slot] = s;
        else if (jr.verdict == UJ_ACCEPT) take(m, li, &s);
        else refuse(m, li, &s, jr.verdict);
    }
}

void smooth_merge_print_utime(const smooth_merge_t *m, FILE *f)
{
    uint64_t n[UJ_NVERDICT] = {0}, jumps = 0, total = 0;
    int64_t largest = 0;
    for (int i = 0; i < m->nlogs; i++) {
        for (int v = UJ_ZERO; v < UJ_NVERDICT; v++) n[v] += m->judge[i].refused[v];
        jumps += m->judge[i].jumps;
        if (m->judge[i].largest_jump_us > largest) largest = m->judge[i].largest_jump_us;
    }
    for (int k = 0; k < SK_N; k++) total += m->implausible[k];
    fprintf(f, "  time stamps: %" PRIu64 " implausible refused (%" PRIu64 " zero or negative, %"
            PRIu64 " outside 1980..2100, %" PRIu64 " ahead of their log unconfirmed, %" PRIu64
            " more than %.0f s behind it); %" PRIu64 " confirmed jump%s forward", total,
            n[UJ_ZERO], n[UJ_CALENDAR], n[UJ_AHEAD], n[UJ_PAST],
            m->nlogs ? (double)m->judge[0].cfg.max_jump_us * 1e-6 : 0.0, jumps,
            jumps == 1 ? "" : "s");
    if (jumps) fprintf(f, " (largest %.1f s)", (double)largest * 1e-6);
    fprintf(f, "\n");
}

double smooth_merge_progress(const smooth_merge_t *m)
{
    if (m->total_bytes == 0) return 0.0;
    uint64_t done = 0;
    for (int i = 0; i < m->nlogs; i++) done += lcmlog_tell(m->log[i]);
    return (double)done / (double)m->total_bytes;
}

void smooth_merge_close(smooth_merge_t *m)
{
    for (int i = 0; i < m->nlogs; i++) {
        if (m->log[i]) lcmlog_close(m->log[i]);
        free(m->log[i]);
        m->log[i] = NULL;
    }
    free(m->slot);
    free(m->run);
    free(m->heap);
    free(m->free_slot);
    m->slot = NULL;
    m->run = m->heap = NULL;
    m->free_slot = NULL;
}
