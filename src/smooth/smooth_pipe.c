/*
 * smooth_pipe.c — the reader thread of aidnav-smooth (smooth_pipe.h).
 */
#include "smooth_pipe.h"

#include <signal.h>
#include <stdio.h>
#include <string.h>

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
        if (s.kind == SK_ATTITUDE) aidnav_attitude_prepare(&s.u.attp, &s.u.att);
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
    /* signals (SIGINT, SIGTERM: aidnav-smooth removes its temporaries)
     * are taken by the main thread */
    sigset_t all, old;
    sigfillset(&all);
    pthread_sigmask(SIG_SETMASK, &all, &old);
    const int rc = pthread_create(&f->thread, NULL, feed_main, f);
    pthread_sigmask(SIG_SETMASK, &old, NULL);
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
        if (r == 1) {
            f->used[s->kind]++;
            if (s->kind == SK_ATTITUDE) aidnav_attitude_prepare(&s->u.attp, &s->u.att);
        }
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

/* ---- the outputs of the backward pass ------------------------------------ */

static void *out_main(void *arg)
{
    smooth_out_t *o = arg;
    for (;;) {
        pthread_mutex_lock(&o->mu);
        while (o->count == 0) pthread_cond_wait(&o->filled, &o->mu);
        smooth_out_chunk_t *c = &o->ring[o->head];
        pthread_mutex_unlock(&o->mu);
        for (uint32_t i = 0; i < c->n && !o->result; i++) o->result = o->fn(o->ctx, &c->s[i]);
        const int end = c->end;
        pthread_mutex_lock(&o->mu);
        if (o->result) o->failed = 1;
        o->head = (o->head + 1) % SMOOTH_OUT_CHUNKS;
        o->count--;
        pthread_cond_signal(&o->freed);
        pthread_mutex_unlock(&o->mu);
        if (end) return NULL;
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
    return c;
}

/* Hand the chunk being filled to the output thread; 1 when fn has failed. */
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

int smooth_out_start(smooth_out_t *o, int threads, smooth_out_fn fn, void *ctx, char *err,
                     size_t errlen)
{
    o->fn = fn;
    o->ctx = ctx;
    o->threaded = threads > 1;
    o->running = 0;
    o->result = 0;
    o->failed = 0;
    o->head = o->count = o->ptail = 0;
    o->pc = NULL;
    if (!o->threaded) return 0;
    pthread_mutex_init(&o->mu, NULL);
    pthread_cond_init(&o->filled, NULL);
    pthread_cond_init(&o->freed, NULL);
    sigset_t all, old;
    sigfillset(&all);
    pthread_sigmask(SIG_SETMASK, &all, &old);
    const int rc = pthread_create(&o->thread, NULL, out_main, o);
    pthread_sigmask(SIG_SETMASK, &old, NULL);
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

int smooth_out_put(void *ctx, const aidnav_solution_t *s)
{
    smooth_out_t *o = ctx;
    if (!o->threaded) return o->result = o->fn(o->ctx, s);
    o->pc->s[o->pc->n++] = *s;
    if (o->pc->n < SMOOTH_OUT_CHUNK) return 0;
    if (out_publish(o, 0)) {
        o->pc = out_acquire(o);        /* (emptied: finish sends it as the end) */
        return 1;
    }
    o->pc = out_acquire(o);
    return 0;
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
