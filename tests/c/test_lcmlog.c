/*
 * test_lcmlog.c — unit tests of the streaming LCM log reader (src/common/lcmlog.c):
 * good events, garbage, corrupt lengths, truncation, caller rejection, large
 * events and buffer boundaries.  Logs are built in memory and written to a
 * temporary file.
 */
#include <setjmp.h>
#include <inttypes.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <cmocka.h>

#include "lcmlog.h"

typedef struct { uint8_t *b; size_t n, cap; } buf_t;

static void put(buf_t *b, const void *p, size_t n)
{
    if (b->n + n > b->cap) {
        b->cap = (b->n + n) * 2;
        b->b = realloc(b->b, b->cap);
    }
    memcpy(b->b + b->n, p, n);
    b->n += n;
}

static void put_be(buf_t *b, uint64_t v, int bytes)
{
    uint8_t t[8];
    for (int i = 0; i < bytes; i++) t[i] = (uint8_t)(v >> (8 * (bytes - 1 - i)));
    put(b, t, (size_t)bytes);
}

/* Append an event; returns its offset. */
static size_t event(buf_t *b, int64_t num, const char *ch, const void *data, uint32_t len)
{
    size_t off = b->n;
    put_be(b, LCMLOG_SYNC, 4);
    put_be(b, (uint64_t)num, 8);
    put_be(b, (uint64_t)(1000 + num), 8);
    put_be(b, strlen(ch), 4);
    put_be(b, len, 4);
    put(b, ch, strlen(ch));
    put(b, data, len);
    return off;
}

typedef struct { int n; uint64_t off[16], len[16]; char why[16][160]; } bads_t;

static void on_bad(void *ctx, const char *path, uint64_t off, uint64_t len, const char *why)
{
    bads_t *b = ctx;
    (void)path;
    if (b->n < 16) {
        b->off[b->n] = off;
        b->len[b->n] = len;
        snprintf(b->why[b->n], sizeof b->why[0], "%s", why);
    }
    b->n++;
}

static lcmlog_t lg;
static char path[64];

static void write_file(const buf_t *b)
{
    strcpy(path, "/tmp/test_lcmlog_XXXXXX");
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    assert_int_equal(write(fd, b->b, b->n), (ssize_t)b->n);
    close(fd);
}

/* Read every event; offsets into offs, returns the count. */
static int read_all(const buf_t *b, bads_t *bads, uint64_t *offs, int max)
{
    write_file(b);
    memset(bads, 0, sizeof *bads);
    assert_int_equal(lcmlog_open(&lg, path, on_bad, bads), 0);
    lcmlog_event_t ev;
    int n = 0, r;
    while ((r = lcmlog_next(&lg, &ev)) == 1) {
        if (n < max) offs[n] = ev.offset;
        n++;
    }
    assert_int_equal(r, 0);
    lcmlog_close(&lg);
    unlink(path);
    return n;
}

/* The channel check takes eight bytes at a time (issue 17): every byte value
 * at every place of names of 1..19 bytes is judged as the byte loop judges
 * it, with the byte loop's reason. */
static void channel_bytes_should_be_judged_one_by_one(void **st)
{
    (void)st;
    for (int len = 1; len <= 19; len++)
        for (int v = 0; v < 256; v++) {
            buf_t b = {0};
            const int printable = v >= 0x20 && v <= 0x7e;
            for (int j = 0; j < len; j++) {
                char ch[24];
                memset(ch, 'A', (size_t)len);
                ch[len] = 0;
                event(&b, 2 * j, "G", "x", 1);
                /* (event() takes strlen: a NUL in the name is written by hand) */
                size_t off = event(&b, 2 * j + 1, ch, "y", 1);
                b.b[off + LCMLOG_HEADER + (size_t)j] = (uint8_t)v;
            }
            event(&b, 2 * len, "G", "x", 1);
            bads_t bads;
            uint64_t offs[64];
            const int n = read_all(&b, &bads, offs, 64);
            assert_int_equal(n, printable ? 2 * len + 1 : len + 1);
            assert_int_equal(bads.n, printable ? 0 : len);
            if (!printable) {
                char want[80];
                snprintf(want, sizeof want, "non-printable byte 0x%02x in the channel name", v);
                assert_string_equal(bads.why[0], want);
            }
            free(b.b);
        }
}

static void good_log_should_return_every_event_with_fields(void **st)
{
    (void)st;
    buf_t b = {0};
    uint8_t d[100];
    for (int i = 0; i < 100; i++) d[i] = (uint8_t)i;
    event(&b, 0, "DVL", d, 37);
    event(&b, 1, "HEADING", d, 0);
    event(&b, 2, "X", d, 100);
    write_file(&b);
    bads_t bads = {0};
    assert_int_equal(lcmlog_open(&lg, path, on_bad, &bads), 0);
    lcmlog_event_t ev;
    assert_int_equal(lcmlog_next(&lg, &ev), 1);
    assert_string_equal(ev.channel, "DVL");
    assert_int_equal(ev.data_len, 37);
    assert_int_equal(ev.timestamp, 1000);
    assert_memory_equal(ev.data, d, 37);
    assert_int_equal(lcmlog_next(&lg, &ev), 1);
    assert_string_equal(ev.channel, "HEADING");
    assert_int_equal(ev.data_len, 0);
    assert_int_equal(lcmlog_next(&lg, &ev), 1);
    assert_int_equal(ev.eventnum, 2);
    assert_memory_equal(ev.data, d, 100);
    assert_int_equal(lcmlog_next(&lg, &ev), 0);
    assert_int_equal(bads.n, 0);
    lcmlog_close(&lg);
    unlink(path);
    free(b.b);
}

static void garbage_should_be_one_span_and_keep_neighbours(void **st)
{
    (void)st;
    buf_t b = {0};
    uint8_t d[20] = {0}, junk[50];
    for (int i = 0; i < 50; i++) junk[i] = (uint8_t)(0xED ^ i);
    junk[10] = 0xED; junk[11] = 0xA1; junk[12] = 0xDA; junk[13] = 0x01;   /* false sync */
    size_t e0 = event(&b, 0, "A", d, 20);
    size_t g = b.n;
    put(&b, junk, sizeof junk);
    size_t e1 = event(&b, 1, "B", d, 20);
    bads_t bads;
    uint64_t offs[4];
    assert_int_equal(read_all(&b, &bads, offs, 4), 2);
    assert_int_equal(offs[0], e0);
    assert_int_equal(offs[1], e1);
    assert_int_equal(bads.n, 1);
    assert_int_equal(bads.off[0], g);
    assert_int_equal(bads.len[0], 50);
    free(b.b);
}

static void larger_length_should_not_swallow_following_events(void **st)
{
    (void)st;
    buf_t b = {0};
    uint8_t d[20] = {0};
    size_t e0 = event(&b, 0, "A", d, 20);
    size_t e1 = event(&b, 1, "A", d, 20);
    size_t e2 = event(&b, 2, "A", d, 20);
    b.b[e0 + 24 + 3] = 200;            /* data_len 20 -> 200: runs into e1, e2 */
    event(&b, 3, "A", d, 20);
    bads_t bads;
    uint64_t offs[4];
    assert_int_equal(read_all(&b, &bads, offs, 4), 3);
    assert_int_equal(offs[0], e1);
    assert_int_equal(offs[1], e2);
    assert_int_equal(bads.n, 1);
    assert_int_equal(bads.off[0], e0);
    assert_int_equal(bads.len[0], e1 - e0);
    assert_non_null(strstr(bads.why[0], "corrupt data length 200"));
    free(b.b);
}

static void truncated_tail_should_be_reported_with_its_offset(void **st)
{
    (void)st;
    buf_t b = {0};
    uint8_t d[40] = {0};
    event(&b, 0, "A", d, 40);
    size_t e1 = event(&b, 1, "A", d, 40);
    b.n -= 10;
    bads_t bads;
    uint64_t offs[4];
    assert_int_equal(read_all(&b, &bads, offs, 4), 1);
    assert_int_equal(bads.n, 1);
    assert_int_equal(bads.off[0], e1);
    assert_int_equal(bads.len[0], b.n - e1);
    assert_non_null(strstr(bads.why[0], "truncated event"));
    free(b.b);
}

static void rejected_event_should_resync_inside_it(void **st)
{
    (void)st;
    buf_t b = {0};
    uint8_t d[20] = {0};
    /* an event whose claimed data hold a complete event and 3 more bytes (not
     * a chain of events, so the reader cannot tell): the caller knows its
     * channel's type is 20 bytes and rejects it */
    size_t e0 = b.n;
    buf_t inner = {0};
    size_t i0 = event(&inner, 7, "A", d, 20);
    (void)i0;
    put(&inner, "\x01\x02\x03", 3);
    event(&b, 0, "A", inner.b, (uint32_t)inner.n);
    size_t e1 = event(&b, 1, "A", d, 20);
    write_file(&b);
    bads_t bads = {0};
    assert_int_equal(lcmlog_open(&lg, path, on_bad, &bads), 0);
    lcmlog_event_t ev;
    assert_int_equal(lcmlog_next(&lg, &ev), 1);
    assert_int_equal(ev.offset, e0);
    lcmlog_reject(&lg, "does not fit");
    assert_int_equal(lcmlog_next(&lg, &ev), 1);
    assert_int_equal(ev.eventnum, 7);                 /* the inner event */
    assert_int_equal(ev.offset, e0 + 28 + 1);
    assert_int_equal(bads.n, 1);
    assert_int_equal(bads.off[0], e0);
    assert_int_equal(bads.len[0], 29);
    assert_string_equal(bads.why[0], "does not fit");
    assert_int_equal(lcmlog_next(&lg, &ev), 1);
    assert_int_equal(ev.offset, e1);
    assert_int_equal(bads.n, 2);                      /* the 3 bytes after the inner event */
    assert_int_equal(bads.off[1], e1 - 3);
    assert_int_equal(bads.len[1], 3);
    assert_int_equal(lcmlog_next(&lg, &ev), 0);
    assert_int_equal(lg.rejected, 1);
    lcmlog_close(&lg);
    unlink(path);
    free(b.b);
    free(inner.b);
}

static void large_event_should_be_skipped_not_loaded(void **st)
{
    (void)st;
    buf_t b = {0};
    size_t big = LCMLOG_LOAD_MAX + 12345;
    uint8_t *d = calloc(1, big);
    event(&b, 0, "CAMERA", d, (uint32_t)big);
    size_t e1 = event(&b, 1, "A", d, 8);
    write_file(&b);
    bads_t bads = {0};
    assert_int_equal(lcmlog_open(&lg, path, on_bad, &bads), 0);
    lcmlog_event_t ev;
    assert_int_equal(lcmlog_next(&lg, &ev), 1);
    assert_null(ev.data);
    assert_int_equal(ev.data_len, big);
    assert_int_equal(lcmlog_next(&lg, &ev), 1);
    assert_int_equal(ev.offset, e1);
    assert_int_equal(lcmlog_next(&lg, &ev), 0);
    assert_int_equal(bads.n, 0);
    lcmlog_close(&lg);
    unlink(path);
    free(d);
    free(b.b);
}

static void many_events_across_buffer_refills_should_all_be_read(void **st)
{
    (void)st;
    buf_t b = {0};
    uint8_t d[300];
    memset(d, 0xED, sizeof d);          /* sync-like bytes everywhere */
    int n = 20000;
    for (int i = 0; i < n; i++) event(&b, i, "ATTITUDE", d, (uint32_t)(i % 300));
    bads_t bads;
    static uint64_t offs[20000];
    assert_int_equal(read_all(&b, &bads, offs, n), n);
    assert_int_equal(bads.n, 0);
    free(b.b);
}

/* Issue 11 item 2: one flipped length bit makes an event claim more than
 * LCMLOG_LOAD_MAX bytes inside the file.  No header follows where that length
 * ends, so the reader must resynchronise byte by byte: only the damaged event
 * is lost, not the hundreds of KB its length covers. */
static void flipped_large_length_without_header_after_it_should_lose_one_event(void **st)
{
    (void)st;
    uint32_t flips[] = {0x00010000u, 0x00100000u, 0x01000000u};
    for (size_t f = 0; f < sizeof flips / sizeof flips[0]; f++) {
        buf_t b = {0};
        uint8_t d[56];
        memset(d, 0x5A, sizeof d);
        /* enough events that the corrupt length ends inside the file */
        size_t want = flips[f] + (flips[f] >> 2) + 4096;
        size_t nev = 0;
        static size_t offs_in[400000];
        while (b.n < want) {
            offs_in[nev] = event(&b, (int64_t)nev, (nev % 3) ? "ATTITUDE" : "HEADING", d,
                                 (nev % 3) ? 56u : 24u);
            nev++;
        }
        size_t k = 17;                  /* the damaged event */
        b.b[offs_in[k] + 24] |= (uint8_t)(flips[f] >> 24);
        b.b[offs_in[k] + 25] |= (uint8_t)(flips[f] >> 16);
        bads_t bads;
        static uint64_t offs[400000];
        int n = read_all(&b, &bads, offs, 400000);
        assert_int_equal(n, (int)nev - 1);
        for (size_t i = 0, j = 0; i < nev; i++) {
            if (i == k) continue;
            assert_int_equal(offs[j], offs_in[i]);
            j++;
        }
        assert_int_equal(bads.n, 1);
        assert_int_equal(bads.off[0], offs_in[k]);
        assert_int_equal(bads.len[0], offs_in[k + 1] - offs_in[k]);
        assert_non_null(strstr(bads.why[0], "corrupt data length"));
        assert_non_null(strstr(bads.why[0], "no event header where it ends"));
        free(b.b);
    }
}

/* A large event followed by garbage (no header where it ends): refused and
 * resynchronised; the event after the garbage is kept. */
static void large_event_followed_by_garbage_should_be_refused(void **st)
{
    (void)st;
    buf_t b = {0};
    size_t big = LCMLOG_LOAD_MAX + 100;
    uint8_t *d = calloc(1, big);
    uint8_t junk[40];
    memset(junk, 0x33, sizeof junk);
    size_t e0 = event(&b, 0, "A", d, 8);
    size_t e1 = event(&b, 1, "CAMERA", d, (uint32_t)big);
    put(&b, junk, sizeof junk);
    size_t e2 = event(&b, 2, "A", d, 8);
    bads_t bads;
    uint64_t offs[4];
    assert_int_equal(read_all(&b, &bads, offs, 4), 2);
    assert_int_equal(offs[0], e0);
    assert_int_equal(offs[1], e2);
    assert_int_equal(bads.n, 1);
    assert_int_equal(bads.off[0], e1);
    assert_int_equal(bads.len[0], e2 - e1);
    assert_non_null(strstr(bads.why[0], "no event header where it ends"));
    free(d);
    free(b.b);
}

/* A large event that ends exactly at the end of the file is accepted. */
static void large_event_at_the_end_of_the_file_should_be_accepted(void **st)
{
    (void)st;
    buf_t b = {0};
    size_t big = LCMLOG_LOAD_MAX + 1;
    uint8_t *d = calloc(1, big);
    event(&b, 0, "A", d, 8);
    size_t e1 = event(&b, 1, "CAMERA", d, (uint32_t)big);
    bads_t bads;
    uint64_t offs[4];
    assert_int_equal(read_all(&b, &bads, offs, 4), 2);
    assert_int_equal(offs[1], e1);
    assert_int_equal(bads.n, 0);
    free(d);
    free(b.b);
}

/* The caller refuses a large event (its channel's type is fixed-size): the
 * reader seeks back and finds the events hidden in its claimed data. */
static void rejected_large_event_should_resync_inside_it(void **st)
{
    (void)st;
    buf_t inner = {0};
    uint8_t d[56] = {0};
    int ninner = 0;
    while (inner.n < LCMLOG_LOAD_MAX + 1000) {
        event(&inner, 100 + ninner++, "ATTITUDE", d, 56);
        put(&inner, "\x01", 1);      /* not a chain: the reader cannot tell */
    }
    buf_t b = {0};
    size_t e0 = event(&b, 0, "ATTITUDE", inner.b, (uint32_t)inner.n);
    size_t e1 = event(&b, 1, "ATTITUDE", d, 56);
    write_file(&b);
    bads_t bads = {0};
    assert_int_equal(lcmlog_open(&lg, path, on_bad, &bads), 0);
    lcmlog_event_t ev;
    assert_int_equal(lcmlog_next(&lg, &ev), 1);
    assert_int_equal(ev.offset, e0);
    assert_null(ev.data);
    lcmlog_reject(&lg, "ATTITUDE is 56 bytes");
    for (int i = 0; i < ninner; i++) {
        assert_int_equal(lcmlog_next(&lg, &ev), 1);
        assert_int_equal(ev.eventnum, 100 + i);
        assert_non_null(ev.data);
    }
    assert_int_equal(lcmlog_next(&lg, &ev), 1);
    assert_int_equal(ev.offset, e1);
    assert_int_equal(lcmlog_next(&lg, &ev), 0);
    assert_int_equal(bads.n, 1 + ninner);      /* and each padding byte */
    assert_int_equal(bads.off[0], e0);
    assert_int_equal(bads.len[0], 28 + 8);     /* its header and channel */
    assert_string_equal(bads.why[0], "ATTITUDE is 56 bytes");
    assert_int_equal(lg.rejected, 1);
    lcmlog_close(&lg);
    unlink(path);
    free(b.b);
    free(inner.b);
}

/* A larger length lands the event's end on a false sync word (in the next
 * event's data) whose header is implausible: a sync word alone is not a
 * successor, so the reader finds the real event inside the claimed data,
 * refuses the damaged one and keeps its successor. */
static void false_sync_with_implausible_header_should_not_hide_the_next_event(void **st)
{
    (void)st;
    buf_t b = {0};
    uint8_t d[64] = {0};
    uint8_t d1[64] = {0};
    d1[20] = 0xED; d1[21] = 0xA1; d1[22] = 0xDA; d1[23] = 0x01;   /* channel_len 0 after it */
    size_t e0 = event(&b, 0, "A", d, 20);
    size_t e1 = event(&b, 1, "A", d1, 64);
    size_t e2 = event(&b, 2, "A", d, 8);
    /* data_len 20 -> ends at e1's data byte 20, on the false sync */
    uint32_t dl = (uint32_t)(e1 + 28 + 1 + 20 - (e0 + 28 + 1));
    b.b[e0 + 24 + 3] = (uint8_t)dl;
    bads_t bads;
    uint64_t offs[4];
    assert_int_equal(read_all(&b, &bads, offs, 4), 2);
    assert_int_equal(offs[0], e1);
    assert_int_equal(offs[1], e2);
    assert_int_equal(bads.n, 1);
    assert_int_equal(bads.off[0], e0);
    assert_non_null(strstr(bads.why[0], "an event starts inside it"));
    free(b.b);
}

/* A flipped length bit that lands the event's end exactly on a later event's
 * start (regular logs make that likely: 1 in ~90 for a 10-minute mission):
 * a plausible header follows, but the events it would swallow start inside
 * it one after the other, so it is refused.  Both a length under the load
 * limit (bit 13) and one over it (bit 16). */
static void flipped_length_landing_on_an_event_start_should_lose_one_event(void **st)
{
    (void)st;
    for (int large = 0; large <= 1; large++) {
        buf_t b = {0};
        uint8_t d[56] = {0};
        static size_t offs_in[4000];
        size_t nev = 0;
        while (b.n < 200000) offs_in[nev] = event(&b, (int64_t)nev, "ATTITUDE", d, 56), nev++;
        /* every event is 28 + 8 + 56 = 92 bytes: a jump of 92 * m lands on a start */
        size_t k = 5;
        uint32_t dl = large ? 56u + 92u * 713u : 56u + 92u * 89u;
        b.b[offs_in[k] + 24] = (uint8_t)(dl >> 24);
        b.b[offs_in[k] + 25] = (uint8_t)(dl >> 16);
        b.b[offs_in[k] + 26] = (uint8_t)(dl >> 8);
        b.b[offs_in[k] + 27] = (uint8_t)dl;
        assert_true((dl > LCMLOG_LOAD_MAX) == large);
        bads_t bads;
        static uint64_t offs[4000];
        int n = read_all(&b, &bads, offs, 4000);
        assert_int_equal(n, (int)nev - 1);
        assert_int_equal(offs[k], offs_in[k + 1]);
        assert_int_equal(bads.n, 1);
        assert_int_equal(bads.off[0], offs_in[k]);
        assert_int_equal(bads.len[0], 92);
        assert_non_null(strstr(bads.why[0], "events start inside it"));
        free(b.b);
    }
}

/* Fault injection: single-bit flips in a log of mixed events; every event
 * not touched by a flip is returned (the loss is bounded by the damaged
 * events), under ASan/UBSan. */
static void random_bit_flips_should_lose_only_the_damaged_events(void **st)
{
    (void)st;
    static const char *const ch[] = {"ATTITUDE", "DVL", "HEADING", "DEPTH", "POSITION_FIX"};
    static const uint32_t len[] = {56, 41, 24, 24, 64};
    enum { NEV = 6000, NFLIP = 40 };
    static size_t offs_in[NEV + 1];
    static uint64_t offs[2 * NEV];
    uint64_t good = 0, kept = 0;
    for (unsigned seed = 1; seed <= 5; seed++) {
        srand(seed);
        buf_t b = {0};
        uint8_t d[64];
        for (int i = 0; i < NEV; i++) {
            for (int j = 0; j < 64; j++) d[j] = (uint8_t)rand();
            int c = rand() % 5;
            offs_in[i] = event(&b, i, ch[c], d, len[c]);
        }
        offs_in[NEV] = b.n;
        static uint8_t hit[NEV];
        memset(hit, 0, sizeof hit);
        for (int f = 0; f < NFLIP; f++) {
            size_t bit = (size_t)(((uint64_t)rand() << 16 ^ (uint64_t)rand()) % (b.n * 8));
            b.b[bit / 8] ^= (uint8_t)(1u << (bit % 8));
            size_t lo = 0, hi = NEV;                  /* the event holding the byte */
            while (hi - lo > 1) {
                size_t mid = (lo + hi) / 2;
                if (offs_in[mid] <= bit / 8) lo = mid; else hi = mid;
            }
            hit[lo] = 1;
        }
        bads_t bads;
        int n = read_all(&b, &bads, offs, 2 * NEV);
        assert_true(n <= 2 * NEV);
        int j = 0;
        for (int i = 0; i < NEV; i++) {
            if (hit[i]) continue;
            good++;
            while (j < n && offs[j] < offs_in[i]) j++;
            if (j < n && offs[j] == offs_in[i]) kept++;
        }
        free(b.b);
    }
    print_message("bit flips: %" PRIu64 " of %" PRIu64 " undamaged events recovered\n", kept, good);
    assert_int_equal(kept, good);
}

static void missing_file_should_fail_with_its_name(void **st)
{
    (void)st;
    assert_int_equal(lcmlog_open(&lg, "/nonexistent/x.lcmlog", NULL, NULL), -1);
    assert_non_null(strstr(lg.err, "/nonexistent/x.lcmlog: cannot open"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(good_log_should_return_every_event_with_fields),
        cmocka_unit_test(channel_bytes_should_be_judged_one_by_one),
        cmocka_unit_test(garbage_should_be_one_span_and_keep_neighbours),
        cmocka_unit_test(larger_length_should_not_swallow_following_events),
        cmocka_unit_test(truncated_tail_should_be_reported_with_its_offset),
        cmocka_unit_test(rejected_event_should_resync_inside_it),
        cmocka_unit_test(large_event_should_be_skipped_not_loaded),
        cmocka_unit_test(many_events_across_buffer_refills_should_all_be_read),
        cmocka_unit_test(missing_file_should_fail_with_its_name),
        cmocka_unit_test(flipped_large_length_without_header_after_it_should_lose_one_event),
        cmocka_unit_test(large_event_followed_by_garbage_should_be_refused),
        cmocka_unit_test(large_event_at_the_end_of_the_file_should_be_accepted),
        cmocka_unit_test(rejected_large_event_should_resync_inside_it),
        cmocka_unit_test(false_sync_with_implausible_header_should_not_hide_the_next_event),
        cmocka_unit_test(flipped_length_landing_on_an_event_start_should_lose_one_event),
        cmocka_unit_test(random_bit_flips_should_lose_only_the_damaged_events),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
