/*
 * lcmlog.c — streaming, resynchronising LCM event-log reader (lcmlog.h).
 *
 * One buffer buf[pos, end) mirrors the file from offset base + pos.  Every
 * candidate event is checked in the buffer before it is consumed, so a
 * refused candidate costs nothing: the scan resumes one byte after its sync
 * word (rule 2 of lcmlog.h) and no good event hidden in a bogus length is
 * lost.
 */
#include "lcmlog.h"

#include <errno.h>
#include <stddef.h>
#include <inttypes.h>
#include <string.h>
#include <sys/stat.h>

static uint32_t be32(const uint8_t *p)
{
    return ((uint32_t)p[0] << 24) | ((uint32_t)p[1] << 16) |
           ((uint32_t)p[2] << 8) | (uint32_t)p[3];
}

static int64_t be64(const uint8_t *p)
{
    uint64_t v = 0;
    for (int i = 0; i < 8; i++) v = (v << 8) | p[i];
    return (int64_t)v;
}

/* Make at least n bytes available from pos if the file has them; returns the
 * number available (less than n only at the end of the file). */
static uint32_t ensure(lcmlog_t *lg, uint32_t n)
{
    if (lg->end - lg->pos >= n || lg->eof) return lg->end - lg->pos;
    if (lg->pos > 0) {
        memmove(lg->buf, lg->buf + lg->pos, lg->end - lg->pos);
        lg->base += lg->pos;
        lg->end -= lg->pos;
        lg->pos = 0;
        lg->have_last = 0;        /* the last event's bytes may be gone */
    }
    while (lg->end - lg->pos < n && !lg->eof) {
        size_t got = fread(lg->buf + lg->end, 1, sizeof lg->buf - lg->end, lg->f);
        lg->end += (uint32_t)got;
        if (got == 0) {
            if (ferror(lg->f)) {
                lg->io_error = 1;
                snprintf(lg->err, sizeof lg->err, "%s: byte %" PRIu64 ": read error: %s",
                         lg->path, lg->base + lg->end, strerror(errno));
            }
            lg->eof = 1;
        }
    }
    return lg->end - lg->pos;
}

/* Is there a plausible header at p (avail bytes)?  NULL if so (cl, dl set),
 * else the reason, written to why. */
static const char *check_header(const uint8_t *p, uint32_t avail, uint32_t *cl,
                                uint32_t *dl, char *why, size_t whylen)
{
    if (avail < LCMLOG_HEADER) {
        snprintf(why, whylen, "truncated event header (%u of %u bytes before the end of the file)",
                 avail, LCMLOG_HEADER);
        return why;
    }
    if (be32(p) != LCMLOG_SYNC) {
        snprintf(why, whylen, "no sync word (0x%08x instead of 0x%08x)", be32(p), LCMLOG_SYNC);
        return why;
    }
    int64_t eventnum = be64(p + 4);
    uint32_t c = be32(p + 20), d = be32(p + 24);
    if (eventnum < 0) {
        snprintf(why, whylen, "implausible event number %" PRId64, eventnum);
        return why;
    }
    if (c < 1 || c > LCMLOG_CHANNEL_MAX) {
        snprintf(why, whylen, "implausible channel length %u (limit %u)", c, LCMLOG_CHANNEL_MAX);
        return why;
    }
    if (d > LCMLOG_DATA_MAX) {
        snprintf(why, whylen, "implausible data length %u (limit %u)", d, LCMLOG_DATA_MAX);
        return why;
    }
    if (avail < LCMLOG_HEADER + c) {
        snprintf(why, whylen, "event truncated in its channel name (%u of %u bytes)",
                 avail - LCMLOG_HEADER, c);
        return why;
    }
    for (uint32_t i = 0; i < c; i++) {
        uint8_t ch = p[LCMLOG_HEADER + i];
        if (ch < 0x20 || ch > 0x7e) {
            snprintf(why, whylen, "non-printable byte 0x%02x in the channel name", ch);
            return why;
        }
    }
    *cl = c;
    *dl = d;
    return NULL;
}

static void mark_bad(lcmlog_t *lg, uint64_t off, const char *why)
{
    if (lg->in_bad) return;
    lg->in_bad = 1;
    lg->bad_start = off;
    snprintf(lg->bad_reason, sizeof lg->bad_reason, "%s", why);
}

static void flush_bad(lcmlog_t *lg, uint64_t upto)
{
    if (!lg->in_bad) return;
    uint64_t len = upto - lg->bad_start;
    lg->bad_spans++;
    lg->bad_bytes += len;
    if (lg->on_bad) lg->on_bad(lg->on_bad_ctx, lg->path, lg->bad_start, len, lg->bad_reason);
    lg->in_bad = 0;
}

int lcmlog_open(lcmlog_t *lg, const char *path, lcmlog_bad_fn on_bad, void *ctx)
{
    memset(lg, 0, offsetof(lcmlog_t, buf));
    lg->base = 0;
    lg->pos = lg->end = 0;
    lg->eof = lg->in_bad = lg->have_last = lg->io_error = 0;
    lg->events = lg->bad_spans = lg->bad_bytes = lg->rejected = 0;
    lg->on_bad = on_bad;
    lg->on_bad_ctx = ctx;
    lg->err[0] = 0;
    snprintf(lg->path, sizeof lg->path, "%s", path);
    lg->f = fopen(path, "rb");
    if (!lg->f) {
        snprintf(lg->err, sizeof lg->err, "%s: cannot open: %s", path, strerror(errno));
        return -1;
    }
    struct stat st;
    if (fstat(fileno(lg->f), &st) == 0 && S_ISDIR(st.st_mode)) {
        snprintf(lg->err, sizeof lg->err, "%s: is a directory, not an LCM log", path);
        fclose(lg->f);
        lg->f = NULL;
        return -1;
    }
    lg->size = (fstat(fileno(lg->f), &st) == 0 && S_ISREG(st.st_mode)) ? (uint64_t)st.st_size
                                                                        : UINT64_MAX;
    return 0;
}

/* Skip n bytes from pos (data too large to load). 0, or -1 at the end. */
static int skip_bytes(lcmlog_t *lg, uint64_t n)
{
    while (n > 0) {
        uint32_t avail = ensure(lg, 1);
        if (avail == 0) return -1;
        uint32_t k = avail < n ? avail : (uint32_t)n;
        lg->pos += k;
        n -= k;
    }
    return 0;
}

int lcmlog_next(lcmlog_t *lg, lcmlog_event_t *ev)
{
    char why[160];
    for (;;) {
        if (lg->io_error) return -1;
        uint32_t avail = ensure(lg, LCMLOG_HEADER + LCMLOG_CHANNEL_MAX);
        if (lg->io_error) return -1;
        if (avail == 0) {
            flush_bad(lg, lg->base + lg->end);
            return 0;
        }
        const uint8_t *p = lg->buf + lg->pos;
        uint64_t off = lg->base + lg->pos;
        uint32_t cl = 0, dl = 0;
        const char *bad = check_header(p, avail, &cl, &dl, why, sizeof why);
        uint64_t total = (uint64_t)LCMLOG_HEADER + cl + dl;
        int large = dl > LCMLOG_LOAD_MAX;
        int past_end = !bad && lg->size != UINT64_MAX && off + total > lg->size;
        if (!bad && (!large || past_end)) {
            uint64_t want = total + 4u < LCMLOG_BUF ? total + 4u : LCMLOG_BUF;
            avail = ensure(lg, (uint32_t)want);
            p = lg->buf + lg->pos;
            int short_ = past_end || avail < total;
            /* Followed by neither the end nor a sync word, or running past the
             * end: is the length corrupt (a real event starts inside the
             * claimed data)? */
            if (short_ || (avail >= total + 4u && be32(p + total) != LCMLOG_SYNC)) {
                uint32_t c2, d2, lim = avail < total ? avail : (uint32_t)total;
                char w2[160];
                for (uint32_t i = LCMLOG_HEADER + cl; i < lim; i++) {
                    if (p[i] != 0xED) continue;
                    if (!check_header(p + i, avail - i, &c2, &d2, w2, sizeof w2)) {
                        snprintf(why, sizeof why, "corrupt data length %u: an event starts"
                                 " inside it at byte %" PRIu64, dl, off + i);
                        bad = why;
                        break;
                    }
                }
            }
            if (!bad && short_) {
                uint64_t left = lg->size != UINT64_MAX ? lg->size - off : avail;
                snprintf(why, sizeof why, "truncated event: it claims %" PRIu64
                         " bytes, the file ends after %" PRIu64, total, left);
                bad = why;
            }
        }
        if (bad) {
            mark_bad(lg, off, bad);
            /* resume at the next candidate sync byte */
            const uint8_t *q = memchr(p + 1, 0xED, lg->end - lg->pos - 1);
            lg->pos = q ? (uint32_t)(q - lg->buf) : lg->end;
            continue;
        }
        flush_bad(lg, off);
        ev->eventnum = be64(p + 4);
        ev->timestamp = be64(p + 12);
        ev->offset = off;
        ev->channel_len = cl;
        ev->data_len = dl;
        memcpy(ev->channel, p + LCMLOG_HEADER, cl);
        ev->channel[cl] = 0;
        lg->events++;
        if (large) {
            ev->data = NULL;
            lg->pos += LCMLOG_HEADER + cl;
            lg->have_last = 0;
            if (skip_bytes(lg, dl) != 0) {
                /* only without a known file size: the file ended inside */
                lg->events--;
                mark_bad(lg, off, "truncated event (large data ends beyond the end of the file)");
                continue;
            }
            return 1;
        }
        ev->data = p + LCMLOG_HEADER + cl;
        lg->pos += (uint32_t)total;
        lg->last_offset = off;
        lg->have_last = 1;
        return 1;
    }
}

void lcmlog_reject(lcmlog_t *lg, const char *reason)
{
    if (!lg->have_last || lg->last_offset < lg->base) return;
    lg->events--;
    lg->rejected++;
    lg->have_last = 0;
    lg->pos = (uint32_t)(lg->last_offset - lg->base) + 1u;
    mark_bad(lg, lg->last_offset, reason);
}

uint64_t lcmlog_tell(const lcmlog_t *lg)
{
    return lg->base + lg->pos;
}

void lcmlog_close(lcmlog_t *lg)
{
    if (lg->f) fclose(lg->f);
    lg->f = NULL;
}
