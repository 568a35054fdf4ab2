/*
 * test_lcmlog.c — unit tests of the streaming LCM log reader (tools/lcmlog.c):
 * good events, garbage, corrupt lengths, truncation, caller rejection, large
 * events and buffer boundaries.  Logs are built in memory and written to a
 * temporary file.
 */
#include <setjmp.h>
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
    /* an event whose claimed data hold a complete event: the caller knows its
     * channel's type is 20 bytes and rejects it */
    size_t e0 = b.n;
    buf_t inner = {0};
    size_t i0 = event(&inner, 7, "A", d, 20);
    (void)i0;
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
        cmocka_unit_test(garbage_should_be_one_span_and_keep_neighbours),
        cmocka_unit_test(larger_length_should_not_swallow_following_events),
        cmocka_unit_test(truncated_tail_should_be_reported_with_its_offset),
        cmocka_unit_test(rejected_event_should_resync_inside_it),
        cmocka_unit_test(large_event_should_be_skipped_not_loaded),
        cmocka_unit_test(many_events_across_buffer_refills_should_all_be_read),
        cmocka_unit_test(missing_file_should_fail_with_its_name),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
