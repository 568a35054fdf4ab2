/*
 * aidnav-smooth — post-mission smoothing of recorded LCM logs.
 *
 *   aidnav-smooth LOG... -o OUT.lcmlog [--csv F] [--sbet F] [--fnv F] [--geojson F] ...
 *
 * Pipeline, in constant memory however long the mission:
 *  1. smooth_merge: every LOG streamed through its own fixed buffer
 *     (lcmlog.c, resynchronising after corruption), decoded with the lcm-gen
 *     C code after a fingerprint check, merged by utime through a bounded
 *     reorder buffer (fixes reach the vessel log seconds late).
 *  2. forward pass: each sample to the navigator (lib/aidnav.h), which
 *     writes one record per filter step to the file storage backend
 *     (OUT.store.tmp next to the output).  For every step this program
 *     writes its own fixed-size side record (OUT.side.tmp): the filtered
 *     solution, the dead reckoning and the held MRU values the outputs need
 *     but the smoothed solution does not carry.  With two threads both
 *     files are written by a writer thread (smooth_pipe.h: the store's
 *     block flushes through its caller I/O, the side records in batches),
 *     and read only after its barrier.
 *  3. aidnav_smooth: the RTS pass, then the smoothed solutions in time
 *     order; the side file is read forward in lock-step, so the output log
 *     holds NAV_DEADRECKON, NAV_FILTERED and NAV_SMOOTHED of each epoch
 *     together, in time order, and the exports stream alongside.
 * Outputs are written as NAME.partial and renamed on success; on failure
 * they and the temporary files are removed.
 */
#include "smooth_export.h"

#include <errno.h>
#include <getopt.h>
#include <inttypes.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <limits.h>
#include <sched.h>
#include <signal.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <lcm/eventlog.h>

#include "aidnav_nav_t.h"
#include "smooth_encode.h"
#include "smooth_crosscov.h"
#include "aidnav_store_file.h"
#include "navd_records.h"
#include "smooth_pipe.h"

#define DEG (M_PI / 180.0)

static const char *usage_text =
"usage: aidnav-smooth LOG... -o OUT.lcmlog [options]\n"
"\n"
"Merge LCM logs (vehicle: ATTITUDE, HEADING, DVL, DEPTH; vessel: POSITION_FIX)\n"
"by message utime, run the aided-navigation filter forward and the RTS\n"
"smoother backward, and write NAV_DEADRECKON, NAV_FILTERED and NAV_SMOOTHED\n"
"(aidnav.nav_t) at every filter epoch to OUT.lcmlog.\n"
"\n"
"  -o, --output F        output LCM log (required)\n"
"  --config F            INI configuration (error model, lever arms, declination,\n"
"                        gate, output rate); keys left out keep their defaults\n"
"  --print-config        print the defaults as a valid config file and exit\n"
"  --csv F               smoothed navigation as CSV (header row, SI units)\n"
"  --sbet F              Applanix SBET (GPS seconds of week, GPS = UTC + 18 s;\n"
"                        altitude = -depth, not ellipsoidal; velocity north,\n"
"                        east, down); writes F's smrmsg beside it (X.sbet ->\n"
"                        X.smrmsg, else F.smrmsg; attitude RMS in arc-minutes),\n"
"                        the GPS week, datum and axes in F.json and a POSPac-style\n"
"                        export log (X.export.log, else F.export.log: Kluster's\n"
"                        logfile)\n"
"  --fnv F               MB-System navigation text (fnv columns)\n"
"  --geojson F           GeoJSON Feature of the smoothed track: a LineString, or\n"
"                        a MultiLineString cut at the antimeridian (RFC 7946);\n"
"                        per-vertex utime, depth, heading, sigmas, flags arrays\n"
"                        in its properties\n"
"  --time-offset LOG=S   add S seconds to every utime of LOG (as given on the\n"
"                        command line, or its file name); repeatable\n"
"  --origin LAT,LON      origin of north/east in degrees (default: first fix)\n"
"  --rate HZ             smoothed output and exports on a regular grid of HZ\n"
"                        (multiples of 1/HZ s since 1970) between the first and\n"
"                        last epoch, linearly interpolated between the two\n"
"                        bracketing smoothed epochs (angles along the shorter\n"
"                        arc, sigmas linearly: an approximation; flags of the\n"
"                        later epoch).  NAV_DEADRECKON and NAV_FILTERED stay\n"
"                        at the filter epochs.  Default: every filter epoch\n"
"  --window S            reorder window: how much later than its log's newest\n"
"                        sample a sample may appear (default 30 s); later ones\n"
"                        are dropped and counted\n"
"  --records DIR         instead of LOGs: smooth the forward-pass records that\n"
"                        aidnav-navd persisted in DIR (backward pass only; DIR is\n"
"                        not modified).  --config must be the one navd ran with\n"
"  --keep-storage        keep the storage and side files (OUT.store.tmp,\n"
"                        OUT.side.tmp)\n"
"  --fix-step MODE       report (default): a persistent offset of the fixes\n"
"                        (the gate recovers and the fixes then agree) is\n"
"                        reported and flagged; the track before it is never\n"
"                        moved, after it it follows the fixes.  split: the\n"
"                        step starts a new fix-error regime: a first pass\n"
"                        finds the steps, the second corrects every later fix\n"
"                        by the step, so the vehicle's track stays continuous\n"
"  --picks F             sonar target picks (aidnav-verify's CSV contract) for\n"
"  --cross-cov F         the cross-covariance of the smoothed errors at the\n"
"                        epochs of every two picks at least S apart, in one\n"
"                        segment: one CSV row per pair, c_xy = Cov(error of x at\n"
"                        epoch a, error of y at epoch b), x, y in north, east (m)\n"
"                        and heading (rad); docs/VERIFY.md. Both or neither\n"
"  --cross-cov-min-separation S\n"
"                        seconds between the two picks of a pair (default 1800,\n"
"                        aidnav-verify's --min-separation; 0: also each pick with\n"
"                        itself, the smoothed covariance of its epoch)\n"
"  --cross-cov-retire R  drop a pick's carry when all 21 correlations of its\n"
"                        epoch's (north, east, heading) errors with the 7 states\n"
"                        are below R (default 1e-6; its later pairs are left out\n"
"                        as negligible and counted); 0: never (exact)\n"
"  --summary-json F      the summary as JSON (counts, gaps, recoveries, fix\n"
"                        steps, segments, messages written, the cross-covariance's\n"
"                        counts, faults, exit status; \"source\": \"logs\"); with\n"
"                        --records its own (\"source\": \"records\": the records'\n"
"                        epochs and span, messages written, faults, exit status)\n"
"  --threads N           1: everything in one thread; 2: the input (read,\n"
"                        decode, merge) in a thread of its own feeding the\n"
"                        filter, the storage and side file writes in a writer\n"
"                        thread, and the outputs of the backward pass in one\n"
"                        beside the smoother's.  The same bytes and the same\n"
"                        messages either way.  Default: 2 when the process may\n"
"                        run on two CPUs or more, else 1\n"
"  --quiet               no progress and no summary on stderr (a run with\n"
"                        faults still prints its one-line verdict)\n"
"  -h, --help            this text\n"
"\n"
"Data gaps (no sample for more than gap_min_s) are crossed with the model's\n"
"growth and widened by the unseen motion; a gap longer than max_gap_s (1 h)\n"
"ends a segment: the filter starts anew after it, each segment is smoothed on\n"
"its own, nav_t.flags bits 16-23 give the segment, bit 10 a fix step, bit 9\n"
"the first epoch after a data gap.\n""\n"
"Depth: an epoch before the first DEPTH sample of its segment has no depth\n"
"(the navigator would give 0 m, the sonar at the surface): it is held out of\n"
"every output (NAV_* and the exports, not flagged and back-filled: a first\n"
"depth carried back would be as wrong while the vehicle dives), counted in the\n"
"summary; a wait longer than gap_min_s is a fault (exit 3); no DEPTH sample at\n"
"all is an error (exit 1).  Export layouts, units, axes: docs/EXPORTS.md.\n"
"\n"
"Exit status: 0 success; 2 bad usage; 1 bad input or failure (one line on\n"
"stderr: file, byte offset or record, reason); 3 outputs written, but the\n"
"input had faults the summary lists (data dropped or refused, gaps crossed,\n"
"gate recoveries, fix steps, segments); 4 outputs written, but not to be\n"
"trusted: more than max_discard (1 %) of a stream discarded, the streams do\n"
"not overlap in time, or samples after a gap never reached the filter.\n";

/* What the forward passes met (issue 10), listed in the summary. */
#define SMOOTH_MAX_EVENTS 64       /* listed; more are counted */
typedef struct {
    int64_t t_first, t_last;       /* us: first and last epoch */
    uint64_t epochs;
    int64_t gap_after_us;          /* the gap that ended it (0: the end of the input) */
} smooth_segment_t;
typedef struct {
    int64_t t0, t1;                /* us: last sample before, first after */
} smooth_gap_t;
typedef struct {
    int64_t t_first_rejected;      /* us: the first fix of the run of rejections */
    int64_t t;                     /* us: the recovery */
    double dn, de;                 /* m: mean innovation of the run (fix - filter) */
    double spread;                 /* m: largest distance of a run member from it */
    int nrejected;                 /* fixes rejected before the recovery */
    int after;                     /* fixes accepted after it (without another recovery) */
} smooth_recovery_t;
/* The run of rejected fixes being watched. */
typedef struct {
    int n;
    int64_t t0;
    double sn, se;                 /* sums of the innovations */
    double nu[32][2];
} smooth_fixrun_t;
/* Extra NAV flags of this tool (bits of nav_t.flags above the core's). */
#define SMOOTH_F_FIX_STEP (1u << 10)   /* the epoch of a recovery judged a fix step */
#define SMOOTH_F_SEGMENT_SHIFT 16      /* bits 16-23: the segment, 0-based (255: later) */
/* Side records only, never in an output: no DEPTH sample yet in the
 * segment (navd_records.h; navd sets it in its side records too). */
#define SMOOTH_SIDE_NO_DEPTH NAVD_SIDE_NO_DEPTH

/* One side record per filter step, fixed size, native layout (private). */
typedef struct {
    int64_t utime;
    aidnav_solution_t filt;
    aidnav_deadreckon_t dr;
    double rate[3];                /* rad/s, held MRU body rate */
} side_rec_t;

typedef struct {
    const char *out;
    smooth_config_t cfg;
    smooth_export_t x;
    aidnav_t nav;
    aidnav_file_t fs;
    FILE *side;
    char store_path[1100], side_path[1100], out_tmp[1100];
    char side_name[1100];          /* the side file, for messages (side_path: ours to remove) */
    lcm_eventlog_t *log;
    uint64_t written[3];
    uint64_t k;                    /* smoothed epochs delivered */
    int have_prev;
    smooth_epoch_t prev;           /* previous smoothed epoch (rate grid, depth rate) */
    int64_t grid_us, next_grid;
    double origin_lat, origin_lon;
    int progress;
    double t_start;
    uint64_t nrec;
    char err[1400];
    /* the run (set by main) */
    int quiet, keep, nlogs, threads;
    const char *const *logs;
    const int64_t *offset_us;
    int outputs_open;
    /* what the forward passes met (issue 10): segments, gaps, recoveries */
    int nseg;
    smooth_segment_t seg[SMOOTH_MAX_EVENTS];
    int ngaps;
    uint64_t gaps_total;
    smooth_gap_t gap[SMOOTH_MAX_EVENTS];
    int nrecov;
    uint64_t recov_total, steps_total;
    smooth_recovery_t recov[SMOOTH_MAX_EVENTS];
    int nsteps_split;
    smooth_recovery_t split[SMOOTH_MAX_EVENTS];
    uint64_t fixes_corrected;
    smooth_fixrun_t fr;
    /* totals over the segments */
    uint64_t samples, refused[SK_N], before_init, lost_segment_samples;
    uint64_t fixes_used, fixes_rejected, recoveries;
    double nolock_time, t_fwd, t_smooth;
    int64_t t_first, t_last;
    int64_t span_first[SK_N], span_last[SK_N];
    int have_span[SK_N];
    int first_fix_seen, reported_refused;
    /* epochs held out of every output before the first DEPTH sample of
     * their segment: in all, in the segment being written, the longest wait */
    uint64_t depth_held, seg_held, depth_known;   /* depth_known: epochs not held */
    int64_t seg_held_first, depth_held_first;
    double depth_held_max_s;
    int depth_held_segments;
    int recov_cursor;
    const char *summary_json;
    char summary_tmp[1100];
    smooth_xcov_t xc;              /* --picks/--cross-cov (smooth_crosscov.h) */
} run_t;

/* The input stage, in a reader thread of its own unless --threads 1
 * (smooth_pipe.h). */
static smooth_feed_t F;

/* The forward pass's file writes (the store's block flushes, the side
 * records), in a writer thread unless --threads 1 (smooth_pipe.h): started
 * with a segment's files, stopped at the end of the pass or on failure.
 * The store and side files are read (the RTS pass, the delivery) only
 * after its barrier: the store calls it itself through its hook. */
static smooth_wr_t W;
enum { WR_STORE, WR_SIDE };

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double wrap_pi(double a)
{
    a = fmod(a + M_PI, 2.0 * M_PI);
    if (a < 0) a += 2.0 * M_PI;
    return a - M_PI;
}

static double wrap_2pi(double a)
{
    a = fmod(a, 2.0 * M_PI);
    return a < 0 ? a + 2.0 * M_PI : a;
}

static int die_usage(const char *msg)
{
    fprintf(stderr, "aidnav-smooth: %s\n(aidnav-smooth --help for usage)\n", msg);
    return 2;
}

/* The nav_t of epoch e; origin_deg: the run's origin in degrees.  Every
 * field smooth_encode_nav reads is set, nothing else (lcm-gen's encoder,
 * which would read any other, gets a zeroed nav_t: encode_lcmgen).  Inline
 * always: where the nav_t is a local encoded at once (smooth_encode_nav,
 * inline too) the compiler then writes the fields straight to the buffer. */
#if defined(__GNUC__)
__attribute__((always_inline))
#endif
static inline void fill_nav(aidnav_nav_t *m, const double origin_deg[2], int8_t kind,
                     const smooth_epoch_t *e)
{
    m->utime = e->utime;
    m->kind = kind;
    m->latitude_deg = e->latitude / DEG;
    m->longitude_deg = e->longitude / DEG;
    m->depth_m = e->depth;
    m->north_m = e->north;
    m->east_m = e->east;
    m->origin_latitude_deg = origin_deg[0];
    m->origin_longitude_deg = origin_deg[1];
    m->roll_rad = e->roll;
    m->pitch_rad = e->pitch;
    m->heading_rad = e->heading;
    m->sigma_north_m = e->sigma_north;
    m->sigma_east_m = e->sigma_east;
    m->sigma_heading_rad = e->sigma_heading;
    m->compass_error_rad = e->compass_error;
    m->gyro_error_rad_s = e->gyro_error;
    m->fix_error_north_m = e->fix_error_north;
    m->fix_error_east_m = e->fix_error_east;
    m->flags = (int32_t)e->flags;
}

/* The output log, created by liblcm (lcm_eventlog_create), its events
 * encoded straight into one 1 MB buffer (the bytes lcm_eventlog_write_event
 * writes: sync word, eventnum = the log's count, timestamp, lengths,
 * channel, data; big-endian; the nav_t from its wire layout,
 * smooth_encode.h) and written 1 MB at a time (stdio unbuffered: no second
 * copy). */
#define OUT_BUF (1u << 20)
#define ERRLEN sizeof(((run_t *)0)->err)   /* r->err, and the build stage's build_err */
static uint8_t outbuf[OUT_BUF];
static size_t outlen;
static int nav_direct = -1;        /* smooth_encode_nav's layout holds (-1: not yet asked) */

/* The emit stage's state during a backward pass, apart from the run's: the
 * build stage writes run_t's fields next to r->log and r->written (k, prev)
 * on every solution, and one cache line written from both cores would move
 * between them on every event.  Set by smooth_deliver, the counts added to
 * r->written after it. */
static struct {
    _Alignas(64) lcm_eventlog_t *log;
    uint64_t written[3];
} EM;
/* Read by both stages, written by smooth_deliver before they start. */
static struct {
    _Alignas(64) double origin_deg[2];   /* r->origin_lat, r->origin_lon / DEG: fill_nav's */
} ORIG;

static lcm_eventlog_t *out_log_create(const char *path)
{
    lcm_eventlog_t *l = lcm_eventlog_create(path, "w");
    if (l) setvbuf(l->f, NULL, _IONBF, 0);
    outlen = 0;
    if (nav_direct < 0) nav_direct = smooth_encode_nav_layout_ok();
    return l;
}

/* The buffered events to the file: 0, or -1 (errno set). */
static int out_flush(run_t *r)
{
    size_t n = outlen;
    outlen = 0;
    if (n && fwrite(outbuf, 1, n, r->log->f) != n) return -1;
    return 0;
}

static void put_be(uint8_t *p, uint64_t v, int n)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    if (n == 8) {
        v = __builtin_bswap64(v);
        memcpy(p, &v, 8);
        return;
    }
    if (n == 4) {
        uint32_t w = __builtin_bswap32((uint32_t)v);
        memcpy(p, &w, 4);
        return;
    }
#endif
    for (int i = n - 1; i >= 0; i--, v >>= 8) p[i] = (uint8_t)v;
}

/* lcm-gen's encoder, when smooth_encode_nav's layout does not hold (out of
 * line: the direct path's nav_t stays a local the compiler can dissolve). */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static int encode_lcmgen(uint8_t *p, int8_t kind, const smooth_epoch_t *e)
{
    aidnav_nav_t m;
    memset(&m, 0, sizeof m);
    fill_nav(&m, ORIG.origin_deg, kind, e);
    return aidnav_nav_t_encode(p, 0, 256, &m);
}

/* Epoch e as the nav_t of kind `kind` (0 NAV_DEADRECKON, 1 NAV_FILTERED,
 * 2 NAV_SMOOTHED: also the index of r->written) on `channel` (EM: during
 * smooth_deliver only). */
/* Room in outbuf for one event on a channel of cl bytes (flushed first if
 * need be): where it starts, or NULL (err says why). */
static uint8_t *event_room(run_t *r, char *err, size_t cl)
{
    if (cl > 32 || (OUT_BUF - outlen < LCMLOG_HEADER + 32 + 256 && out_flush(r) != 0)) {
        snprintf(err, ERRLEN, "%s: write error: %s", r->out_tmp,
                 cl > 32 ? "channel name too long" : strerror(errno));
        return NULL;
    }
    return outbuf + outlen;
}

/* The event at buf (its n data bytes after the channel, its utime at buf +
 * 12 set by the caller): the rest of its header and its channel; counted. */
static void event_close(uint8_t *buf, const char *channel, size_t cl, int kind, size_t n)
{
    put_be(buf, LCMLOG_SYNC, 4);
    put_be(buf + 4, (uint64_t)EM.log->eventcount, 8);
    put_be(buf + 20, cl, 4);
    put_be(buf + 24, (uint64_t)n, 4);
    memcpy(buf + LCMLOG_HEADER, channel, cl);
    outlen += LCMLOG_HEADER + cl + n;
    EM.log->eventcount++;
    EM.written[kind]++;
}

static int write_nav(run_t *r, char *err, const char *channel, size_t cl, int kind,
                     const smooth_epoch_t *e)
{
    uint8_t *buf = event_room(r, err, cl);
    if (!buf) return -1;
    int n;
    if (nav_direct) {
        aidnav_nav_t m;
        fill_nav(&m, ORIG.origin_deg, (int8_t)kind, e);
        n = smooth_encode_nav(buf + LCMLOG_HEADER + cl, &m);
    } else {
        n = encode_lcmgen(buf + LCMLOG_HEADER + cl, (int8_t)kind, e);
    }
    if (n < 0) {
        snprintf(err, ERRLEN, "%s: cannot encode a nav_t", r->out_tmp);
        return -1;
    }
    put_be(buf + 12, (uint64_t)e->utime, 8);   /* the nav_t's utime */
    event_close(buf, channel, cl, kind, (size_t)n);
    return 0;
}

/* As write_nav, the nav_t already encoded (SMOOTH_NAV_SIZE bytes at nav,
 * by encode_nav_item): the event around it. */
static int write_nav_bytes(run_t *r, char *err, const char *channel, size_t cl, int kind,
                           const uint8_t *nav)
{
    uint8_t *buf = event_room(r, err, cl);
    if (!buf) return -1;
    memcpy(buf + 12, nav + 8, 8);       /* the nav_t's utime, big-endian already */
    memcpy(buf + LCMLOG_HEADER + cl, nav, SMOOTH_NAV_SIZE);
    event_close(buf, channel, cl, kind, SMOOTH_NAV_SIZE);
    return 0;
}

#define WRITE_NAV_BYTES(r, err, ch, kind, nav) write_nav_bytes(r, err, ch, sizeof ch - 1, kind, nav)
typedef char nav_fits_an_item[SMOOTH_NAV_SIZE <= sizeof(((smooth_out_item_t *)0)->u.bytes) ? 1 : -1];

/* The build stage's encoding of epoch e as the nav_t of kind `kind` into
 * the item (smooth_encode_nav's layout; else the epoch itself, for
 * write_nav to encode with lcm-gen's encoder). */
#if defined(__GNUC__)
__attribute__((always_inline))
#endif
static inline void encode_nav_item(smooth_out_item_t *it, int kind, const smooth_epoch_t *e)
{
    it->kind = kind;
    if (nav_direct) {
        aidnav_nav_t m;
        fill_nav(&m, ORIG.origin_deg, (int8_t)kind, e);
        it->nbytes = smooth_encode_nav(it->u.bytes, &m);
    } else {
        it->nbytes = 0;
        it->u.e = *e;
    }
}
#define WRITE_NAV(r, err, ch, kind, e) write_nav(r, err, ch, sizeof ch - 1, kind, e)

/* Epoch from the filtered solution (+ side) or the dead reckoning. */
/* (Every field stored once, not a memset over the struct first and the
 * fields after it: the string stores were a fifth of the build stage.) */
static void epoch_from_solution(smooth_epoch_t *e, const aidnav_solution_t *s,
                                const side_rec_t *sd)
{
    *e = (smooth_epoch_t){
        .utime = s->utime,
        .latitude = s->latitude,
        .longitude = s->longitude,
        .depth = sd->dr.depth,
        .north = s->north,
        .east = s->east,
        .heading = s->heading,
        .roll = sd->dr.roll,
        .pitch = sd->dr.pitch,
        .velocity = {sd->dr.velocity_north, sd->dr.velocity_east, 0.0},
        .rate = {sd->rate[0], sd->rate[1], sd->rate[2]},
        .sigma_north = s->sigma_north,
        .sigma_east = s->sigma_east,
        .sigma_heading = s->sigma_heading,
        .compass_error = s->compass_error,
        .gyro_error = s->gyro_error,
        .fix_error_north = s->fix_error_north,
        .fix_error_east = s->fix_error_east,
        .flags = s->flags,
    };
}

static void epoch_from_dr(smooth_epoch_t *e, const side_rec_t *sd)
{
    e->utime = sd->dr.utime;
    e->latitude = sd->dr.latitude;
    e->longitude = sd->dr.longitude;
    e->depth = sd->dr.depth;
    e->north = sd->dr.north;
    e->east = sd->dr.east;
    e->heading = sd->dr.heading_compass;   /* the heading p_DR is integrated with */
    e->roll = sd->dr.roll;
    e->pitch = sd->dr.pitch;
    for (int i = 0; i < 3; i++) e->velocity[i] = e->rate[i] = 0.0;
    e->sigma_north = e->sigma_east = e->sigma_heading = 0.0;   /* not estimated */
    e->compass_error = e->gyro_error = e->fix_error_north = e->fix_error_east = 0.0;
    e->flags = sd->dr.flags & ~SMOOTH_SIDE_NO_DEPTH;
}

static void interpolate(const run_t *r, const smooth_epoch_t *a, const smooth_epoch_t *b,
                        int64_t t, smooth_epoch_t *e)
{
    double w = (double)(t - a->utime) / (double)(b->utime - a->utime);
#define LIN(f) e->f = a->f + w * (b->f - a->f)
    e->utime = t;
    LIN(depth); LIN(north); LIN(east);
    LIN(sigma_north); LIN(sigma_east); LIN(sigma_heading);
    LIN(compass_error); LIN(gyro_error); LIN(fix_error_north); LIN(fix_error_east);
    for (int i = 0; i < 3; i++) {
        LIN(velocity[i]);
        LIN(rate[i]);
    }
#undef LIN
    e->heading = wrap_2pi(a->heading + w * wrap_pi(b->heading - a->heading));
    e->roll = a->roll + w * wrap_pi(b->roll - a->roll);
    e->pitch = a->pitch + w * (b->pitch - a->pitch);
    aidnav_to_latlon(&r->nav, e->north, e->east, &e->latitude, &e->longitude);
    e->flags = b->flags;
}

static int emit_smoothed(run_t *r, const smooth_epoch_t *e)
{
    if (WRITE_NAV(r, r->err, "NAV_SMOOTHED", 2, e) != 0) return -1;
    if (smooth_export_epoch(&r->x, e) != 0) {
        snprintf(r->err, sizeof r->err, "%s", r->x.err);
        return -1;
    }
    return 0;
}

static int recovery_is_step(const smooth_recovery_t *rc);

/* The run of epochs held before a segment's first depth ends at t (the
 * first epoch with a depth, or the segment's last epoch). */
static void held_run_end(run_t *r, int64_t t)
{
    const double s = (double)(t - r->seg_held_first) * 1e-6;
    if (s > r->depth_held_max_s) r->depth_held_max_s = s;
    r->depth_held_segments++;
    r->seg_held = 0;
}

/* The two stages of the outputs of the backward pass (smooth_pipe.h): the
 * build of each smoothed solution's epochs (the calling thread: the side
 * record, the epochs, the flags, the grid, the held depths, the progress)
 * and their emit (the output thread, unless --threads 1: the rest of the
 * encoding and writing, see log_in_build).  The build's own failures have
 * their text in build_err (the output thread may be writing r->err
 * meanwhile) and return BUILD_FAILED; the emit's have it in r->err and
 * return 1. */
#define BUILD_FAILED 2
#define ITEM_EXPORT 3              /* an item only for the exports (the smoothed epoch) */
/* With exports (their text and writes the most work of the emit stage), the
 * build stage writes the output log itself (the same write_nav, flushes,
 * sizes) and hands the emit stage the smoothed epochs for the exports only;
 * without, it encodes every event's nav_t and the emit stage writes (smooth_pipe.h).
 * --threads 1: the log as with exports (write_nav straight to the buffer, no
 * item in between: the calls of the one-thread program before the split). */
static int log_in_build;
static char build_err[ERRLEN];

static int on_smoothed_emit(void *ctx, const smooth_out_item_t *it)
{
    run_t *r = ctx;
    if (it->kind == ITEM_EXPORT) {
        if (smooth_export_epoch(&r->x, &it->u.e) == 0) return 0;
        snprintf(r->err, sizeof r->err, "%s", r->x.err);
        return 1;
    }
    if (it->nbytes) {
        if (it->kind == 0) return WRITE_NAV_BYTES(r, r->err, "NAV_DEADRECKON", 0, it->u.bytes) != 0;
        if (it->kind == 1) return WRITE_NAV_BYTES(r, r->err, "NAV_FILTERED", 1, it->u.bytes) != 0;
        return WRITE_NAV_BYTES(r, r->err, "NAV_SMOOTHED", 2, it->u.bytes) != 0;
    }
    if (it->kind == 2) return emit_smoothed(r, &it->u.e) != 0;
    if (it->kind == 0) return WRITE_NAV(r, r->err, "NAV_DEADRECKON", 0, &it->u.e) != 0;
    return WRITE_NAV(r, r->err, "NAV_FILTERED", 1, &it->u.e) != 0;
}

/* One output epoch of the build stage, nav_t kind `kind`: 0; BUILD_FAILED
 * (its own write failed: build_err); 1 (the emit stage has failed). */
#if defined(__GNUC__)
__attribute__((always_inline))     /* kind a constant at every call */
#endif
static inline int put_epoch(run_t *r, smooth_out_t *o, int kind, const smooth_epoch_t *e)
{
    static const char *const ch[3] = {"NAV_DEADRECKON", "NAV_FILTERED", "NAV_SMOOTHED"};
    if (log_in_build) {
        if (write_nav(r, build_err, ch[kind], strlen(ch[kind]), kind, e) != 0) return BUILD_FAILED;
        if (kind != 2) return 0;
        smooth_out_item_t *it = smooth_out_next(o);   /* the smoothed epoch, for the exports */
        it->kind = ITEM_EXPORT;
        it->nbytes = 0;
        it->u.e = *e;
    } else {
        encode_nav_item(smooth_out_next(o), kind, e);
    }
    return smooth_out_push(o) ? 1 : 0;
}

/* The side records, read a block at a time straight into SB (a request of
 * at least the stream's 1 MB buffer bypasses it: one copy, not two), handed
 * out one by one in file order; emptied by smooth_deliver.  NULL: none left
 * (the end of the file, or a read error), as fread of one record gives. */
#define SIDE_BLOCK (((1u << 20) + sizeof(side_rec_t) - 1) / sizeof(side_rec_t))
static struct {
    side_rec_t rec[SIDE_BLOCK];
    size_t n, i;
    uint64_t off;                  /* file offset of rec[0] */
    int punch;                     /* drop what was read (punch_behind) */
    uint64_t store_punched;        /* storage records dropped so far */
} SB;

/* The temporaries' parts this delivery has read for the last time go to
 * the writer thread to be dropped (smooth_wr_punch): the side block just
 * used up, and the storage records below both of the store's block buffers
 * (the core's delivery reads them forward, once).  Only our own
 * temporaries (not --keep-storage, not --records' side file, not with
 * --cross-cov, which reads the side file itself), only with the thread. */
static void punch_behind(run_t *r)
{
    const size_t rs = r->fs.hdr.record_size;
    uint64_t lo = UINT64_MAX;
    smooth_wr_punch(&W, WR_SIDE, SB.off, (uint64_t)SB.n * sizeof SB.rec[0]);
    for (int b = 0; b < 2; b++)
        if (r->fs.blk[b].n && r->fs.blk[b].first < lo) lo = r->fs.blk[b].first;
    if (lo != UINT64_MAX && lo > SB.store_punched) {
        smooth_wr_punch(&W, WR_STORE, AIDNAV_FILE_HEADER_SIZE + SB.store_punched * rs,
                        (lo - SB.store_punched) * rs);
        SB.store_punched = lo;
    }
}

static const side_rec_t *side_next(run_t *r)
{
    if (SB.i == SB.n) {
        if (SB.punch && SB.n) punch_behind(r);
        SB.off += (uint64_t)SB.n * sizeof SB.rec[0];
        SB.i = 0;
        SB.n = fread(SB.rec, sizeof SB.rec[0], SIDE_BLOCK, r->side);
        if (SB.n == 0) return NULL;
    }
    return &SB.rec[SB.i++];
}

static int on_smoothed_build(void *ctx, smooth_out_t *o, const aidnav_solution_t *s)
{
    run_t *r = ctx;
    const side_rec_t *sdp = side_next(r);
    if (!sdp) {
        snprintf(build_err, sizeof build_err, "%s: record %" PRIu64 ": cannot read the side file",
                 r->side_name, r->k);
        return BUILD_FAILED;
    }
    if (sdp->utime != s->utime) {
        snprintf(build_err, sizeof build_err, "%s: record %" PRIu64 ": utime %" PRId64
                 " does not match the smoothed step's %" PRId64 " (internal error)",
                 r->side_name, r->k, sdp->utime, s->utime);
        return BUILD_FAILED;
    }
    if (sdp->dr.flags & SMOOTH_SIDE_NO_DEPTH) {
        /* no DEPTH sample yet in this segment: its depth is unknown (the
         * core holds 0): held out of every output, counted, summarised */
        if (r->seg_held++ == 0) r->seg_held_first = sdp->utime;
        if (r->depth_held++ == 0) r->depth_held_first = sdp->utime;
        r->k++;
        return 0;
    }
    if (r->seg_held && !r->have_prev) held_run_end(r, sdp->utime);
    r->depth_known++;
    /* the segment being smoothed (--records: the one of navd's records) */
    const int si = r->nseg > 1 ? r->nseg - 1 : 0;
    const uint32_t seg = (uint32_t)(si < 255 ? si : 255) << SMOOTH_F_SEGMENT_SHIFT;
    smooth_epoch_t sm;
    epoch_from_solution(&sm, s, sdp);
    sm.flags |= seg;
    while (r->recov_cursor < r->nrecov && r->recov[r->recov_cursor].t < sm.utime)
        r->recov_cursor++;
    if (r->recov_cursor < r->nrecov && r->recov[r->recov_cursor].t == sm.utime &&
        recovery_is_step(&r->recov[r->recov_cursor]))
        sm.flags |= SMOOTH_F_FIX_STEP;
    /* the vertical velocity, for the exports (no nav_t carries one) */
    if (r->have_prev && sm.utime > r->prev.utime)
        sm.velocity[2] = (sm.depth - r->prev.depth) / ((double)(sm.utime - r->prev.utime) * 1e-6);
    else if (r->have_prev)
        sm.velocity[2] = r->prev.velocity[2];
    int rc;
    if (r->grid_us > 0) {
        if (!r->have_prev) {
            r->next_grid = (sm.utime / r->grid_us) * r->grid_us;
            if (r->next_grid < sm.utime) r->next_grid += r->grid_us;
            if (r->next_grid == sm.utime) {
                if ((rc = put_epoch(r, o, 2, &sm)) != 0) return rc;
                r->next_grid += r->grid_us;
            }
        } else {
            while (r->next_grid <= sm.utime) {
                smooth_epoch_t g;
                if (r->next_grid == sm.utime) g = sm;
                else interpolate(r, &r->prev, &sm, r->next_grid, &g);
                if ((rc = put_epoch(r, o, 2, &g)) != 0) return rc;
                r->next_grid += r->grid_us;
            }
        }
    }
    smooth_epoch_t e;
    epoch_from_dr(&e, sdp);
    e.flags |= seg;
    if ((rc = put_epoch(r, o, 0, &e)) != 0) return rc;
    epoch_from_solution(&e, &sdp->filt, sdp);
    e.flags |= seg;
    if ((rc = put_epoch(r, o, 1, &e)) != 0) return rc;
    if (r->grid_us == 0 && (rc = put_epoch(r, o, 2, &sm)) != 0) return rc;
    r->prev = sm;
    r->have_prev = 1;
    r->k++;
    if (r->progress && (r->k & 0x3fff) == 0) {
        double dt = now_s() - r->t_start;
        fprintf(stderr, "\raidnav-smooth: smoothing %5.1f %%, %.0f k epochs/s   ",
                100.0 * (double)r->k / (double)(r->nrec ? r->nrec : 1),
                dt > 0 ? (double)r->k / dt * 1e-3 : 0.0);
    }
    return 0;
}

/* The backward pass: aidnav_smooth (through smooth_xcov_smooth: with
 * --cross-cov its hook, in this thread, during the RTS pass, before any
 * solution is delivered), each solution's epochs built in this thread,
 * their encoding and writing shared between this thread and an output
 * thread of its own unless --threads 1 (smooth_pipe.h: who does what, with
 * and without exports).  Its status; AIDNAV_E_CALLBACK with r->err when an
 * output failed (r->xc.err when the cross-covariance did). */
static smooth_out_t O;

static aidnav_status_t smooth_deliver(run_t *r)
{
    memset(&EM, 0, sizeof EM);
    log_in_build = r->x.csv || r->x.sbet || r->x.fnv || r->x.geojson || r->threads < 2;
    SB.n = SB.i = 0;
    SB.off = SB.store_punched = 0;
    SB.punch = W.started && !r->keep && r->side_path[0] && r->store_path[0] && !r->xc.active;
    EM.log = r->log;
    ORIG.origin_deg[0] = r->origin_lat / DEG;
    ORIG.origin_deg[1] = r->origin_lon / DEG;
    if (smooth_out_start(&O, r->threads, on_smoothed_build, on_smoothed_emit, r, r->err,
                         sizeof r->err) != 0)
        return AIDNAV_E_CALLBACK;
    const aidnav_status_t st = smooth_xcov_smooth(&r->xc, &r->nav, r->side, smooth_out_put, &O);
    const int rc = smooth_out_finish(&O);
    for (int i = 0; i < 3; i++) r->written[i] += EM.written[i];
    if (rc == BUILD_FAILED) snprintf(r->err, sizeof r->err, "%s", build_err);
    if (rc != 0) return AIDNAV_E_CALLBACK;
    return st;
}

static void snapshot(const aidnav_t *nav, const double rate[3], side_rec_t *sd)
{
    memset(sd, 0, sizeof *sd);
    aidnav_solution(nav, &sd->filt);
    aidnav_deadreckon(nav, &sd->dr);
    if (aidnav_counters(nav)->depth == 0) sd->dr.flags |= SMOOTH_SIDE_NO_DEPTH;
    sd->utime = sd->filt.utime;
    for (int i = 0; i < 3; i++) sd->rate[i] = rate[i];
}

static const char *fmt_utc(int64_t utime, char *buf, size_t n)
{
    time_t sec = (time_t)(utime / 1000000);
    struct tm tm;
    gmtime_r(&sec, &tm);
    size_t k = strftime(buf, n, "%Y-%m-%dT%H:%M:%S", &tm);
    snprintf(buf + k, n - k, ".%03dZ", (int)((utime % 1000000) / 1000));
    return buf;
}

static void cleanup_temp(run_t *r, int keep)
{
    if (r->side) fclose(r->side);
    r->side = NULL;
    if (!keep) {
        if (r->store_path[0]) unlink(r->store_path);
        if (r->side_path[0]) unlink(r->side_path);
    }
}

static int fail(run_t *r, smooth_merge_t *m, int keep, const char *msg)
{
    smooth_feed_stop(&F);          /* the merge is ours again */
    fprintf(stderr, "aidnav-smooth: %s\n", msg);
    if (r->log) {
        lcm_eventlog_destroy(r->log);
        r->log = NULL;
    }
    if (r->out_tmp[0]) unlink(r->out_tmp);
    smooth_export_abort(&r->x);
    smooth_xcov_abort(&r->xc);
    if (r->fs.f) aidnav_file_close(&r->fs);
    smooth_wr_stop(&W);            /* the side file complete (--keep-storage) and ours again */
    cleanup_temp(r, keep);
    if (m) smooth_merge_close(m);
    return 1;
}

/* ==== outputs: all or nothing (issue 11) ===================================
 *
 * Every output is written under a temporary name beside its target
 * (OUT.partial, F.partial) and takes its final name only when everything
 * has been written; on failure, and on SIGINT/SIGTERM, the temporaries are
 * removed.  Before anything is opened, no output may be an input, another
 * output or inside navd's records directory (same path or same inode), nor
 * an existing directory, and every derived name must fit its buffer. */

static int close_outputs(run_t *r)
{
    int werr = out_flush(r) != 0;
    fflush(r->log->f);
    werr |= ferror(r->log->f);
    lcm_eventlog_destroy(r->log);
    r->log = NULL;
    if (werr) {
        snprintf(r->err, sizeof r->err, "%s: write error: %s", r->out_tmp, strerror(errno));
        return -1;
    }
    if (smooth_export_close(&r->x) != 0) {
        snprintf(r->err, sizeof r->err, "%s", r->x.err);
        return -1;
    }
    if (smooth_xcov_close(&r->xc) != 0) {
        snprintf(r->err, sizeof r->err, "%s", r->xc.err);
        return -1;
    }
    return 0;
}

static int commit_outputs(run_t *r)
{
    if (smooth_export_commit(&r->x) != 0) {
        snprintf(r->err, sizeof r->err, "%s", r->x.err);
        return -1;
    }
    if (smooth_xcov_commit(&r->xc) != 0) {
        snprintf(r->err, sizeof r->err, "%s", r->xc.err);
        return -1;
    }
    if (r->summary_json && r->summary_tmp[0]) {
        if (rename(r->summary_tmp, r->summary_json) != 0) {
            snprintf(r->err, sizeof r->err, "%s: cannot rename into place: %s", r->summary_json,
                     strerror(errno));
            return -1;
        }
        r->summary_tmp[0] = 0;
    }
    if (rename(r->out_tmp, r->out) != 0) {
        snprintf(r->err, sizeof r->err, "%s: cannot rename into place: %s", r->out,
                 strerror(errno));
        return -1;
    }
    r->out_tmp[0] = 0;
    return 0;
}

static run_t R;                    /* large (aidnav_file_t holds its block buffer) */

/* SIGINT/SIGTERM: remove the temporaries (unlink is async-signal-safe), then
 * die of the signal. */
static void on_signal(int sig)
{
    if (R.out_tmp[0]) unlink(R.out_tmp);
    if (R.summary_tmp[0]) unlink(R.summary_tmp);
    if (R.xc.active && R.xc.tmp[0]) unlink(R.xc.tmp);
    for (int i = 0; i < SMOOTH_EXPORT_FILES; i++)
        if (R.x.tmp[i][0]) unlink(R.x.tmp[i]);
    if (!R.keep) {
        if (R.store_path[0]) unlink(R.store_path);
        if (R.side_path[0]) unlink(R.side_path);
    }
    signal(sig, SIG_DFL);
    raise(sig);
}

/* The name a path will have: its directory resolved, its last component as given. */
static void canonical(const char *p, char *out, size_t n)
{
    char dir[PATH_MAX], real[PATH_MAX];
    const char *slash = strrchr(p, '/');
    const char *base = slash ? slash + 1 : p;
    if (slash == p) snprintf(dir, sizeof dir, "/");
    else if (slash) snprintf(dir, sizeof dir, "%.*s", (int)(slash - p), p);
    else snprintf(dir, sizeof dir, ".");
    if (!realpath(dir, real)) snprintf(real, sizeof real, "%s", dir);
    snprintf(out, n, "%s/%s", strcmp(real, "/") == 0 ? "" : real, base);
}

static int same_file(const char *a, const char *b)
{
    struct stat sa, sb;
    char ca[2 * PATH_MAX], cb[2 * PATH_MAX];
    if (stat(a, &sa) == 0 && stat(b, &sb) == 0)
        return sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
    canonical(a, ca, sizeof ca);
    canonical(b, cb, sizeof cb);
    return strcmp(ca, cb) == 0;
}

/* 0, or a usage error (exit 2) naming the collision. */
static int check_outputs(run_t *r, const char *const *inputs, int ninputs, const char *records_dir)
{
    char outs[24][1100], msg[3000];
    const char *what[24];
    int n = 0;
    const char *suffix[] = {"", ".partial", ".store.tmp", ".side.tmp"};
    if (strlen(r->out) + 16 >= sizeof r->store_path) return die_usage("-o: path too long");
    for (int i = 0; i < 4; i++) {
        snprintf(outs[n], sizeof outs[n], "%s%s", r->out, suffix[i]);
        what[n++] = i == 0 ? "-o" : "a temporary of -o";
    }
    if (r->summary_json) {
        if (strlen(r->summary_json) + 9 >= sizeof r->summary_tmp)
            return die_usage("--summary-json: path too long");
        snprintf(outs[n], sizeof outs[n], "%s", r->summary_json);
        what[n++] = "--summary-json";
        snprintf(r->summary_tmp, sizeof r->summary_tmp, "%s.partial", r->summary_json);
        snprintf(outs[n], sizeof outs[n], "%s", r->summary_tmp);
        what[n++] = "a temporary of --summary-json";
    }
    {
        const char *xs[] = {r->x.csv, r->x.sbet, r->x.fnv, r->x.geojson};
        for (int i = 0; i < 4; i++)
            if (xs[i] && strlen(xs[i]) + 24 >= sizeof r->x.tmp[0])   /* X.export.log.partial.v */
                return die_usage("an export path is too long");
        char ex[SMOOTH_EXPORT_FILES][1100];
        const int ne = smooth_export_paths(&r->x, ex, SMOOTH_EXPORT_FILES);
        for (int i = 0; i < ne; i++) {
            snprintf(outs[n], sizeof outs[n], "%.1099s", ex[i]);
            what[n++] = "an export";
            snprintf(outs[n], sizeof outs[n], "%.1090s.partial", ex[i]);
            what[n++] = "a temporary of an export";
        }
    }
    if (r->xc.out_path) {
        if (strlen(r->xc.out_path) + 9 >= sizeof outs[0]) return die_usage("--cross-cov: path too long");
        snprintf(outs[n], sizeof outs[n], "%s", r->xc.out_path);
        what[n++] = "--cross-cov";
        snprintf(outs[n], sizeof outs[n], "%s.partial", r->xc.out_path);
        what[n++] = "a temporary of --cross-cov";
    }
    for (int i = 0; i < n; i++) {
        struct stat st;
        if (stat(outs[i], &st) == 0 && S_ISDIR(st.st_mode)) {
            snprintf(msg, sizeof msg, "%s %.1099s is a directory", what[i], outs[i]);
            return die_usage(msg);
        }
        for (int j = 0; j < ninputs; j++)
            if (inputs[j] && same_file(outs[i], inputs[j])) {
                snprintf(msg, sizeof msg, "%s %.1099s would overwrite the input %.1099s", what[i], outs[i],
                         inputs[j]);
                return die_usage(msg);
            }
        for (int j = 0; j < i; j++)
            if (same_file(outs[i], outs[j])) {
                snprintf(msg, sizeof msg, "%s %.1099s and %s %.1099s are the same file", what[j], outs[j],
                         what[i], outs[i]);
                return die_usage(msg);
            }
        if (records_dir) {
            char co[2 * PATH_MAX], dir[PATH_MAX];
            canonical(outs[i], co, sizeof co);
            if (realpath(records_dir, dir)) {
                const size_t dl = strlen(dir);
                if (strncmp(co, dir, dl) == 0 && co[dl] == '/') {
                    snprintf(msg, sizeof msg, "%s %.1099s is inside the records directory %.1099s (navd's "
                             "files are never written)", what[i], outs[i], records_dir);
                    return die_usage(msg);
                }
            }
        }
    }
    return 0;
}

/* ==== --records DIR: the backward pass over aidnav-navd's records ==========
 *
 * A separate path (issue 5): aidnav-navd ran the forward pass onboard and
 * persisted its records (src/common/navd_records.h); here only the RTS pass and
 * the outputs run: aidnav_resume gives a navigator over the persisted
 * records (origin, t_init, count from the metadata), and aidnav_smooth runs
 * the RTS pass and delivers the solutions to the same on_smoothed as the
 * normal path.  The store is copied next to the output first, so DIR keeps
 * its forward-pass records. */
#include <stddef.h>
#include "navd_records.h"

typedef char side_layout_matches_navd[(sizeof(side_rec_t) == sizeof(navd_side_t) &&
                                       offsetof(side_rec_t, filt) == offsetof(navd_side_t, filt) &&
                                       offsetof(side_rec_t, dr) == offsetof(navd_side_t, dr) &&
                                       offsetof(side_rec_t, rate) == offsetof(navd_side_t, rate))
                                      ? 1 : -1];

static int rec_copy(const char *from, const char *to, char *err, size_t n)
{
    FILE *a = fopen(from, "rb"), *b = a ? fopen(to, "wb") : NULL;
    static char buf[1 << 20];
    size_t k;
    int ok = a && b;
    while (ok && (k = fread(buf, 1, sizeof buf, a)) > 0) ok = fwrite(buf, 1, k, b) == k;
    if (a && ferror(a)) ok = 0;
    if (b && fclose(b) != 0) ok = 0;
    if (a) fclose(a);
    if (!ok) snprintf(err, n, "%s: cannot copy the records to %s: %s", from, to, strerror(errno));
    return ok ? 0 : -1;
}


/* ==== --summary-json: the parts both summaries have ======================== */

static void json_str(FILE *f, const char *s)
{
    fputc('"', f);
    for (; *s; s++) {
        if (*s == '"' || *s == '\\') fprintf(f, "\\%c", *s);
        else if ((unsigned char)*s < 0x20) fprintf(f, "\\u%04x", *s);
        else fputc(*s, f);
    }
    fputc('"', f);
}

/* The summary file (r->summary_tmp) opened and begun: exit status, fault
 * lines, source ("logs", "records"), up to its next key.  NULL: not opened. */
static FILE *json_begin(const run_t *r, int status, const char (*faults)[200], int nfaults,
                        const char *source)
{
    FILE *f = fopen(r->summary_tmp, "w");
    if (!f) return NULL;
    fprintf(f, "{\n  \"exit_status\": %d,\n  \"faults\": [", status);
    for (int i = 0; i < nfaults; i++) {
        fputs(i ? ", " : "", f);
        json_str(f, faults[i]);
    }
    fprintf(f, "],\n  \"source\": \"%s\",\n", source);
    return f;
}

/* "written" (the NAV messages of the output log) and, with --cross-cov,
 * "cross_covariance" (the counts its summary line gives), each a line
 * ending ",\n". */
static void json_written_xcov(FILE *f, const run_t *r)
{
    fprintf(f, "  \"written\": {\"NAV_DEADRECKON\": %" PRIu64 ", \"NAV_FILTERED\": %" PRIu64
            ", \"NAV_SMOOTHED\": %" PRIu64 "},\n", r->written[0], r->written[1], r->written[2]);
    if (!r->xc.active) return;
    const smooth_xcov_t *x = &r->xc;
    fprintf(f, "  \"cross_covariance\": {\"output\": ");
    json_str(f, x->out_path);
    fprintf(f, ", \"picks\": %ld, \"bad_lines\": %ld, \"outside\": %" PRIu64 ", \"pairs\": %"
            PRIu64 ", \"self_pairs\": %" PRIu64 ", \"min_separation_s\": %.6f, \"retire\": %g, "
            "\"retired\": %" PRIu64 ", \"carries_max\": %" PRIu64 ", \"pairs_left_out\": %" PRIu64
            "},\n", x->np, x->nbad, x->outside, x->pairs, x->self_pairs, x->min_sep_s, x->retire,
            x->retired, x->carries_max, x->pairs_retired);
}

/* The summary of --records (its own keys: no input logs were read). */
static int write_records_json(run_t *r, const char *dir, const navd_meta_t *meta, uint64_t count,
                              int64_t t_last, char xl[][200], int nx, int status)
{
    FILE *f = json_begin(r, status, (const char (*)[200])xl, nx, "records");
    if (!f) return -1;
    fprintf(f, "  \"records_dir\": ");
    json_str(f, dir);
    fprintf(f, ",\n  \"navd_stopped_cleanly\": %s,\n  \"epochs\": %" PRIu64
            ", \"first_utime\": %" PRId64 ", \"last_utime\": %" PRId64 ",\n",
            meta->state == NAVD_META_STOPPED ? "true" : "false", count, meta->t_init, t_last);
    json_written_xcov(f, r);
    fprintf(f, "  \"depth_held_epochs\": %" PRIu64 ", \"depth_held_longest_s\": %.6f\n}\n",
            r->depth_held, r->depth_held_max_s);
    return fclose(f) != 0 ? -1 : 0;
}

static int smooth_records(run_t *r, const char *dir, int quiet)
{
    char src[1100], msg[1600];
    aidnav_file_header_t want;
    double t0 = now_s();
    memset(&want, 0, sizeof want);
    want.record_size = AIDNAV_RECORD_SIZE;
    want.n = NAV7_N;
    want.user_bytes = AIDNAV_USER_BYTES;
    want.config_hash = aidnav_config_hash(&r->cfg.nav);
    snprintf(src, sizeof src, "%s/%s", dir, NAVD_STORE_NAME);
    if (aidnav_file_open(&r->fs, src, &want) != 0) {
        snprintf(msg, sizeof msg, "%s%s", aidnav_file_error(&r->fs),
                 strstr(aidnav_file_error(&r->fs), "configuration")
                     ? " (pass the --config aidnav-navd ran with)" : "");
        return fail(r, NULL, 0, msg);
    }
    navd_meta_t meta;
    memcpy(&meta, r->fs.hdr.meta, sizeof meta);
    uint64_t count = r->fs.hdr.count;
    aidnav_file_close(&r->fs);
    if (memcmp(meta.magic, NAVD_META_MAGIC, 8) != 0 || meta.version != NAVD_META_VERSION) {
        snprintf(msg, sizeof msg, "%s: byte 64: no aidnav-navd metadata (version %u) in the "
                 "header: not a navd records file", src, NAVD_META_VERSION);
        return fail(r, NULL, 0, msg);
    }
    if (meta.side_size != sizeof(navd_side_t) || meta.record_version != AIDNAV_RECORD_VERSION ||
        meta.records != count) {
        snprintf(msg, sizeof msg, "%s: byte 64: metadata inconsistent (side records %u B, record "
                 "version %u, %" PRIu64 " records; header %" PRIu64 ", this build %zu B, %u)", src,
                 meta.side_size, meta.record_version, meta.records, count, sizeof(navd_side_t),
                 AIDNAV_RECORD_VERSION);
        return fail(r, NULL, 0, msg);
    }
    if (count == 0) {
        snprintf(msg, sizeof msg, "%s: no records (the navigator was never initialised)", src);
        return fail(r, NULL, 0, msg);
    }
    snprintf(r->side_path, sizeof r->side_path, "%s/%s", dir, NAVD_SIDE_NAME);
    snprintf(r->side_name, sizeof r->side_name, "%s", r->side_path);
    r->side = fopen(r->side_path, "rb");
    struct stat sst;
    /* one side record per epoch (the records less their inflation records,
     * docs/MODEL.md §5a): at most one per record; a short one is found when
     * the delivery reads past its end */
    if (!r->side || fstat(fileno(r->side), &sst) != 0 ||
        (uint64_t)sst.st_size < sizeof(navd_side_t)) {
        snprintf(msg, sizeof msg, "%s: %s (%" PRIu64 " records, no side record)",
                 r->side_path, r->side ? "truncated" : strerror(errno), count);
        r->side_path[0] = 0;       /* never remove DIR's files */
        return fail(r, NULL, 0, msg);
    }
    static char sidebuf[1 << 20];
    setvbuf(r->side, sidebuf, _IOFBF, sizeof sidebuf);

    /* a private copy of the store: the RTS pass rewrites it in place */
    snprintf(r->store_path, sizeof r->store_path, "%s.store.tmp", r->out);
    if (rec_copy(src, r->store_path, msg, sizeof msg) != 0) {
        unlink(r->store_path);
        r->store_path[0] = 0;
        r->side_path[0] = 0;
        return fail(r, NULL, 0, msg);
    }
    if (aidnav_file_open(&r->fs, r->store_path, &want) != 0) {
        snprintf(msg, sizeof msg, "%s", aidnav_file_error(&r->fs));
        r->side_path[0] = 0;
        return fail(r, NULL, 0, msg);
    }
    lkf_storage_t store = aidnav_file_storage(&r->fs);

    /* the navigator of the records: the core's aidnav_resume (origin,
     * t_init, count), then its own RTS pass and delivery (aidnav_smooth) */
    if (aidnav_resume(&r->nav, &r->cfg.nav, &store, count, meta.t_init, meta.origin_lat,
                      meta.origin_lon) != AIDNAV_OK) {
        snprintf(msg, sizeof msg, "%s: byte 88: origin %.9f, %.9f deg refused by the navigator",
                 src, meta.origin_lat / DEG, meta.origin_lon / DEG);
        r->side_path[0] = 0;
        return fail(r, NULL, 0, msg);
    }
    r->nrec = count;
    r->progress = !quiet && isatty(2);

    snprintf(r->out_tmp, sizeof r->out_tmp, "%s.partial", r->out);
    r->log = out_log_create(r->out_tmp);
    if (!r->log) {
        snprintf(msg, sizeof msg, "%s: cannot create: %s", r->out_tmp, strerror(errno));
        r->out_tmp[0] = 0;
        r->side_path[0] = 0;
        return fail(r, NULL, 0, msg);
    }
    r->side_path[0] = 0;           /* from here on r->side is DIR's: never unlink it */
    if (smooth_export_open(&r->x, &r->cfg) != 0) return fail(r, NULL, 0, r->x.err);
    aidnav_to_latlon(&r->nav, 0.0, 0.0, &r->origin_lat, &r->origin_lon);
    r->grid_us = r->cfg.rate_hz > 0.0 ? (int64_t)llround(1e6 / r->cfg.rate_hz) : 0;
    r->t_start = now_s();
    double t1 = now_s();
    aidnav_status_t smst = smooth_deliver(r);
    if (smst == AIDNAV_E_CALLBACK) return fail(r, NULL, 0, r->xc.err[0] ? r->xc.err : r->err);
    if (smst != AIDNAV_OK) {
        snprintf(msg, sizeof msg, "smoothing the records of %s failed (%s: %s)", dir,
                 aidnav_status_str(smst), aidnav_file_error(&r->fs));
        return fail(r, NULL, 0, msg);
    }
    if (r->seg_held) held_run_end(r, meta.t_last);
    if (r->depth_known == 0) {
        snprintf(msg, sizeof msg, "%s: no DEPTH sample reached the navigator: the depth of all %"
                 PRIu64 " epochs is unknown, nothing written", dir, r->depth_held);
        return fail(r, NULL, 0, msg);
    }
    double t_rts = now_s() - t1;
    int64_t t = r->have_prev ? r->prev.utime : meta.t_init;   /* the last epoch */
    if (r->progress) fprintf(stderr, "\r%70s\r", "");
    aidnav_file_close(&r->fs);
    unlink(r->store_path);
    fclose(r->side);
    r->side = NULL;
    if (close_outputs(r) != 0) return fail(r, NULL, 0, r->err);
    /* --picks: bad lines and picks outside are faults (exit 3), even with --quiet */
    char xl[2][200];
    const int nx = smooth_xcov_faults(&r->xc, xl, 2);
    if (r->summary_json && write_records_json(r, dir, &meta, count, t, xl, nx, nx ? 3 : 0) != 0) {
        snprintf(msg, sizeof msg, "%s: cannot write the summary: %s", r->summary_json,
                 strerror(errno));
        return fail(r, NULL, 0, msg);
    }
    if (commit_outputs(r) != 0) return fail(r, NULL, 0, r->err);
    if (!quiet) {
        char a[40], b[40];
        fprintf(stderr, "aidnav-smooth: records of %s (%s, %" PRIu64 " epochs, %s to %s): "
                "backward pass %.2f s, total %.2f s\n  wrote %s (%" PRIu64 " NAV_DEADRECKON, %"
                PRIu64 " NAV_FILTERED, %" PRIu64 " NAV_SMOOTHED)\n", dir,
                meta.state == NAVD_META_STOPPED ? "navd stopped cleanly"
                                                : "navd was running: records up to its last checkpoint",
                count, fmt_utc(meta.t_init, a, sizeof a), fmt_utc(t, b, sizeof b), t_rts,
                now_s() - t0, r->out, r->written[0], r->written[1], r->written[2]);
        if (r->depth_held)
            fprintf(stderr, "  depth: %" PRIu64 " epochs before the first DEPTH sample held out of "
                    "every output (the longest wait %.1f s)\n", r->depth_held, r->depth_held_max_s);
        smooth_xcov_summary(&r->xc, stderr);
    }
    if (nx) {
        fprintf(stderr, "aidnav-smooth: written, with faults in the input (exit 3):");
        for (int i = 0; i < nx; i++) fprintf(stderr, "%s %s", i ? ";" : "", xl[i]);
        fprintf(stderr, "\n");
        return 3;
    }
    return 0;
}

/* ==== the forward pass, segment by segment (issue 10) =====================
 *
 * A sample more than max_gap after the previous one ends a segment
 * (AIDNAV_E_GAP): the segment is finished and smoothed, its epochs written,
 * and a new navigator starts with that sample.  The outputs carry the
 * segment in nav_t.flags bits 16-23. */

static double wgs84_rm(double lat, double *rn)
{
    const double a = 6378137.0, f = 1.0 / 298.257223563, e2 = f * (2.0 - f);
    const double s = sin(lat), w = 1.0 - e2 * s * s;
    *rn = a / sqrt(w);
    return a * (1.0 - e2) / (w * sqrt(w));
}

/* Open the storage and side file of a new segment and its navigator. */
static int segment_open(run_t *r, smooth_merge_t *m)
{
    aidnav_file_header_t hdr;
    char msg[1400];
    memset(&hdr, 0, sizeof hdr);
    hdr.record_size = AIDNAV_RECORD_SIZE;
    hdr.n = NAV7_N;
    hdr.user_bytes = AIDNAV_USER_BYTES;
    hdr.config_hash = smooth_config_hash(&r->cfg);
    snprintf(r->store_path, sizeof r->store_path, "%s.store.tmp", r->out);
    snprintf(r->side_path, sizeof r->side_path, "%s.side.tmp", r->out);
    snprintf(r->side_name, sizeof r->side_name, "%s", r->side_path);
    if (r->threads > 1 && !W.started && smooth_wr_start(&W, r->threads, msg, sizeof msg) != 0)
        return fail(r, m, r->keep, msg);
    if (aidnav_file_create(&r->fs, r->store_path, &hdr) != 0) {
        snprintf(msg, sizeof msg, "%s", aidnav_file_error(&r->fs));
        r->store_path[0] = 0;
        return fail(r, m, r->keep, msg);
    }
    if (W.started) {               /* the block flushes to the writer thread */
        smooth_wr_open(&W, WR_STORE, fileno(r->fs.f), 0);
        const aidnav_file_io_t io = smooth_wr_store_io(&W, WR_STORE);
        aidnav_file_set_io(&r->fs, &io);
    }
    if (r->side) {
        /* (the side file of a segment only detected or never initialised:
         * its writes complete before it is closed) */
        if (W.started) smooth_wr_barrier(&W, WR_SIDE, 0, UINT64_MAX);
        fclose(r->side);
    }
    r->side = fopen(r->side_path, "w+b");
    if (!r->side) {
        snprintf(msg, sizeof msg, "%s: cannot create: %s", r->side_path, strerror(errno));
        r->side_path[0] = 0;
        return fail(r, m, r->keep, msg);
    }
    static char sidebuf[1 << 20];
    setvbuf(r->side, sidebuf, _IOFBF, sizeof sidebuf);
    if (W.started) smooth_wr_open(&W, WR_SIDE, fileno(r->side), 0);
    lkf_storage_t store = aidnav_file_storage(&r->fs);
    if (aidnav_init(&r->nav, &r->cfg.nav, &store) != AIDNAV_OK)
        return fail(r, m, r->keep, "configuration refused by the navigator");
    memset(&r->fr, 0, sizeof r->fr);
    return 0;
}

/* A fix result of the forward pass: the run of rejections, recoveries and
 * whether the fixes after a recovery agree with it (a persistent step). */
static void watch_fix(run_t *r, int64_t t, const aidnav_fix_result_t *res)
{
    smooth_fixrun_t *fr = &r->fr;
    if (res->used_for_init) return;
    if (!res->accepted) {
        if (fr->n == 0) {
            fr->t0 = t;
            fr->sn = fr->se = 0.0;
        }
        if (fr->n < 32) {
            fr->nu[fr->n][0] = res->innovation[0];
            fr->nu[fr->n][1] = res->innovation[1];
            fr->sn += res->innovation[0];
            fr->se += res->innovation[1];
            fr->n++;
        }
        return;
    }
    if (!res->recovery) {
        fr->n = 0;
        if (r->nrecov > 0 && r->recov_total == (uint64_t)r->nrecov) r->recov[r->nrecov - 1].after++;
        return;
    }
    r->recov_total++;
    if (r->nrecov < SMOOTH_MAX_EVENTS) {
        smooth_recovery_t *rc = &r->recov[r->nrecov++];
        const int n = fr->n < 32 ? fr->n + 1 : 32;
        double sn = fr->sn, se = fr->se, spread = 0.0;
        if (fr->n < 32) {
            fr->nu[fr->n][0] = res->innovation[0];
            fr->nu[fr->n][1] = res->innovation[1];
            sn += res->innovation[0];
            se += res->innovation[1];
        }
        memset(rc, 0, sizeof *rc);
        rc->t_first_rejected = fr->n ? fr->t0 : t;
        rc->t = t;
        rc->nrejected = fr->n;
        rc->dn = sn / n;
        rc->de = se / n;
        for (int i = 0; i < n; i++)
            spread = fmax(spread, hypot(fr->nu[i][0] - rc->dn, fr->nu[i][1] - rc->de));
        rc->spread = spread;
    }
    fr->n = 0;
}

/* A recovery is a fix step when the rejected run and the recovering fix
 * agree on one offset (spread within 3 m or 20 % of it) and the fixes after
 * it follow the new track (3 accepted before any other recovery). */
static int recovery_is_step(const smooth_recovery_t *rc)
{
    return rc->nrejected >= 1 && rc->spread <= fmax(3.0, 0.2 * hypot(rc->dn, rc->de)) &&
           rc->after >= 3;
}

/* --fix-step split: the fix less the offsets of the steps before it. */
static void correct_fix(run_t *r, aidnav_fix_in_t *f)
{
    double dn = 0.0, de = 0.0, rn;
    for (int i = 0; i < r->nsteps_split; i++)
        if (f->utime >= r->split[i].t_first_rejected) {
            dn += r->split[i].dn;
            de += r->split[i].de;
        }
    if (dn == 0.0 && de == 0.0) return;
    const double rm = wgs84_rm(f->latitude, &rn);
    f->latitude -= dn / rm;
    f->longitude -= de / (rn * cos(f->latitude));
    r->fixes_corrected++;
}

static void note_gap(run_t *r, int64_t t0, int64_t t1)
{
    r->gaps_total++;
    if (r->ngaps < SMOOTH_MAX_EVENTS) {
        r->gap[r->ngaps].t0 = t0;
        r->gap[r->ngaps].t1 = t1;
        r->ngaps++;
    }
}

/* One side record to the side file: batched to the writer thread, or
 * fwrite (--threads 1).  0, or -1 (side_error says why). */
static int side_put(run_t *r, const side_rec_t *sd)
{
    if (W.started) return smooth_wr_append(&W, WR_SIDE, sd, sizeof *sd);
    return fwrite(sd, sizeof *sd, 1, r->side) == 1 ? 0 : -1;
}

/* "SIDE: write error: reason" after a failed side_put (errno) or barrier. */
static void side_error(const run_t *r, char *msg, size_t n)
{
    int e = errno, we;
    uint64_t off;
    if (W.started && smooth_wr_error(&W, WR_SIDE, &off, &we)) e = we;
    snprintf(msg, n, "%s: write error: %s", r->side_path, e ? strerror(e) : "short write");
}

/*
 * The forward pass of one segment: 0 at the end of the input, 1 when a gap
 * longer than max_gap ended the segment (*carry holds the sample after it),
 * -1 after a failure (reported).
 */
static int forward(run_t *r, smooth_merge_t *m, smooth_sample_t *carry, int *have_carry,
                   int64_t *t_prev_sample)
{
    smooth_sample_t s;
    double rate_held[3] = {0, 0, 0};
    side_rec_t pending;
    int have_pending = 0;
    uint64_t steps = 0;
    double t0 = now_s(), t_last_prog = t0;
    const int64_t gap_min_us = (int64_t)(r->cfg.nav.gap_min * 1e6);
    int rr, ended = 0;
    aidnav_status_t st;
    for (;;) {
        if (*have_carry) {
            s = *carry;
            *have_carry = 0;
        } else {
            if ((rr = smooth_feed_next(&F, &s)) != 1) break;
            r->samples++;
        }
        aidnav_fix_result_t res;
        switch (s.kind) {
        case SK_ATTITUDE: st = aidnav_attitude(&r->nav, &s.u.att); break;
        case SK_DEPTH: st = aidnav_depth(&r->nav, &s.u.depth); break;
        case SK_DVL: st = aidnav_dvl(&r->nav, &s.u.dvl); break;
        case SK_HEADING: st = aidnav_heading(&r->nav, &s.u.heading); break;
        default:
            if (r->nsteps_split) correct_fix(r, &s.u.fix);
            st = aidnav_fix(&r->nav, &s.u.fix, &res);
            r->first_fix_seen = 1;
            break;
        }
        if (st == AIDNAV_E_GAP) {
            note_gap(r, *t_prev_sample, s.utime);
            *carry = s;
            *have_carry = 1;
            ended = 1;
            rr = 1;
            break;
        }
        if (st == AIDNAV_E_NOT_INIT) {
            r->before_init++;
            continue;
        }
        if (st != AIDNAV_OK) {
            r->refused[s.kind]++;
            if (st == AIDNAV_E_STORAGE) {
                char msg[1400];
                snprintf(msg, sizeof msg, "storage: %s", aidnav_file_error(&r->fs));
                return fail(r, m, r->keep, msg), -1;
            }
            if (r->reported_refused < 5 && !r->quiet) {
                fprintf(stderr, "%s: byte %" PRIu64 ": %s sample at utime %" PRId64
                        " refused by the navigator: %s%s\n", m->path[s.log], s.offset,
                        smooth_kind_channel[s.kind], s.utime, aidnav_status_str(st),
                        r->reported_refused == 4 ? " (further ones only counted)" : "");
                r->reported_refused++;
            }
            continue;
        }
        if (*t_prev_sample != INT64_MIN && r->nav.initialised &&
            s.utime - *t_prev_sample > gap_min_us)
            note_gap(r, *t_prev_sample, s.utime);
        *t_prev_sample = s.utime;
        if (!r->have_span[s.kind]) {
            r->have_span[s.kind] = 1;
            r->span_first[s.kind] = s.utime;
        }
        r->span_last[s.kind] = s.utime;
        if (s.kind == SK_FIX && r->nav.initialised) watch_fix(r, s.utime, &res);
        if (s.kind == SK_ATTITUDE)
            for (int i = 0; i < 3; i++) rate_held[i] = s.u.att.rate[i];
        uint64_t now = aidnav_epoch_count(&r->nav);
        if (now > steps) {
            if (have_pending && side_put(r, &pending) != 0) {
                char msg[1400];
                side_error(r, msg, sizeof msg);
                return fail(r, m, r->keep, msg), -1;
            }
            snapshot(&r->nav, rate_held, &pending);
            have_pending = 1;
            steps = now;
        } else if (have_pending && s.utime == pending.utime) {
            snapshot(&r->nav, rate_held, &pending);   /* a sample sharing the step */
        }
        if (r->progress && (r->samples & 0xffff) == 0) {
            double t = now_s();
            if (t - t_last_prog > 0.25) {
                t_last_prog = t;
                fprintf(stderr, "\raidnav-smooth: input %5.1f %%, %" PRIu64 " epochs, %.0f k epochs/s   ",
                        100.0 * smooth_feed_progress(&F), steps,
                        (double)steps / (t - t0) * 1e-3);
            }
        }
    }
    if (!ended && rr < 0) return fail(r, m, r->keep, m->err), -1;
    if (have_pending && side_put(r, &pending) != 0) {
        char msg[1400];
        side_error(r, msg, sizeof msg);
        return fail(r, m, r->keep, msg), -1;
    }
    r->t_fwd += now_s() - t0;
    if (r->progress) fprintf(stderr, "\r%70s\r", "");
    return ended;
}

/* The output log and exports, opened with the first segment to smooth. */
static int outputs_open(run_t *r, smooth_merge_t *m)
{
    if (r->outputs_open) return 0;
    snprintf(r->out_tmp, sizeof r->out_tmp, "%s.partial", r->out);
    r->log = out_log_create(r->out_tmp);
    if (!r->log) {
        char msg[1400];
        snprintf(msg, sizeof msg, "%s: cannot create: %s", r->out_tmp, strerror(errno));
        r->out_tmp[0] = 0;
        return fail(r, m, r->keep, msg);
    }
    if (smooth_export_open(&r->x, &r->cfg) != 0) return fail(r, m, r->keep, r->x.err);
    r->outputs_open = 1;
    return 0;
}

/* Finish the segment's forward pass, smooth it and write its epochs. */
static int segment_close(run_t *r, smooth_merge_t *m, int detect_only, int64_t gap_after_us)
{
    aidnav_status_t st;
    char msg[1400];
    const aidnav_counters_t *cn = aidnav_counters(&r->nav);
    if ((st = aidnav_finish(&r->nav)) != AIDNAV_OK) {
        snprintf(msg, sizeof msg, "finishing the forward pass: %s (%s)", aidnav_status_str(st),
                 aidnav_file_error(&r->fs));
        return fail(r, m, r->keep, msg);
    }
    r->fixes_used += cn->fixes_used;
    r->fixes_rejected += cn->fixes_rejected;
    r->recoveries += cn->gate_recoveries;
    r->nolock_time += cn->nolock_time;
    if (r->nseg == 0) r->t_first = r->nav.t_init;
    smooth_segment_t *sg = r->nseg < SMOOTH_MAX_EVENTS ? &r->seg[r->nseg] : NULL;
    r->nseg++;
    if (sg) {
        memset(sg, 0, sizeof *sg);
        sg->t_first = r->nav.t_init;
        sg->t_last = r->nav.t_step;
        sg->epochs = aidnav_epoch_count(&r->nav);
        sg->gap_after_us = gap_after_us;
    }
    r->t_last = r->nav.t_step;
    if (detect_only) {
        aidnav_file_close(&r->fs);
        return 0;
    }
    r->nrec = aidnav_epoch_count(&r->nav);
    /* the side records on the file before they are read (on_smoothed_build) */
    errno = 0;
    if ((W.started && smooth_wr_barrier(&W, WR_SIDE, 0, UINT64_MAX) != 0) ||
        fflush(r->side) != 0 || fseek(r->side, 0, SEEK_SET) != 0) {
        side_error(r, msg, sizeof msg);
        return fail(r, m, r->keep, msg);
    }
    if (outputs_open(r, m) != 0) return 1;
    aidnav_to_latlon(&r->nav, 0.0, 0.0, &r->origin_lat, &r->origin_lon);
    r->have_prev = 0;              /* the rate grid and depth rate restart */
    r->seg_held = 0;
    r->k = 0;
    r->recov_cursor = 0;
    double t1 = now_s();
    r->t_start = t1;
    st = smooth_deliver(r);
    if (st != AIDNAV_OK) {
        if (st == AIDNAV_E_CALLBACK) snprintf(msg, sizeof msg, "%s", r->xc.err[0] ? r->xc.err : r->err);
        else snprintf(msg, sizeof msg, "smoothing: %s (%s)", aidnav_status_str(st),
                      aidnav_file_error(&r->fs));
        return fail(r, m, r->keep, msg);
    }
    if (r->k != r->nrec) return fail(r, m, r->keep, "smoothing delivered fewer epochs than steps");
    if (r->seg_held) held_run_end(r, r->nav.t_step);   /* no DEPTH in the whole segment */
    r->t_smooth += now_s() - t1;
    if (r->progress) fprintf(stderr, "\r%70s\r", "");
    aidnav_file_set_state(&r->fs, 2);
    if (aidnav_file_close(&r->fs) != 0) {
        snprintf(msg, sizeof msg, "%s", aidnav_file_error(&r->fs));
        return fail(r, m, r->keep, msg);
    }
    return 0;
}

/* Reset what a pass counts (before the second pass of --fix-step split). */
static void pass_reset(run_t *r)
{
    r->nseg = r->ngaps = r->nrecov = 0;
    r->gaps_total = r->recov_total = r->fixes_corrected = 0;
    r->samples = r->before_init = r->lost_segment_samples = 0;
    r->fixes_used = r->fixes_rejected = r->recoveries = 0;
    r->nolock_time = r->t_fwd = r->t_smooth = 0.0;
    memset(r->refused, 0, sizeof r->refused);
    memset(r->have_span, 0, sizeof r->have_span);
    r->first_fix_seen = r->reported_refused = 0;
    r->depth_held = r->seg_held = r->depth_known = 0;
    r->depth_held_max_s = 0.0;
    r->depth_held_segments = 0;
}

/* One pass over the input: every segment forward, smoothed and written
 * (detect_only: forward only, to find the fix steps). */
static int run_pass(run_t *r, smooth_merge_t *m, int detect_only)
{
    smooth_sample_t carry;
    int have_carry = 0, rr;
    int64_t t_prev_sample = INT64_MIN;
    if (smooth_merge_open(m, r->nlogs, r->logs, r->offset_us, r->cfg.reorder_window) != 0)
        return fail(r, m, 0, m->err);
    if (detect_only) m->quiet_errors = 1;
    {
        char msg[200];
        if (smooth_feed_start(&F, m, r->threads, msg, sizeof msg) != 0) return fail(r, m, 0, msg);
    }
    do {
        if (segment_open(r, m) != 0) return 1;
        uint64_t samples_before = r->samples;
        if ((rr = forward(r, m, &carry, &have_carry, &t_prev_sample)) < 0) return 1;
        if (r->nseg == 0 && (!r->nav.initialised || smooth_feed_used(&F, SK_DVL) == 0)) {
            char msg[1400];
            const char *what = NULL;
            /* (the merge is the reader thread's until the end of the input;
             * before it, a sample was read, so an event was) */
            uint64_t read_events = rr == 1;
            if (rr != 1)
                for (int i = 0; i < m->nlogs; i++) read_events += m->log[i]->events;
            if (read_events == 0)
                what = "contains no readable LCM event";
            else if (smooth_feed_used(&F, SK_FIX) == 0 && !r->first_fix_seen)
                what = "has no POSITION_FIX message (aidnav.position_fix_t): the navigator starts at the first fix";
            else if (smooth_feed_used(&F, SK_DVL) == 0)
                what = "has no DVL message (aidnav.dvl_t): nothing to dead-reckon with";
            else if (rr == 0)
                what = "never initialised the navigator: no POSITION_FIX after both a HEADING and an ATTITUDE message";
            if (what) {
                if (r->nlogs == 1) snprintf(msg, sizeof msg, "%s: %s", r->logs[0], what);
                else snprintf(msg, sizeof msg, "the input (%d logs, first %s) %s", r->nlogs,
                              r->logs[0], what);
                return fail(r, m, r->keep, msg);
            }
        }
        if (!r->nav.initialised) {
            /* a segment after a gap that never initialised: its samples lost */
            r->lost_segment_samples += r->samples - samples_before;
            aidnav_file_close(&r->fs);
            continue;
        }
        if (segment_close(r, m, detect_only,
                          rr ? carry.utime - t_prev_sample : 0) != 0) return 1;
    } while (rr == 1);
    smooth_wr_stop(&W);            /* (every file of the pass closed: nothing queued) */
    if (detect_only) smooth_merge_close(m);
    return 0;
}

/* ==== the end of the run: outputs into place, summary, exit status ======= */

/* Exit statuses (usage text): 0 clean; 3 written, but the input had faults
 * the summary lists (data dropped or refused, gaps crossed, recoveries,
 * fix steps, segments); 4 written, but not to be trusted (more than
 * max_discard of a stream discarded, or the streams do not overlap). */
enum { EXIT_FAULTS = 3, EXIT_UNTRUSTED = 4 };

typedef struct {
    uint64_t used[SK_N], discarded[SK_N];
    uint64_t events, late, ooo, wrong, badlen, nref, implausible;
    int nfaults, untrusted;
    char faults[16][200];
} verdict_t;

static void add_fault(verdict_t *v, int untrusted, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
#include <stdarg.h>
static void add_fault(verdict_t *v, int untrusted, const char *fmt, ...)
{
    va_list ap;
    if (untrusted) v->untrusted = 1;
    if (v->nfaults >= 16) return;
    va_start(ap, fmt);
    vsnprintf(v->faults[v->nfaults++], sizeof v->faults[0], fmt, ap);
    va_end(ap);
}

static void judge(const run_t *r, const smooth_merge_t *m, verdict_t *v)
{
    char a[40], b[40];
    memset(v, 0, sizeof *v);
    for (int i = 0; i < m->nlogs; i++) v->events += m->log[i]->events;
    for (int k = 0; k < SK_N; k++) {
        v->late += m->late[k];
        v->ooo += m->out_of_order[k];
        v->wrong += m->wrong_type[k];
        v->badlen += m->bad_length[k];
        v->nref += r->refused[k];
        v->discarded[k] = m->late[k] + m->wrong_type[k] + m->bad_length[k] + r->refused[k] +
                          m->implausible[k];
        v->used[k] = m->used[k] - r->refused[k];
    }
    if (m->corrupt_spans)
        add_fault(v, 0, "%" PRIu64 " corrupt span%s skipped (%" PRIu64 " bytes)", m->corrupt_spans,
                  m->corrupt_spans == 1 ? "" : "s", m->corrupt_bytes);
    if (v->late) add_fault(v, 0, "%" PRIu64 " samples later than the reorder window dropped", v->late);
    if (v->wrong + v->badlen)
        add_fault(v, 0, "%" PRIu64 " events of another type or a corrupt length refused",
                  v->wrong + v->badlen);
    uint64_t nimp = 0;
    for (int k = 0; k < SK_N; k++) nimp += m->implausible[k];
    if (nimp) add_fault(v, 0, "%" PRIu64 " samples with an implausible time stamp refused", nimp);
    if (v->nref) add_fault(v, 0, "%" PRIu64 " samples refused by the navigator", v->nref);
    if (m->heap_full) add_fault(v, 0, "%" PRIu64 " samples forced out of order by a full reorder buffer",
                                m->heap_full);
    if (r->gaps_total)
        add_fault(v, 0, "%" PRIu64 " data gap%s crossed (no sample for more than %.0f s)",
                  r->gaps_total, r->gaps_total == 1 ? "" : "s", r->cfg.nav.gap_min);
    if (r->recoveries) {
        int nstep = 0;
        for (int i = 0; i < r->nrecov; i++) nstep += recovery_is_step(&r->recov[i]);
        add_fault(v, 0, "%" PRIu64 " gate recover%s (%d judged fix step%s)", r->recoveries,
                  r->recoveries == 1 ? "y" : "ies", nstep, nstep == 1 ? "" : "s");
    }
    if (r->nseg > 1) add_fault(v, 0, "%d segments (gaps longer than max_gap %.0f s)", r->nseg,
                               r->cfg.nav.max_gap);
    if (r->lost_segment_samples)
        add_fault(v, 1, "%" PRIu64 " samples after a gap never reached an initialised navigator",
                  r->lost_segment_samples);
    /* a depth sensor that starts later than gap_min after the navigator is
     * a data gap of its own; a first sample a few epochs late is not */
    if (r->depth_held && r->depth_held_max_s > r->cfg.nav.gap_min)
        add_fault(v, 0, "%" PRIu64 " epochs before the first DEPTH sample held out of every output "
                  "(depth unknown for %.1f s from %s)", r->depth_held, r->depth_held_max_s,
                  fmt_utc(r->depth_held_first, a, sizeof a));
    if (r->fixes_corrected)
        add_fault(v, 0, "%" PRIu64 " fixes corrected by the fix steps of --fix-step split",
                  r->fixes_corrected);
    {
        char xl[2][200];
        const int nx = smooth_xcov_faults(&r->xc, xl, 2);
        for (int i = 0; i < nx; i++) add_fault(v, 0, "%s", xl[i]);
    }
    for (int k = 0; k < SK_N; k++) {
        const uint64_t all = v->used[k] + v->discarded[k];
        if (all && (double)v->discarded[k] > r->cfg.max_discard * (double)all)
            add_fault(v, 1, "%s: %.1f %% of the samples discarded (more than max_discard %.1f %%)",
                      smooth_kind_channel[k], 100.0 * (double)v->discarded[k] / (double)all,
                      100.0 * r->cfg.max_discard);
    }
    /* overlap: the span the dead-reckoning sensors and the fixes share */
    {
        const int need[4] = {SK_ATTITUDE, SK_HEADING, SK_DVL, SK_FIX};
        int64_t lo = INT64_MIN, hi = INT64_MAX, ulo = INT64_MAX, uhi = INT64_MIN;
        int all = 1;
        for (int i = 0; i < 4; i++) {
            const int k = need[i];
            if (!r->have_span[k]) { all = 0; continue; }
            if (r->span_first[k] > lo) lo = r->span_first[k];
            if (r->span_last[k] < hi) hi = r->span_last[k];
            if (r->span_first[k] < ulo) ulo = r->span_first[k];
            if (r->span_last[k] > uhi) uhi = r->span_last[k];
        }
        if (all && uhi > ulo && (hi <= lo || (double)(hi - lo) < 0.5 * (double)(uhi - ulo)))
            add_fault(v, 1, "the streams overlap in time over %.0f s of %.0f s (%s to %s): a time "
                      "offset or a wrong clock?", hi > lo ? (double)(hi - lo) * 1e-6 : 0.0,
                      (double)(uhi - ulo) * 1e-6, fmt_utc(ulo, a, sizeof a), fmt_utc(uhi, b, sizeof b));
    }
}

static int write_summary_json(run_t *r, const smooth_merge_t *m, const verdict_t *v,
                              int status)
{
    FILE *f = json_begin(r, status, v->faults, v->nfaults, "logs");
    if (!f) return -1;
    fprintf(f, "  \"events\": %" PRIu64 ",\n  \"samples\": {", v->events);
    for (int k = 0; k < SK_N; k++)
        fprintf(f, "%s\"%s\": {\"used\": %" PRIu64 ", \"discarded\": %" PRIu64 ", \"late\": %"
                PRIu64 ", \"refused\": %" PRIu64 "}", k ? ", " : "", smooth_kind_channel[k],
                v->used[k], v->discarded[k], m->late[k], r->refused[k]);
    fprintf(f, "},\n  \"corrupt_spans\": %" PRIu64 ", \"corrupt_bytes\": %" PRIu64 ",\n",
            m->corrupt_spans, m->corrupt_bytes);
    fprintf(f, "  \"fixes_used\": %" PRIu64 ", \"fixes_rejected\": %" PRIu64
            ", \"gate_recoveries\": %" PRIu64 ", \"fixes_corrected\": %" PRIu64 ",\n",
            r->fixes_used, r->fixes_rejected, r->recoveries, r->fixes_corrected);
    fprintf(f, "  \"depth_held_epochs\": %" PRIu64 ", \"depth_held_longest_s\": %.6f,\n",
            r->depth_held, r->depth_held_max_s);
    json_written_xcov(f, r);
    fprintf(f, "  \"nolock_time_s\": %.3f,\n  \"segments\": [", r->nolock_time);
    for (int i = 0; i < r->nseg && i < SMOOTH_MAX_EVENTS; i++)
        fprintf(f, "%s{\"first_utime\": %" PRId64 ", \"last_utime\": %" PRId64 ", \"epochs\": %"
                PRIu64 ", \"gap_after_s\": %.6f}", i ? ", " : "", r->seg[i].t_first,
                r->seg[i].t_last, r->seg[i].epochs, (double)r->seg[i].gap_after_us * 1e-6);
    fprintf(f, "],\n  \"gaps_total\": %" PRIu64 ",\n  \"gaps\": [", r->gaps_total);
    for (int i = 0; i < r->ngaps; i++)
        fprintf(f, "%s{\"from_utime\": %" PRId64 ", \"to_utime\": %" PRId64 ", \"duration_s\": %.6f}",
                i ? ", " : "", r->gap[i].t0, r->gap[i].t1, (double)(r->gap[i].t1 - r->gap[i].t0) * 1e-6);
    fprintf(f, "],\n  \"recoveries\": [");
    for (int i = 0; i < r->nrecov; i++) {
        const smooth_recovery_t *rc = &r->recov[i];
        fprintf(f, "%s{\"utime\": %" PRId64 ", \"first_rejected_utime\": %" PRId64
                ", \"north_m\": %.3f, \"east_m\": %.3f, \"spread_m\": %.3f, \"rejected\": %d, "
                "\"accepted_after\": %d, \"fix_step\": %s}", i ? ", " : "", rc->t,
                rc->t_first_rejected, rc->dn, rc->de, rc->spread, rc->nrejected, rc->after,
                recovery_is_step(rc) ? "true" : "false");
    }
    fprintf(f, "],\n  \"fix_steps_split\": [");
    for (int i = 0; i < r->nsteps_split; i++)
        fprintf(f, "%s{\"from_utime\": %" PRId64 ", \"north_m\": %.3f, \"east_m\": %.3f}",
                i ? ", " : "", r->split[i].t_first_rejected, r->split[i].dn, r->split[i].de);
    fprintf(f, "]\n}\n");
    if (fclose(f) != 0) return -1;
    return 0;
}

static int finish_run(run_t *r, smooth_merge_t *m)
{
    verdict_t v;
    char msg[1400];
    if (r->depth_known == 0 && r->depth_held) {
        snprintf(msg, sizeof msg, "no DEPTH sample reached the navigator (aidnav.depth_t): the depth "
                 "of all %" PRIu64 " epochs is unknown, nothing written", r->depth_held);
        return fail(r, m, r->keep, msg);
    }
    if (r->grid_us > 0 && r->written[2] == 0) {
        snprintf(msg, sizeof msg, "--rate %g Hz: no point of its %.0f s grid falls within the "
                 "mission (%.1f s): nothing smoothed to write", r->cfg.rate_hz,
                 (double)r->grid_us * 1e-6, (double)(r->t_last - r->t_first) * 1e-6);
        return fail(r, m, r->keep, msg);
    }
    if (close_outputs(r) != 0) return fail(r, m, r->keep, r->err);
    judge(r, m, &v);
    const int status = v.untrusted ? EXIT_UNTRUSTED : v.nfaults ? EXIT_FAULTS : 0;
    if (r->summary_json && write_summary_json(r, m, &v, status) != 0) {
        snprintf(msg, sizeof msg, "%s: cannot write the summary: %s", r->summary_json,
                 strerror(errno));
        return fail(r, m, r->keep, msg);
    }
    /* everything is written: only now does anything take its final name */
    if (commit_outputs(r) != 0) return fail(r, m, r->keep, r->err);
    cleanup_temp(r, r->keep);

    if (!r->quiet) {
        char a[40], b[40];
        double span = (double)(r->t_last - r->t_first) * 1e-6;
        uint64_t epochs = 0;
        for (int i = 0; i < r->nseg && i < SMOOTH_MAX_EVENTS; i++) epochs += r->seg[i].epochs;
        fprintf(stderr, "aidnav-smooth: %d log%s, %.1f MB, %" PRIu64 " events; forward %.2f s "
                "(%.2f M input messages/s), smoothing %.2f s\n", r->nlogs, r->nlogs > 1 ? "s" : "",
                (double)m->total_bytes / 1e6, v.events, r->t_fwd,
                r->t_fwd > 0 ? (double)v.events / r->t_fwd * 1e-6 : 0.0, r->t_smooth);
        fprintf(stderr, "  messages per channel:");
        for (int i = 0; i < m->nchan; i++)
            fprintf(stderr, " %s %" PRIu64, m->chan[i].name, m->chan[i].count);
        if (m->chan_other) fprintf(stderr, " (more channels) %" PRIu64, m->chan_other);
        fprintf(stderr, "\n  corrupt: %" PRIu64 " span%s skipped (%" PRIu64 " bytes, %" PRIu64
                " with a corrupt length); %" PRIu64 " with another message type refused\n",
                m->corrupt_spans, m->corrupt_spans == 1 ? "" : "s", m->corrupt_bytes, v.badlen,
                v.wrong);
        fprintf(stderr, "  unknown channels: %" PRIu64 " events (ignored); outputs/truth channels"
                " in the input: %" PRIu64 " (ignored)\n", m->unknown_events, m->ignored_events);
        fprintf(stderr, "  samples: %" PRIu64 " used, %" PRIu64 " before initialisation, %" PRIu64
                " refused by the navigator, %" PRIu64 " out of order within their channel (sorted), %"
                PRIu64 " later than the %.0f s window (dropped)\n",
                r->samples - v.nref - r->before_init - r->lost_segment_samples, r->before_init,
                v.nref, v.ooo, v.late, r->cfg.reorder_window);
        smooth_merge_print_utime(m, stderr);
        fprintf(stderr, "  fixes: %" PRIu64 " used, %" PRIu64 " rejected by the gate, %" PRIu64
                " gate recoveries\n", r->fixes_used, r->fixes_rejected, r->recoveries);
        for (int i = 0; i < r->nrecov; i++) {
            const smooth_recovery_t *rc = &r->recov[i];
            fprintf(stderr, "    recovery at %s: %.1f m north, %.1f m east after %d rejected fixes "
                    "(from %s, spread %.1f m), %d fixes accepted after: %s\n",
                    fmt_utc(rc->t, a, sizeof a), rc->dn, rc->de, rc->nrejected,
                    fmt_utc(rc->t_first_rejected, b, sizeof b), rc->spread, rc->after,
                    recovery_is_step(rc)
                        ? (r->cfg.fix_step_split ? "a fix step (not corrected: found in the second pass)"
                                                 : "a FIX STEP: the track after it follows the fixes; "
                                                   "the track before it is unmoved (--fix-step split "
                                                   "to correct the later fixes instead)")
                        : "not a persistent step");
        }
        if ((uint64_t)r->nrecov < r->recov_total)
            fprintf(stderr, "    (%" PRIu64 " more recoveries not listed)\n",
                    r->recov_total - (uint64_t)r->nrecov);
        for (int i = 0; i < r->nsteps_split; i++)
            fprintf(stderr, "  fix step from %s: %.1f m north, %.1f m east: every later fix "
                    "corrected (a new fix-error regime; %" PRIu64 " fixes corrected in all)\n",
                    fmt_utc(r->split[i].t_first_rejected, a, sizeof a), r->split[i].dn,
                    r->split[i].de, r->fixes_corrected);
        fprintf(stderr, "  time without DVL bottom lock: %.1f s (%.1f %% of the mission)\n",
                r->nolock_time, span > 0 ? 100.0 * r->nolock_time / span : 0.0);
        fprintf(stderr, "  data gaps (no sample for more than %.0f s): %" PRIu64,
                r->cfg.nav.gap_min, r->gaps_total);
        for (int i = 0; i < r->ngaps; i++)
            fprintf(stderr, "%s%s + %.1f s", i ? ", " : ": ", fmt_utc(r->gap[i].t0, a, sizeof a),
                    (double)(r->gap[i].t1 - r->gap[i].t0) * 1e-6);
        fprintf(stderr, "\n");
        if (r->nseg > 1) {
            fprintf(stderr, "  %d segments (a gap longer than max_gap = %.0f s restarts the filter; "
                    "nav_t.flags bits 16-23):", r->nseg, r->cfg.nav.max_gap);
            for (int i = 0; i < r->nseg && i < SMOOTH_MAX_EVENTS; i++)
                fprintf(stderr, " [%d] %s to %s, %" PRIu64 " epochs;", i,
                        fmt_utc(r->seg[i].t_first, a, sizeof a), fmt_utc(r->seg[i].t_last, b, sizeof b),
                        r->seg[i].epochs);
            fprintf(stderr, "\n");
        }
        if (r->depth_held)
            fprintf(stderr, "  depth: %" PRIu64 " epochs before the first DEPTH sample of their "
                    "segment held out of every output (from %s; the longest wait %.1f s, %d "
                    "segment%s)\n", r->depth_held, fmt_utc(r->depth_held_first, a, sizeof a),
                    r->depth_held_max_s, r->depth_held_segments,
                    r->depth_held_segments == 1 ? "" : "s");
        if (r->lost_segment_samples)
            fprintf(stderr, "  %" PRIu64 " samples lost: a segment after a gap never initialised\n",
                    r->lost_segment_samples);
        fprintf(stderr, "  mission: %s to %s (%.1f s), %" PRIu64 " filter epochs\n",
                fmt_utc(r->t_first, a, sizeof a), fmt_utc(r->t_last, b, sizeof b), span, epochs);
        fprintf(stderr, "  wrote %s (%" PRIu64 " NAV_DEADRECKON, %" PRIu64 " NAV_FILTERED, %"
                PRIu64 " NAV_SMOOTHED)", r->out, r->written[0], r->written[1], r->written[2]);
        for (int i = 0; i < SMOOTH_EXPORT_FILES; i++)
            if (r->x.final_[i][0]) fprintf(stderr, ", %s", r->x.final_[i]);
        if (r->summary_json) fprintf(stderr, ", %s", r->summary_json);
        if (r->keep) fprintf(stderr, ", kept %s and %s", r->store_path, r->side_path);
        fprintf(stderr, "\n");
        smooth_xcov_summary(&r->xc, stderr);
    }
    if (status) {                  /* even with --quiet: a faulty result must not look clean */
        fprintf(stderr, "aidnav-smooth: %s (exit %d):", status == EXIT_UNTRUSTED
                ? "NOT TO BE TRUSTED" : "written, with faults in the input", status);
        for (int i = 0; i < v.nfaults; i++) fprintf(stderr, "%s %s", i ? ";" : "", v.faults[i]);
        fprintf(stderr, "\n");
    }
    smooth_merge_close(m);
    return status;
}

static smooth_merge_t M;

/* --picks/--cross-cov: the picks read up front (bad lines on stderr). */
static int open_xcov(run_t *r, const char *picks, const char *out, double sep, double retire)
{
    if (smooth_xcov_open(&r->xc, picks, out, sep, retire, stderr) != 0) {
        fprintf(stderr, "aidnav-smooth: %s\n", r->xc.err);
        return 1;
    }
    return 0;
}

int main(int argc, char **argv)
{
    run_t *r = &R;
    const char *config = NULL, *origin = NULL;
    const char *offs[SMOOTH_MAX_LOGS * 2];
    int noffs = 0, print_config = 0, keep = 0, quiet = 0, fix_step = -1, threads = 0;
    const char *records_dir = NULL;
    double rate = -1.0, window = -1.0;
    const char *picks = NULL, *xcov = NULL;
    double xcov_sep = SMOOTH_XCOV_MIN_SEP_DEFAULT, xcov_retire = SMOOTH_XCOV_RETIRE_DEFAULT;
    enum { O_CONFIG = 256, O_PRINT, O_CSV, O_SBET, O_FNV, O_GEO, O_TOFF, O_ORIGIN, O_RATE,
           O_KEEP, O_QUIET, O_WINDOW, O_RECORDS, O_FIXSTEP, O_SUMMARY, O_PICKS, O_XCOV,
           O_XCOV_SEP, O_XCOV_RETIRE, O_THREADS };
    static const struct option opts[] = {
        {"output", required_argument, 0, 'o'}, {"config", required_argument, 0, O_CONFIG},
        {"print-config", no_argument, 0, O_PRINT}, {"csv", required_argument, 0, O_CSV},
        {"sbet", required_argument, 0, O_SBET}, {"fnv", required_argument, 0, O_FNV},
        {"geojson", required_argument, 0, O_GEO}, {"time-offset", required_argument, 0, O_TOFF},
        {"origin", required_argument, 0, O_ORIGIN}, {"rate", required_argument, 0, O_RATE},
        {"window", required_argument, 0, O_WINDOW}, {"records", required_argument, 0, O_RECORDS},
        {"keep-storage", no_argument, 0, O_KEEP}, {"quiet", no_argument, 0, O_QUIET},
        {"fix-step", required_argument, 0, O_FIXSTEP},
        {"summary-json", required_argument, 0, O_SUMMARY},
        {"picks", required_argument, 0, O_PICKS}, {"cross-cov", required_argument, 0, O_XCOV},
        {"cross-cov-min-separation", required_argument, 0, O_XCOV_SEP},
        {"cross-cov-retire", required_argument, 0, O_XCOV_RETIRE},
        {"threads", required_argument, 0, O_THREADS},
        {"help", no_argument, 0, 'h'}, {0, 0, 0, 0}};
    int c;
    char *end;
    memset(&r->x, 0, sizeof r->x);
    opterr = 0;
    while ((c = getopt_long(argc, argv, ":o:h", opts, NULL)) != -1) {
        switch (c) {
        case 'o': r->out = optarg; break;
        case O_CONFIG: config = optarg; break;
        case O_PRINT: print_config = 1; break;
        case O_CSV: r->x.csv = optarg; break;
        case O_SBET: r->x.sbet = optarg; break;
        case O_FNV: r->x.fnv = optarg; break;
        case O_GEO: r->x.geojson = optarg; break;
        case O_TOFF:
            if (noffs >= SMOOTH_MAX_LOGS * 2) return die_usage("too many --time-offset");
            offs[noffs++] = optarg;
            break;
        case O_ORIGIN: origin = optarg; break;
        case O_RATE:
            rate = strtod(optarg, &end);
            if (*end || !(rate == 0.0 || (rate >= 1e-6 && rate <= 1000.0)))
                return die_usage("--rate wants a rate in Hz, 1e-6..1000 (0: every epoch)");
            break;
        case O_WINDOW:
            window = strtod(optarg, &end);
            if (*end || !(window >= 0.0 && window <= 3600.0))
                return die_usage("--window wants seconds, 0..3600");
            break;
        case O_KEEP: keep = 1; break;
        case O_FIXSTEP:
            if (strcmp(optarg, "report") == 0) fix_step = 0;
            else if (strcmp(optarg, "split") == 0) fix_step = 1;
            else return die_usage("--fix-step wants report or split");
            break;
        case O_SUMMARY: r->summary_json = optarg; break;
        case O_PICKS: picks = optarg; break;
        case O_XCOV: xcov = optarg; break;
        case O_XCOV_SEP:
            xcov_sep = strtod(optarg, &end);
            if (*end || !(xcov_sep >= 0.0 && xcov_sep <= 1e7))
                return die_usage("--cross-cov-min-separation wants seconds, 0..1e7");
            break;
        case O_XCOV_RETIRE:
            xcov_retire = strtod(optarg, &end);
            if (*end || !(xcov_retire >= 0.0 && xcov_retire < 1.0))
                return die_usage("--cross-cov-retire wants a correlation, 0 <= R < 1 (0: never)");
            break;
        case O_THREADS:
            if (strcmp(optarg, "1") == 0) threads = 1;
            else if (strcmp(optarg, "2") == 0) threads = 2;
            else return die_usage("--threads wants 1 or 2");
            break;
        case O_RECORDS: records_dir = optarg; break;
        case O_QUIET: quiet = 1; break;
        case 'h': fputs(usage_text, stdout); return 0;
        case ':': {
            char msg[200];
            snprintf(msg, sizeof msg, "option %s needs a value", argv[optind - 1]);
            return die_usage(msg);
        }
        default: {
            char msg[200];
            snprintf(msg, sizeof msg, "unknown option %s", argv[optind - 1]);
            return die_usage(msg);
        }
        }
    }
    if (threads == 0) {            /* a second thread only pays with a second CPU */
        cpu_set_t cs;
        threads = sched_getaffinity(0, sizeof cs, &cs) == 0 && CPU_COUNT(&cs) < 2 ? 1 : 2;
    }
    r->threads = threads;
    smooth_config_default(&r->cfg);
    if (config) {
        char err[700];
        if (smooth_config_load(&r->cfg, config, err, sizeof err) != 0) {
            fprintf(stderr, "aidnav-smooth: %s\n", err);
            return 1;
        }
    }
    if (origin) {
        double la, lo;
        char tail;
        if (sscanf(origin, "%lf,%lf%c", &la, &lo, &tail) != 2 || !(fabs(la) <= 89.9) ||
            !(fabs(lo) <= 180.0))
            return die_usage("--origin wants LAT,LON in degrees, e.g. --origin 59.9,10.7");
        r->cfg.nav.use_origin = 1;
        r->cfg.nav.origin_latitude = la * DEG;
        r->cfg.nav.origin_longitude = lo * DEG;
    }
    if (rate >= 0.0) r->cfg.rate_hz = rate;
    if (fix_step >= 0) r->cfg.fix_step_split = fix_step;
    if (window >= 0.0) r->cfg.reorder_window = window;
    if (print_config) {
        smooth_config_print(&r->cfg, stdout);
        return 0;
    }
    if (!picks != !xcov) return die_usage("--picks and --cross-cov go together");
    r->xc.out_path = xcov;         /* for check_outputs; smooth_xcov_open sets the rest */
    int nlogs = argc - optind;
    if (records_dir) {
        if (nlogs > 0)
            return die_usage("--records DIR replaces the input logs (to merge new vessel data, "
                             "smooth the logs instead)");
        if (noffs || window >= 0.0)
            return die_usage("--time-offset and --window apply to input logs, not to --records");
        if (!r->out) return die_usage("no output given (-o OUT.lcmlog)");
        const char *in[2] = {config, picks};
        if (check_outputs(r, in, 2, records_dir) != 0) return 2;
        if (xcov && open_xcov(r, picks, xcov, xcov_sep, xcov_retire) != 0) return 1;
        signal(SIGINT, on_signal);
        signal(SIGTERM, on_signal);
        return smooth_records(r, records_dir, quiet);
    }
    const char *const *logs = (const char *const *)argv + optind;
    if (nlogs < 1) return die_usage("no input log given");
    if (nlogs > SMOOTH_MAX_LOGS) return die_usage("too many input logs (at most 64)");
    if (!r->out) return die_usage("no output given (-o OUT.lcmlog)");
    {
        const char *in[SMOOTH_MAX_LOGS + 2];
        for (int i = 0; i < nlogs; i++) in[i] = logs[i];
        in[nlogs] = config;
        in[nlogs + 1] = picks;
        if (check_outputs(r, in, nlogs + 2, NULL) != 0) return 2;
    }
    if (xcov && open_xcov(r, picks, xcov, xcov_sep, xcov_retire) != 0) return 1;
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    int64_t offset_us[SMOOTH_MAX_LOGS] = {0};
    for (int i = 0; i < noffs; i++) {
        const char *eq = strrchr(offs[i], '=');
        double sec;
        if (!eq || eq == offs[i] || (sec = strtod(eq + 1, &end), *end) || eq[1] == 0 ||
            !isfinite(sec) || fabs(sec) > 1e9)
            return die_usage("--time-offset wants LOG=SECONDS");
        size_t len = (size_t)(eq - offs[i]);
        int hit = 0;
        for (int j = 0; j < nlogs; j++) {
            const char *base = strrchr(logs[j], '/');
            base = base ? base + 1 : logs[j];
            if ((strlen(logs[j]) == len && strncmp(logs[j], offs[i], len) == 0) ||
                (strlen(base) == len && strncmp(base, offs[i], len) == 0)) {
                offset_us[j] = (int64_t)llround(sec * 1e6);
                hit++;
            }
        }
        if (hit == 0) {
            char msg[1200];
            snprintf(msg, sizeof msg, "--time-offset %s: %.*s is none of the input logs",
                     offs[i], (int)len, offs[i]);
            return die_usage(msg);
        }
    }

    r->progress = !quiet && isatty(2);
    r->grid_us = r->cfg.rate_hz > 0.0 ? (int64_t)llround(1e6 / r->cfg.rate_hz) : 0;
    r->quiet = quiet;
    r->keep = keep;
    r->threads = threads;
    r->nlogs = nlogs;
    r->logs = logs;
    r->offset_us = offset_us;
    smooth_merge_t *m = &M;

    /* --fix-step split: a forward pass that only detects the fix steps,
     * then the real run with the fixes after each step corrected by it. */
    if (r->cfg.fix_step_split) {
        if (run_pass(r, m, 1) != 0) return 1;
        r->nsteps_split = 0;
        for (int i = 0; i < r->nrecov && r->nsteps_split < SMOOTH_MAX_EVENTS; i++)
            if (recovery_is_step(&r->recov[i])) r->split[r->nsteps_split++] = r->recov[i];
        pass_reset(r);
    }
    if (run_pass(r, m, 0) != 0) return 1;
    return finish_run(r, m);
}
