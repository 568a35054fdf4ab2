/*
 * smooth_pipe.h — aidnav-smooth's input stage in a thread of its own, and
 * the outputs of its backward pass split over two threads (issue 17).
 *
 * The feed: a reader thread runs the whole input stage (smooth_merge_next:
 * read, resynchronise, decode, judge, reorder) and hands the samples to the
 * filter thread through a bounded ring of SMOOTH_FEED_CHUNKS chunks of
 * SMOOTH_FEED_CHUNK samples.  The filter thread sees exactly the samples
 * smooth_merge_next would have returned, in the same order, so every output
 * is the same bytes.  The merge's per-event messages (corrupt spans,
 * refused time stamps, late samples, other message types: smooth.h's
 * say hook) travel in the chunks with the samples and are printed by the
 * filter thread at the place of the stream where smooth_merge_next would
 * have printed them: before the sample they came with, after everything the
 * filter thread printed about the samples before it.  So stderr is the
 * same text in the same order as with one thread.
 *
 * threads == 1: no thread, smooth_feed_next is smooth_merge_next (the
 * reference; aidnav-smooth --threads 1).
 *
 * Memory: the ring (about 1 MB) inside smooth_feed_t, allocate it
 * statically; nothing grows with the input.  The merge object belongs to
 * the reader thread from smooth_feed_start until smooth_feed_next has
 * returned 0 or -1 (the thread is joined then) or smooth_feed_stop: the
 * caller must not look at it in between (smooth_feed_used and
 * smooth_feed_progress give what the filter thread needs meanwhile).
 */
#ifndef AIDNAV_SMOOTH_PIPE_H
#define AIDNAV_SMOOTH_PIPE_H

#include <pthread.h>
#include <stddef.h>
#include <stdint.h>

#include "aidnav_store_file.h"
#include "smooth.h"

#define SMOOTH_FEED_CHUNK 1024u        /* samples per chunk */
#define SMOOTH_FEED_CHUNKS 8u          /* chunks in the ring */
#define SMOOTH_FEED_MSGS 64u           /* messages per chunk (more: the next chunk) */
#define SMOOTH_FEED_TEXT 16384u        /* bytes of message text per chunk */

typedef struct {
    uint32_t n;                        /* samples in s[] */
    int rr;                            /* after them: 1 more chunks; 0 end; -1 error (merge err) */
    double progress;                   /* smooth_merge_progress when published */
    uint32_t nmsg, textlen;
    struct {
        uint32_t at;                   /* printed before sample `at` (n: after the last) */
        uint32_t off;                  /* NUL-terminated text at text + off */
    } msg[SMOOTH_FEED_MSGS];
    char text[SMOOTH_FEED_TEXT];
    smooth_sample_t s[SMOOTH_FEED_CHUNK];
} smooth_feed_chunk_t;

/* The two threads' fields on cache lines of their own: the filter thread
 * touches its side on every sample, the reader thread its own on every
 * sample; sharing one line made each sample a cache-line transfer between
 * the cores (false sharing: half of smooth_feed_next's time, perf). */
#define SMOOTH_FEED_LINE 64

typedef struct {
    /* set by smooth_feed_start, then read only */
    smooth_merge_t *m;
    int threaded, running;
    pthread_t thread;
    /* consumer side (the filter thread) */
    _Alignas(SMOOTH_FEED_LINE) smooth_feed_chunk_t *cc;   /* the chunk being read (NULL: take the next) */
    uint32_t ci, cm;
    int ended, end_rr;
    uint64_t used[SK_N];               /* samples handed out per kind (= m->used meanwhile) */
    double progress;
    /* producer side (the reader thread) */
    _Alignas(SMOOTH_FEED_LINE) smooth_feed_chunk_t *pc;   /* the chunk being filled (NULL: stopped) */
    uint32_t ptail;
    /* the ring: chunks [head, head + count) are filled, the others free
     * (under mu; touched once per chunk) */
    _Alignas(SMOOTH_FEED_LINE) pthread_mutex_t mu;
    pthread_cond_t filled, freed;
    uint32_t head, count;
    int stop;
    _Alignas(SMOOTH_FEED_LINE) smooth_feed_chunk_t ring[SMOOTH_FEED_CHUNKS];
} smooth_feed_t;

/* Start handing out m's samples (m opened, its options set): threads 1 or 2.
 * 0, or -1 (the thread could not start; err set). */
int smooth_feed_start(smooth_feed_t *f, smooth_merge_t *m, int threads, char *err, size_t errlen);
/* As smooth_merge_next: the next sample 1; none left 0; read error -1
 * (m->err; m is the caller's again after 0 or -1). */
int smooth_feed_next(smooth_feed_t *f, smooth_sample_t *s);
/* Samples of kind k handed out so far (m->used[k] of one thread). */
uint64_t smooth_feed_used(const smooth_feed_t *f, int k);
/* Share of the input consumed, 0..1 (as of the chunk being read). */
double smooth_feed_progress(const smooth_feed_t *f);
/* Stop the reader thread, if it runs (after a failure); m is the caller's
 * again.  Safe to call at any time, and more than once. */
void smooth_feed_stop(smooth_feed_t *f);

/* ---- the outputs of the backward pass ------------------------------------
 *
 * aidnav_smooth (the core, in the calling thread) delivers the smoothed
 * solutions in time order to smooth_out_put.  Their outputs are made in two
 * stages, one per thread (issue 17: before, one output thread did all of it
 * and was busy all the time, while the calling thread, re-reading the
 * core's records, was busy about a quarter of it):
 *
 *   build (the calling thread, inside smooth_out_put): everything that
 *     follows the order of the solutions and its state: the side record,
 *     the epochs (dead reckoning, filtered, smoothed, the grid's), the
 *     flags, the held-depth bookkeeping, the progress line; it hands the
 *     output on as items (smooth_out_next gives the slot, built in place;
 *     smooth_out_push sends it).
 *   emit (the output thread): each item in the order pushed.
 *
 * What each stage does is the caller's choice (aidnav_smooth.c), made from
 * the per-thread profile of the 6 h mission (perf, 2 cores; the writes'
 * kernel time stays with whichever thread writes a file):
 *   - no exports: build also encodes every nav_t (dead reckoning,
 *     filtered, smoothed) into the item (the payload: the epochs serve
 *     nothing else); emit puts every event's header with the log's event
 *     number around it and does the 1 MB writes.  (Session 8 split it 2
 *     events in 3 with the smoothed ones encoded by emit: the delivery
 *     145 -> 104 ms.  Session 9 measured emit the longer stage then, 49 ms
 *     of a 62 ms delivery against build's 37 ms plus the temporaries'
 *     removal after it, perf at 4 kHz; with the third encode in build the
 *     6 h run is 2 % faster: median of 20 alternating pairs 0.980, medians
 *     0.320 -> 0.306 s.)
 *   - with exports (CSV, SBET, fnv, GeoJSON: their text and writes as much
 *     work as all the rest): build writes the output log itself, emit gets
 *     the smoothed epochs for the exports only.
 * Either way the log's events are encoded and flushed exactly as with one
 * thread (one buffer, the same flush points and write sizes), so the bytes,
 * and which write fails first, are the same.
 *
 * The items travel through a bounded ring (SMOOTH_OUT_CHUNKS chunks of
 * SMOOTH_OUT_CHUNK items, about 0.8 MB inside smooth_out_t: allocate it
 * statically); nothing grows with the mission.  A grid (--rate) may give
 * any number of items for one solution: a chunk is published whenever it
 * is full, in the middle of a solution too.  The ring's cache lines pass
 * from one core to the other and back: smooth_out_next prefetches the lines
 * of the item a few ahead for writing (without it, with the ring full, the
 * build stalled on its stores: 5x its time with the exports).
 *
 * Failures, in the order of the outputs, whichever stage has them: emit's
 * first nonzero return stops the emits (the rest of the ring is drained
 * unseen); build sees it at its next publish and smooth_out_put returns
 * nonzero (aidnav_smooth then AIDNAV_E_CALLBACK).  build's nonzero return
 * (the side file unreadable; a write of the log, when build writes it)
 * stops the build at once (smooth_out_put returns nonzero) and travels
 * after the items it had pushed: if every one of them is emitted without
 * failure, smooth_out_finish returns build's code, else emit's.  So the
 * failure reported is the first in the order of the outputs, as with one
 * thread, though build runs up to a ring ahead; build and emit keep their
 * error texts apart (different return codes say whose it is).
 *
 * threads == 1: no thread; smooth_out_push calls emit on the item at once
 * (the one-thread reference: the same calls in the same order). */
#include "smooth_export.h"

#define SMOOTH_OUT_CHUNK 512u          /* items per chunk */
#define SMOOTH_OUT_CHUNKS 8u

typedef struct {
    int32_t kind;                      /* the caller's (aidnav-smooth: nav_t.kind) */
    int32_t nbytes;                    /* 0: u.e, the epoch; else u.bytes, its message encoded */
    union {
        smooth_epoch_t e;
        uint8_t bytes[sizeof(smooth_epoch_t)];
    } u;
} smooth_out_item_t;

typedef struct smooth_out smooth_out_t;
/* build: one solution to items (smooth_out_next/smooth_out_push); 0, or
 * nonzero: stop (its own failure, or smooth_out_push's nonzero return). */
typedef int (*smooth_out_build_fn)(void *ctx, smooth_out_t *o, const aidnav_solution_t *s);
/* emit: one item; 0, or nonzero: stop. */
typedef int (*smooth_out_emit_fn)(void *ctx, const smooth_out_item_t *it);

typedef struct {
    uint32_t n;                        /* items in it[] */
    int end;                           /* the last chunk */
    int stop;                          /* after the n items: build's failure (0: none) */
    smooth_out_item_t it[SMOOTH_OUT_CHUNK];
} smooth_out_chunk_t;

struct smooth_out {
    smooth_out_build_fn build;
    smooth_out_emit_fn emit;
    void *ctx;
    int threaded, running;
    int result;                        /* the first failure in the order of the items */
    int stopped;                       /* build: smooth_out_put has returned nonzero */
    int failed;                        /* emit has failed (read under mu) */
    smooth_out_item_t one;             /* threads == 1: the slot */
    pthread_t thread;
    pthread_mutex_t mu;
    pthread_cond_t filled, freed;
    uint32_t head, count, ptail;
    smooth_out_chunk_t *pc;            /* the chunk build fills */
    smooth_out_chunk_t ring[SMOOTH_OUT_CHUNKS];
};

/* 0, or -1 (the thread could not start; err set). */
int smooth_out_start(smooth_out_t *o, int threads, smooth_out_build_fn build,
                     smooth_out_emit_fn emit, void *ctx, char *err, size_t errlen);
/* The aidnav_solution_fn to give aidnav_smooth, with ctx = o: build. */
int smooth_out_put(void *o, const aidnav_solution_t *s);
/* For build: the slot of the next item (never NULL), then sent by
 * smooth_out_push (0; nonzero: the outputs have failed, build must return
 * nonzero). */
smooth_out_item_t *smooth_out_next(smooth_out_t *o);
int smooth_out_push(smooth_out_t *o);
/* After aidnav_smooth: every item through emit, the thread joined; the
 * first failure in the order of the items (emit's or build's return), or 0. */
int smooth_out_finish(smooth_out_t *o);

/* ---- the file writes of the forward pass ---------------------------------
 *
 * A writer thread takes the filter thread's file writes: the core store's
 * block flushes (aidnav_store_file.h's caller I/O: smooth_wr_store_io) and
 * the side records (smooth_wr_append, batched).  The filter thread copies
 * the bytes into one of SMOOTH_WR_BUFS buffers of SMOOTH_WR_BUF bytes (it
 * waits when all are queued: memory stays flat, 3 MiB) and goes on; the
 * writer pwrite()s them in the order handed over.  Streams (SMOOTH_WR_STREAMS,
 * e.g. the store and the side file) are independent files: each has its
 * own offset and its own first failure.  After a stream's write failed its
 * later writes are dropped and every call on it returns -1 with the failure
 * (smooth_wr_error); the other streams go on.
 * Reads of a stream's file only after smooth_wr_barrier (the store calls it
 * itself, through its hook, before it reads a block, and at close).
 * Signals go to the main thread (the writer blocks them all).
 * threads == 1: no thread, every write done in the calling thread at once
 * (a side batch when its buffer is full, or at the barrier). */
#define SMOOTH_WR_BUF (512u * 1024u)   /* bytes per buffer (= AIDNAV_FILE_BLOCK) */
#define SMOOTH_WR_BUFS 6u
#define SMOOTH_WR_STREAMS 2u

typedef struct {
    int fd;                            /* -1: closed */
    uint64_t off;                      /* smooth_wr_append's next offset */
    int batch;                         /* the buffer being filled by smooth_wr_append, or -1 */
    size_t blen;                       /* bytes in it */
    int failed, errnum;                /* first failure (written by the writer, read under mu) */
    uint64_t err_off;                  /* the offset its write was handed over with */
} smooth_wr_stream_t;

typedef struct {
    int stream;
    int fd;
    uint64_t off;
    size_t len;
    int punch;                         /* not a write: drop [off, off + len) (smooth_wr_punch) */
} smooth_wr_job_t;

typedef struct {
    struct smooth_wr_s *w;
    int stream;
} smooth_wr_hook_t;

typedef struct smooth_wr_s {
    int threaded, started, running, stop;
    pthread_t thread;
    pthread_mutex_t mu;
    pthread_cond_t work, done;
    /* the queue: q[(qhead + i) % BUFS], i < qcount, job indices in order;
     * q[qhead] is the one being written (it stays queued until done) */
    uint32_t q[SMOOTH_WR_BUFS], qhead, qcount;
    uint32_t freel[SMOOTH_WR_BUFS], nfree;
    smooth_wr_stream_t st[SMOOTH_WR_STREAMS];
    smooth_wr_hook_t hook[SMOOTH_WR_STREAMS];
    smooth_wr_job_t job[SMOOTH_WR_BUFS];
    uint8_t buf[SMOOTH_WR_BUFS][SMOOTH_WR_BUF];
} smooth_wr_t;

/* 0, or -1 (the thread could not start; err set).  Every stream closed. */
int smooth_wr_start(smooth_wr_t *w, int threads, char *err, size_t errlen);
/* Stream s writes to fd from now on (smooth_wr_append from offset off); its
 * failure forgotten.  Its earlier writes must be complete (smooth_wr_barrier). */
void smooth_wr_open(smooth_wr_t *w, int s, int fd, uint64_t off);
/* Queue len bytes (copied) at offset off of stream s's file.  0, or -1:
 * stream s has failed (smooth_wr_error). */
int smooth_wr_put(smooth_wr_t *w, int s, const void *buf, size_t len, uint64_t off);
/* Drop bytes [off, off + len) of stream s's file, behind the stream's
 * queued writes (not a batch smooth_wr_append is still filling: that one
 * is queued when full, or at the barrier) with fallocate
 * FALLOC_FL_PUNCH_HOLE, the file's size kept: for the
 * parts of a temporary that nothing reads again, so that their page cache
 * is freed by the writer thread while the caller works, not by the caller
 * when it removes the file (6 h mission: 9 ms at the end of the run).  Best
 * effort: a refusal is ignored and the stream does not fail.  Without the
 * thread it does nothing.  0, or -1 when stream s has failed. */
int smooth_wr_punch(smooth_wr_t *w, int s, uint64_t off, uint64_t len);
/* Append len bytes to stream s (into its batch, written when full).  0/-1. */
int smooth_wr_append(smooth_wr_t *w, int s, const void *buf, size_t len);
/* Stream s's batch handed over, and every write of s overlapping
 * [off, off + len) complete.  0, or -1: s has failed. */
int smooth_wr_barrier(smooth_wr_t *w, int s, uint64_t off, uint64_t len);
/* Stream s's first failure: 1 with the offset its write was handed over
 * with and its errno (0: a short write), or 0 (none). */
int smooth_wr_error(smooth_wr_t *w, int s, uint64_t *off, int *errnum);
/* The store's caller I/O (aidnav_file_set_io) through stream s. */
aidnav_file_io_t smooth_wr_store_io(smooth_wr_t *w, int s);
/* Every write handed over complete, the thread joined (safe at any time,
 * more than once; afterwards a new smooth_wr_start). */
void smooth_wr_stop(smooth_wr_t *w);

#endif /* AIDNAV_SMOOTH_PIPE_H */
