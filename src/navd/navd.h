/*
 * navd.h — the real-time part of aidnav-navd without any LCM: the input
 * ring buffer, the fixed-lag feeding of the navigator, the extrapolation of
 * the lagged estimate to "now", the records directory and the checkpoint.
 * src/navd/aidnav_navd.c binds it to LCM.  docs/NAVD.md explains the design.
 *
 * Time: every time here is message time (utime, us), never wall time,
 * except the silence extension of "now", which the caller computes.
 *
 * Memory: navd_t is one fixed-size object (the ring of NAVD_RING_CAP samples,
 * two navigators and the file storage's block buffer, about 1.5 MB); nothing
 * is allocated after navd_open.  Not thread-safe.
 */
#ifndef AIDNAV_NAVD_H
#define AIDNAV_NAVD_H

#include <stdint.h>
#include <stdio.h>

#include "aidnav.h"
#include "aidnav_store_file.h"
#include "navd_records.h"
#include "smooth_decode.h"         /* SK_* kinds, in the merge's tie order */
#include "smooth.h"                /* smooth_sample_u: one sample of any kind */

/* Input ring capacity (samples, compile time): 120 s of the nominal 67 Hz
 * input; it must hold lag x input rate.  When it is full the oldest sample
 * is fed early (counted as ring_overflow): the lag shrinks, nothing is lost. */
#ifndef NAVD_RING_CAP
#define NAVD_RING_CAP 8192
#endif

/* Flags navd adds to nav_t.flags (above the core's AIDNAV_F_*, bits 0-8). */
enum {
    NAVD_F_REALTIME = 1u << 16,    /* real-time NAV_FILTERED: the lagged filter
                                      carried to the message's utime */
    NAVD_F_SILENCE = 1u << 17,     /* no valid input for > silence timeout */
    NAVD_F_EXTRAPOLATED = 1u << 18,/* utime beyond the newest sample held by
                                      more than max_step (held-value DR) */
    NAVD_F_LAGGED = 1u << 19       /* a lagged filter epoch (bit-exact forward pass) */
};

/* navd_status_t.flags */
enum {
    NAVD_S_INITIALISED = 1, NAVD_S_SILENCE = 2, NAVD_S_NO_FIX = 4, NAVD_S_NO_ATTITUDE = 8,
    NAVD_S_RECORDING = 16, NAVD_S_RESUMED = 32, NAVD_S_RECORDS_ERROR = 64
};

typedef struct {
    int64_t utime;                 /* us, time of validity */
    uint64_t seq;                  /* arrival order (ties) */
    int64_t wall_us;               /* CLOCK_MONOTONIC us at reception */
    uint8_t kind;                  /* SK_* */
    smooth_sample_u u;
} navd_sample_t;

typedef struct {
    uint64_t messages[SK_N];       /* valid input messages per kind */
    uint64_t late[SK_N];           /* older than the fed cutoff: dropped */
    uint64_t refused;              /* refused by the navigator */
    uint64_t overflow;             /* fed early, ring full */
    uint64_t epochs;               /* lagged epochs completed */
    uint64_t published;            /* real-time solutions made */
} navd_counts_t;

/* Called for every completed lagged epoch (side record written). */
typedef void (*navd_epoch_fn)(void *ctx, const navd_side_t *epoch);

/* What the storage callbacks of both navigators go through. */
typedef struct {
    aidnav_file_t *fs;             /* NULL: no records */
    int discard;                   /* 1: writes succeed without storing */
    int failed;                    /* records stopped after an error */
} navd_store_t;

typedef struct {
    /* configuration */
    aidnav_config_t cfg;
    int64_t lag_us;
    char dir[900];                 /* records directory, "" = none */
    /* state */
    aidnav_t nav;                  /* the lagged navigator */
    aidnav_t scratch;              /* extrapolation copy */
    navd_store_t store;
    aidnav_file_t fs;
    int side_fd;                   /* DIR/nav.side, -1: none */
    int lock_fd;                   /* DIR itself, flock'ed (one daemon per DIR), -1: none */
    navd_sample_t ring[NAVD_RING_CAP];
    uint32_t ring_head, ring_n;    /* oldest at ring_head */
    uint64_t seq;
    int have_cutoff;
    int64_t cutoff;                /* samples with utime <= cutoff were fed */
    uint64_t steps;                /* record count seen after the last feed */
    int have_pending;
    navd_side_t pending;           /* side record of the pending epoch */
    double rate_held[3];
    int64_t last_fix_utime;        /* newest fix received (INT64_MIN: none) */
    int64_t last_fix_used_utime;   /* newest fix applied (INT64_MIN: none) */
    int resumed;
    int resume_pending;            /* a checkpoint is loaded, its files untouched:
                                      navd_resume() or navd_new_mission() decides */
    int64_t t_init;                /* utime of record 0 (INT64_MIN: none yet) */
    navd_counts_t count;
    navd_epoch_fn on_epoch;
    void *on_epoch_ctx;
    char err[1200];
} navd_t;

/*
 * Open: cfg (checked), lag in s, records directory or NULL.  With a
 * directory holding a usable checkpoint (same build layout and
 * configuration) the checkpoint is loaded (navigator, ring, counters) but
 * the files are not touched yet (resume_pending): the caller decides from
 * the first messages' agreed time (utime_judge.h) whether they continue it
 * (navd_resume) or start a new mission (navd_new_mission).  Until then
 * navd_checkpoint and navd_close write nothing.  An unusable checkpoint is
 * an error unless `fresh` (then the old files are renamed *.prev).
 * 0, or -1 with d->err.
 */
int navd_open(navd_t *d, const aidnav_config_t *cfg, double lag_s, const char *dir,
              int fresh);
/* Message time at which the loaded checkpoint stopped (cutoff + lag, us). */
int64_t navd_ckpt_clock(const navd_t *d);
/* Continue the loaded checkpoint: the records are cut back to it and
 * reopened.  0, or -1 with d->err. */
int navd_resume(navd_t *d);
/*
 * Abandon the loaded checkpoint for a new mission: its files (nav.store,
 * nav.side, navd.ckpt, as they were at the last stop) are moved into the
 * dated subdirectory DIR/mission-YYYYMMDDTHHMMSSZ (the old records' first
 * epoch, UTC; "-2", "-3"... when taken) named in `where`, and the daemon
 * starts afresh in DIR (new records, a first checkpoint).  The callbacks
 * (on_epoch) are kept.  0, or -1 with d->err.
 */
int navd_new_mission(navd_t *d, char *where, size_t where_len);
/* A decoded sample arrives (utime set in both s->utime and the union). */
void navd_push(navd_t *d, const navd_sample_t *s);
/* Feed every sample with utime <= now - lag to the navigator. */
void navd_advance(navd_t *d, int64_t now);
/* Feed everything buffered (shutdown). */
void navd_drain(navd_t *d);
/*
 * The real-time solution at utime t (>= the cutoff): a copy of the lagged
 * navigator fed every buffered sample with utime <= t (fixes included, in
 * time order), then carried to t with the held values.  0, or -1 when no
 * navigator is initialised yet.  *newest = utime of the newest real sample
 * used.
 */
int navd_solution_at(navd_t *d, int64_t t, aidnav_solution_t *sol, aidnav_deadreckon_t *dr,
                     int64_t *newest);
/* Write the records and the checkpoint (records flushed first). 0 or -1. */
int navd_checkpoint(navd_t *d);
/* Shutdown: checkpoint, drain, finish the records (state STOPPED), close. */
int navd_close(navd_t *d);
/* Records written so far (valid after the next checkpoint). */
uint64_t navd_records(const navd_t *d);

#endif /* AIDNAV_NAVD_H */
