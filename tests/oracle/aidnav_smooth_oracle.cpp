/*
 * aidnav-smooth-oracle — aidnav-smooth on the second core: the same LCM logs,
 * read, merged and configured by the same code (src/common/lcmlog.c,
 * smooth_merge.c, smooth_decode.c, smooth_config.c, linked, not copied),
 * but the samples go to the independent C++/Eigen oracle of the filter and
 * RTS smoother (tests/oracle/nav7_oracle.hpp) instead of the C core.
 *
 *   aidnav-smooth-oracle LOG... -o OUT.lcmlog [--config F] [--float-increments] [--quiet]
 *   aidnav-smooth-oracle --print-config
 *
 * A verification tool: its NAV_FILTERED and NAV_SMOOTHED are compared with
 * aidnav-smooth's epoch by epoch (tests/python/test_smooth_oracle.py) and
 * it is the second core of aidnav-montecarlo --core both / oracle.
 *
 * Passes:
 *  1. count: the merged stream once, counting the HEADING and POSITION_FIX
 *     samples, the data gaps and the time span, for the oracle's
 *     preallocated history (every filter step is made by a heading or fix
 *     sample, or is a propagate-only step after more than max_step without
 *     one; an inflation record (docs/MODEL.md §5a) by a data gap or a gate
 *     recovery, at most one per fix: records <= headings + 2 fixes + gaps +
 *     span / max_step + 2);
 *  2. forward: the samples to the oracle; per output epoch (one per
 *     distinct step time, §5a: records superseded by an inflation record
 *     of their own time are not epochs) the held roll, pitch and depth (as
 *     aidnav-smooth snapshots them: after the last sample at the epoch's
 *     utime) and the status flags (NO_FIX, NO_ATTITUDE, which the oracle
 *     leaves to the caller: lib/aidnav.h defines them) are kept; after the
 *     pass the filtered solution of every epoch is copied out;
 *  3. the oracle's RTS pass (over every record), then NAV_FILTERED and
 *     NAV_SMOOTHED of every epoch to OUT.lcmlog (written as
 *     OUT.lcmlog.partial, renamed on success).  No NAV_DEADRECKON, no
 *     exports, no --rate grid.
 * A sample more than max_gap after the previous one ends a segment
 * (§5a); the oracle tool does not do segments: it stops with a one-line
 * error naming the sample, and writes nothing.
 *
 * Latitude/longitude from north/east by the inverse of MODEL.md §8 (WGS-84
 * radii at the origin, written here, not taken from the C core); the
 * origin is the initialising fix's position unless the configuration sets
 * one, as MODEL.md §4 says.
 *
 * The history is O(steps) in memory (about 700 bytes per step): a test and
 * Monte Carlo tool, not the production smoother.
 */
#include "nav7_oracle.hpp"

#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include <getopt.h>
#include <unistd.h>

extern "C" {
#include "smooth.h"
#include <lcm/eventlog.h>
#include "aidnav_nav_t.h"
}

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
const char *const kProg = "aidnav-smooth-oracle";

const char *usage_text =
"usage: aidnav-smooth-oracle LOG... -o OUT.lcmlog [options]\n"
"\n"
"aidnav-smooth on the second core: merge the LCM logs (vehicle: ATTITUDE,\n"
"HEADING, DVL, DEPTH; vessel: POSITION_FIX) with aidnav-smooth's own reader,\n"
"merge and configuration code, run the independent C++/Eigen oracle of the\n"
"filter and RTS smoother (tests/oracle/) instead of the C core, and write\n"
"NAV_FILTERED and NAV_SMOOTHED (aidnav.nav_t) at every filter epoch to\n"
"OUT.lcmlog.  For verification: compare with aidnav-smooth's output, or run\n"
"aidnav-montecarlo --core both.\n"
"\n"
"  -o, --output F        output LCM log (required)\n"
"  --config F            INI configuration, as aidnav-smooth's (output_rate is\n"
"                        not applied: every filter epoch is written)\n"
"  --print-config        print the defaults as a valid config file and exit\n"
"  --float-increments    round the DR increments of each step to float32 with\n"
"                        the residue carried, as the C core stores them\n"
"                        (docs/MODEL.md §5); default: the exact double form\n"
"  --quiet               no progress and no summary on stderr\n"
"  -h, --help            this text\n"
"\n"
"Memory grows with the mission (about 700 bytes per filter epoch).\n"
"\n"
"Exit status: 0 success, 2 bad usage, 1 bad input or failure (one line on\n"
"stderr: file, byte offset or record, reason).\n";

/* Held values and status of one step (the oracle keeps the filter state). */
struct StepAux {
    int64_t utime;
    double roll, pitch, depth;
    bool depth_known;  /* a DEPTH sample before it: else held out, as aidnav-smooth does */
    uint32_t status;   /* AIDNAV_F_NO_FIX | AIDNAV_F_NO_ATTITUDE */
};

smooth_merge_t M;      /* large: static */

double now_s() {
    timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

int die_usage(const std::string &msg) {
    std::fprintf(stderr, "%s: %s\n(%s --help for usage)\n", kProg, msg.c_str(), kProg);
    return 2;
}

int fail(const std::string &msg, const std::string &partial = std::string()) {
    std::fprintf(stderr, "%s: %s\n", kProg, msg.c_str());
    if (!partial.empty()) unlink(partial.c_str());
    smooth_merge_close(&M);
    return 1;
}

const char *status_str(nav7o::Status s) {
    switch (s) {
    case nav7o::OR_OK: return "ok";
    case nav7o::OR_E_TIME: return "time goes backwards";
    case nav7o::OR_E_NONFINITE: return "non-finite value";
    case nav7o::OR_E_FULL: return "history full";
    case nav7o::OR_E_NUMERIC: return "numerical failure (covariance not positive definite)";
    case nav7o::OR_E_STATE: return "wrong state";
    case nav7o::OR_E_GAP: return "more than max_gap after the previous sample";
    case nav7o::OR_E_RANGE: return "utime out of range (|utime| >= 2^62 us)";
    }
    return "unknown status";
}

/* MODEL.md §8: the inverse of the local frame at the origin. */
struct Frame {
    double lat0 = 0, lon0 = 0, RM0 = 0, RN0 = 0;
    void set(double lat, double lon) {
        lat0 = lat;
        lon0 = lon;
        nav7o::wgs84_radii(lat0, &RM0, &RN0);
    }
    void to_latlon(double north, double east, double *lat, double *lon) const {
        *lat = lat0 + north / RM0;
        *lon = nav7o::wrap_pi(lon0 + east / (RN0 * std::cos(lat0)));
    }
};

void fill_nav(aidnav_nav_t *m, int8_t kind, const nav7o::Solution &s, const StepAux &a,
              const Frame &fr) {
    std::memset(m, 0, sizeof *m);
    double lat, lon;
    fr.to_latlon(s.north, s.east, &lat, &lon);
    m->utime = s.utime;
    m->kind = kind;
    m->latitude_deg = lat / kDeg;
    m->longitude_deg = lon / kDeg;
    m->depth_m = a.depth;
    m->north_m = s.north;
    m->east_m = s.east;
    m->origin_latitude_deg = fr.lat0 / kDeg;
    m->origin_longitude_deg = fr.lon0 / kDeg;
    m->roll_rad = a.roll;
    m->pitch_rad = a.pitch;
    m->heading_rad = s.heading;
    m->sigma_north_m = s.sigma_north;
    m->sigma_east_m = s.sigma_east;
    m->sigma_heading_rad = s.sigma_heading;
    m->compass_error_rad = s.compass_error;
    m->gyro_error_rad_s = s.gyro_error;
    m->fix_error_north_m = s.fix_error_north;
    m->fix_error_east_m = s.fix_error_east;
    m->flags = static_cast<int32_t>(s.flags | a.status);
}

int write_nav(lcm_eventlog_t *log, const char *channel, const aidnav_nav_t *m) {
    uint8_t buf[256];
    const int n = aidnav_nav_t_encode(buf, 0, static_cast<int>(sizeof buf), m);
    if (n < 0) return -1;
    lcm_eventlog_event_t ev;
    std::memset(&ev, 0, sizeof ev);
    ev.timestamp = m->utime;
    ev.channellen = static_cast<int32_t>(std::strlen(channel));
    ev.datalen = n;
    ev.channel = const_cast<char *>(channel);
    ev.data = buf;
    return lcm_eventlog_write_event(log, &ev);
}

}  // namespace

int main(int argc, char **argv) {
    const char *out = nullptr, *config = nullptr;
    bool quiet = false, print_config = false;
    nav7o::Oracle::Options opt;
    enum { O_CONFIG = 256, O_QUIET, O_FLOAT, O_PRINT };
    static const option opts[] = {
        {"output", required_argument, nullptr, 'o'}, {"config", required_argument, nullptr, O_CONFIG},
        {"float-increments", no_argument, nullptr, O_FLOAT},
        {"print-config", no_argument, nullptr, O_PRINT}, {"quiet", no_argument, nullptr, O_QUIET},
        {"help", no_argument, nullptr, 'h'}, {nullptr, 0, nullptr, 0}};
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, ":o:h", opts, nullptr)) != -1) {
        switch (c) {
        case 'o': out = optarg; break;
        case O_CONFIG: config = optarg; break;
        case O_FLOAT: opt.float_increments = true; break;
        case O_QUIET: quiet = true; break;
        case O_PRINT: print_config = true; break;
        case 'h': std::fputs(usage_text, stdout); return 0;
        case ':': return die_usage(std::string("option ") + argv[optind - 1] + " needs a value");
        default: return die_usage(std::string("unknown option ") + argv[optind - 1]);
        }
    }
    smooth_config_t cfg;
    smooth_config_default(&cfg);
    if (config) {
        char err[700];
        if (smooth_config_load(&cfg, config, err, sizeof err) != 0) {
            std::fprintf(stderr, "%s: %s\n", kProg, err);
            return 1;
        }
    }
    if (print_config) {
        smooth_config_print(&cfg, stdout);
        return 0;
    }
    const int nlogs = argc - optind;
    const char *const *logs = argv + optind;
    if (nlogs < 1) return die_usage("no input log given");
    if (nlogs > SMOOTH_MAX_LOGS) return die_usage("too many input logs (at most 64)");
    if (!out) return die_usage("no output given (-o OUT.lcmlog)");
    const int64_t offset_us[SMOOTH_MAX_LOGS] = {0};
    const bool progress = !quiet && isatty(2);
    const double t0 = now_s();

    /* ---- pass 1: the size of the history ---- */
    smooth_merge_t *m = &M;
    if (smooth_merge_open(m, nlogs, logs, offset_us, cfg.reorder_window) != 0) return fail(m->err);
    m->quiet_errors = 1;   /* pass 2 reports them */
    smooth_sample_t s;
    uint64_t n_step_samples = 0, n_fix = 0, n_gaps = 0;
    int64_t t_first = 0, t_last = 0;
    bool any = false;
    int rr;
    while ((rr = smooth_merge_next(m, &s)) == 1) {
        if (s.kind == SK_HEADING || s.kind == SK_FIX) n_step_samples++;
        if (s.kind == SK_FIX) n_fix++;
        /* an upper bound: any interval over gap_min (the merge's order;
         * a sample refused later only removes records) */
        if (any && s.utime > t_last && static_cast<double>(s.utime - t_last) * 1e-6 > cfg.nav.gap_min) n_gaps++;
        if (!any) t_first = s.utime;
        if (!any || s.utime > t_last) t_last = s.utime;
        any = true;
    }
    if (rr < 0) return fail(m->err);
    smooth_merge_close(m);
    const double span = any ? static_cast<double>(t_last - t_first) * 1e-6 : 0.0;
    const double max_step = cfg.nav.max_step > 0 ? cfg.nav.max_step : 1.0;
    const std::size_t cap = static_cast<std::size_t>(n_step_samples + n_fix + n_gaps) +
                            static_cast<std::size_t>(span / max_step) + 2;

    /* ---- pass 2: forward ---- */
    if (smooth_merge_open(m, nlogs, logs, offset_us, cfg.reorder_window) != 0) return fail(m->err);
    nav7o::Oracle o(cfg.nav, cap, opt);
    std::vector<StepAux> aux;
    aux.reserve(cap);
    Frame frame;
    double roll = 0, pitch = 0, depth = 0;
    bool have_att = false, have_depth = false;
    int64_t t_att = 0, t_fix_used = 0;
    uint64_t samples = 0, refused[SK_N] = {0}, fixes_used = 0, fixes_rejected = 0, recoveries = 0;
    int reported = 0;
    bool fix_seen = false;
    double t_prog = t0;
    while ((rr = smooth_merge_next(m, &s)) == 1) {
        samples++;
        nav7o::Status st = nav7o::OR_OK;
        nav7o::FixResult res;
        switch (s.kind) {
        case SK_ATTITUDE: st = o.attitude(s.u.att); break;
        case SK_DEPTH: st = o.depth(s.u.depth); break;
        case SK_DVL: st = o.dvl(s.u.dvl); break;
        case SK_HEADING: st = o.heading(s.u.heading); break;
        default:
            st = o.fix(s.u.fix, &res);
            fix_seen = true;
            break;
        }
        if (st == nav7o::OR_E_FULL) {
            char msg[1400];
            std::snprintf(msg, sizeof msg, "%s: byte %" PRIu64 ": more filter steps than the %zu "
                          "counted in the first pass (internal error)", m->path[s.log], s.offset, cap);
            return fail(msg);
        }
        if (st == nav7o::OR_E_GAP) {
            char msg[1400];
            std::snprintf(msg, sizeof msg, "%s: byte %" PRIu64 ": %s sample at utime %" PRId64
                          ": more than max_gap (%.0f s) after the previous sample: a new segment, "
                          "which the oracle tool does not do (nothing written)", m->path[s.log], s.offset,
                          smooth_kind_channel[s.kind], s.utime, cfg.nav.max_gap);
            return fail(msg);
        }
        if (st == nav7o::OR_E_NUMERIC) {
            char msg[1400];
            std::snprintf(msg, sizeof msg, "%s: byte %" PRIu64 ": %s sample at utime %" PRId64
                          ": the oracle failed: %s", m->path[s.log], s.offset,
                          smooth_kind_channel[s.kind], s.utime, status_str(st));
            return fail(msg);
        }
        if (st != nav7o::OR_OK) {
            refused[s.kind]++;
            if (reported < 5 && !quiet) {
                std::fprintf(stderr, "%s: byte %" PRIu64 ": %s sample at utime %" PRId64
                             " refused by the oracle: %s%s\n", m->path[s.log], s.offset,
                             smooth_kind_channel[s.kind], s.utime, status_str(st),
                             reported == 4 ? " (further ones only counted)" : "");
                reported++;
            }
            continue;
        }
        switch (s.kind) {
        case SK_ATTITUDE:
            roll = s.u.att.roll;
            pitch = s.u.att.pitch;
            have_att = true;
            t_att = s.utime;
            break;
        case SK_DEPTH:
            depth = s.u.depth.depth;
            have_depth = true;
            break;
        case SK_FIX:
            if (res.used_for_init) {
                if (cfg.nav.use_origin) frame.set(cfg.nav.origin_latitude, cfg.nav.origin_longitude);
                else frame.set(s.u.fix.latitude, s.u.fix.longitude);
                t_fix_used = s.utime;
            } else if (res.accepted) {
                t_fix_used = s.utime;
                fixes_used++;
                recoveries += res.recovery;
            } else if (o.initialised()) {
                fixes_rejected++;
            }
            break;
        default: break;
        }
        if (o.initialised()) {
            /* a new epoch, or a sample at the latest epoch's utime: the held
             * values and status after it (lib/aidnav.h flag definitions) */
            const std::size_t k = o.epochs() - 1;
            if (k == aux.size() || s.utime == aux.back().utime) {
                if (k == aux.size()) aux.push_back(StepAux());
                StepAux &a = aux.back();
                a.utime = s.utime;
                a.roll = roll;
                a.pitch = pitch;
                a.depth = depth;
                a.depth_known = have_depth;
                a.status = 0;
                if (static_cast<double>(s.utime - t_fix_used) * 1e-6 > cfg.nav.fix_timeout)
                    a.status |= AIDNAV_F_NO_FIX;
                if (!have_att || static_cast<double>(s.utime - t_att) * 1e-6 > cfg.nav.attitude_timeout)
                    a.status |= AIDNAV_F_NO_ATTITUDE;
            }
        }
        if (progress && (samples & 0xffff) == 0 && now_s() - t_prog > 0.25) {
            t_prog = now_s();
            std::fprintf(stderr, "\r%s: input %5.1f %%, %zu epochs   ", kProg,
                         100.0 * smooth_merge_progress(m), o.epochs());
        }
    }
    if (rr < 0) return fail(m->err);
    if (progress) std::fprintf(stderr, "\r%70s\r", "");
    {
        const char *what = nullptr;
        uint64_t read_events = 0;
        for (int i = 0; i < m->nlogs; i++) read_events += m->log[i]->events;
        if (read_events == 0)
            what = "contains no readable LCM event";
        else if (m->used[SK_FIX] == 0 && !fix_seen)
            what = "has no POSITION_FIX message (aidnav.position_fix_t): the navigator starts at the first fix";
        else if (m->used[SK_DVL] == 0)
            what = "has no DVL message (aidnav.dvl_t): nothing to dead-reckon with";
        else if (!o.initialised())
            what = "never initialised the navigator: no POSITION_FIX after both a HEADING and an ATTITUDE message";
        if (what) {
            char msg[1400];
            if (nlogs == 1) std::snprintf(msg, sizeof msg, "%s: %s", logs[0], what);
            else std::snprintf(msg, sizeof msg, "the input (%d logs, first %s) %s", nlogs, logs[0], what);
            return fail(msg);
        }
    }
    const std::size_t n = o.epochs();
    if (aux.size() != n) return fail("held values of " + std::to_string(aux.size()) + " epochs for " +
                                     std::to_string(n) + " filter epochs (internal error)");
    std::vector<nav7o::Solution> filt(n);
    for (std::size_t k = 0; k < n; ++k) filt[k] = o.epoch(k);
    const double t_fwd = now_s() - t0;

    /* ---- pass 3: RTS and the output ---- */
    const double t1 = now_s();
    const nav7o::Status sst = o.smooth();
    if (sst != nav7o::OR_OK) return fail(std::string("smoothing: ") + status_str(sst));
    const double t_rts = now_s() - t1;
    const std::string partial = std::string(out) + ".partial";
    lcm_eventlog_t *log = lcm_eventlog_create(partial.c_str(), "w");
    if (!log) return fail(partial + ": cannot create: " + std::strerror(errno));
    std::size_t written = 0;
    for (std::size_t k = 0; k < n; ++k) {
        const nav7o::Solution sm = o.epoch(k);
        if (filt[k].utime != aux[k].utime || sm.utime != aux[k].utime) {
            lcm_eventlog_destroy(log);
            return fail("epoch " + std::to_string(k) + ": utimes of the filtered, smoothed and held "
                        "values differ (internal error)", partial);
        }
        if (!aux[k].depth_known) continue;   /* before the first DEPTH (docs/EXPORTS.md) */
        written++;
        aidnav_nav_t msg;
        fill_nav(&msg, 1, filt[k], aux[k], frame);
        int e = write_nav(log, "NAV_FILTERED", &msg);
        fill_nav(&msg, 2, sm, aux[k], frame);
        if (e == 0) e = write_nav(log, "NAV_SMOOTHED", &msg);
        if (e != 0) {
            const std::string why = std::strerror(errno);
            lcm_eventlog_destroy(log);
            return fail(partial + ": write error: " + why, partial);
        }
    }
    std::fflush(log->f);
    const int werr = std::ferror(log->f);
    lcm_eventlog_destroy(log);
    if (werr) return fail(partial + ": write error", partial);
    if (std::rename(partial.c_str(), out) != 0)
        return fail(std::string(out) + ": cannot rename into place: " + std::strerror(errno), partial);

    if (!quiet) {
        uint64_t events = 0, nref = 0;
        for (int i = 0; i < m->nlogs; i++) events += m->log[i]->events;
        for (int k = 0; k < SK_N; k++) nref += refused[k];
        std::fprintf(stderr, "%s: %d log%s, %.1f MB, %" PRIu64 " events, %" PRIu64 " samples (%" PRIu64
                     " refused by the oracle); forward %.2f s (2 passes), smoothing %.2f s\n", kProg,
                     nlogs, nlogs > 1 ? "s" : "", static_cast<double>(m->total_bytes) / 1e6, events,
                     samples, nref, t_fwd, t_rts);
        std::fprintf(stderr, "  fixes: %" PRIu64 " used, %" PRIu64 " rejected by the gate, %" PRIu64
                     " gate recoveries; %zu data gaps; %zu filter epochs, %zu records (history for %zu)%s\n",
                     fixes_used, fixes_rejected, recoveries, o.gaps(), n, o.steps(), cap,
                     opt.float_increments ? "; float32 DR increments" : "");
        if (cfg.rate_hz > 0)
            std::fprintf(stderr, "  output_rate %.3g Hz of the configuration not applied: every filter "
                         "epoch written\n", cfg.rate_hz);
        std::fprintf(stderr, "  wrote %s (%zu NAV_FILTERED, %zu NAV_SMOOTHED)\n", out, written, written);
    }
    smooth_merge_close(m);
    return 0;
}
