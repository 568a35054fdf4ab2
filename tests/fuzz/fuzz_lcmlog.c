/*
 * fuzz_lcmlog.c — the LCM log reader (src/common/lcmlog.c) on damaged logs.
 *
 * Input, first byte (mode):
 *   bit 0 = 0: the rest of the input is the log, as it is;
 *   bit 0 = 1: the rest is a list of edits applied to a valid seed log
 *              (build/fuzz/seeds/lcmlog-seed.lcmlog, the first events of
 *              fixtures/mission-small/vehicle.lcmlog): byte flips, 32-bit
 *              overwrites (length fields), insertions, deletions, a
 *              truncation, copies of byte ranges;
 *   bit 1 = 1: the log is read through a pipe (file size unknown) instead
 *              of a memfd (size known).
 * The reader is driven as a typed caller drives it (smooth_merge.c): an
 * event whose (channel, data_len) is not one of the seed's is refused with
 * lcmlog_reject.
 *
 * Invariants (each failure aborts with the reason):
 *  - events come in increasing file offset; accepted events and reported bad
 *    spans tile the file exactly (every byte is in one or the other), and
 *    the reader's counters equal what was returned and reported;
 *  - edit mode: every seed event whose bytes survived the edits intact is
 *    returned at its new offset, unless the reader's rules make the loss
 *    undecidable: a plausible event header starts inside its data (rule 1:
 *    its length may be the corrupt one), or it lies inside an accepted
 *    event of a seed (channel, length) pair that is not itself a seed event
 *    (a forged event that no reader can tell from a real one).
 */
#include <fcntl.h>
#include <inttypes.h>

#include "fuzz_common.h"
#include "lcmlog.h"

#define MAXEV 4096
#define MAXSPANS 8192
#define OUT_MAX (1u << 20)

static lcmlog_t LG;
static uint8_t *seed;
static size_t seed_n;
static struct { uint64_t off, len; } sev[MAXEV];   /* seed events */
static int nsev;
static struct { char ch[LCMLOG_CHANNEL_MAX + 1]; uint32_t dl; } typed[32];
static int ntyped;

static uint8_t out[OUT_MAX];
static int32_t origin[OUT_MAX];      /* seed byte of out[i], -1: changed/new */
static int64_t where_[OUT_MAX];      /* out position of seed byte j, -1: gone */
static size_t out_n;

typedef struct { uint64_t off, len; int kind; } piece_t;   /* 0 event, 1 bad */
static piece_t pieces[MAXSPANS + MAXEV * 4];
static int npieces;
static uint64_t bad_cb_spans, bad_cb_bytes;

static void on_bad(void *ctx, const char *path, uint64_t off, uint64_t len, const char *why)
{
    (void)ctx; (void)path;
    FUZZ_CHECK(why && why[0] && !strchr(why, '\n'), "bad-span reason must be one line");
    FUZZ_CHECK(len > 0, "empty bad span at %" PRIu64, off);
    bad_cb_spans++;
    bad_cb_bytes += len;
    if (npieces < (int)(sizeof pieces / sizeof pieces[0]))
        pieces[npieces++] = (piece_t){off, len, 1};
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc; (void)argv;
    if (seed) return 0;
    seed = fuzz_slurp(FUZZ_SEEDS "/lcmlog-seed.lcmlog", &seed_n);
    size_t o = 0;
    while (o + LCMLOG_HEADER <= seed_n && nsev < MAXEV) {
        uint32_t cl = fuzz_be32(seed + o + 20), dl = fuzz_be32(seed + o + 24);
        sev[nsev].off = o;
        sev[nsev].len = LCMLOG_HEADER + cl + dl;
        int t;
        for (t = 0; t < ntyped; t++)
            if (typed[t].dl == dl && strlen(typed[t].ch) == cl &&
                memcmp(typed[t].ch, seed + o + LCMLOG_HEADER, cl) == 0) break;
        if (t == ntyped && ntyped < 32) {
            memcpy(typed[ntyped].ch, seed + o + LCMLOG_HEADER, cl);
            typed[ntyped].ch[cl] = 0;
            typed[ntyped++].dl = dl;
        }
        o += sev[nsev].len;
        nsev++;
    }
    if (o != seed_n || seed_n >= OUT_MAX / 2) {
        fprintf(stderr, "fuzz: the seed log is not a clean log under 512 KB\n");
        abort();
    }
    return 0;
}

static int is_typed(const char *ch, uint32_t dl)
{
    for (int t = 0; t < ntyped; t++)
        if (typed[t].dl == dl && strcmp(typed[t].ch, ch) == 0) return 1;
    return 0;
}

/* Plausible header at out[i] (the reader's check_header, restated). */
static int plausible(size_t i)
{
    if (i + LCMLOG_HEADER > out_n) return 0;
    const uint8_t *p = out + i;
    if (fuzz_be32(p) != LCMLOG_SYNC || fuzz_be64(p + 4) < 0) return 0;
    uint32_t c = fuzz_be32(p + 20), d = fuzz_be32(p + 24);
    if (c < 1 || c > LCMLOG_CHANNEL_MAX || d > LCMLOG_DATA_MAX) return 0;
    if (i + LCMLOG_HEADER + c > out_n) return 0;
    for (uint32_t k = 0; k < c; k++)
        if (p[LCMLOG_HEADER + k] < 0x20 || p[LCMLOG_HEADER + k] > 0x7e) return 0;
    return 1;
}

static void ins(size_t at, const uint8_t *src, size_t k, int from_input)
{
    if (out_n + k > OUT_MAX) return;
    memmove(out + at + k, out + at, out_n - at);
    memmove(origin + at + k, origin + at, (out_n - at) * sizeof origin[0]);
    for (size_t j = 0; j < k; j++) {
        out[at + j] = from_input ? src[j] : 0;
        origin[at + j] = -1;
    }
    out_n += k;
}

static void apply_edits(fuzz_in_t *in)
{
    memcpy(out, seed, seed_n);
    out_n = seed_n;
    for (size_t j = 0; j < seed_n; j++) origin[j] = (int32_t)j;
    for (int e = 0; e < 24 && fuzz_left(in); e++) {
        uint32_t op = fuzz_u8(in) % 7;
        size_t pos = out_n ? fuzz_u32(in) % out_n : 0;
        uint32_t arg = fuzz_u16(in);
        switch (op) {
        case 0:                                   /* flip bits of one byte */
            if (pos < out_n) { out[pos] ^= (uint8_t)(arg | 1); origin[pos] = -1; }
            break;
        case 1: {                                 /* overwrite a big-endian u32 */
            uint32_t v = fuzz_u32(in);
            for (int k = 0; k < 4 && pos + (size_t)k < out_n; k++) {
                out[pos + k] = (uint8_t)(v >> (24 - 8 * k));
                origin[pos + k] = -1;
            }
            break;
        }
        case 2: {                                 /* insert bytes from the input */
            size_t k = arg % 64 + 1;
            if (in->i + k > in->n) k = in->n - in->i;
            ins(pos, in->p + in->i, k, 1);
            in->i += k;
            break;
        }
        case 3: {                                 /* delete a range */
            size_t k = arg % 512 + 1;
            if (pos + k > out_n) k = out_n - pos;
            memmove(out + pos, out + pos + k, out_n - pos - k);
            memmove(origin + pos, origin + pos + k, (out_n - pos - k) * sizeof origin[0]);
            out_n -= k;
            break;
        }
        case 4:                                   /* truncate */
            out_n = pos;
            break;
        case 5: {                                 /* overwrite with a copy of another range */
            size_t src = out_n ? fuzz_u32(in) % out_n : 0, k = arg % 256 + 1;
            if (src + k > out_n) k = out_n - src;
            if (pos + k > out_n) k = out_n - pos;
            memmove(out + pos, out + src, k);
            for (size_t j = 0; j < k; j++) origin[pos + j] = -1;
            break;
        }
        case 6: {                                 /* insert zero bytes (a hole) */
            ins(pos, NULL, (size_t)arg + 1, 0);
            break;
        }
        }
    }
}

static int cmp_piece(const void *a, const void *b)
{
    const piece_t *x = a, *y = b;
    return x->off < y->off ? -1 : x->off > y->off;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (!seed) LLVMFuzzerInitialize(NULL, NULL);
    if (size < 1) return 0;
    fuzz_in_t in = {data + 1, size - 1, 0};
    int edit = data[0] & 1, use_pipe = (data[0] >> 1) & 1;
    if (edit) {
        apply_edits(&in);
    } else {
        out_n = size - 1 < OUT_MAX ? size - 1 : OUT_MAX;
        memcpy(out, data + 1, out_n);
    }

    char path[64];
    int pfd[2] = {-1, -1};
    if (use_pipe) {
        if (pipe(pfd) != 0) abort();
        if (fcntl(pfd[1], F_SETPIPE_SZ, (int)OUT_MAX) < (int)out_n) {
            close(pfd[0]);
            close(pfd[1]);
            return 0;                            /* cannot hold it: skip */
        }
        size_t done = 0;
        while (done < out_n) {
            ssize_t w = write(pfd[1], out + done, out_n - done);
            if (w <= 0) abort();
            done += (size_t)w;
        }
        close(pfd[1]);
        snprintf(path, sizeof path, "/proc/self/fd/%d", pfd[0]);
    } else {
        fuzz_memfd(0, out, out_n, path);
    }

    npieces = 0;
    bad_cb_spans = bad_cb_bytes = 0;
    FUZZ_CHECK(lcmlog_open(&LG, path, on_bad, NULL) == 0, "open: %s", LG.err);
    if (use_pipe) FUZZ_CHECK(LG.size == UINT64_MAX, "a pipe has no size");
    else FUZZ_CHECK(LG.size == out_n, "size %" PRIu64 " != %zu", LG.size, out_n);

    lcmlog_event_t ev;
    uint64_t returned = 0, rejected = 0, last_off = 0;
    int first = 1, r;
    while ((r = lcmlog_next(&LG, &ev)) == 1) {
        FUZZ_CHECK(first || ev.offset > last_off, "event offsets not increasing (%" PRIu64
                   " after %" PRIu64 ")", ev.offset, last_off);
        uint64_t total = (uint64_t)LCMLOG_HEADER + ev.channel_len + ev.data_len;
        FUZZ_CHECK(ev.offset + total <= out_n, "event at %" PRIu64 " runs past the end",
                   ev.offset);
        FUZZ_CHECK(fuzz_be32(out + ev.offset) == LCMLOG_SYNC, "event without a sync word");
        FUZZ_CHECK(strlen(ev.channel) == ev.channel_len &&
                   memcmp(ev.channel, out + ev.offset + LCMLOG_HEADER, ev.channel_len) == 0,
                   "channel name is not the file's");
        FUZZ_CHECK(ev.timestamp == fuzz_be64(out + ev.offset + 12), "timestamp is not the file's");
        if (ev.data) {
            FUZZ_CHECK(ev.data_len <= LCMLOG_LOAD_MAX, "loaded data over LCMLOG_LOAD_MAX");
            FUZZ_CHECK(memcmp(ev.data, out + ev.offset + LCMLOG_HEADER + ev.channel_len,
                              ev.data_len) == 0, "data are not the file's");
        } else {
            FUZZ_CHECK(ev.data_len > LCMLOG_LOAD_MAX, "NULL data for a small event");
        }
        first = 0;
        last_off = ev.offset;
        returned++;
        int keep = !edit || is_typed(ev.channel, ev.data_len);
        if (!keep) {
            uint64_t before = LG.rejected;
            lcmlog_reject(&LG, "not a type of the seed");
            if (LG.rejected > before) {
                rejected++;
                continue;                         /* resumes one byte after its sync */
            }
        }
        if (npieces < (int)(sizeof pieces / sizeof pieces[0]))
            pieces[npieces++] = (piece_t){ev.offset, total, 0};
    }
    FUZZ_CHECK(r == 0, "read error on a memory file: %s", LG.err);
    lcmlog_close(&LG);
    if (pfd[0] >= 0) close(pfd[0]);

    /* counters */
    FUZZ_CHECK(LG.events == returned - rejected, "events %" PRIu64 " != returned %" PRIu64
               " - rejected %" PRIu64, LG.events, returned, rejected);
    FUZZ_CHECK(LG.rejected == rejected, "rejected count");
    FUZZ_CHECK(LG.bad_spans == bad_cb_spans && LG.bad_bytes == bad_cb_bytes,
               "bad-span counters differ from the reports");
    /* tiling */
    qsort(pieces, (size_t)npieces, sizeof pieces[0], cmp_piece);
    uint64_t at = 0;
    for (int i = 0; i < npieces; i++) {
        FUZZ_CHECK(pieces[i].off == at, "%s at %" PRIu64 " but the previous piece ends at %"
                   PRIu64, pieces[i].kind ? "bad span" : "event", pieces[i].off, at);
        if (i > 0 && pieces[i].kind == 1 && !edit)   /* (a reject may follow a bad span) */
            FUZZ_CHECK(pieces[i - 1].kind == 0, "two adjacent bad spans at %" PRIu64,
                       pieces[i].off);
        at += pieces[i].len;
    }
    FUZZ_CHECK(at == out_n, "events and bad spans cover %" PRIu64 " of %zu bytes", at, out_n);

    if (!edit) return 0;
    /* recovery of every intact seed event */
    for (size_t j = 0; j < seed_n; j++) where_[j] = -1;
    for (size_t i = 0; i < out_n; i++)
        if (origin[i] >= 0) where_[origin[i]] = (int64_t)i;
    int pi = 0;
    for (int e = 0; e < nsev; e++) {
        int64_t j0 = where_[sev[e].off];
        if (j0 < 0) continue;
        int intact = 1;
        for (uint64_t k = 1; k < sev[e].len && intact; k++)
            intact = where_[sev[e].off + k] == j0 + (int64_t)k;
        if (!intact) continue;
        uint64_t j = (uint64_t)j0;
        while (pi < npieces && pieces[pi].off < j) pi++;
        if (pi < npieces && pieces[pi].off == j && pieces[pi].kind == 0) continue;  /* found */
        /* excused: a plausible header inside its data (rule 1) */
        uint32_t cl = fuzz_be32(seed + sev[e].off + 20);
        int excused = 0;
        for (uint64_t i = j + LCMLOG_HEADER + cl; i < j + sev[e].len && !excused; i++)
            excused = out[i] == 0xED && plausible((size_t)i);
        /* excused: inside a forged event of a seed type that was accepted */
        const piece_t *cover = NULL;
        for (int q = 0; q < npieces && !excused; q++) {
            const piece_t *p = &pieces[q];
            if (p->off >= j + sev[e].len || p->off + p->len <= j) continue;
            cover = p;
            /* FUZZ_ALLOW_LARGE_SKIP=1 (exploration only, never in the replay):
             * excuse the known loss of issue 11 item 2, an event whose data
             * exceed LCMLOG_LOAD_MAX skipped (or, size unknown, run to the
             * end) without looking inside */
            if (getenv("FUZZ_ALLOW_LARGE_SKIP") && plausible((size_t)p->off) &&
                fuzz_be32(out + p->off + 24) > LCMLOG_LOAD_MAX) {
                excused = 1;
                break;
            }
            if (p->kind != 0) continue;
            char ch[LCMLOG_CHANNEL_MAX + 1];
            uint32_t pcl = fuzz_be32(out + p->off + 20);
            memcpy(ch, out + p->off + LCMLOG_HEADER, pcl);
            ch[pcl] = 0;
            excused = is_typed(ch, fuzz_be32(out + p->off + 24));
        }
        FUZZ_CHECK(excused, "intact seed event %d (seed byte %" PRIu64 ", %" PRIu64
                   " bytes) at byte %" PRIu64 " of the damaged log (%s size) was not recovered;"
                   " it lies in %s at byte %" PRIu64 " (%" PRIu64 " bytes%s)", e, sev[e].off,
                   sev[e].len, j, use_pipe ? "unknown" : "known",
                   !cover ? "nothing" : cover->kind ? "a bad span" : "an accepted event",
                   cover ? cover->off : 0, cover ? cover->len : 0,
                   cover && plausible((size_t)cover->off) &&
                   fuzz_be32(out + cover->off + 24) > LCMLOG_LOAD_MAX
                   ? ", it starts with an event header whose data_len is over LCMLOG_LOAD_MAX:"
                     " skipped unread" : "");
    }
    return 0;
}
