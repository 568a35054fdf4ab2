/*
 * smooth_pipe.c — aidnav-smooth's threads (smooth_pipe.h): the reader, the
 * output thread and the writer of the forward pass's files.
 */
#include "smooth_pipe.h"

#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

/* Start fn(arg) in thread *t with every signal blocked in it (SIGINT and
 * SIGTERM, on which aidnav-smooth removes its temporaries, are taken by the
 * main thread): pthread_create's result. */
static int start_thread(pthread_t *t, void *(*fn)(void *), void *arg)
{
    sigset_t all, old;
    sigfillset(&all);
    pthread_sigmask(SIG_SETMASK, &all, &old);
    const int rc = pthread_create(t, NULL, fn, arg);
    pthread_sigmask(SIG_SETMASK, &old, NULL);
    return rc;
}

/* ---- the ring ------------------------------------------------------------ */

/* A free chunk for the producer, emptied; NULL when told to stop. */
static smooth_feed_chunk_t *producer_acquire(smooth_feed_t *f)
{
    smooth_feed_chunk_t *c = NULL;
    pthread_mutex_lock(&f->mu);
    while (f->count == SMOOTH_FEED_CHUNKS && !f->stop) pthread_cond_wait(&f->freed, &f->mu);
    if (!f->stop) c = &f->ring[f->ptail];
    pthread_mutex_unlock(&f->mu);
    if (c) {
        c->n = 0;
        c->rr = 1;
        c->nmsg = c->textlen = 0;
    }
    return c;
}

static void producer_publish(smooth_feed_t *f, smooth_feed_chunk_t *c, int rr)
{
    c->rr = rr;
    c->progress = smooth_merge_progress(f->m);
    pthread_mutex_lock(&f->mu);
    f->ptail = (f->ptail + 1) % SMOOTH_FEED_CHUNKS;
    f->count++;
    pthread_cond_signal(&f->filled);
    pthread_mutex_unlock(&f->mu);
}

/* The merge's message hook: the line goes with the samples. */
static void feed_say(void *ctx, const char *line)
{
    smooth_feed_t *f = ctx;
    const size_t len = strlen(line) + 1;
    if (!f->pc) return;                /* stopped */
    if (f->pc->nmsg == SMOOTH_FEED_MSGS || f->pc->textlen + len > SMOOTH_FEED_TEXT) {
        producer_publish(f, f->pc, 1);
        if (!(f->pc = producer_acquire(f))) return;
    }
    smooth_feed_chunk_t *c = f->pc;
    const size_t n = len <= SMOOTH_FEED_TEXT ? len : SMOOTH_FEED_TEXT;
    memcpy(c->text + c->textlen, line, n);
    c->text[c->textlen + n - 1] = 0;
    c->msg[c->nmsg].at = c->n;
    c->msg[c->nmsg].off = c->textlen;
    c->nmsg++;
    c->textlen += (uint32_t)n;
}

static void *feed_main(void *arg)
{
    smooth_feed_t *f = arg;
    if (!(f->pc = producer_acquire(f))) return NULL;
    for (;;) {
        smooth_sample_t s;
        /* into a local: a message may move on to the next chunk meanwhile */
        const int r = smooth_merge_next(f->m, &s);
        if (!f->pc) return NULL;       /* stopped inside a message */
        if (r != 1) {
            producer_publish(f, f->pc, r);
            f->pc = NULL;
            return NULL;
        }
        f->pc->s[f->pc->n++] = s;
        if (f->pc->n == SMOOTH_FEED_CHUNK) {
            producer_publish(f, f->pc, 1);
            if (!(f->pc = producer_acquire(f))) return NULL;
        }
    }
}

/* ---- the filter thread's side ------------------------------------------- */

int smooth_feed_start(smooth_feed_t *f, smooth_merge_t *m, int threads, char *err, size_t errlen)
{
    f->m = m;
    f->threaded = threads > 1;
    f->running = f->ended = f->stop = 0;
    f->end_rr = 0;
    memset(f->used, 0, sizeof f->used);
    f->progress = 0.0;
    f->head = f->count = f->ptail = 0;
    f->pc = f->cc = NULL;
    f->ci = f->cm = 0;
    if (!f->threaded) return 0;
    m->say = feed_say;
    m->say_ctx = f;
    pthread_mutex_init(&f->mu, NULL);
    pthread_cond_init(&f->filled, NULL);
    pthread_cond_init(&f->freed, NULL);
    const int rc = start_thread(&f->thread, feed_main, f);
    if (rc != 0) {
        snprintf(err, errlen, "cannot start the reader thread: %s", strerror(rc));
        m->say = NULL;
        return -1;
    }
    f->running = 1;
    return 0;
}

static void feed_join(smooth_feed_t *f)
{
    if (!f->running) return;
    pthread_join(f->thread, NULL);
    f->running = 0;
    f->m->say = NULL;
    pthread_mutex_destroy(&f->mu);
    pthread_cond_destroy(&f->filled);
    pthread_cond_destroy(&f->freed);
}

int smooth_feed_next(smooth_feed_t *f, smooth_sample_t *s)
{
    if (!f->threaded) {
        const int r = smooth_merge_next(f->m, s);
        if (r == 1) f->used[s->kind]++;
        return r;
    }
    if (f->ended) return f->end_rr;
    for (;;) {
        smooth_feed_chunk_t *c = f->cc;
        if (!c) {
            pthread_mutex_lock(&f->mu);
            while (f->count == 0) pthread_cond_wait(&f->filled, &f->mu);
            c = f->cc = &f->ring[f->head];
            pthread_mutex_unlock(&f->mu);
            f->ci = f->cm = 0;
        }
        /* the messages that came before this sample */
        while (f->cm < c->nmsg && c->msg[f->cm].at == f->ci) fputs(c->text + c->msg[f->cm++].off, stderr);
        if (f->ci < c->n) {
            *s = c->s[f->ci++];
            f->used[s->kind]++;
            return 1;
        }
        f->progress = c->progress;
        const int rr = c->rr;
        pthread_mutex_lock(&f->mu);
        f->head = (f->head + 1) % SMOOTH_FEED_CHUNKS;
        f->count--;
        pthread_cond_signal(&f->freed);
        pthread_mutex_unlock(&f->mu);
        f->cc = NULL;
        if (rr != 1) {
            feed_join(f);
            f->ended = 1;
            f->end_rr = rr;
            return rr;
        }
    }
}

uint64_t smooth_feed_used(const smooth_feed_t *f, int k)
{
    return f->used[k];
}

double smooth_feed_progress(const smooth_feed_t *f)
{
    return f->threaded ? f->progress : smooth_merge_progress(f->m);
}

void smooth_feed_stop(smooth_feed_t *f)
{
    if (!f->threaded || !f->running) return;
    pthread_mutex_lock(&f->mu);
    f->stop = 1;
    pthread_cond_broadcast(&f->freed);
    pthread_mutex_unlock(&f->mu);
    feed_join(f);
    f->ended = 1;
    f->end_rr = -1;
}

/* ---- the outputs of the backward pass: build here, emit there ----------- */

static void *out_main(void *arg)
{
    smooth_out_t *o = arg;
    int result = 0;                    /* emit's first failure, or build's reached */
    for (;;) {
        pthread_mutex_lock(&o->mu);
        while (o->count == 0) pthread_cond_wait(&o->filled, &o->mu);
        smooth_out_chunk_t *c = &o->ring[o->head];
        pthread_mutex_unlock(&o->mu);
        for (uint32_t i = 0; i < c->n && !result; i++) result = o->emit(o->ctx, &c->it[i]);
        const int emit_failed = result != 0;
        if (!result && c->stop) result = c->stop;   /* every item before it emitted */
        const int end = c->end;
        pthread_mutex_lock(&o->mu);
        if (emit_failed) o->failed = 1;
        o->head = (o->head + 1) % SMOOTH_OUT_CHUNKS;
        o->count--;
        pthread_cond_signal(&o->freed);
        pthread_mutex_unlock(&o->mu);
        if (end) {
            o->result = result;        /* read after the join */
            return NULL;
        }
    }
}

static smooth_out_chunk_t *out_acquire(smooth_out_t *o)
{
    pthread_mutex_lock(&o->mu);
    while (o->count == SMOOTH_OUT_CHUNKS) pthread_cond_wait(&o->freed, &o->mu);
    smooth_out_chunk_t *c = &o->ring[o->ptail];
    pthread_mutex_unlock(&o->mu);
    c->n = 0;
    c->end = 0;
    c->stop = 0;
    return c;
}

/* Hand the chunk being filled to the output thread; 1 when emit has failed. */
static int out_publish(smooth_out_t *o, int end)
{
    o->pc->end = end;
    pthread_mutex_lock(&o->mu);
    o->ptail = (o->ptail + 1) % SMOOTH_OUT_CHUNKS;
    o->count++;
    const int failed = o->failed;
    pthread_cond_signal(&o->filled);
    pthread_mutex_unlock(&o->mu);
    o->pc = NULL;
    return failed;
}

int smooth_out_start(smooth_out_t *o, int threads, smooth_out_build_fn build,
                     smooth_out_emit_fn emit, void *ctx, char *err, size_t errlen)
{
    o->build = build;
    o->emit = emit;
    o->ctx = ctx;
    o->threaded = threads > 1;
    o->running = 0;
    o->result = 0;
    o->stopped = 0;
    o->failed = 0;
    o->head = o->count = o->ptail = 0;
    o->pc = NULL;
    if (!o->threaded) return 0;
    pthread_mutex_init(&o->mu, NULL);
    pthread_cond_init(&o->filled, NULL);
    pthread_cond_init(&o->freed, NULL);
    const int rc = start_thread(&o->thread, out_main, o);
    if (rc != 0) {
        snprintf(err, errlen, "cannot start the output thread: %s", strerror(rc));
        pthread_mutex_destroy(&o->mu);
        pthread_cond_destroy(&o->filled);
        pthread_cond_destroy(&o->freed);
        return -1;
    }
    o->running = 1;
    o->pc = out_acquire(o);
    return 0;
}

/* Items ahead of the one being built whose cache lines are asked for, for
 * writing, before the build stores into them: the ring's lines come from
 * the output thread's cache, where the emit last read them. */
#define OUT_PREFETCH 4u

smooth_out_item_t *smooth_out_next(smooth_out_t *o)
{
    if (!o->threaded) return &o->one;
    smooth_out_chunk_t *c = o->pc;
#if defined(__GNUC__)
    if (c->n + OUT_PREFETCH < SMOOTH_OUT_CHUNK) {
        const char *p = (const char *)&c->it[c->n + OUT_PREFETCH];
        for (size_t k = 0; k < sizeof(smooth_out_item_t); k += 64) __builtin_prefetch(p + k, 1);
    }
#endif
    return &c->it[c->n];
}

int smooth_out_push(smooth_out_t *o)
{
    if (!o->threaded) {
        const int rc = o->emit(o->ctx, &o->one);
        if (rc && !o->result) o->result = rc;
        return rc;
    }
    if (++o->pc->n < SMOOTH_OUT_CHUNK) return 0;
    const int failed = out_publish(o, 0);
    o->pc = out_acquire(o);            /* (emptied after a failure: finish sends it as the end) */
    if (failed) o->stopped = 1;
    return failed;
}

int smooth_out_put(void *ctx, const aidnav_solution_t *s)
{
    smooth_out_t *o = ctx;
    if (o->stopped) return 1;
    const int rc = o->build(o->ctx, o, s);
    if (!rc) return 0;
    o->stopped = 1;
    if (!o->threaded) {
        if (!o->result) o->result = rc;   /* build's own (emit's is set already) */
    } else if (!o->pc->stop) {
        o->pc->stop = rc;              /* after the items pushed so far; emit's if it came first */
    }
    return 1;
}

int smooth_out_finish(smooth_out_t *o)
{
    if (!o->threaded) return o->result;
    if (!o->running) return -1;
    out_publish(o, 1);
    pthread_join(o->thread, NULL);
    o->running = 0;
    pthread_mutex_destroy(&o->mu);
    pthread_cond_destroy(&o->filled);
    pthread_cond_destroy(&o->freed);
    return o->result;
}

/* ---- the file writes of the forward pass --------------------------------- */

/* Write job j from buffer b: 0, or -1 with *errnum (0: a short write). */
static int wr_write(const smooth_wr_job_t *j, const uint8_t *b, int *errnum)
{
    size_t done = 0;
    while (done < j->len) {
        const ssize_t n = pwrite(j->fd, b + done, j->len - done, (off_t)(j->off + done));
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
            *errnum = n < 0 ? errno : 0;
            return -1;
        }
        done += (size_t)n;
    }
    return 0;
}

/* The queue's front job written (or dropped: its stream failed), then
 * freed; called with mu held, returns with it held. */
static void wr_do_front(smooth_wr_t *w)
{
    const uint32_t ji = w->q[w->qhead];
    const smooth_wr_job_t *j = &w->job[ji];
    smooth_wr_stream_t *st = &w->st[j->stream];
    const int skip = st->failed;
    int errnum = 0, rc = 0;
    if (w->threaded) pthread_mutex_unlock(&w->mu);
    if (j->punch) {
        if (!skip) (void)fallocate(j->fd, FALLOC_FL_PUNCH_HOLE | FALLOC_FL_KEEP_SIZE, (off_t)j->off,
                                   (off_t)j->len);
    } else if (!skip) {
        rc = wr_write(j, w->buf[ji], &errnum);
    }
    if (w->threaded) pthread_mutex_lock(&w->mu);
    if (rc != 0 && !st->failed) {
        st->failed = 1;
        st->errnum = errnum;
        st->err_off = j->off;
    }
    w->qhead = (w->qhead + 1) % SMOOTH_WR_BUFS;
    w->qcount--;
    w->freel[w->nfree++] = ji;
    if (w->threaded) pthread_cond_broadcast(&w->done);
}

static void *wr_main(void *arg)
{
    smooth_wr_t *w = arg;
    pthread_mutex_lock(&w->mu);
    for (;;) {
        while (w->qcount == 0 && !w->stop) pthread_cond_wait(&w->work, &w->mu);
        if (w->qcount == 0) break;     /* stopped, and everything written */
        wr_do_front(w);
    }
    pthread_mutex_unlock(&w->mu);
    return NULL;
}

static void wr_lock(smooth_wr_t *w)
{
    if (w->threaded) pthread_mutex_lock(&w->mu);
}
static void wr_unlock(smooth_wr_t *w)
{
    if (w->threaded) pthread_mutex_unlock(&w->mu);
}

/* A free buffer for stream s into *ji (waiting for one: the memory stays
 * flat); -1 when s has failed. */
static int wr_acquire(smooth_wr_t *w, int s, uint32_t *ji)
{
    wr_lock(w);
    while (w->nfree == 0 && !w->st[s].failed) {
        pthread_cond_wait(&w->done, &w->mu);   /* (only with the thread: without it every buffer but the batches is free) */
    }
    const int failed = w->st[s].failed;
    if (!failed) *ji = w->freel[--w->nfree];
    wr_unlock(w);
    return failed ? -1 : 0;
}

/* Queue buffer ji (len bytes at off of fd, stream s; punch: the range
 * dropped instead, smooth_wr_punch): done now without a thread.  0, or -1
 * when s has failed (ji freed). */
static int wr_submit(smooth_wr_t *w, uint32_t ji, int s, int fd, uint64_t off, size_t len,
                     int punch)
{
    smooth_wr_job_t *j = &w->job[ji];
    j->stream = s;
    j->fd = fd;
    j->off = off;
    j->len = len;
    j->punch = punch;
    wr_lock(w);
    const int failed = w->st[s].failed;
    if (failed) {
        w->freel[w->nfree++] = ji;
    } else {
        w->q[(w->qhead + w->qcount) % SMOOTH_WR_BUFS] = ji;
        w->qcount++;
        if (w->threaded) pthread_cond_signal(&w->work);
        else wr_do_front(w);
    }
    const int now_failed = w->st[s].failed;
    wr_unlock(w);
    return failed || (!w->threaded && now_failed) ? -1 : 0;
}

int smooth_wr_start(smooth_wr_t *w, int threads, char *err, size_t errlen)
{
    w->threaded = threads > 1;
    w->running = w->stop = 0;
    w->qhead = w->qcount = 0;
    w->nfree = SMOOTH_WR_BUFS;
    for (uint32_t i = 0; i < SMOOTH_WR_BUFS; i++) w->freel[i] = SMOOTH_WR_BUFS - 1 - i;
    for (uint32_t s = 0; s < SMOOTH_WR_STREAMS; s++) {
        memset(&w->st[s], 0, sizeof w->st[s]);
        w->st[s].fd = -1;
        w->st[s].batch = -1;
    }
    w->started = 1;
    if (!w->threaded) return 0;
    /* every buffer in memory from the start: how many a run happens to
     * have in flight at once would otherwise set its peak RSS (up to
     * 3 MiB more or less, whatever the mission's length) */
    memset(w->buf, 0, sizeof w->buf);
    pthread_mutex_init(&w->mu, NULL);
    pthread_cond_init(&w->work, NULL);
    pthread_cond_init(&w->done, NULL);
    const int rc = start_thread(&w->thread, wr_main, w);
    if (rc != 0) {
        snprintf(err, errlen, "cannot start the writer thread: %s", strerror(rc));
        pthread_mutex_destroy(&w->mu);
        pthread_cond_destroy(&w->work);
        pthread_cond_destroy(&w->done);
        w->started = 0;
        return -1;
    }
    w->running = 1;
    return 0;
}

void smooth_wr_open(smooth_wr_t *w, int s, int fd, uint64_t off)
{
    smooth_wr_stream_t *st = &w->st[s];
    wr_lock(w);
    if (st->batch >= 0) w->freel[w->nfree++] = (uint32_t)st->batch;
    st->fd = fd;
    st->off = off;
    st->batch = -1;
    st->blen = 0;
    st->failed = st->errnum = 0;
    st->err_off = 0;
    wr_unlock(w);
}

static int wr_put_fd(smooth_wr_t *w, int s, int fd, const void *buf, size_t len, uint64_t off)
{
    const uint8_t *p = buf;
    while (len > 0) {
        uint32_t ji;
        const size_t n = len < SMOOTH_WR_BUF ? len : SMOOTH_WR_BUF;
        if (wr_acquire(w, s, &ji) != 0) return -1;
        memcpy(w->buf[ji], p, n);
        if (wr_submit(w, ji, s, fd, off, n, 0) != 0) return -1;
        p += n;
        off += n;
        len -= n;
    }
    return 0;
}

int smooth_wr_punch(smooth_wr_t *w, int s, uint64_t off, uint64_t len)
{
    uint32_t ji;
    if (!w->threaded || len == 0) return 0;
    if (wr_acquire(w, s, &ji) != 0) return -1;
    return wr_submit(w, ji, s, w->st[s].fd, off, (size_t)len, 1);
}

int smooth_wr_put(smooth_wr_t *w, int s, const void *buf, size_t len, uint64_t off)
{
    return wr_put_fd(w, s, w->st[s].fd, buf, len, off);
}

/* Hand stream s's batch over (if it holds bytes). */
static int wr_flush_batch(smooth_wr_t *w, int s)
{
    smooth_wr_stream_t *st = &w->st[s];
    if (st->batch < 0 || st->blen == 0) return 0;
    const uint32_t ji = (uint32_t)st->batch;
    const size_t n = st->blen;
    st->batch = -1;
    st->blen = 0;
    const uint64_t off = st->off;
    st->off += n;
    return wr_submit(w, ji, s, st->fd, off, n, 0);
}

int smooth_wr_append(smooth_wr_t *w, int s, const void *buf, size_t len)
{
    smooth_wr_stream_t *st = &w->st[s];
    const uint8_t *p = buf;
    while (len > 0) {
        if (st->batch < 0) {
            uint32_t ji;
            if (wr_acquire(w, s, &ji) != 0) return -1;
            st->batch = (int)ji;
            st->blen = 0;
        }
        const size_t room = SMOOTH_WR_BUF - st->blen;
        const size_t n = len < room ? len : room;
        memcpy(w->buf[st->batch] + st->blen, p, n);
        st->blen += n;
        p += n;
        len -= n;
        if (st->blen == SMOOTH_WR_BUF && wr_flush_batch(w, s) != 0) return -1;
    }
    return 0;
}

/* A queued write of stream s overlapping [off, end) (mu held). */
static int wr_pending(const smooth_wr_t *w, int s, uint64_t off, uint64_t end)
{
    for (uint32_t i = 0; i < w->qcount; i++) {
        const smooth_wr_job_t *j = &w->job[w->q[(w->qhead + i) % SMOOTH_WR_BUFS]];
        if (j->stream == s && j->off < end && off < j->off + j->len) return 1;
    }
    return 0;
}

int smooth_wr_barrier(smooth_wr_t *w, int s, uint64_t off, uint64_t len)
{
    const int rc = wr_flush_batch(w, s);
    const uint64_t end = len > UINT64_MAX - off ? UINT64_MAX : off + len;
    wr_lock(w);
    if (w->threaded)
        while (wr_pending(w, s, off, end)) pthread_cond_wait(&w->done, &w->mu);
    const int failed = w->st[s].failed;
    wr_unlock(w);
    return rc != 0 || failed ? -1 : 0;
}

int smooth_wr_error(smooth_wr_t *w, int s, uint64_t *off, int *errnum)
{
    wr_lock(w);
    const int failed = w->st[s].failed;
    *off = w->st[s].err_off;
    *errnum = w->st[s].errnum;
    wr_unlock(w);
    return failed;
}

static int wr_store_write(void *ctx, FILE *f, const void *buf, size_t len, uint64_t off,
                          aidnav_file_ioerr_t *e)
{
    const smooth_wr_hook_t *h = ctx;
    if (wr_put_fd(h->w, h->stream, fileno(f), buf, len, off) == 0) return 0;
    smooth_wr_error(h->w, h->stream, &e->offset, &e->errnum);
    return -1;
}

static int wr_store_barrier(void *ctx, FILE *f, uint64_t off, uint64_t len, aidnav_file_ioerr_t *e)
{
    const smooth_wr_hook_t *h = ctx;
    (void)f;
    if (smooth_wr_barrier(h->w, h->stream, off, len) == 0) return 0;
    smooth_wr_error(h->w, h->stream, &e->offset, &e->errnum);
    return -1;
}

aidnav_file_io_t smooth_wr_store_io(smooth_wr_t *w, int s)
{
    aidnav_file_io_t io;
    w->hook[s].w = w;
    w->hook[s].stream = s;
    io.ctx = &w->hook[s];
    io.write = wr_store_write;
    io.barrier = wr_store_barrier;
    return io;
}

void smooth_wr_stop(smooth_wr_t *w)
{
    if (!w->started) return;
    for (int s = 0; s < (int)SMOOTH_WR_STREAMS; s++) wr_flush_batch(w, s);
    if (w->running) {
        pthread_mutex_lock(&w->mu);
        w->stop = 1;
        pthread_cond_signal(&w->work);
        pthread_mutex_unlock(&w->mu);
        pthread_join(w->thread, NULL);
        w->running = 0;
    }
    if (w->threaded) {
        pthread_mutex_destroy(&w->mu);
        pthread_cond_destroy(&w->work);
        pthread_cond_destroy(&w->done);
    }
    w->started = 0;
}
