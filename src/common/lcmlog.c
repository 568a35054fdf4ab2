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
#include <unistd.h>

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
static uint32_t be32(const uint8_t *p)
{
    uint32_t v;
    memcpy(&v, p, 4);
    return __builtin_bswap32(v);
}

static int64_t be64(const uint8_t *p)
{
    uint64_t v;
    memcpy(&v, p, 8);
    return (int64_t)__builtin_bswap64(v);
}
#else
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
#endif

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

/* Are the c >= 1 bytes at q all printable (0x20..0x7e)?  Eight at a time
 * (exact: no byte carries into another in either test, as 0x20 <= 0x80 and
 * 0x7e < 0x80); the byte loop after a 0 finds the first bad byte. */
static int channel_printable(const uint8_t *q, uint32_t c)
{
    const uint64_t ones = 0x0101010101010101u, high = 0x8080808080808080u;
    uint64_t bad = 0, x;
    uint32_t i = 0;
    /* a byte below 0x20 | a byte above 0x7e (exact as a whole: a carry can
     * flag a printable byte only beside a byte 0xff, itself flagged) */
#define UNPRINTABLE(x) (((x - ones * 0x20) & ~x & high) | (((x + ones * (0x7f - 0x7e)) | x) & high))
    for (; i + 8 <= c; i += 8) {
        memcpy(&x, q + i, 8);
        bad |= UNPRINTABLE(x);
    }
    if (i < c) {
        if (c >= 8) {
            memcpy(&x, q + c - 8, 8);      /* the last 8 bytes (again, in part) */
        } else {
            x = ones * 0x20;               /* the name, padded with spaces */
            memcpy(&x, q, c);
        }
        bad |= UNPRINTABLE(x);
    }
#undef UNPRINTABLE
    return bad == 0;
}

/* Is there a plausible header at p (avail bytes)?  NULL if so (cl, dl set),
 * else the reason, written to why; why == NULL: the reason is not wanted
 * (a static placeholder is returned, nothing is formatted: the hot paths
 * only ask whether). */
#define BAD_REASON(...) (why ? (snprintf(why, whylen, __VA_ARGS__), (const char *)why) : "bad header")
static const char *check_header_t(const uint8_t *p, uint32_t avail, uint32_t *cl,
                                  uint32_t *dl, char *why, size_t whylen, int *truncated)
{
    *truncated = 0;
    if (avail < LCMLOG_HEADER) {
        *truncated = 1;
        return BAD_REASON("truncated event header (%u of %u bytes before the end of the file)",
                          avail, LCMLOG_HEADER);
    }
    if (be32(p) != LCMLOG_SYNC)
        return BAD_REASON("no sync word (0x%08x instead of 0x%08x)", be32(p), LCMLOG_SYNC);
    int64_t eventnum = be64(p + 4);
    uint32_t c = be32(p + 20), d = be32(p + 24);
    if (eventnum < 0) return BAD_REASON("implausible event number %" PRId64, eventnum);
    if (c < 1 || c > LCMLOG_CHANNEL_MAX)
        return BAD_REASON("implausible channel length %u (limit %u)", c, LCMLOG_CHANNEL_MAX);
    if (d > LCMLOG_DATA_MAX)
        return BAD_REASON("implausible data length %u (limit %u)", d, LCMLOG_DATA_MAX);
    if (avail < LCMLOG_HEADER + c) {
        *truncated = 1;
        return BAD_REASON("event truncated in its channel name (%u of %u bytes)",
                          avail - LCMLOG_HEADER, c);
    }
    if (!channel_printable(p + LCMLOG_HEADER, c))
        for (uint32_t i = 0; i < c; i++) {
            uint8_t ch = p[LCMLOG_HEADER + i];
            if (ch < 0x20 || ch > 0x7e)
                return BAD_REASON("non-printable byte 0x%02x in the channel name", ch);
        }
    *cl = c;
    *dl = d;
    return NULL;
}
#undef BAD_REASON

static const char *check_header(const uint8_t *p, uint32_t avail, uint32_t *cl,
                                uint32_t *dl, char *why, size_t whylen)
{
    int truncated;
    return check_header_t(p, avail, cl, dl, why, whylen, &truncated);
}

/* Read up to n bytes at file offset `at` with pread (the stream is not
 * moved); the count, or -1 on a read error (lg->err). */
static int64_t peek(lcmlog_t *lg, uint64_t at, uint8_t *dst, size_t n)
{
    size_t got = 0;
    while (got < n) {
        ssize_t r = pread(fileno(lg->f), dst + got, n - got, (off_t)(at + got));
        if (r < 0) {
            if (errno == EINTR) continue;
            lg->io_error = 1;
            snprintf(lg->err, sizeof lg->err, "%s: byte %" PRIu64 ": read error: %s", lg->path,
                     at + got, strerror(errno));
            return -1;
        }
        if (r == 0) break;
        got += (size_t)r;
    }
    return (int64_t)got;
}

/* Is file offset `at` the end of the file or the start of a plausible header
 * (one cut short by the end of the file counts)?  From the buffer when it
 * holds those bytes, else with pread (file of known size; unknown: no).
 * 1 yes, 0 no (reason in why), -1 read error. */
static int plausible_at(lcmlog_t *lg, uint64_t at, char *why, size_t whylen)
{
    uint8_t h[LCMLOG_HEADER + LCMLOG_CHANNEL_MAX];
    const uint8_t *q;
    uint64_t got, left;
    uint64_t bstart = lg->base + lg->pos, bend = lg->base + lg->end;
    if (at >= bstart && (at + sizeof h <= bend || (lg->eof && at <= bend))) {
        q = lg->buf + (at - lg->base);
        left = bend - at;
        got = left < sizeof h ? left : sizeof h;
        if (!lg->eof) left = UINT64_MAX;
    } else if (lg->size != UINT64_MAX) {
        if (at >= lg->size) {
            if (why && at != lg->size)
                snprintf(why, whylen, "byte %" PRIu64 " is past the end of the file", at);
            return at == lg->size;
        }
        left = lg->size - at;
        int64_t r = peek(lg, at, h, left < sizeof h ? (size_t)left : sizeof h);
        if (r < 0) return -1;
        q = h;
        got = (uint64_t)r;
    } else {
        if (why) snprintf(why, whylen, "byte %" PRIu64 " is not buffered", at);
        return 0;
    }
    if (left == 0) return 1;
    uint32_t c2, d2;
    int trunc;
    char w2[160];
    const char *bad = check_header_t(q, (uint32_t)got, &c2, &d2, why ? w2 : NULL, sizeof w2,
                                     &trunc);
    if (!bad) {
        /* a whole plausible header: the next lcmlog_next there need not check it again */
        lg->checked_at = at + 1u;
        lg->checked_cl = c2;
        lg->checked_dl = d2;
        return 1;
    }
    if (trunc && got == left && (got < 4 || be32(q) == LCMLOG_SYNC)) return 1;
    if (why) snprintf(why, whylen, "%s", bad);
    return 0;
}

/* Does a chained event (a plausible header whose own end is followed by
 * another plausible header or the end of the file) start inside
 * [from, to)?  The bytes at p (from the buffer) hold [from, from + n).
 * 1 yes (*where set), 0 no, -1 read error. */
static int chained_inside(lcmlog_t *lg, const uint8_t *p, uint32_t n, uint64_t from,
                          uint64_t to, uint64_t *where)
{
    uint64_t lim = to - from < n ? to - from : n;
    for (uint64_t i = 0; i < lim; i++) {
        const uint8_t *c = memchr(p + i, 0xED, lim - i);
        if (!c) break;
        i = (uint64_t)(c - p);
        uint32_t c2, d2;
        /* no sync word here: check_header would say so (the common case,
         * a data byte 0xED) */
        if (n - i < 4 || be32(p + i) != LCMLOG_SYNC) continue;
        if (check_header(p + i, (uint32_t)(n - i), &c2, &d2, NULL, 0)) continue;
        int r = plausible_at(lg, from + i + LCMLOG_HEADER + c2 + d2, NULL, 0);
        if (r < 0) return -1;
        if (r) {
            *where = from + i;
            return 1;
        }
    }
    return 0;
}

/* chained_inside for data not in the buffer (a large event), read with
 * pread in blocks that overlap by one header. */
static int chained_inside_file(lcmlog_t *lg, uint64_t from, uint64_t to, uint64_t *where)
{
    uint8_t blk[16384 + LCMLOG_HEADER + LCMLOG_CHANNEL_MAX];
    for (uint64_t at = from; at < to; at += 16384) {
        int64_t got = peek(lg, at, blk, sizeof blk);
        if (got < 0) return -1;
        if (got == 0) break;
        uint64_t end = at + 16384 < to ? at + 16384 : to;
        int r = chained_inside(lg, blk, (uint32_t)got, at, end, where);
        if (r) return r;
    }
    return 0;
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
    lg->checked_at = 0;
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

/* The event's header fields from its bytes at p (both paths of lcmlog_next). */
static void take_header(lcmlog_t *lg, lcmlog_event_t *ev, const uint8_t *p, uint64_t off, uint32_t cl,
                        uint32_t dl)
{
    ev->eventnum = be64(p + 4);
    ev->timestamp = be64(p + 12);
    ev->offset = off;
    ev->channel_len = cl;
    ev->data_len = dl;
    memcpy(ev->channel, p + LCMLOG_HEADER, cl);
    ev->channel[cl] = 0;
    lg->events++;
}

int lcmlog_next(lcmlog_t *lg, lcmlog_event_t *ev)
{
    char why[LCMLOG_REASON_MAX];
    for (;;) {
        if (lg->io_error) return -1;
        /* The common case first, decided exactly as the general path below
         * decides it (issue 17): the header at pos already found whole and
         * plausible (checked_at), no bad span open, the event and the header
         * region after it in the buffer, within the file, not large; then
         * the header after it plausible and no chained event inside the
         * data: accepted.  Anything else (nothing changed but checked_at,
         * a cache of facts): the general path. */
#ifndef LCMLOG_NO_FAST_PATH     /* (the reference build of the tests) */
        if (lg->checked_at == lg->base + lg->pos + 1u && !lg->in_bad) {
            const uint32_t cl = lg->checked_cl, dl = lg->checked_dl;
            const uint64_t off = lg->base + lg->pos, total = (uint64_t)LCMLOG_HEADER + cl + dl;
            const uint32_t avail = lg->end - lg->pos;
            const uint8_t *p = lg->buf + lg->pos;
            uint32_t c2, d2;
            int trunc, r = 1;
            uint64_t at;
            if (dl <= LCMLOG_LOAD_MAX && avail >= total + LCMLOG_HEADER + LCMLOG_CHANNEL_MAX &&
                (lg->size == UINT64_MAX || off + total <= lg->size) &&
                !check_header_t(p + total, LCMLOG_HEADER + LCMLOG_CHANNEL_MAX, &c2, &d2, NULL, 0,
                                &trunc)) {
                lg->checked_at = off + total + 1u;   /* as plausible_at sets it */
                lg->checked_cl = c2;
                lg->checked_dl = d2;
                /* no byte 0xED in the data: no header can start inside */
                if (dl > 0 && memchr(p + LCMLOG_HEADER + cl, 0xED, dl))
                    r = chained_inside(lg, p + LCMLOG_HEADER + cl, avail - LCMLOG_HEADER - cl,
                                       off + LCMLOG_HEADER + cl, off + total, &at) == 0;
                else
                    r = 1;
                if (r) {
                    take_header(lg, ev, p, off, cl, dl);
                    ev->data = p + LCMLOG_HEADER + cl;
                    lg->pos += (uint32_t)total;
                    lg->last_offset = off;
                    lg->last_large = 0;
                    lg->have_last = 1;
                    return 1;
                }
                if (lg->io_error) return -1;
            }
        }
#endif
        uint32_t avail = ensure(lg, LCMLOG_HEADER + LCMLOG_CHANNEL_MAX);
        if (lg->io_error) return -1;
        if (avail == 0) {
            flush_bad(lg, lg->base + lg->end);
            return 0;
        }
        const uint8_t *p = lg->buf + lg->pos;
        uint64_t off = lg->base + lg->pos;
        uint32_t cl = 0, dl = 0;
        /* (inside a bad span its reason is not wanted: the span's is its first
         * byte's; a header plausible_at found whole and plausible is not
         * checked twice: the bytes at a file offset do not change) */
        const char *bad = NULL;
        if (lg->checked_at == off + 1u) {
            cl = lg->checked_cl;
            dl = lg->checked_dl;
        } else {
            bad = check_header(p, avail, &cl, &dl, lg->in_bad ? NULL : why, sizeof why);
        }
        uint64_t total = (uint64_t)LCMLOG_HEADER + cl + dl;
        int large = dl > LCMLOG_LOAD_MAX;
        int past_end = !bad && lg->size != UINT64_MAX && off + total > lg->size;
        if (!bad && large && lg->size == UINT64_MAX) {
            /* Rule 4 on a pipe: nothing can be read ahead to check the length */
            snprintf(why, sizeof why, "data length %u over the %u-byte load limit on an input "
                     "that cannot be read ahead (a pipe): taken as corrupt", dl,
                     (unsigned)LCMLOG_LOAD_MAX);
            bad = why;
        } else if (!bad && large && !past_end && lg->size != UINT64_MAX) {
            /* Rule 4: skipped unread only when a plausible header (or the end
             * of the file) follows where the length says and no chained
             * event starts inside; else the length is taken as corrupt and
             * the reader resynchronises byte by byte. */
            char w2[160];
            uint64_t at;
            int r = plausible_at(lg, off + total, w2, sizeof w2);
            if (r < 0) return -1;
            if (r == 0) {
                snprintf(why, sizeof why, "corrupt data length %u: no event header where it"
                         " ends, at byte %" PRIu64 " (%s)", dl, off + total, w2);
                bad = why;
            } else if ((r = chained_inside_file(lg, off + LCMLOG_HEADER + cl, off + total, &at))) {
                if (r < 0) return -1;
                snprintf(why, sizeof why, "corrupt data length %u: events start inside it at"
                         " byte %" PRIu64, dl, at);
                bad = why;
            }
        } else if (!bad && (!large || past_end)) {
            /* room for the event and the header after it */
            uint64_t want = total + LCMLOG_HEADER + LCMLOG_CHANNEL_MAX;
            if (want > LCMLOG_BUF) want = LCMLOG_BUF;
            avail = ensure(lg, (uint32_t)want);
            if (lg->io_error) return -1;
            p = lg->buf + lg->pos;
            int short_ = past_end || avail < total;
            /* Followed by neither the end nor a plausible header, or running
             * past the end: is the length corrupt (a real event starts inside
             * the claimed data)?  Followed by a plausible header, the length
             * may still be corrupt, landing on a later event: then events
             * chained one after the other start inside it. */
            int followed = 0;
            if (!short_) {
                int r = plausible_at(lg, off + total, NULL, 0);
                if (r < 0) return -1;
                followed = r;
                uint64_t at;
                if (followed && dl > 0 &&
                    (r = chained_inside(lg, p + LCMLOG_HEADER + cl, avail - LCMLOG_HEADER - cl,
                                        off + LCMLOG_HEADER + cl, off + total, &at))) {
                    if (r < 0) return -1;
                    snprintf(why, sizeof why, "corrupt data length %u: events start inside it"
                             " at byte %" PRIu64, dl, at);
                    bad = why;
                }
            }
            if (!followed && !bad) {
                uint32_t c2, d2, lim = avail < total ? avail : (uint32_t)total;
                for (uint32_t i = LCMLOG_HEADER + cl; i < lim; i++) {
                    if (p[i] != 0xED) continue;
                    if (!check_header(p + i, avail - i, &c2, &d2, NULL, 0)) {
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
        take_header(lg, ev, p, off, cl, dl);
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
            lg->last_offset = off;
            lg->last_large = 1;
            lg->have_last = 1;
            return 1;
        }
        ev->data = p + LCMLOG_HEADER + cl;
        lg->pos += (uint32_t)total;
        lg->last_offset = off;
        lg->last_large = 0;
        lg->have_last = 1;
        return 1;
    }
}

void lcmlog_reject(lcmlog_t *lg, const char *reason)
{
    if (!lg->have_last) return;
    if (lg->last_large) {
        /* its data were skipped, not buffered: seek back to its second byte
         * (regular files); on a stream the skipped bytes are gone and the
         * bad span is the event itself */
        lg->events--;
        lg->rejected++;
        lg->have_last = 0;
        mark_bad(lg, lg->last_offset, reason);
        if (lg->size == UINT64_MAX) return;
        if (fseeko(lg->f, (off_t)(lg->last_offset + 1u), SEEK_SET) != 0) {
            lg->io_error = 1;
            snprintf(lg->err, sizeof lg->err, "%s: byte %" PRIu64 ": cannot seek: %s", lg->path,
                     lg->last_offset + 1u, strerror(errno));
            return;
        }
        lg->base = lg->last_offset + 1u;
        lg->pos = lg->end = 0;
        lg->eof = 0;
        return;
    }
    if (lg->last_offset < lg->base) return;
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
