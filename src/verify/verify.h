/*
 * verify.h — aidnav-verify: truth-free verification of a navigation
 * solution from seabed objects mapped twice (the paper's Section VI /
 * Table 3) and sidescan coverage/overlap with libccd.
 *
 * Stages (each in its own file):
 *   verify_io.c     inputs: the NAV log (NAV_FILTERED, NAV_SMOOTHED), the
 *                   mission logs (POSITION_FIX, HEADING: the raw solution),
 *                   the picks CSV, the objects-truth CSV, the INI config.
 *                   Logs go through src/common/lcmlog (resynchronising) and
 *                   the lcm-gen decoders (smooth_decode, verify_decode).
 *   verify_geo.c    interpolation of a solution at a pick time and the
 *                   georeferencing of a pick with its 2x2 covariance.
 *   verify_cover.c  passes, swath footprints of 1 s segments, the broad
 *                   phase (uniform grid) and libccd's MPR narrow phase:
 *                   passes over objects, automatic association, overlapping
 *                   segment pairs, overlap fraction, holidays (GeoJSON).
 *   verify_table3.c grouping, pairing, Table 3 (text, JSON, Markdown).
 *
 * Frames: north/east metres in the NAV log's local frame (docs/MODEL.md
 * §8, the origin of its first record); body x forward, y starboard; angles
 * in radians; times int64 us (utime).  Memory: the tool keeps the solutions
 * (about 56 B per record and solution) and the segments in heap arrays; it
 * is not the core, so it may.
 */
#ifndef AIDNAV_VERIFY_H
#define AIDNAV_VERIFY_H

#include <stdint.h>
#include <stdio.h>

enum { SOL_RAW = 0, SOL_FILTERED, SOL_SMOOTHED, SOL_N };
extern const char *const verify_sol_name[SOL_N];

/* One record of a solution, in the NAV log's local frame. */
typedef struct {
    int64_t utime;
    double n, e;          /* m */
    double psi;           /* rad, true heading */
    double sn, se;        /* m, 1 sigma */
    double spsi;          /* rad, 1 sigma */
} verify_rec_t;

typedef struct {
    verify_rec_t *r;
    size_t n, cap;
} verify_series_t;

/* Raw measurements: fixes (local metres, white sigma per axis) and the
 * compass (true heading = magnetic + declination). */
typedef struct {
    int64_t utime;
    double n, e;          /* m, local */
    double white_n, white_e; /* m, the fix's white sigma */
} verify_fix_t;

typedef struct {
    int64_t utime;
    double psi;           /* rad, true */
} verify_hdg_t;

typedef struct {
    verify_fix_t *fix; size_t nfix, capfix;
    verify_hdg_t *hdg; size_t nhdg, caphdg;
    uint64_t fixes_unordered, headings_unordered;
} verify_raw_t;

typedef struct {
    /* [sonar] */
    double lever_x, lever_y;          /* m, body: sonar position from the reference point */
    double min_range, max_range;      /* m, horizontal across-track swath limits per side */
    /* [pick] */
    double range_sigma, along_sigma, altitude_sigma; /* m */
    double resolution;                /* m: offsets below are "< r", averaged r/2 */
    /* [raw] the unfiltered data set's uncertainty (DESIGN.md error model) */
    double fix_white, fix_slant_k, fix_colored; /* m, -, m */
    double compass_white, compass_colored;      /* rad */
    double fix_tau, compass_tau;                 /* s, time constants of the colored parts */
    double raw_cross_cov;                        /* 1: the colored parts correlate the two
                                                    raw observations of a pair; 0: independent */
    double declination;                          /* rad, true = magnetic + this */
    /* [verify] */
    double min_separation;            /* s, between the two paired observations */
    double heading_sigma;             /* rad; > 0 overrides filtered/smoothed heading sigma */
    double segment_s;                 /* s, track segment of the coverage */
    double object_size;               /* m, side of the box of an object without a size */
    double pass_turn_rate;            /* rad/s: faster turning is not a pass */
    double pass_min_length;           /* m: shorter straight runs are not passes */
    double cell;                      /* m, raster of the overlap fraction and holidays */
    double assoc_gate;                /* chi-square (2 dof) gate of automatic association */
    double prism_half_height;         /* m, half height of the extruded prisms */
} verify_config_t;

void verify_config_default(verify_config_t *c);
int verify_config_load(verify_config_t *c, const char *path, char *err, size_t errlen);
void verify_config_print(const verify_config_t *c, FILE *f);

/* A sonar target pick (the CSV contract). */
typedef struct {
    char id[64];          /* "" = unlabelled */
    int64_t utime;
    int side;             /* -1 port, +1 starboard */
    double slant, altitude, along; /* m */
    int line;             /* line number in the CSV */
} verify_pick_t;

/* A pick georeferenced with one solution. */
typedef struct {
    int ok;               /* 0: the solution does not cover the pick time */
    double n, e;          /* m, object position */
    double C[3];          /* covariance [nn, ne, ee] (m^2) */
    double psi;           /* rad, heading used */
    double g[2];          /* m/rad, d(n, e)/d psi: the heading's lever */
    double hk;            /* heading sigma used / the solution's own (1 unless overridden) */
} verify_obs_t;

typedef struct {
    verify_pick_t pick;
    verify_obs_t obs[SOL_N];
    int pass;             /* verify_cover's pass index, -1 in a turn */
    int object;           /* index into the object list */
    char assoc_id[64];    /* id after association (= pick id when labelled) */
} verify_pickobs_t;

/* An object truth row (simulation). */
typedef struct {
    char id[64];
    double lat, lon, n, e, size;
} verify_truth_t;

/* ---- verify_io.c ---- */
typedef struct {
    uint64_t bad_spans, bad_bytes, undecodable, events;
} verify_logstats_t;

int verify_read_nav(const char *path, verify_series_t *filt, verify_series_t *smooth,
                    double *lat0, double *lon0, verify_logstats_t *st, char *err, size_t errlen);
int verify_read_raw(const char *path, const verify_config_t *c, double lat0, double lon0,
                    verify_raw_t *raw, verify_logstats_t *st, char *err, size_t errlen);
void verify_sort_raw(verify_raw_t *raw);
/* Picks: every bad line reported to `bad` as "file:line: reason" and
 * counted; returns the number of good picks, or -1 (err) when the file
 * cannot be read or has no header. */
long verify_read_picks(const char *path, verify_pick_t **out, FILE *bad, long *nbad,
                       char *err, size_t errlen);
long verify_read_truth(const char *path, double lat0, double lon0, verify_truth_t **out,
                       FILE *bad, long *nbad, char *err, size_t errlen);
void verify_latlon_to_local(double lat0, double lon0, double lat, double lon,
                            double *n, double *e);
void verify_local_to_latlon(double lat0, double lon0, double n, double e,
                            double *lat, double *lon);

/* Cross-covariance of the smoothed errors at two pick times (aidnav-smooth
 * --cross-cov): X[3 i + j] = Cov(error i at a, error j at b), i, j in
 * (north m, east m, heading rad).  Sorted by (utime_a, utime_b). */
typedef struct {
    int64_t utime_a, utime_b;
    double X[9];
} verify_xcov_t;

typedef struct {
    verify_xcov_t *x;
    size_t n;
} verify_xcovtab_t;

/* Read the cross-covariance CSV: bad lines reported to `bad` as
 * "file:line: reason" and counted; 0, or -1 (err) when the file cannot be
 * read or has no header. */
int verify_read_xcov(const char *path, verify_xcovtab_t *t, FILE *bad, long *nbad,
                     char *err, size_t errlen);
/* The entry for the pair (a, b), NULL when the file has none. */
const verify_xcov_t *verify_xcov_find(const verify_xcovtab_t *t, int64_t a, int64_t b);

/* ---- verify_geo.c ---- */
/* Interpolate a series at t: 1, or 0 when t is outside its span. */
int verify_interp(const verify_series_t *s, int64_t t, verify_rec_t *out);
/* The raw solution at t (fixes and compass interpolated; the white parts
 * of their variances scaled by (1-a)^2 + a^2 of the interpolation): 1 or 0. */
int verify_raw_at(const verify_raw_t *raw, const verify_config_t *c, int64_t t,
                  verify_rec_t *out);
/* Georeference a pick with one solution record (covariance: the record's
 * position sigmas, heading sigma times the lever, the pick's noise). */
void verify_georef(const verify_config_t *c, const verify_pick_t *p, const verify_rec_t *r,
                   double heading_sigma_override, verify_obs_t *o);
/* Cov(object a, object b) (2x2 [nn, ne, en, ee]) of two georeferenced
 * observations whose solution errors (north, east, heading) have the
 * cross-covariance X (3x3, row a, column b): J_a X J_b' with
 * J = [1 0 g_n; 0 1 g_e], the heading rows and columns scaled by hk.  The
 * picks' own noises are independent. */
void verify_obs_crosscov(const verify_obs_t *a, const verify_obs_t *b, const double X[9], double out[4]);
/* The raw solution's cross-covariance at two times dt apart (s): the
 * colored fix and compass errors, first-order Markov ([raw] model). */
void verify_raw_xcov(const verify_config_t *c, double dt, double X[9]);


/* ---- verify_table3.c ---- */
#define VERIFY_MAX_PASSES_PER_OBJECT 64

typedef struct {
    char id[64];
    int auto_id;          /* 1: named by automatic association */
    int *obs; int nobs;   /* indices into the pick observations, time order */
    double n, e;          /* m, mean of its smoothed observations */
    int pair_a, pair_b;   /* the paired observations (-1: none) */
    const char *unpaired; /* why not paired */
    int npass;            /* passes whose footprint covers it (smoothed box) */
    int passes[VERIFY_MAX_PASSES_PER_OBJECT];
    int64_t pass_times[VERIFY_MAX_PASSES_PER_OBJECT];
    int truth;            /* index into the truth, -1 */
} verify_object_t;

typedef struct {
    long assoc_links, assoc_conflicts, unlabelled;
} verify_assoc_stats_t;

struct verify_cover_s;
/* Automatic association: unlabelled picks joined to each other and to the
 * labelled objects (verify_table3.c states the rule); ids written to
 * assoc_id.  `covers(ctx, n, e, passes, max)` lists the passes whose
 * footprints meet the object box at (n, e). */
typedef int (*verify_covers_fn)(void *ctx, double n, double e, int *passes, int64_t *times, int max);
void verify_associate(verify_pickobs_t *po, size_t npo, const verify_config_t *c, int best_sol,
                      verify_covers_fn covers, void *ctx, verify_assoc_stats_t *st);
/* Group by assoc_id, pair, and return the objects (time order of first sight). */
verify_object_t *verify_objects(verify_pickobs_t *po, size_t npo, const verify_config_t *c,
                                int best_sol, size_t *nobj);
/* P(|d| <= R) for d ~ N(0, C), C = [nn, ne, ee] (exact, by quadrature). */
double verify_p_within_radius(const double C[3], double R);

#endif /* AIDNAV_VERIFY_H */
