/*
 * binding.h — the C side of the Python binding (python/aidnav/binding.py,
 * the cffi extension aidnav._core built by src/binding/build_ffi.py).
 *
 * A bnd_t wraps one navigator (lib/aidnav.h) with what Python needs around
 * it and must not do per sample: the storage (lib's memory store, grown
 * here between calls; lib's file store; or a write-only sink when nothing
 * will be smoothed), one filtered snapshot per epoch taken exactly as
 * aidnav-smooth takes its side records, the smoothed epochs, and the
 * innovation log-likelihood.  bnd_run is the batch driver: whole arrays of
 * samples merged by time with aidnav-smooth's tie order and fed to the
 * navigator in one C loop, segments (AIDNAV_E_GAP) handled as aidnav-smooth
 * handles them.  The filter itself is lib/ only; nothing here changes a
 * number it computes.
 *
 * Memory: this layer (not the core) allocates: the epoch arrays and the
 * memory store grow by doubling (malloc/realloc, freed by bnd_free or handed
 * to the caller by bnd_take_*).  Not thread-safe per object.
 */
#ifndef AIDNAV_BINDING_H
#define AIDNAV_BINDING_H

#include <stddef.h>
#include <stdint.h>

#include "aidnav.h"
#include "aidnav_store_file.h"
#include "aidnav_store_mem.h"
#include "smooth.h"

/* Statuses of this layer, beyond aidnav_status_t's. */
enum {
    BND_E_NOMEM = 100,             /* malloc failed */
    BND_E_FILE = 101,              /* the file store could not be created */
    BND_E_UNSORTED = 102,          /* a sample array is not in time order */
    BND_E_STATE = 103              /* call out of order (sample after finish...) */
};
const char *bnd_status_str(int st);

/* Sample kinds, in aidnav-smooth's tie order at equal utime
 * (src/common/smooth_merge.c: held values first, then the samples that make
 * a filter step; then the order within the array). */
enum { BND_ATTITUDE = 0, BND_DEPTH, BND_DVL, BND_HEADING, BND_FIX, BND_NKIND };

/* Storage kinds. */
enum { BND_STORE_MEMORY = 0, BND_STORE_FILE, BND_STORE_SINK };

/* One epoch: the filtered (or smoothed) solution and the values held by the
 * dead reckoning at the epoch (as aidnav-smooth writes NAV_FILTERED and
 * NAV_SMOOTHED: depth, roll, pitch of the filtered snapshot). */
typedef struct {
    int64_t utime;
    double north, east, latitude, longitude, heading;
    double sigma_north, sigma_east, cov_north_east, sigma_heading;
    double compass_error, gyro_error, fix_error_north, fix_error_east;
    double sigma_compass_error;
    double depth, roll, pitch;
    uint32_t flags;                /* AIDNAV_F_* */
    uint32_t segment;              /* 0, 1, ...: navigator of the epoch */
    int32_t depth_known;           /* 0: no DEPTH sample yet in the segment
                                      (aidnav-smooth holds these out) */
    int32_t reserved;
} bnd_epoch_t;

/* The innovation log-likelihood so far (docs in python/aidnav/binding.py). */
typedef struct {
    double heading, fix;           /* sums of log N(nu; 0, S) */
    uint64_t n_heading, n_fix;     /* updates in the sums */
    uint64_t n_fix_gated;          /* fixes rejected by the gate (incl. the
                                      ones a recovery applied): not summed */
    uint64_t n_recoveries;
    uint64_t n_fix_init;           /* fixes that initialised a segment */
} bnd_loglik_t;

typedef struct {
    aidnav_t nav;
    aidnav_config_t cfg;
    int store_kind;
    aidnav_mem_t mem;
    aidnav_file_t *file;           /* BND_STORE_FILE: malloc'd (about 1 MB) */
    char path[512];
    uint64_t sink_count;
    int keep_epochs;               /* 0: no epoch arrays (likelihood only) */
    bnd_epoch_t *ep;               /* filtered epochs of every segment */
    size_t nep, cap_ep;
    size_t seg_first;              /* index in ep of the segment's first epoch */
    uint64_t seg_steps;            /* epochs of the segment seen so far */
    bnd_epoch_t last;              /* the segment's latest epoch (keep_epochs 0) */
    bnd_epoch_t *sm;               /* smoothed epochs */
    size_t nsm, cap_sm;
    size_t sm_k;                   /* smoothed epochs of the segment delivered */
    int smooth_in_place;           /* 1: the smoothed epochs overwrite the
                                      filtered ones (no second array) */
    uint32_t segment;
    int finished, smoothed;
    bnd_loglik_t ll;
    aidnav_counters_t total;       /* counters of the finished segments */
} bnd_t;

/* Start a session: cfg checked; store_kind BND_STORE_*, path for the file
 * store.  0 or a status (nothing to free on failure). */
int bnd_init(bnd_t *b, const aidnav_config_t *cfg, int store_kind, const char *path,
             int keep_epochs);
void bnd_free(bnd_t *b);

/* One sample each: the core's status (or BND_E_*); on failure nothing
 * changed (the core's rule; a failed allocation happens before the core is
 * called).  res may be NULL. */
int bnd_attitude(bnd_t *b, const aidnav_attitude_in_t *s);
int bnd_depth(bnd_t *b, const aidnav_depth_in_t *s);
int bnd_dvl(bnd_t *b, const aidnav_dvl_in_t *s);
int bnd_heading(bnd_t *b, const aidnav_heading_in_t *s, aidnav_heading_result_t *res);
int bnd_fix(bnd_t *b, const aidnav_fix_in_t *s, aidnav_fix_result_t *res);

/* End the segment's forward pass (aidnav_finish); then bnd_smooth runs the
 * RTS pass and appends the segment's smoothed epochs (with smooth_in_place
 * set: writes them over the segment's filtered epochs, which are then
 * gone; bnd_take_smoothed hands out that array). */
int bnd_finish(bnd_t *b);
int bnd_smooth(bnd_t *b);
/* Finish (and smooth if `smooth`) the segment and start the next one with
 * a new navigator of the same configuration. */
int bnd_next_segment(bnd_t *b, int smooth);

/* Counters of every segment so far (the current one included). */
void bnd_counters(const bnd_t *b, aidnav_counters_t *out);

/* The batch: per kind an array of samples in non-decreasing utime (the
 * merge takes them by (utime, kind, index)). */
typedef struct {
    const aidnav_attitude_in_t *attitude;
    size_t n_attitude;
    const aidnav_depth_in_t *depth;
    size_t n_depth;
    const aidnav_dvl_in_t *dvl;
    size_t n_dvl;
    const aidnav_heading_in_t *heading;
    size_t n_heading;
    const aidnav_fix_in_t *fix;
    size_t n_fix;
} bnd_inputs_t;

typedef struct {
    int status;                    /* 0, or the status that stopped the run */
    int kind;                      /* BND_*: the sample that failed */
    size_t index;                  /* its index in its array */
    uint64_t sample;               /* its index in the merged stream */
    uint64_t samples;              /* samples fed */
    uint64_t refused[BND_NKIND];   /* skip_errors: refused and skipped */
    int first_refused_status[BND_NKIND];
    size_t first_refused_index[BND_NKIND];
} bnd_run_t;

/*
 * Every sample of `in` through the navigator; a gap longer than max_gap
 * starts a new segment (the segment before it finished, and smoothed when
 * `smooth`); at the end the last segment is finished (and smoothed).
 * skip_errors: a sample the core refuses is counted in out->refused and
 * skipped, as aidnav-smooth skips it; otherwise the run stops there with
 * out->status/kind/index/sample.  0 or the stopping status.
 */
int bnd_run(bnd_t *b, const bnd_inputs_t *in, int smooth, int skip_errors, bnd_run_t *out);

/* The epoch arrays: ownership passes to the caller (free with bnd_release);
 * the session's arrays are empty afterwards. */
bnd_epoch_t *bnd_take_filtered(bnd_t *b, size_t *n);
bnd_epoch_t *bnd_take_smoothed(bnd_t *b, size_t *n);
void bnd_release(void *p);

/* The session's epoch arrays as they stand (filtered: smoothed = 0), owned
 * by the session: valid until its next call. */
const bnd_epoch_t *bnd_epochs(const bnd_t *b, int smoothed, size_t *n);
/* The latest filtered epoch (after at least one epoch): 0 or a status. */
int bnd_last_epoch(const bnd_t *b, bnd_epoch_t *out);

/* The configuration as aidnav-smooth --print-config writes it, into buf
 * (size n): the length written (truncated beyond n - 1), or -1. */
long bnd_config_ini(const smooth_config_t *c, char *buf, size_t n);

#endif /* AIDNAV_BINDING_H */
