/*
 * lcmlog.h — a streaming, resynchronising reader of LCM event logs.
 *
 * Why not liblcm's lcm_eventlog_read_next_event: it returns NULL both at the
 * end of the file and at corruption, drops the good event before a bad
 * header, and cannot say where the damage is (FIELD-NOTES.md).  This reader
 * streams a log of any size through one fixed buffer, skips damaged spans,
 * and reports each of them as "file: byte offset: reason".
 *
 * Format (no file header; every field big-endian):
 *     u32 sync 0xEDA1DA01 | i64 eventnum | i64 timestamp_us |
 *     u32 channel_len | u32 data_len | channel[channel_len] | data[data_len]
 *
 * Rules:
 *  1. An event is accepted when its header is plausible (sync word,
 *     1 <= channel_len <= LCMLOG_CHANNEL_MAX, printable channel,
 *     data_len <= LCMLOG_DATA_MAX), it ends inside the file, and it is
 *     followed by the end of the file or by another plausible header (sync
 *     word and plausible lengths).  When it is followed by something else,
 *     the reader looks for a plausible header inside the claimed data: one
 *     there means the length field is corrupt (the event would swallow its
 *     successors) and the event is refused; none means the event is good and
 *     garbage follows it.
 *  2. Anything else is a bad span: the reader scans forward byte by byte for
 *     the next sync word that starts an acceptable event.  Each maximal bad
 *     span is reported once, through on_bad, with its file offset, its length
 *     and the reason found at its first byte, before the next good event is
 *     returned (or at the end of the file).
 *  3. The caller may refuse an event it has just received (lcmlog_reject,
 *     e.g. its data_len does not fit its channel's fixed-size type): the
 *     reader then treats the event's first byte as the start of a bad span
 *     and resynchronises after it, so good events inside the claimed data
 *     are not lost.
 *  4. Events whose data exceed LCMLOG_LOAD_MAX are returned with data ==
 *     NULL (header and channel only; their data are skipped, not loaded),
 *     and only when the end of the file or a plausible header lies where
 *     the length says (read ahead with pread); otherwise the length is
 *     corrupt (one flipped bit can claim megabytes) and the event is a bad
 *     span, resynchronised byte by byte like any other, so the loss is the
 *     damaged event.  On an input of unknown size (a pipe) the header after
 *     a large event cannot be read ahead, so its length cannot be checked:
 *     it is taken as corrupt and resynchronised like the others (a genuine
 *     event that large is lost, counted as a bad span; no input type of
 *     the contract comes near LCMLOG_LOAD_MAX, and a corrupt length never
 *     swallows its successors).
 *     lcmlog_reject works on a large event too: the reader seeks back to
 *     its second byte (regular files) and resynchronises from there.
 *
 * Memory: one lcmlog_t (about LCMLOG_BUF + 1 KB, allocate it statically or
 * once); nothing else is allocated.  Not thread-safe per object.
 */
#ifndef AIDNAV_LCMLOG_H
#define AIDNAV_LCMLOG_H

#include <stdint.h>
#include <stdio.h>

#define LCMLOG_SYNC 0xEDA1DA01u
#define LCMLOG_HEADER 28u                 /* bytes before the channel */
#define LCMLOG_CHANNEL_MAX 255u           /* plausibility limit */
#define LCMLOG_DATA_MAX (256u << 20)      /* plausibility limit, 256 MiB */
#define LCMLOG_LOAD_MAX (64u << 10)       /* larger data are skipped */
#define LCMLOG_REASON_MAX 320u         /* bytes of a bad span's reason */
#define LCMLOG_BUF (LCMLOG_HEADER + LCMLOG_CHANNEL_MAX + LCMLOG_LOAD_MAX + 4u + (128u << 10))

typedef struct {
    int64_t eventnum;
    int64_t timestamp;                    /* us, the logger's receive time */
    uint64_t offset;                      /* file offset of its sync word */
    uint32_t channel_len, data_len;
    char channel[LCMLOG_CHANNEL_MAX + 1]; /* NUL-terminated */
    const uint8_t *data;                  /* data_len bytes, valid until the
                                             next call; NULL: too large */
} lcmlog_event_t;

/* Bad span [offset, offset + length) of `path`; reason of its first byte. */
typedef void (*lcmlog_bad_fn)(void *ctx, const char *path, uint64_t offset,
                              uint64_t length, const char *reason);

typedef struct {
    FILE *f;
    char path[1024];
    uint64_t size;                        /* file size at open */
    uint8_t buf[LCMLOG_BUF];
    uint64_t base;                        /* file offset of buf[0] */
    uint32_t pos, end;                    /* valid bytes buf[pos, end) */
    int eof;                              /* no more bytes from the file */
    /* the bad span being collected */
    int in_bad;
    uint64_t bad_start;
    char bad_reason[LCMLOG_REASON_MAX];
    /* the last event returned (for lcmlog_reject) */
    uint64_t last_offset;
    int have_last;
    int last_large;                       /* its data were skipped unread */
    /* the last whole header found plausible (file offset + 1; 0 none) */
    uint64_t checked_at;
    uint32_t checked_cl, checked_dl;
    lcmlog_bad_fn on_bad;
    void *on_bad_ctx;
    /* counters */
    uint64_t events;                      /* accepted events */
    uint64_t bad_spans, bad_bytes;
    uint64_t rejected;                    /* refused by the caller */
    int io_error;
    char err[1200];
} lcmlog_t;

/* Open `path`; 0, or -1 with lg->err set ("path: reason"). */
int lcmlog_open(lcmlog_t *lg, const char *path, lcmlog_bad_fn on_bad, void *ctx);
/* Next good event: 1; end of file: 0; read error: -1 (lg->err). */
int lcmlog_next(lcmlog_t *lg, lcmlog_event_t *ev);
/* Refuse the event just returned (rule 3); `reason` names why. */
void lcmlog_reject(lcmlog_t *lg, const char *reason);
/* Bytes consumed so far (for progress). */
uint64_t lcmlog_tell(const lcmlog_t *lg);
void lcmlog_close(lcmlog_t *lg);

#endif /* AIDNAV_LCMLOG_H */
