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
