/*
 * smooth.h — what aidnav-smooth and aidnav-navd share: the configuration
 * (smooth_config.c, INI via inih) and the merge of any number of LCM logs
 * into one time-ordered sample stream (smooth_merge.c).  The exports of the
 * smoothed navigation are aidnav-smooth's alone: src/smooth/smooth_export.h.
 *
 * Memory: every object here has a fixed size set at creation (one reader
 * buffer per log, a reorder heap of SMOOTH_HEAP_CAP samples); nothing grows
 * with the length of the mission.
 */
#ifndef AIDNAV_SMOOTH_H
#define AIDNAV_SMOOTH_H

#include <stdint.h>
#include <stdio.h>
#include "aidnav.h"
#include "lcmlog.h"
#include "smooth_decode.h"
#include "utime_judge.h"

/* ---- configuration ------------------------------------------------------ */

typedef struct {
    aidnav_config_t nav;           /* every parameter of the navigator */
    double reorder_window;         /* s: how late a sample may arrive in its log */
    double rate_hz;                /* output grid; 0: every filter epoch */
    double depth_sigma;            /* m: depth 1-sigma written to smrmsg */
    int leap_seconds;              /* GPS - UTC, s (18 since 2017-01-01) */
    double max_discard;            /* share of a stream discarded before exit 4 */
    int fix_step_split;            /* 1: a fix step starts a new fix-error regime */
} smooth_config_t;

void smooth_config_default(smooth_config_t *c);
/* Read an INI file over *c.  0, or -1 with a one-line "file: line N: reason". */
int smooth_config_load(smooth_config_t *c, const char *path, char *err, size_t errlen);
/* The checks smooth_config_load ends with (relations between keys, the
 * [smooth] ranges): 0, or -1 with "what: reason". */
int smooth_config_check(const smooth_config_t *c, const char *what, char *err, size_t errlen);
/* Set one key as a config file line `key = value` in [section] sets it (the
 * same parsing, units and range; no relation checks: smooth_config_check
 * after the last key).  0, or -1 with a one-line reason. */
int smooth_config_set(smooth_config_t *c, const char *section, const char *key,
                      const char *value, char *err, size_t errlen);
/* Key i of the table (0..): 1 with its section, name and description, or 0
 * past the last key. */
int smooth_config_key(size_t i, const char **section, const char **key, const char **doc);
/* Key i's plausible range lo .. hi in the file's unit (what the loader
 * accepts, ends included): 1, or 0 past the last key. */
int smooth_config_key_range(size_t i, double *lo, double *hi);
/* Write *c as a valid, commented config file. */
void smooth_config_print(const smooth_config_t *c, FILE *f);
/* FNV-1a hash of the printed configuration (the storage file's config hash). */
uint64_t smooth_config_hash(const smooth_config_t *c);

/* ---- merge -------------------------------------------------------------- */

extern const char *const smooth_kind_channel[SK_N];

/* One sample of any input type, as the core takes it (kind: SK_*). */
typedef union {
    aidnav_attitude_in_t att;
    aidnav_depth_in_t depth;
    aidnav_dvl_in_t dvl;
    aidnav_heading_in_t heading;
    aidnav_fix_in_t fix;
} smooth_sample_u;

/* The sample of kind SK_* decoded in *raw, as the core takes it (fix
 * latitude/longitude to radians), with utime as its time of validity; the
 * one conversion the merge, navd and the fuzz harnesses use. */
void smooth_sample_from_raw(smooth_sample_u *u, int kind, const smooth_raw_t *raw, int64_t utime);

typedef struct {
    int64_t utime;                 /* us, time of validity incl. the log's offset */
    uint64_t seq;                  /* arrival order (ties) */
    uint64_t offset;               /* byte offset of the event in its log */
    uint16_t log;                  /* index of the log */
    uint8_t kind;                  /* SK_* */
    smooth_sample_u u;
} smooth_sample_t;

#define SMOOTH_HEAP_CAP 131072u    /* samples held for reordering (about 14 MB) */

/* A held sample's place in the order: utime, then ks = kind << 61 |
 * seq << 17 | slot (seq < 2^44; the slot, below SMOOTH_HEAP_CAP = 2^17,
 * does not change the order of two samples, their seqs differ). */
typedef struct {
    int64_t utime;
    uint64_t ks;
} smooth_key_t;
#define SMOOTH_SEQ_MAX (1ull << 44)
#define SMOOTH_RUN_CAP 16384u      /* keys of the in-order run (a power of 2) */
#define SMOOTH_MAX_LOGS 64
#define SMOOTH_MAX_CHANNELS 64     /* distinct channel names counted by name */

typedef struct {
    char name[LCMLOG_CHANNEL_MAX + 1];
    uint64_t count;
} smooth_chan_count_t;

typedef struct {
    int nlogs;
    lcmlog_t *log[SMOOTH_MAX_LOGS];
    const char *path[SMOOTH_MAX_LOGS];
    int64_t offset_us[SMOOTH_MAX_LOGS];
    int64_t frontier[SMOOTH_MAX_LOGS];     /* largest utime accepted from each log
                                              (its judge's clock: utime_judge.h) */
    uj_judge_t judge[SMOOTH_MAX_LOGS];     /* time-stamp plausibility, per log */
    smooth_sample_t held[SMOOTH_MAX_LOGS][UJ_HOLD_MAX];  /* candidates by judge slot */
    int done[SMOOTH_MAX_LOGS];
    int64_t last_utime[SMOOTH_MAX_LOGS][SK_N];
    uint64_t total_bytes;
    int64_t window_us;
    /* the reorder buffer (smooth_merge.c): heap_n samples in slot[], keyed
     * by (utime, kind, seq); the keys that arrived in order in a FIFO run,
     * the others in a min-heap; free slots on a stack */
    smooth_sample_t *slot;
    smooth_key_t *run, *heap;
    uint32_t *free_slot;
    uint32_t heap_n;                       /* samples held: run_n + hp_n */
    uint32_t run_head, run_n, hp_n, nfree;
    uint64_t seq;
    int kind_size[SK_N];                   /* smooth_kind_size, smooth_kind_hash */
    int64_t kind_hash[SK_N];
    int64_t last_out;                      /* utime of the last sample handed out */
    uint8_t last_out_kind;                 /* and its kind (ties: kind order) */
    int have_out;
    int quiet_errors;                      /* do not print per-event messages */
    /* where the per-event messages go: NULL (smooth_merge_open's default)
     * stderr; else say(say_ctx, line), the whole line with its newline (the
     * reader thread of aidnav-smooth hands them on in order, smooth_pipe.h) */
    void (*say)(void *ctx, const char *line);
    void *say_ctx;
    /* counters */
    uint64_t used[SK_N];                   /* samples handed out per kind */
    uint64_t out_of_order[SK_N];           /* utime below its channel's previous */
    uint64_t late[SK_N];                   /* later than the window: dropped */
    uint64_t implausible[SK_N];            /* refused by the judge (any reason) */
    uint64_t implausible_reported;         /* messages printed */
    uint64_t wrong_type[SK_N];             /* fingerprint of another type */
    uint64_t bad_length[SK_N];             /* right type, corrupt length */
    uint64_t heap_full;                    /* forced out by a full buffer */
    uint64_t unknown_events;               /* channels outside the contract */
    uint64_t ignored_events;               /* contract channels that are not inputs */
    uint64_t large_events;                 /* data too large to load */
    uint64_t corrupt_spans, corrupt_bytes; /* bad spans in all logs */
    int nchan;
    smooth_chan_count_t chan[SMOOTH_MAX_CHANNELS];
    /* chan[] index + 1 of each input kind's and output channel's name once
     * counted (0: not yet): their events skip the search by name */
    int kind_chan[SK_N], output_chan[4];
    uint64_t chan_other;                   /* events of channels beyond the table */
    int wrong_type_reported[SMOOTH_MAX_LOGS][SK_N];
    char err[1400];
} smooth_merge_t;

/* Open every log; 0, or -1 with m->err (the first log that cannot open). */
int smooth_merge_open(smooth_merge_t *m, int nlogs, const char *const *paths,
                      const int64_t *offset_us, double window_s);
/* Time-stamp judgement of every log (utime_judge.h); smooth_merge_open sets
 * the defaults SMOOTH_UJ_STEP_S, SMOOTH_UJ_MAX_JUMP_S, SMOOTH_UJ_CONFIRM.
 * Call before the first smooth_merge_next.  0, or -1 with m->err. */
#define SMOOTH_UJ_STEP_S 10.0
#define SMOOTH_UJ_MAX_JUMP_S 600.0
#define SMOOTH_UJ_CONFIRM 4
int smooth_merge_set_judge(smooth_merge_t *m, double step_s, double max_jump_s, int confirm);
/* One summary line on the time stamps refused and the jumps confirmed. */
void smooth_merge_print_utime(const smooth_merge_t *m, FILE *f);
/* Next sample in time order: 1; none left: 0; read error: -1 (m->err). */
int smooth_merge_next(smooth_merge_t *m, smooth_sample_t *s);
/* Share of the input bytes consumed, 0..1. */
double smooth_merge_progress(const smooth_merge_t *m);
void smooth_merge_close(smooth_merge_t *m);

#endif /* AIDNAV_SMOOTH_H */
