/*
 * aidnav-verify — truth-free verification of a navigation solution: the
 * paper's Table 3 (seabed objects mapped twice, offsets against their
 * theoretical uncertainty) and sidescan coverage/overlap with libccd.
 *
 *   aidnav-verify NAV.lcmlog MISSION.lcmlog [VESSEL.lcmlog] --picks PICKS.csv
 *                 [--config F] [--out DIR] [--min-separation S]
 *                 [--heading-sigma-deg D] [--objects-truth F] [--quiet]
 *
 * Stages: read (verify_io.c) -> georeference every pick with the three
 * solutions (verify_geo.c) -> passes and footprints (verify_cover.c) ->
 * association, objects, pairs (verify_table3.c) -> Table 3 and coverage
 * reports (verify_report.c).  docs/VERIFY.md is the navigator's procedure.
 */
#include "verify.h"
#include "verify_cover.h"
#include "verify_report.h"

#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#define DEG (M_PI / 180.0)

static const char *usage_text =
"usage: aidnav-verify NAV.lcmlog MISSION.lcmlog [VESSEL.lcmlog] --picks PICKS.csv [options]\n"
"\n"
"Georeference sonar target picks with three navigation solutions (raw: the\n"
"POSITION_FIX fixes and the HEADING compass of the mission logs; NAV_FILTERED\n"
"and NAV_SMOOTHED of NAV.lcmlog, written by aidnav-smooth), pair the\n"
"observations of each object from passes at least --min-separation apart and\n"
"print the paper's Table 3 (offsets between the two observations against\n"
"their theoretical 1 sigma); compute sidescan coverage and overlap of the\n"
"smoothed track with libccd (MPR) and write them as GeoJSON.\n"
"\n"
"  --picks F              picks CSV: object_id,utime,side,slant_range_m,altitude_m,along_m\n"
"                         (header row; object_id may be empty: automatic association)\n"
"  --config F             INI (sonar lever arm and swath, pick noise, raw error model,\n"
"                         coverage); --print-config lists every key with its default\n"
"  --print-config         print the defaults as a valid config file and exit\n"
"  --out DIR              output directory (default .): table3.json, table3.md,\n"
"                         observations.csv, coverage.json, passes.geojson,\n"
"                         overlap.geojson, holidays.geojson, overlap_pairs.csv\n"
"  --min-separation S     seconds between the paired observations (default 1800)\n"
"  --heading-sigma-deg D  heading sigma of the filtered and smoothed solutions\n"
"                         instead of theirs (the paper assumed 0.8)\n"
"  --objects-truth F      CSV object_id,latitude_deg,longitude_deg,size_m (simulation):\n"
"                         also the RMS of each solution's object positions against it\n"
"  --cross-cov F          aidnav-smooth --picks PICKS.csv --cross-cov F's rows: the\n"
"                         smoothed errors' cross-covariance at the two picks of a pair,\n"
"                         so that the offset sigma does not assume them independent\n"
"                         (raw: from the [raw] Markov model, cross_cov = 0 to drop)\n"
"  --no-coverage          skip the overlap pairs, raster and GeoJSON (Table 3 only)\n"
"  --quiet                no table on stdout and no summary on stderr\n"
"\n"
"Bad pick lines (unparsable, negative range, altitude above the slant range,\n"
"time outside the navigation) are reported as file:line: reason, skipped and\n"
"counted.  Exit status: 0 success; 2 bad usage; 1 an input cannot be used\n"
"(no pick at all, unreadable log); 3 the reports were written but input was\n"
"skipped (bad pick or --cross-cov lines, damaged log spans, a --cross-cov file\n"
"that matches none of the pairs): see the summary.\n"
"The figure: aidnav-verify-figure DIR (python/aidnav/verify/figure.py).\n";

enum { O_PICKS = 1000, O_CONFIG, O_PRINT, O_OUT, O_MINSEP, O_HSIG, O_TRUTH, O_QUIET, O_NOCOV, O_XCOV };

static int covers_cb(void *ctx, double n, double e, int *passes, int64_t *times, int max)
{
    const verify_cover_t *cv = ((void **)ctx)[0];
    const verify_config_t *c = ((void **)ctx)[1];
    return verify_cover_object(cv, n, e, c->object_size, c->prism_half_height, passes, times, max);
}

static FILE *open_out(const char *dir, const char *name, char *path, size_t n)
{
    snprintf(path, n, "%s/%s", dir, name);
    FILE *f = fopen(path, "w");
    if (!f) fprintf(stderr, "aidnav-verify: %s: cannot write: %s\n", path, strerror(errno));
    return f;
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {
        {"picks", required_argument, 0, O_PICKS}, {"config", required_argument, 0, O_CONFIG},
        {"print-config", no_argument, 0, O_PRINT}, {"out", required_argument, 0, O_OUT},
        {"min-separation", required_argument, 0, O_MINSEP},
        {"heading-sigma-deg", required_argument, 0, O_HSIG},
        {"objects-truth", required_argument, 0, O_TRUTH}, {"quiet", no_argument, 0, O_QUIET},
        {"no-coverage", no_argument, 0, O_NOCOV}, {"cross-cov", required_argument, 0, O_XCOV}, {"help", no_argument, 0, 'h'}, {0, 0, 0, 0}};
    const char *picks_path = NULL, *config = NULL, *out = ".", *truth_path = NULL, *xcov_path = NULL;
    int print_config = 0, quiet = 0, no_cov = 0, opt;
    double minsep = -1, hsig = -1;
    char err[1400];
    while ((opt = getopt_long(argc, argv, ":h", opts, NULL)) != -1) {
        char *end;
        switch (opt) {
        case O_PICKS: picks_path = optarg; break;
        case O_CONFIG: config = optarg; break;
        case O_PRINT: print_config = 1; break;
        case O_OUT: out = optarg; break;
        case O_TRUTH: truth_path = optarg; break;
        case O_QUIET: quiet = 1; break;
        case O_NOCOV: no_cov = 1; break;
        case O_XCOV: xcov_path = optarg; break;
        case O_MINSEP:
            minsep = strtod(optarg, &end);
            if (*end || !(minsep >= 0) || !isfinite(minsep)) {
                fprintf(stderr, "aidnav-verify: --min-separation %s: want seconds >= 0\n", optarg);
                return 2;
            }
            break;
        case O_HSIG:
            hsig = strtod(optarg, &end);
            if (*end || !(hsig > 0 && hsig <= 90)) {
                fprintf(stderr, "aidnav-verify: --heading-sigma-deg %s: want degrees in (0, 90]\n", optarg);
                return 2;
            }
            break;
        case 'h': fputs(usage_text, stdout); return 0;
        case ':': fprintf(stderr, "aidnav-verify: %s needs a value\n", argv[optind - 1]); return 2;
        default: fprintf(stderr, "aidnav-verify: unknown option %s (--help)\n", argv[optind - 1]); return 2;
        }
    }
    verify_config_t c;
    verify_config_default(&c);
    if (config && verify_config_load(&c, config, err, sizeof err)) {
        fprintf(stderr, "aidnav-verify: %s\n", err);
        return 1;
    }
    if (minsep >= 0) c.min_separation = minsep;
    if (hsig > 0) c.heading_sigma = hsig * DEG;
    if (print_config) {
        verify_config_print(&c, stdout);
        return 0;
    }
    int nlogs = argc - optind;
    if (nlogs < 2 || nlogs > 3) {
        fprintf(stderr, "aidnav-verify: want NAV.lcmlog MISSION.lcmlog [VESSEL.lcmlog] (--help)\n");
        return 2;
    }
    if (!picks_path) {
        fprintf(stderr, "aidnav-verify: --picks PICKS.csv is required (--help)\n");
        return 2;
    }
    struct stat sb;
    if (stat(out, &sb) != 0 || !S_ISDIR(sb.st_mode)) {
        fprintf(stderr, "aidnav-verify: --out %s: not a directory\n", out);
        return 1;
    }

    /* ---- inputs */
    verify_report_t R;
    memset(&R, 0, sizeof R);
    R.cfg = &c;
    R.nav_path = argv[optind];
    R.picks_path = picks_path;
    verify_series_t filt = {0}, smooth = {0};
    verify_raw_t raw;
    memset(&raw, 0, sizeof raw);
    if (verify_read_nav(argv[optind], &filt, &smooth, &R.lat0, &R.lon0, &R.navstats, err, sizeof err)) {
        fprintf(stderr, "aidnav-verify: %s\n", err);
        return 1;
    }
    for (int i = 1; i < nlogs; i++)
        if (verify_read_raw(argv[optind + i], &c, R.lat0, R.lon0, &raw, &R.rawstats, err, sizeof err)) {
            fprintf(stderr, "aidnav-verify: %s\n", err);
            return 1;
        }
    verify_sort_raw(&raw);
    R.nfix = raw.nfix;
    R.nhdg = raw.nhdg;
    R.nfilt = filt.n;
    R.nsmooth = smooth.n;
    if (!raw.nfix || !raw.nhdg)
        fprintf(stderr, "aidnav-verify: warning: the mission logs have %zu POSITION_FIX and %zu HEADING "
                "messages: no raw solution\n", raw.nfix, raw.nhdg);
    verify_pick_t *picks = NULL;
    long nbad = 0;
    long np = verify_read_picks(picks_path, &picks, stderr, &nbad, err, sizeof err);
    if (np < 0) {
        fprintf(stderr, "aidnav-verify: %s\n", err);
        return 1;
    }
    R.bad_lines = nbad;
    if (np == 0) {
        fprintf(stderr, "aidnav-verify: %s: no pick at all (%ld bad lines)\n", picks_path, nbad);
        return 1;
    }
    const verify_series_t *best = smooth.n >= 2 ? &smooth : &filt;
    int best_sol = smooth.n >= 2 ? SOL_SMOOTHED : SOL_FILTERED;
    R.best_sol = best_sol;

    /* ---- passes and footprints */
    verify_cover_t cv;
    struct timespec cbuild0, cbuild1;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &cbuild0);
    int built = verify_cover_build(&cv, best, &c);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &cbuild1);
    R.cpu_build_s = (double)(cbuild1.tv_sec - cbuild0.tv_sec) + 1e-9 * (double)(cbuild1.tv_nsec - cbuild0.tv_nsec);
    if (built) {
        fprintf(stderr, "aidnav-verify: %s: the %s track is too short for coverage\n", argv[optind],
                verify_sol_name[best_sol]);
        return 1;
    }
    R.cv = &cv;

    /* ---- georeference */
    verify_pickobs_t *po = calloc((size_t)np, sizeof *po);
    size_t npo = 0;
    if (!po) { fprintf(stderr, "aidnav-verify: out of memory\n"); return 1; }
    for (long i = 0; i < np; i++) {
        verify_rec_t rec;
        verify_pickobs_t *q = &po[npo];
        memset(q, 0, sizeof *q);
        q->pick = picks[i];
        if (!verify_interp(best, picks[i].utime, &rec)) {
            fprintf(stderr, "%s:%d: pick time %lld outside the navigation (%s %lld .. %lld)\n", picks_path,
                    picks[i].line, (long long)picks[i].utime, verify_sol_name[best_sol],
                    (long long)best->r[0].utime, (long long)best->r[best->n - 1].utime);
            R.outside_nav++;
            continue;
        }
        if (verify_raw_at(&raw, &c, picks[i].utime, &rec)) verify_georef(&c, &q->pick, &rec, 0, &q->obs[SOL_RAW]);
        else R.raw_missing++;
        if (verify_interp(&filt, picks[i].utime, &rec))
            verify_georef(&c, &q->pick, &rec, c.heading_sigma, &q->obs[SOL_FILTERED]);
        if (verify_interp(&smooth, picks[i].utime, &rec))
            verify_georef(&c, &q->pick, &rec, c.heading_sigma, &q->obs[SOL_SMOOTHED]);
        q->pass = verify_cover_pass_at(&cv, picks[i].utime);
        if (q->pass < 0) R.picks_in_turns++;
        npo++;
    }
    R.po = po;
    R.npo = npo;
    if (npo == 0) {
        fprintf(stderr, "aidnav-verify: %s: no pick inside the navigation's time span\n", picks_path);
        return 1;
    }

    /* ---- association, objects, pairs */
    void *ctx[2] = {&cv, &c};
    verify_associate(po, npo, &c, best_sol, covers_cb, ctx, &R.assoc);
    R.obj = verify_objects(po, npo, &c, best_sol, &R.nobj);
    if (!R.obj) { fprintf(stderr, "aidnav-verify: out of memory\n"); return 1; }
    for (size_t o = 0; o < R.nobj; o++) {
        verify_object_t *b = &R.obj[o];
        if (isfinite(b->n))
            b->npass = verify_cover_object(&cv, b->n, b->e, c.object_size, c.prism_half_height, b->passes,
                                           b->pass_times, VERIFY_MAX_PASSES_PER_OBJECT);
    }
    verify_xcovtab_t xcov = {0};
    if (xcov_path) {
        if (verify_read_xcov(xcov_path, &xcov, stderr, &R.xcov_bad, err, sizeof err)) {
            fprintf(stderr, "aidnav-verify: %s\n", err);
            return 1;
        }
        R.xcov = &xcov;
        R.xcov_path = xcov_path;
    }
    if (truth_path) {
        long tbad = 0;
        R.ntruth = verify_read_truth(truth_path, R.lat0, R.lon0, &R.truth, stderr, &tbad, err, sizeof err);
        if (R.ntruth < 0) {
            fprintf(stderr, "aidnav-verify: %s\n", err);
            return 1;
        }
        R.truth_bad = tbad;
    }

    /* ---- coverage */
    char path[4200];
    FILE *pairs = NULL;
    if (!no_cov) {
        struct timespec t0, t1, c0, c1, ca, cb;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
#define CPU_S(a, b) ((double)((b).tv_sec - (a).tv_sec) + 1e-9 * (double)((b).tv_nsec - (a).tv_nsec))
        pairs = open_out(out, "overlap_pairs.csv", path, sizeof path);
        if (!pairs) return 1;
        fprintf(pairs, "pass_a,utime_a,side_a,pass_b,utime_b,side_b,penetration_m,mpr_depth_m\n");
        cv.pairs_csv = pairs;
        if (verify_cover_overlap(&cv)) { fprintf(stderr, "aidnav-verify: out of memory\n"); return 1; }
        fclose(pairs);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ca);
        R.cpu_overlap_s = CPU_S(c0, ca);
        FILE *og = open_out(out, "overlap.geojson", path, sizeof path);
        FILE *hg = og ? open_out(out, "holidays.geojson", path, sizeof path) : NULL;
        if (!og || !hg) return 1;
        if (verify_cover_raster(&cv, &c, R.lat0, R.lon0, og, hg)) {
            fprintf(stderr, "aidnav-verify: out of memory (raster)\n");
            return 1;
        }
        fclose(og);
        fclose(hg);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &cb);
        R.cpu_raster_s = CPU_S(ca, cb);
        FILE *pg = open_out(out, "passes.geojson", path, sizeof path);
        if (!pg) return 1;
        verify_cover_passes_geojson(&cv, &c, R.lat0, R.lon0, pg);
        fclose(pg);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
        R.cpu_coverage_s = CPU_S(c0, c1) + R.cpu_build_s;
        R.coverage_s = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
        R.coverage_done = 1;
    }

    /* ---- reports */
    verify_report_compute(&R);
    if (verify_report_write(&R, out)) return 1;
    if (!quiet) verify_report_print(&R, stdout);
    /* a --cross-cov file that matches none of the smoothed pairs was made
     * for other picks: the sigmas fell back to independent, which must not
     * look like success */
    const verify_solstats_t *Ss = &R.st[SOL_SMOOTHED];
    int xcov_unmatched = R.xcov && Ss->npairs > 0 && Ss->xcov_used == 0;
    int xcov_bad = R.xcov_bad > 0 || Ss->xcov_not_pd > 0 || R.st[SOL_RAW].xcov_not_pd > 0;
    if (xcov_unmatched)
        fprintf(stderr, "aidnav-verify: %s: none of the %d smoothed pairs has a row (made for other picks? "
                "aidnav-smooth --picks %s --cross-cov ...): their sigmas assume independence\n", xcov_path,
                Ss->npairs, picks_path);
    int skipped = R.bad_lines > 0 || R.outside_nav > 0 || R.navstats.bad_spans || R.rawstats.bad_spans ||
                  R.navstats.undecodable || R.rawstats.undecodable || R.truth_bad || xcov_unmatched || xcov_bad;
    if (!quiet) verify_report_summary(&R, stderr);
    return skipped ? 3 : 0;
}
