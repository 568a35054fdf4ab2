/*
 * test_smooth_pipe.c — aidnav-smooth's writer of the forward pass's files
 * (src/smooth/smooth_pipe.h: smooth_wr_*), with and without its thread: the
 * core store through its caller I/O (aidnav_store_file.h) and a batched
 * stream of side records reach their files with the same bytes as written
 * in order, reads after the barrier see every earlier write, and a failed
 * write is reported on its stream (offset, errno) and only there; a punch
 * drops its range of the file and nothing else.
 * The reader thread of smooth_pipe.c (smooth_feed_*) is tested through
 * aidnav-smooth (tests/python/test_smooth_threads.py): its merge is stubbed.
 */
#include <setjmp.h>
#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <cmocka.h>

#include "aidnav_store_file.h"
#include "smooth_pipe.h"

/* (smooth_pipe.c's reader thread calls the merge; not used here) */
int smooth_merge_next(smooth_merge_t *m, smooth_sample_t *s)
{
    (void)m;
    (void)s;
    fail_msg("the merge is not used by the writer");
    return -1;
}
double smooth_merge_progress(const smooth_merge_t *m)
{
    (void)m;
    return 0.0;
}

enum { RS = 300, SIDE = 264, NREC = 9000 };   /* 9000 x 300 B: six 512 KiB blocks */

static smooth_wr_t W;
static aidnav_file_t FS;

static void pattern(uint8_t *b, size_t n, uint64_t k, unsigned salt)
{
    for (size_t i = 0; i < n; i++) b[i] = (uint8_t)(k * 131u + i * 7u + salt);
}

static void writes_reach_the_files_in_order(int threads)
{
    char sp[] = "/tmp/aidnav-test-pipe-XXXXXX", dp[] = "/tmp/aidnav-test-pipe-XXXXXX";
    static uint8_t got[NREC * SIDE];
    uint8_t rec[RS], want[RS];
    aidnav_file_header_t hdr;
    char err[200];
    int fd = mkstemp(sp), sfd = mkstemp(dp);
    assert_true(fd >= 0 && sfd >= 0);
    close(fd);
    memset(&hdr, 0, sizeof hdr);
    hdr.record_size = RS; hdr.n = 7; hdr.user_bytes = 20; hdr.config_hash = 3;
    assert_int_equal(smooth_wr_start(&W, threads, err, sizeof err), 0);
    assert_int_equal(aidnav_file_create(&FS, sp, &hdr), 0);
    smooth_wr_open(&W, 0, fileno(FS.f), 0);
    const aidnav_file_io_t io = smooth_wr_store_io(&W, 0);
    aidnav_file_set_io(&FS, &io);
    smooth_wr_open(&W, 1, sfd, 0);
    lkf_storage_t s = aidnav_file_storage(&FS);
    for (uint64_t k = 0; k < NREC; k++) {
        uint8_t side[SIDE];
        pattern(rec, RS, k, 1);
        if (s.write(s.ctx, k, rec, RS) != 0) fail_msg("record %llu: %s", (unsigned long long)k, aidnav_file_error(&FS));
        pattern(side, SIDE, k, 2);
        assert_int_equal(smooth_wr_append(&W, 1, side, SIDE), 0);
        /* a record written back blocks ago, maybe still queued */
        if (k % 1000 == 999 && k > 3000) {
            assert_int_equal(s.read(s.ctx, k - 3000 + 1, rec, RS), 0);
            pattern(want, RS, k - 3000 + 1, 1);
            assert_memory_equal(rec, want, RS);
        }
    }
    /* rewritten in reverse (as the RTS pass does), read back in order */
    for (uint64_t k = NREC; k-- > 0;) {
        pattern(rec, RS, k, 3);
        assert_int_equal(s.write(s.ctx, k, rec, RS), 0);
    }
    for (uint64_t k = 0; k < NREC; k++) {
        assert_int_equal(s.read(s.ctx, k, rec, RS), 0);
        pattern(want, RS, k, 3);
        assert_memory_equal(rec, want, RS);
    }
    /* the side records: all on the file after the barrier */
    assert_int_equal(smooth_wr_barrier(&W, 1, 0, UINT64_MAX), 0);
    assert_int_equal(lseek(sfd, 0, SEEK_END), (off_t)sizeof got);
    assert_int_equal(pread(sfd, got, sizeof got, 0), (ssize_t)sizeof got);
    for (uint64_t k = 0; k < NREC; k++) {
        uint8_t side[SIDE];
        pattern(side, SIDE, k, 2);
        assert_memory_equal(got + k * SIDE, side, SIDE);
    }
    assert_int_equal(aidnav_file_close(&FS), 0);
    smooth_wr_stop(&W);
    smooth_wr_stop(&W);                 /* (more than once) */
    /* the store file as the store writes it itself */
    assert_int_equal(aidnav_file_open(&FS, sp, &hdr), 0);
    s = aidnav_file_storage(&FS);
    for (uint64_t k = 0; k < NREC; k++) {
        assert_int_equal(s.read(s.ctx, k, rec, RS), 0);
        pattern(want, RS, k, 3);
        assert_memory_equal(rec, want, RS);
    }
    assert_int_equal(aidnav_file_close(&FS), 0);
    close(sfd);
    unlink(sp);
    unlink(dp);
}

/* smooth_wr_punch: behind the stream's queued writes, the range is dropped
 * (reads as zeros), the rest and the file's size are kept; without the
 * thread it does nothing. */
static void punch_drops_only_its_range(int threads)
{
    char dp[] = "/tmp/aidnav-test-pipe-XXXXXX";
    static uint8_t buf[3u << 20], got[3u << 20];
    char err[200];
    const int fd = mkstemp(dp);
    assert_true(fd >= 0);
    pattern(buf, sizeof buf, 11, 5);
    assert_int_equal(smooth_wr_start(&W, threads, err, sizeof err), 0);
    smooth_wr_open(&W, 1, fd, 0);
    /* six full batches, queued (not waited for): the punches come after them */
    assert_int_equal(smooth_wr_append(&W, 1, buf, sizeof buf), 0);
    /* one page-aligned megabyte and one unaligned range */
    assert_int_equal(smooth_wr_punch(&W, 1, 0, 1u << 20), 0);
    assert_int_equal(smooth_wr_punch(&W, 1, (2u << 20) + 100, 5000), 0);
    assert_int_equal(smooth_wr_barrier(&W, 1, 0, UINT64_MAX), 0);
    smooth_wr_stop(&W);
    assert_int_equal(lseek(fd, 0, SEEK_END), (off_t)sizeof buf);
    assert_int_equal(pread(fd, got, sizeof got, 0), (ssize_t)sizeof got);
    if (threads > 1) {
        for (size_t i = 0; i < sizeof buf; i++) {
            const int dropped = i < (1u << 20) || (i >= (2u << 20) + 100 && i < (2u << 20) + 5100);
            if (got[i] != (dropped ? 0 : buf[i])) fail_msg("byte %zu: %u", i, (unsigned)got[i]);
        }
    } else {
        assert_memory_equal(got, buf, sizeof buf);
    }
    close(fd);
    unlink(dp);
}

static void punch_drops_only_its_range_with_the_thread(void **st)
{
    (void)st;
    punch_drops_only_its_range(2);
}
static void punch_does_nothing_without_the_thread(void **st)
{
    (void)st;
    punch_drops_only_its_range(1);
}

/* (after a failed assertion too: no thread left running into the next test) */
static int stop_writer(void **st)
{
    (void)st;
    if (FS.f) aidnav_file_close(&FS);
    smooth_wr_stop(&W);
    return 0;
}

static void writes_reach_the_files_in_order_with_the_thread(void **st)
{
    (void)st;
    writes_reach_the_files_in_order(2);
}
static void writes_reach_the_files_in_order_without_the_thread(void **st)
{
    (void)st;
    writes_reach_the_files_in_order(1);
}

/* Stream 0 to /dev/full: its first batch fails (ENOSPC at offset 0), every
 * later call on it says so; stream 1 is written as if nothing happened. */
static void a_failed_write_is_reported_on_its_stream_only(int threads)
{
    char dp[] = "/tmp/aidnav-test-pipe-XXXXXX", err[200];
    static uint8_t blob[3 * SMOOTH_WR_BUF / 2], got[3 * SMOOTH_WR_BUF / 2];
    const int full = open("/dev/full", O_WRONLY), ok = mkstemp(dp);
    uint64_t off = 99;
    int e = 0;
    assert_true(full >= 0 && ok >= 0);
    pattern(blob, sizeof blob, 7, 5);
    assert_int_equal(smooth_wr_start(&W, threads, err, sizeof err), 0);
    smooth_wr_open(&W, 0, full, 0);
    smooth_wr_open(&W, 1, ok, 0);
    assert_int_equal(smooth_wr_error(&W, 0, &off, &e), 0);
    /* the full batch is handed over (without the thread: written, failed) */
    const int r = smooth_wr_append(&W, 0, blob, sizeof blob);
    assert_true(threads > 1 ? r == 0 || r == -1 : r == -1);
    assert_int_equal(smooth_wr_append(&W, 1, blob, sizeof blob), 0);
    assert_int_equal(smooth_wr_barrier(&W, 0, 0, UINT64_MAX), -1);
    assert_int_equal(smooth_wr_error(&W, 0, &off, &e), 1);
    assert_int_equal(off, 0);
    assert_int_equal(e, ENOSPC);
    assert_int_equal(smooth_wr_append(&W, 0, blob, 10), -1);
    assert_int_equal(smooth_wr_put(&W, 0, blob, 10, 0), -1);
    /* stream 1 */
    assert_int_equal(smooth_wr_put(&W, 1, blob, 100, sizeof blob), 0);
    assert_int_equal(smooth_wr_barrier(&W, 1, 0, UINT64_MAX), 0);
    assert_int_equal(smooth_wr_error(&W, 1, &off, &e), 0);
    assert_int_equal(pread(ok, got, sizeof got, 0), (ssize_t)sizeof got);
    assert_memory_equal(got, blob, sizeof blob);
    assert_int_equal(lseek(ok, 0, SEEK_END), (off_t)(sizeof blob + 100));
    assert_int_equal(pread(ok, got, 100, sizeof blob), 100);
    assert_memory_equal(got, blob, 100);
    /* a stream opened again forgets its failure */
    smooth_wr_open(&W, 0, ok, 0);
    assert_int_equal(smooth_wr_error(&W, 0, &off, &e), 0);
    smooth_wr_stop(&W);
    close(full);
    close(ok);
    unlink(dp);
}

static void a_failed_write_is_reported_on_its_stream_only_with_the_thread(void **st)
{
    (void)st;
    a_failed_write_is_reported_on_its_stream_only(2);
}
static void a_failed_write_is_reported_on_its_stream_only_without_the_thread(void **st)
{
    (void)st;
    a_failed_write_is_reported_on_its_stream_only(1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_teardown(writes_reach_the_files_in_order_with_the_thread, stop_writer),
        cmocka_unit_test_teardown(writes_reach_the_files_in_order_without_the_thread, stop_writer),
        cmocka_unit_test_teardown(a_failed_write_is_reported_on_its_stream_only_with_the_thread, stop_writer),
        cmocka_unit_test_teardown(a_failed_write_is_reported_on_its_stream_only_without_the_thread, stop_writer),
        cmocka_unit_test_teardown(punch_drops_only_its_range_with_the_thread, stop_writer),
        cmocka_unit_test_teardown(punch_does_nothing_without_the_thread, stop_writer),
    };
    return cmocka_run_group_tests_name("smooth_pipe", tests, NULL, NULL);
}
