/*
 * aidnav-navd — the onboard real-time navigator (docs/NAVD.md).
 *
 *   aidnav-navd [--lcm-url URL] [--config F] [--records DIR] [--lag S] [--rate HZ] ...
 *
 * Subscribes the sensor channels of DESIGN.md (ATTITUDE, HEADING, DVL,
 * DEPTH, POSITION_FIX; queue capacity unlimited), keeps the samples in a
 * ring sorted by utime and feeds the navigator L seconds behind the newest
 * message time (navd_core.c), publishes the real-time solution on
 * NAV_FILTERED at a fixed rate of message time, every completed filter
 * epoch on NAV_FILTERED_LAGGED (bit-identical to aidnav-smooth's
 * NAV_FILTERED) and aidnav.navd_status_t on NAVD_STATUS once a wall second,
 * and persists the forward-pass records to DIR.  SIGTERM/SIGINT: checkpoint,
 * drain the ring into the records, exit 0.
 *
 * Test mode (the in-process HIL variant): --replay LOG plays LOG onto the
 * same lcm_t from a second thread at --speed X (use with memq://), and
 * --record OUT logs every message the daemon receives (its own outputs
 * included) with wall-clock receive times, like lcm-logger.
 */
#include "navd.h"

#include <errno.h>
#include <getopt.h>
#include <inttypes.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include <lcm/eventlog.h>
#include <lcm/lcm.h>

#include "aidnav_nav_t.h"
#include "aidnav_navd_status_t.h"
#include "smooth.h"
#include "utime_judge.h"

#define DEG (M_PI / 180.0)
#define DEFAULT_URL "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=8388608"

static const char *usage_text =
"usage: aidnav-navd [options]\n"
"\n"
"Onboard aided-navigation filter.  Subscribes ATTITUDE, HEADING, DVL, DEPTH and\n"
"POSITION_FIX (aidnav LCM types), runs the filter L seconds behind the newest\n"
"message time so that late position fixes are applied in order, and publishes\n"
"  NAV_FILTERED         the lagged estimate carried to message time \"now\" (rate R)\n"
"  NAV_FILTERED_LAGGED  every completed filter epoch (= aidnav-smooth's NAV_FILTERED)\n"
"  NAVD_STATUS          aidnav.navd_status_t once a wall-clock second\n"
"\n"
"  --lcm-url URL         LCM provider (default " DEFAULT_URL ")\n"
"  --config F            INI configuration, the same file aidnav-smooth reads\n"
"                        (aidnav-smooth --print-config); [smooth] keys are ignored\n"
"  --records DIR         persist the forward-pass records and a checkpoint in DIR;\n"
"                        a restart resumes them (aidnav-smooth --records DIR smooths)\n"
"  --fresh               with --records: start a new mission, keep old files as *.prev\n"
"  --lag S               fixed lag L of the filter behind now (default 6 s, 0..100)\n"
"  --rate HZ             NAV_FILTERED rate in message time (default 10, 0.1..200)\n"
"  --lagged-channel NAME channel of the lagged epochs (default NAV_FILTERED_LAGGED;\n"
"                        \"none\": not published)\n"
"  --silence S           after S wall seconds without input, now advances with the\n"
"                        wall clock and NAV_FILTERED carries the silence flag\n"
"                        (default 2 s)\n"
"  --max-jump S          time stamps more than S s behind the message clock are\n"
"                        refused; a restart whose first messages are more than S s\n"
"                        from the checkpoint starts a new mission (default 600)\n"
"  --confirm-above S     a message more than S s ahead of the message clock is held\n"
"                        until the next messages confirm the jump (default 1)\n"
"  --confirm N           messages that must confirm a jump (default 4, 1..12);\n"
"                        unconfirmed ones are refused (docs/NAVD.md, \"Time stamps\")\n"
"  --checkpoint S        wall seconds between checkpoints (default 10)\n"
"  --summary F           write the final counters as JSON to F at exit\n"
"  --replay LOG          test mode: play LOG onto the same LCM instance (memq://)\n"
"  --speed X             replay speed (default 1)\n"
"  --record OUT          test mode: log every received message to OUT (LCM log)\n"
"  --quiet               no summary on stderr\n"
"  -h, --help            this text\n"
"\n"
"Exit status: 0 after SIGTERM/SIGINT (or the end of --replay), 2 bad usage,\n"
"1 failure to start (one line on stderr).\n";

enum { OUT_FILT = 0, OUT_LAG, OUT_STATUS, OUT_N };

typedef struct {
    lcm_t *lcm;
    navd_t *d;
    smooth_config_t cfg;
    double rate_hz, silence_s, max_jump_s, checkpoint_s;
    const char *lagged_channel;
    int64_t grid_us, next_grid;
    int have_grid;
    int have_tmsg;
    int64_t t_msg;                 /* newest input utime */
    int64_t now;                   /* message clock, monotone */
    int64_t wall_last;             /* monotonic us of the last valid input */
    int64_t wall_start;
    int silence;
    uint64_t other, malformed, wrong_fp;
    double confirm_above_s;
    int confirm;
    uj_judge_t judge;              /* time-stamp plausibility (utime_judge.h) */
    navd_sample_t held[UJ_HOLD_MAX];   /* messages held by the judge, by slot */
    uint64_t implausible_reported;
    int new_mission;               /* 1: the checkpoint was left for a new mission */
    int fatal;                     /* records could not be resumed or started */
    uint64_t published[OUT_N];
    uint64_t reported;
    double origin_lat, origin_lon;
    lcm_eventlog_t *rec;
    uint64_t recorded;
    int quiet;
    int closing;                   /* in navd_close: pace the drained epochs */
} app_t;

static volatile sig_atomic_t g_stop = 0;
static void on_signal(int sig) { (void)sig; g_stop = 1; }

static int64_t mono_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

static int64_t real_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

static int die_usage(const char *msg)
{
    fprintf(stderr, "aidnav-navd: %s\n(aidnav-navd --help for usage)\n", msg);
    return 2;
}

static int64_t be64(const uint8_t *p)
{
    uint64_t v = 0;
    for (int i = 0; i < 8; i++) v = (v << 8) | p[i];
    return (int64_t)v;
}

/* ---- outputs ------------------------------------------------------------ */

/* nav_t exactly as aidnav-smooth fills NAV_FILTERED (fill_nav and
 * epoch_from_solution of src/smooth/aidnav_smooth.c), so the lagged epochs
 * compare bit for bit. */
static void fill_nav(aidnav_nav_t *m, const app_t *a, const aidnav_solution_t *s,
                     const aidnav_deadreckon_t *dr, uint32_t extra)
{
    memset(m, 0, sizeof *m);
    m->utime = s->utime;
    m->kind = 1;
    m->latitude_deg = s->latitude / DEG;
    m->longitude_deg = s->longitude / DEG;
    m->depth_m = dr->depth;
    m->north_m = s->north;
    m->east_m = s->east;
    m->origin_latitude_deg = a->origin_lat / DEG;
    m->origin_longitude_deg = a->origin_lon / DEG;
    m->roll_rad = dr->roll;
    m->pitch_rad = dr->pitch;
    m->heading_rad = s->heading;
    m->sigma_north_m = s->sigma_north;
    m->sigma_east_m = s->sigma_east;
    m->sigma_heading_rad = s->sigma_heading;
    m->compass_error_rad = s->compass_error;
    m->gyro_error_rad_s = s->gyro_error;
    m->fix_error_north_m = s->fix_error_north;
    m->fix_error_east_m = s->fix_error_east;
    m->flags = (int32_t)(s->flags | extra);
}

static void publish_nav(app_t *a, const char *channel, int idx, const aidnav_nav_t *m)
{
    uint8_t buf[256];
    int n = aidnav_nav_t_encode(buf, 0, (int)sizeof buf, m);
    if (n > 0 && lcm_publish(a->lcm, channel, buf, (unsigned)n) == 0) a->published[idx]++;
}

static void origin_update(app_t *a)
{
    if (navd_records(a->d) > 0)
        aidnav_to_latlon(&a->d->nav, 0.0, 0.0, &a->origin_lat, &a->origin_lon);
}

static void on_epoch(void *ctx, const navd_side_t *sd)
{
    app_t *a = ctx;
    aidnav_nav_t m;
    if (!a->lagged_channel) return;
    origin_update(a);
    fill_nav(&m, a, &sd->filt, &sd->dr, NAVD_F_LAGGED);
    publish_nav(a, a->lagged_channel, OUT_LAG, &m);
    /* at shutdown the drain completes L seconds of epochs at once: pace them
     * so that subscribers' receive queues are not overrun (tried: bursts of
     * 60 lost half on udpm loopback) */
    if (a->closing) usleep(1000);
}

/* NAV_FILTERED on the grid up to now.  Bounded: at most 200 grid points per
 * call (a longer way behind is skipped), and saturated arithmetic, so no
 * clock value can make it spin or overflow. */
static void publish_due(app_t *a)
{
    const int64_t floor_now = a->now - a->now % a->grid_us;   /* now > 0: see the judge */
    if (!a->have_grid) {
        a->next_grid = uj_add_sat(floor_now, a->grid_us);
        a->have_grid = 1;
    }
    if (uj_sub_sat(a->now, a->next_grid) > 100 * a->grid_us)   /* far behind: skip to now */
        a->next_grid = floor_now;
    for (int n = 0; n < 200 && a->next_grid <= a->now; n++) {
        aidnav_solution_t s;
        aidnav_deadreckon_t dr;
        int64_t newest = 0;
        if (navd_solution_at(a->d, a->next_grid, &s, &dr, &newest) == 0) {
            uint32_t extra = NAVD_F_REALTIME;
            if (a->silence) extra |= NAVD_F_SILENCE;
            if ((double)uj_sub_sat(a->next_grid, newest) * 1e-6 > a->cfg.nav.max_step)
                extra |= NAVD_F_EXTRAPOLATED;
            if (navd_records(a->d) == 0) {
                /* only the copy is initialised yet: its origin */
                aidnav_to_latlon(&a->d->scratch, 0.0, 0.0, &a->origin_lat, &a->origin_lon);
            } else {
                origin_update(a);
            }
            aidnav_nav_t m;
            fill_nav(&m, a, &s, &dr, extra);
            publish_nav(a, "NAV_FILTERED", OUT_FILT, &m);
        }
        if (a->next_grid > INT64_MAX - a->grid_us) break;
        a->next_grid += a->grid_us;
    }
}

static void publish_status(app_t *a, int64_t wall_mono)
{
    navd_t *d = a->d;
    aidnav_navd_status_t m;
    memset(&m, 0, sizeof m);
    m.utime = a->now;
    m.wall_utime = real_us();
    m.uptime_s = (double)(wall_mono - a->wall_start) * 1e-6;
    m.lag_s = (double)d->lag_us * 1e-6;
    m.filter_utime = d->have_cutoff ? d->cutoff : 0;
    for (int k = 0; k < SK_N; k++) {
        m.messages[k] = (int64_t)d->count.messages[k];
        m.late_dropped[k] = (int64_t)d->count.late[k];
    }
    m.other_messages = (int64_t)a->other;
    m.malformed = (int64_t)(a->malformed + uj_refused_total(&a->judge));
    m.wrong_fingerprint = (int64_t)a->wrong_fp;
    m.refused = (int64_t)d->count.refused;
    m.ring_overflow = (int64_t)d->count.overflow;
    m.ring_fill = (int32_t)d->ring_n;
    m.ring_capacity = NAVD_RING_CAP;
    const aidnav_counters_t *c = aidnav_counters(&d->nav);
    m.fixes_used = (int64_t)c->fixes_used;
    m.gate_rejections = (int64_t)c->fixes_rejected;
    m.gate_recoveries = (int64_t)c->gate_recoveries;
    m.last_fix_age_s = d->last_fix_utime == INT64_MIN
                           ? -1.0 : (double)uj_sub_sat(a->now, d->last_fix_utime) * 1e-6;
    m.last_fix_used_age_s = d->last_fix_used_utime == INT64_MIN
                                ? -1.0 : (double)uj_sub_sat(a->now, d->last_fix_used_utime) * 1e-6;
    m.silence_s = a->have_tmsg ? (double)(wall_mono - a->wall_last) * 1e-6 : -1.0;
    m.records = (int64_t)navd_records(d);
    m.published = (int64_t)a->published[OUT_FILT];
    int32_t f = 0;
    if (navd_records(d) > 0) f |= NAVD_S_INITIALISED;
    if (a->silence) f |= NAVD_S_SILENCE;
    if (m.last_fix_used_age_s < 0 || m.last_fix_used_age_s > a->cfg.nav.fix_timeout)
        f |= NAVD_S_NO_FIX;
    aidnav_deadreckon_t dr;
    if (navd_records(d) > 0 && aidnav_deadreckon(&d->nav, &dr) == AIDNAV_OK &&
        (dr.flags & AIDNAV_F_NO_ATTITUDE))
        f |= NAVD_S_NO_ATTITUDE;
    if (d->store.fs && !d->store.failed) f |= NAVD_S_RECORDING;
    if (d->resumed) f |= NAVD_S_RESUMED;
    if (d->store.failed) f |= NAVD_S_RECORDS_ERROR;
    m.flags = f;
    uint8_t buf[512];
    int n = aidnav_navd_status_t_encode(buf, 0, (int)sizeof buf, &m);
    if (n > 0 && lcm_publish(a->lcm, "NAVD_STATUS", buf, (unsigned)n) == 0)
        a->published[OUT_STATUS]++;
}

/* ---- input -------------------------------------------------------------- */

static const char *const out_channels[] = {"NAV_FILTERED", "NAVD_STATUS"};

static void record_event(app_t *a, const lcm_recv_buf_t *rb, const char *channel)
{
    lcm_eventlog_event_t ev;
    memset(&ev, 0, sizeof ev);
    ev.timestamp = real_us();
    ev.channellen = (int32_t)strlen(channel);
    ev.datalen = (int32_t)rb->data_size;
    ev.channel = (char *)channel;
    ev.data = rb->data;
    if (lcm_eventlog_write_event(a->rec, &ev) == 0) a->recorded++;
}

/* A message the time-stamp judge accepted: into the ring, the clock on. */
static void take(app_t *a, const navd_sample_t *s)
{
    navd_push(a->d, s);
    if (!a->have_tmsg || s->utime > a->t_msg) a->t_msg = s->utime;
    if (!a->have_tmsg || a->t_msg > a->now) a->now = a->t_msg;
    a->have_tmsg = 1;
}

static void refuse(app_t *a, const navd_sample_t *s, int verdict)
{
    if (a->implausible_reported++ < 3 && !a->quiet)
        fprintf(stderr, "aidnav-navd: %s message at utime %" PRId64 ": implausible time stamp "
                "(%s); refused%s\n", smooth_kind_channel[s->kind], s->utime,
                uj_verdict_str(verdict),
                a->implausible_reported == 3 ? " (further ones only counted)" : "");
}

/* The first messages agree on a time (the judge's first clock): do they
 * continue the loaded checkpoint, or is this a new mission? */
static void decide_resume(app_t *a, int64_t t)
{
    navd_t *d = a->d;
    const int64_t ck = navd_ckpt_clock(d);
    const int64_t diff = uj_sub_sat(t, ck);
    const int64_t lim = (int64_t)(a->max_jump_s * 1e6);
    if (ck != INT64_MIN && diff <= lim && diff >= -lim) {
        if (navd_resume(d) != 0) {
            fprintf(stderr, "aidnav-navd: %s\n", d->err);
            a->fatal = 1;
            g_stop = 1;
            return;
        }
        a->now = ck;                 /* the message clock where it stopped */
        a->t_msg = a->now;
        a->have_tmsg = d->have_cutoff;
        origin_update(a);
        if (!a->quiet)
            fprintf(stderr, "aidnav-navd: resumed %s: %" PRIu64 " records, %u samples buffered\n",
                    d->dir, navd_records(d), d->ring_n);
        return;
    }
    char where[1100];
    const uint64_t old = navd_records(d);
    if (navd_new_mission(d, where, sizeof where) != 0) {
        fprintf(stderr, "aidnav-navd: %s\n", d->err);
        a->fatal = 1;
        g_stop = 1;
        return;
    }
    a->new_mission = 1;
    a->have_tmsg = 0;
    a->have_grid = 0;
    fprintf(stderr, "aidnav-navd: the first messages (utime %" PRId64 ") are %.0f s %s the "
            "checkpoint's time (more than --max-jump %.0f s): a new mission; the previous "
            "records (%" PRIu64 ") were moved to %s, new records started in %s\n", t,
            fabs((double)diff * 1e-6), diff > 0 ? "after" : "before", a->max_jump_s, old, where,
            d->dir);
}

static void on_message(const lcm_recv_buf_t *rb, const char *channel, void *user)
{
    app_t *a = user;
    navd_t *d = a->d;
    const int64_t wall = mono_us();
    if (a->rec) record_event(a, rb, channel);
    int k;
    for (k = 0; k < SK_N; k++)
        if (strcmp(channel, smooth_kind_channel[k]) == 0) break;
    if (k == SK_N) {
        for (size_t i = 0; i < sizeof out_channels / sizeof out_channels[0]; i++)
            if (strcmp(channel, out_channels[i]) == 0) return;
        if (a->lagged_channel && strcmp(channel, a->lagged_channel) == 0) return;
        a->other++;
        return;
    }
    const uint8_t *p = rb->data;
    if (rb->data_size < 8 || be64(p) != smooth_kind_hash(k)) {
        if (a->wrong_fp++ < 3 && !a->quiet)
            fprintf(stderr, "aidnav-navd: %s message with fingerprint %s, not %s's: refused%s\n",
                    channel, rb->data_size < 8 ? "(short)" : "of another type",
                    smooth_kind_type(k), a->wrong_fp == 3 ? " (further ones only counted)" : "");
        return;
    }
    smooth_raw_t raw;
    if ((int)rb->data_size != smooth_kind_size(k) ||
        smooth_decode(k, rb->data, (int)rb->data_size, &raw) != (int)rb->data_size) {
        if (a->malformed++ < 3 && !a->quiet)
            fprintf(stderr, "aidnav-navd: %s message of %u bytes (%s is %d): malformed, "
                    "refused%s\n", channel, rb->data_size, smooth_kind_type(k),
                    smooth_kind_size(k), a->malformed == 3 ? " (further ones only counted)" : "");
        return;
    }
    navd_sample_t s;
    memset(&s, 0, sizeof s);
    s.utime = raw.utime;
    s.kind = (uint8_t)k;
    s.wall_us = wall;
    smooth_sample_from_raw(&s.u, k, &raw, raw.utime);
    uj_result_t jr;
    uj_judge(&a->judge, raw.utime, k, &jr);
    if (jr.clock_set && d->resume_pending) {
        decide_resume(a, a->judge.clock);
        d = a->d;
        if (a->fatal) return;
    }
    int took = 0;
    for (int i = 0; i < jr.n; i++) {
        if (jr.done[i].verdict == UJ_ACCEPT) take(a, &a->held[jr.done[i].slot]), took = 1;
        else refuse(a, &a->held[jr.done[i].slot], jr.done[i].verdict);
    }
    if (jr.verdict == UJ_HOLD) a->held[jr.slot] = s;
    else if (jr.verdict == UJ_ACCEPT) take(a, &s), took = 1;
    else refuse(a, &s, jr.verdict);
    if (!took) return;
    a->wall_last = wall;
    a->silence = 0;
    navd_advance(d, a->now);
    publish_due(a);
}

/* Silence: now follows the wall clock from the last input on. */
static void clock_tick(app_t *a, int64_t wall)
{
    if (!a->have_tmsg) return;
    int64_t ref = a->wall_last > a->wall_start ? a->wall_last : a->wall_start;
    if ((double)(wall - ref) * 1e-6 <= a->silence_s) return;
    a->silence = 1;
    int64_t t = uj_add_sat(a->t_msg, wall - ref);
    if (t > a->now) a->now = t;
    navd_advance(a->d, a->now);
    publish_due(a);
}

/* ---- test mode: in-process replay --------------------------------------- */

typedef struct {
    lcm_t *lcm;
    const char *path;
    double speed;
    volatile int done;
    uint64_t played;
    char err[600];
} replay_t;

static void *replay_main(void *arg)
{
    replay_t *r = arg;
    lcm_eventlog_t *log = lcm_eventlog_create(r->path, "r");
    if (!log) {
        snprintf(r->err, sizeof r->err, "%s: cannot open: %s", r->path, strerror(errno));
        r->done = 1;
        return NULL;
    }
    usleep(200000);                /* the subscriber is up before the first event */
    int64_t t0_log = 0, t0_wall = mono_us();
    int first = 1;
    lcm_eventlog_event_t *ev;
    while (!g_stop && (ev = lcm_eventlog_read_next_event(log)) != NULL) {
        if (first) {
            t0_log = ev->timestamp;
            first = 0;
        }
        int64_t due = t0_wall + (int64_t)((double)(ev->timestamp - t0_log) / r->speed);
        int64_t w = mono_us();
        if (due > w) usleep((useconds_t)(due - w));
        if (lcm_publish(r->lcm, ev->channel, ev->data, (unsigned)ev->datalen) == 0) r->played++;
        lcm_eventlog_free_event(ev);
    }
    lcm_eventlog_destroy(log);
    r->done = 1;
    return NULL;
}

/* ---- main --------------------------------------------------------------- */

static navd_t D;
static app_t A;

static void write_summary(const app_t *a, const char *path, uint64_t played)
{
    FILE *f = fopen(path, "w");
    if (!f) {
        fprintf(stderr, "aidnav-navd: %s: cannot write the summary: %s\n", path, strerror(errno));
        return;
    }
    const navd_t *d = a->d;
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    double cpu = (double)ru.ru_utime.tv_sec + 1e-6 * (double)ru.ru_utime.tv_usec +
                 (double)ru.ru_stime.tv_sec + 1e-6 * (double)ru.ru_stime.tv_usec;
    fprintf(f, "{\n  \"messages\": {");
    for (int k = 0; k < SK_N; k++)
        fprintf(f, "%s\"%s\": %" PRIu64, k ? ", " : "", smooth_kind_channel[k],
                d->count.messages[k]);
    fprintf(f, "},\n  \"late_dropped\": {");
    for (int k = 0; k < SK_N; k++)
        fprintf(f, "%s\"%s\": %" PRIu64, k ? ", " : "", smooth_kind_channel[k], d->count.late[k]);
    fprintf(f, "},\n  \"other_messages\": %" PRIu64 ",\n  \"malformed\": %" PRIu64
            ",\n  \"wrong_fingerprint\": %" PRIu64 ",\n  \"time_jumps\": %" PRIu64
            ",\n  \"implausible_utime\": {\"zero\": %" PRIu64 ", \"calendar\": %" PRIu64
            ", \"ahead\": %" PRIu64 ", \"behind\": %" PRIu64 "},\n  \"confirmed_jumps\": %"
            PRIu64 ",\n  \"largest_jump_s\": %.6f,\n  \"new_mission\": %d"
            ",\n  \"refused\": %" PRIu64 ",\n  \"ring_overflow\": %" PRIu64
            ",\n  \"published\": {\"NAV_FILTERED\": %" PRIu64 ", \"lagged\": %" PRIu64
            ", \"NAVD_STATUS\": %" PRIu64 "},\n  \"epochs\": %" PRIu64 ",\n  \"records\": %" PRIu64
            ",\n  \"resumed\": %d,\n  \"records_error\": %d,\n  \"replayed\": %" PRIu64
            ",\n  \"recorded\": %" PRIu64 ",\n  \"cpu_s\": %.6f\n}\n",
            a->other, a->malformed, a->wrong_fp, a->judge.refused[UJ_AHEAD],
            a->judge.refused[UJ_ZERO], a->judge.refused[UJ_CALENDAR], a->judge.refused[UJ_AHEAD],
            a->judge.refused[UJ_PAST], a->judge.jumps, (double)a->judge.largest_jump_us * 1e-6,
            a->new_mission, d->count.refused, d->count.overflow,
            a->published[OUT_FILT], a->published[OUT_LAG], a->published[OUT_STATUS],
            d->count.epochs, navd_records(d), d->resumed, d->store.failed, played, a->recorded,
            cpu);
    fclose(f);
}

int main(int argc, char **argv)
{
    app_t *a = &A;
    const char *url = DEFAULT_URL, *config = NULL, *dir = NULL, *summary = NULL;
    const char *replay = NULL, *record = NULL;
    double lag = 6.0, speed = 1.0;
    int fresh = 0;
    char *end;
    memset(a, 0, sizeof *a);
    a->rate_hz = 10.0;
    a->silence_s = 2.0;
    a->max_jump_s = 600.0;
    a->confirm_above_s = 1.0;
    a->confirm = 4;
    a->checkpoint_s = 10.0;
    a->lagged_channel = "NAV_FILTERED_LAGGED";
    enum { O_URL = 256, O_CONFIG, O_RECORDS, O_FRESH, O_LAG, O_RATE, O_LAGCH, O_SILENCE,
           O_JUMP, O_CKPT, O_SUMMARY, O_REPLAY, O_SPEED, O_RECORD, O_QUIET, O_CABOVE, O_CONFIRM };
    static const struct option opts[] = {
        {"lcm-url", required_argument, 0, O_URL}, {"config", required_argument, 0, O_CONFIG},
        {"records", required_argument, 0, O_RECORDS}, {"fresh", no_argument, 0, O_FRESH},
        {"lag", required_argument, 0, O_LAG}, {"rate", required_argument, 0, O_RATE},
        {"lagged-channel", required_argument, 0, O_LAGCH},
        {"silence", required_argument, 0, O_SILENCE}, {"max-jump", required_argument, 0, O_JUMP},
        {"checkpoint", required_argument, 0, O_CKPT}, {"summary", required_argument, 0, O_SUMMARY},
        {"replay", required_argument, 0, O_REPLAY}, {"speed", required_argument, 0, O_SPEED},
        {"record", required_argument, 0, O_RECORD}, {"quiet", no_argument, 0, O_QUIET},
        {"confirm-above", required_argument, 0, O_CABOVE},
        {"confirm", required_argument, 0, O_CONFIRM},
        {"help", no_argument, 0, 'h'}, {0, 0, 0, 0}};
    int c;
    opterr = 0;
#define NUM(var, lo, hi, what)                                                         \
    do {                                                                               \
        var = strtod(optarg, &end);                                                    \
        if (*end || *optarg == 0 || !(var >= (lo) && var <= (hi))) return die_usage(what); \
    } while (0)
    while ((c = getopt_long(argc, argv, ":h", opts, NULL)) != -1) {
        switch (c) {
        case O_URL: url = optarg; break;
        case O_CONFIG: config = optarg; break;
        case O_RECORDS: dir = optarg; break;
        case O_FRESH: fresh = 1; break;
        case O_LAG: NUM(lag, 0.0, 100.0, "--lag wants seconds, 0..100"); break;
        case O_RATE: NUM(a->rate_hz, 0.1, 200.0, "--rate wants Hz, 0.1..200"); break;
        case O_LAGCH: a->lagged_channel = strcmp(optarg, "none") == 0 ? NULL : optarg; break;
        case O_SILENCE: NUM(a->silence_s, 0.05, 3600.0, "--silence wants seconds, 0.05..3600"); break;
        case O_JUMP: NUM(a->max_jump_s, 1.0, 1e6, "--max-jump wants seconds, >= 1"); break;
        case O_CABOVE: NUM(a->confirm_above_s, 0.001, 3600.0, "--confirm-above wants seconds, 0.001..3600"); break;
        case O_CONFIRM: {
            double n;
            NUM(n, 1.0, (double)UJ_CONFIRM_MAX, "--confirm wants a count, 1..12");
            if (n != floor(n)) return die_usage("--confirm wants a count, 1..12");
            a->confirm = (int)n;
            break;
        }
        case O_CKPT: NUM(a->checkpoint_s, 0.1, 3600.0, "--checkpoint wants seconds, 0.1..3600"); break;
        case O_SUMMARY: summary = optarg; break;
        case O_REPLAY: replay = optarg; break;
        case O_SPEED: NUM(speed, 0.01, 1000.0, "--speed wants a factor, 0.01..1000"); break;
        case O_RECORD: record = optarg; break;
        case O_QUIET: a->quiet = 1; break;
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
#undef NUM
    if (optind < argc) return die_usage("no positional arguments (inputs come over LCM)");
    if (fresh && !dir) return die_usage("--fresh needs --records DIR");
    smooth_config_default(&a->cfg);
    if (config) {
        char err[700];
        if (smooth_config_load(&a->cfg, config, err, sizeof err) != 0) {
            fprintf(stderr, "aidnav-navd: %s\n", err);
            return 1;
        }
    }
    if (a->confirm_above_s > a->max_jump_s)
        return die_usage("--confirm-above must not exceed --max-jump");
    a->grid_us = (int64_t)llround(1e6 / a->rate_hz);
    {
        uj_config_t jc = {(int64_t)llround(a->confirm_above_s * 1e6),
                          (int64_t)llround(a->max_jump_s * 1e6), a->confirm};
        if (uj_init(&a->judge, &jc) != 0) return die_usage("time-stamp judge: bad settings");
    }
    a->d = &D;
    if (navd_open(&D, &a->cfg.nav, lag, dir, fresh) != 0) {
        fprintf(stderr, "aidnav-navd: %s\n", D.err);
        return 1;
    }
    D.on_epoch = on_epoch;
    D.on_epoch_ctx = a;
    if (D.resume_pending && !a->quiet)
        fprintf(stderr, "aidnav-navd: checkpoint in %s (%" PRIu64 " records, stopped at utime %"
                PRId64 "): resumed when the first messages agree with it, a new mission when "
                "they are more than %.0f s away\n", dir, navd_records(&D), navd_ckpt_clock(&D),
                a->max_jump_s);
    a->lcm = lcm_create(url);
    if (!a->lcm) {
        fprintf(stderr, "aidnav-navd: %s: cannot create the LCM instance\n", url);
        navd_close(&D);
        return 1;
    }
    if (record) {
        a->rec = lcm_eventlog_create(record, "w");
        if (!a->rec) {
            fprintf(stderr, "aidnav-navd: %s: cannot create: %s\n", record, strerror(errno));
            return 1;
        }
    }
    lcm_subscription_t *sub = lcm_subscribe(a->lcm, ".*", on_message, a);
    if (!sub) {
        fprintf(stderr, "aidnav-navd: %s: cannot subscribe\n", url);
        return 1;
    }
    lcm_subscription_set_queue_capacity(sub, 0);   /* unlimited: never drop */

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    replay_t rp;
    pthread_t th;
    int have_thread = 0;
    memset(&rp, 0, sizeof rp);
    if (replay) {
        rp.lcm = a->lcm;
        rp.path = replay;
        rp.speed = speed;
        if (pthread_create(&th, NULL, replay_main, &rp) != 0) {
            fprintf(stderr, "aidnav-navd: cannot start the replay thread\n");
            return 1;
        }
        have_thread = 1;
    }

    a->wall_start = mono_us();
    int64_t next_status = a->wall_start + 1000000;
    int64_t next_ckpt = a->wall_start + (int64_t)(a->checkpoint_s * 1e6);
    int64_t replay_end = 0;
    if (!a->quiet)
        fprintf(stderr, "aidnav-navd: listening on %s (lag %.1f s, NAV_FILTERED at %.1f Hz)\n",
                url, lag, a->rate_hz);
    while (!g_stop) {
        int r = lcm_handle_timeout(a->lcm, 20);
        if (r < 0 && !g_stop) {
            fprintf(stderr, "aidnav-navd: LCM receive error; continuing\n");
            usleep(20000);
        }
        int64_t w = mono_us();
        clock_tick(a, w);
        if (w >= next_status) {
            publish_status(a, w);
            next_status += 1000000;
            if (next_status < w) next_status = w + 1000000;
        }
        if (a->fatal) break;
        if (dir && w >= next_ckpt) {
            navd_checkpoint(&D);
            next_ckpt = w + (int64_t)(a->checkpoint_s * 1e6);
        }
        if (replay && rp.done) {
            /* let the last messages through the queue, then stop */
            if (!replay_end) replay_end = w + 300000;
            else if (w >= replay_end && r == 0) break;
        }
    }
    if (have_thread) {
        g_stop = 1;
        pthread_join(th, NULL);
        if (rp.err[0]) fprintf(stderr, "aidnav-navd: %s\n", rp.err);
    }
    /* the last messages still queued, then shut down */
    while (!a->fatal && lcm_handle_timeout(a->lcm, 0) > 0) {}
    if (!a->fatal) {
        /* messages still held by the judge: decided as at the end of a log */
        uj_result_t jr;
        uj_finish(&a->judge, &jr);
        if (jr.clock_set && D.resume_pending) decide_resume(a, a->judge.clock);
        for (int i = 0; !a->fatal && i < jr.n; i++) {
            if (jr.done[i].verdict == UJ_ACCEPT) take(a, &a->held[jr.done[i].slot]);
            else refuse(a, &a->held[jr.done[i].slot], jr.done[i].verdict);
        }
    }
    if (a->fatal) {
        lcm_destroy(a->lcm);
        return 1;
    }
    a->closing = 1;
    int rc = navd_close(&D);
    /* the lagged epochs of the drain went out in navd_close; one last status */
    publish_status(a, mono_us());
    while (lcm_handle_timeout(a->lcm, 0) > 0) {}
    if (a->rec) lcm_eventlog_destroy(a->rec);
    if (summary) write_summary(a, summary, rp.played);
    if (!a->quiet) {
        fprintf(stderr, "aidnav-navd: received");
        for (int k = 0; k < SK_N; k++)
            fprintf(stderr, " %s %" PRIu64, smooth_kind_channel[k], D.count.messages[k]);
        fprintf(stderr, ", other %" PRIu64 "; malformed %" PRIu64 ", wrong fingerprint %" PRIu64
                ", refused %" PRIu64 ", late", a->other, a->malformed, a->wrong_fp,
                D.count.refused);
        for (int k = 0; k < SK_N; k++) fprintf(stderr, " %" PRIu64, D.count.late[k]);
        fprintf(stderr, "; published NAV_FILTERED %" PRIu64 ", lagged %" PRIu64 ", NAVD_STATUS %"
                PRIu64 "; %" PRIu64 " records%s\n", a->published[OUT_FILT],
                a->published[OUT_LAG], a->published[OUT_STATUS], navd_records(&D),
                rc ? " (records incomplete: see above)" : "");
        const uj_judge_t *j = &a->judge;
        fprintf(stderr, "aidnav-navd: time stamps: %" PRIu64 " implausible refused (%" PRIu64
                " zero or negative, %" PRIu64 " outside 1980..2100, %" PRIu64 " ahead unconfirmed, %"
                PRIu64 " more than %.0f s behind); %" PRIu64 " confirmed jump%s forward",
                uj_refused_total(j), j->refused[UJ_ZERO], j->refused[UJ_CALENDAR],
                j->refused[UJ_AHEAD], j->refused[UJ_PAST], a->max_jump_s, j->jumps,
                j->jumps == 1 ? "" : "s");
        if (j->jumps) fprintf(stderr, " (largest %.1f s)", (double)j->largest_jump_us * 1e-6);
        fprintf(stderr, "%s\n", a->new_mission ? "; new mission started" : "");
    }
    lcm_destroy(a->lcm);
    return 0;
}
