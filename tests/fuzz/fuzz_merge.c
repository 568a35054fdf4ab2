/*
 * fuzz_merge.c — merge + decode (src/common/smooth_merge.c, smooth_decode.c,
 * the lcm-gen decoders, the reader) on two arbitrary logs.
 *
 * Input: u32 little-endian n, then the first log (n mod the rest bytes),
 * then the second.  Seeds: slices of fixtures/mission-small (vehicle,
 * vessel).  Both logs are merged as (A, B) and as (B, A).
 *
 * Invariants:
 *  - samples come in (utime, kind) order (the merge's promise: never back in
 *    time, ties in kind order), each of a known kind, from a real log, at an
 *    offset where that log has an event of the sample's channel;
 *  - counts: per log, the reader's accepted events are exactly the samples
 *    handed out + dropped late + refused by the time-stamp judge + other
 *    fingerprints + ignored + unknown channels; every bad length was refused back to the reader; per-kind
 *    counts of the samples equal used[]; the bad spans the merge counted
 *    equal the readers';
 *  - symmetry: when neither order dropped anything (no late sample, no full
 *    heap, no implausible time stamp), both orders give the same samples in the same order up to ties
 *    of equal (utime, kind) (smooth_merge.c: the result does not depend on
 *    how the sensors are split over logs).
 */
#include <inttypes.h>

#include "fuzz_common.h"
#include "smooth.h"

#define MAXOUT 20000

static smooth_merge_t M;
static smooth_sample_t outs[2][MAXOUT];
static int nout[2];

typedef struct { uint64_t late, heap_full, tie_inversions, implausible; } run_info_t;

static int cmp_sample(const void *a, const void *b)
{
    const smooth_sample_t *x = a, *y = b;
    if (x->utime != y->utime) return x->utime < y->utime ? -1 : 1;
    if (x->kind != y->kind) return x->kind < y->kind ? -1 : 1;
    return memcmp(&x->u, &y->u, sizeof x->u);
}

static void run(int which, const char *p0, const char *p1, const uint8_t *d0, size_t n0,
                const uint8_t *d1, size_t n1, run_info_t *info)
{
    const char *paths[2] = {p0, p1};
    const uint8_t *datas[2] = {d0, d1};
    size_t sizes[2] = {n0, n1};
    nout[which] = 0;
    int r = smooth_merge_open(&M, 2, paths, NULL, 30.0);
    if (n0 == 0 || n1 == 0) {
        FUZZ_CHECK(r != 0 && strstr(M.err, "empty file"), "an empty log must be refused: %s", M.err);
        smooth_merge_close(&M);
        return;
    }
    FUZZ_CHECK(r == 0, "open: %s", M.err);
    M.quiet_errors = 1;
    smooth_sample_t s;
    uint64_t per_kind[SK_N] = {0};
    int have = 0;
    smooth_sample_t prev;
    memset(&prev, 0, sizeof prev);
    while ((r = smooth_merge_next(&M, &s)) == 1) {
        FUZZ_CHECK(s.kind < SK_N && s.log < 2, "kind %u log %u", s.kind, s.log);
        /* FUZZ_ALLOW_LATE_TIE=1 (exploration only, never in the replay): a
         * late sample at the utime just handed out, of a lower kind, is let
         * through (known: tests/fuzz/regress/merge/late-sample-at-equal-utime-*) */
        if (have && s.utime == prev.utime && s.kind < prev.kind && getenv("FUZZ_ALLOW_LATE_TIE"))
            info->tie_inversions++;
        else if (have)
            FUZZ_CHECK(s.utime > prev.utime || (s.utime == prev.utime && s.kind >= prev.kind),
                       "out of order: utime %" PRId64 " kind %u after %" PRId64 " kind %u",
                       s.utime, s.kind, prev.utime, prev.kind);
        /* the sample's event is in its log, on its channel */
        const uint8_t *d = datas[s.log];
        const char *ch = smooth_kind_channel[s.kind];
        size_t cl = strlen(ch);
        FUZZ_CHECK(s.offset + LCMLOG_HEADER + cl <= sizes[s.log] &&
                   fuzz_be32(d + s.offset) == LCMLOG_SYNC &&
                   fuzz_be32(d + s.offset + 20) == cl &&
                   memcmp(d + s.offset + LCMLOG_HEADER, ch, cl) == 0,
                   "sample at byte %" PRIu64 " of log %u is not a %s event", s.offset, s.log, ch);
        per_kind[s.kind]++;
        prev = s;
        have = 1;
        if (nout[which] < MAXOUT) outs[which][nout[which]++] = s;
    }
    FUZZ_CHECK(r == 0, "read error on a memory file: %s", M.err);
    uint64_t events = 0, rejected = 0, spans = 0, bytes = 0, used = 0, late = 0, wrong = 0,
             implausible = 0,
             badlen = 0;
    for (int i = 0; i < 2; i++) {
        events += M.log[i]->events;
        rejected += M.log[i]->rejected;
        spans += M.log[i]->bad_spans;
        bytes += M.log[i]->bad_bytes;
    }
    for (int k = 0; k < SK_N; k++) {
        FUZZ_CHECK(per_kind[k] == M.used[k], "kind %d: %" PRIu64 " samples, used says %" PRIu64,
                   k, per_kind[k], M.used[k]);
        used += M.used[k];
        late += M.late[k];
        implausible += M.implausible[k];
        wrong += M.wrong_type[k];
        badlen += M.bad_length[k];
    }
    FUZZ_CHECK(badlen == rejected, "bad lengths %" PRIu64 " but %" PRIu64 " refused to the reader",
               badlen, rejected);
    FUZZ_CHECK(events == used + late + implausible + wrong + M.ignored_events + M.unknown_events,
               "events %" PRIu64 " != used %" PRIu64 " + late %" PRIu64 " + implausible %" PRIu64
               " + wrong type %" PRIu64 " + ignored %" PRIu64 " + unknown %" PRIu64, events, used,
               late, implausible, wrong, M.ignored_events, M.unknown_events);
    FUZZ_CHECK(spans == M.corrupt_spans && bytes == M.corrupt_bytes, "bad-span counts differ");
    FUZZ_CHECK(M.heap_n == 0, "samples left in the heap");
    info->late += late;
    info->implausible += implausible;
    info->heap_full += M.heap_full;
    smooth_merge_close(&M);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 4) return 0;
    uint32_t n = (uint32_t)data[0] | (uint32_t)data[1] << 8 | (uint32_t)data[2] << 16 |
                 (uint32_t)data[3] << 24;
    const uint8_t *a = data + 4;
    size_t rest = size - 4, na = rest ? n % (rest + 1) : 0, nb = rest - na;
    const uint8_t *b = a + na;
    char pa[64], pb[64];
    fuzz_memfd(0, a, na, pa);
    fuzz_memfd(1, b, nb, pb);
    run_info_t i0 = {0, 0, 0, 0}, i1 = {0, 0, 0, 0};
    run(0, pa, pb, a, na, b, nb, &i0);
    run(1, pb, pa, b, nb, a, na, &i1);
    if (i0.late || i1.late || i0.heap_full || i1.heap_full || i0.tie_inversions ||
        i1.tie_inversions || i0.implausible || i1.implausible) return 0;
    FUZZ_CHECK(nout[0] == nout[1], "(A,B) gave %d samples, (B,A) %d", nout[0], nout[1]);
    for (int w = 0; w < 2; w++) {
        for (int i = 0; i < nout[w]; i++) outs[w][i].log = 0, outs[w][i].seq = 0,
                                          outs[w][i].offset = 0;
        /* sort within runs of equal (utime, kind) only: the order is checked */
        int i = 0;
        while (i < nout[w]) {
            int j = i + 1;
            while (j < nout[w] && outs[w][j].utime == outs[w][i].utime &&
                   outs[w][j].kind == outs[w][i].kind) j++;
            qsort(&outs[w][i], (size_t)(j - i), sizeof outs[w][0], cmp_sample);
            i = j;
        }
    }
    for (int i = 0; i < nout[0]; i++)
        FUZZ_CHECK(cmp_sample(&outs[0][i], &outs[1][i]) == 0,
                   "sample %d differs between (A,B) and (B,A): utime %" PRId64 " kind %u vs %"
                   PRId64 " kind %u", i, outs[0][i].utime, outs[0][i].kind, outs[1][i].utime,
                   outs[1][i].kind);
    return 0;
}
