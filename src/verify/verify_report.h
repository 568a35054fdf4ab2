/*
 * verify_report.h — Table 3 statistics and aidnav-verify's reports:
 * the table on stdout (the paper's layout), table3.json, table3.md,
 * observations.csv, coverage.json and the summary on stderr.
 */
#ifndef AIDNAV_VERIFY_REPORT_H
#define AIDNAV_VERIFY_REPORT_H

#include "verify.h"
#include "verify_cover.h"

typedef struct {
    int npairs;
    double avg_n, avg_e;          /* m, mean |offset|; offsets below r count r/2 */
    double avg_sig_n, avg_sig_e;  /* m, mean theoretical 1 sigma */
    int within, axes;             /* axis offsets inside 1 sigma, of 2 x pairs */
    double p_axis;                /* 0.6827 */
    int band_lo, band_hi;         /* binomial 95 % band of `within` */
    int mag_within;               /* |d| <= sqrt(trace S) */
    double mag_expected;          /* sum of the exact probabilities */
    double rms_n, rms_e, rms_sig_n, rms_sig_e;
    double nrms;                  /* sqrt(mean((d / sigma)^2)) over both axes */
    int xcov_used;                /* pairs whose offset covariance has the cross terms */
    int xcov_missing;             /* smoothed pairs without a row in the --cross-cov file */
    int xcov_not_pd;              /* pairs whose cross terms left no positive definite
                                     covariance: taken as independent, counted */
    /* truth */
    int ntruth;
    double truth_rms_n, truth_rms_e, truth_pred_n, truth_pred_e;
} verify_solstats_t;

typedef struct {
    const verify_config_t *cfg;
    const char *nav_path, *picks_path;
    double lat0, lon0;
    verify_logstats_t navstats, rawstats;
    size_t nfix, nhdg, nfilt, nsmooth;
    long bad_lines, outside_nav, raw_missing, picks_in_turns;
    int best_sol;
    verify_pickobs_t *po; size_t npo;
    verify_object_t *obj; size_t nobj;
    verify_assoc_stats_t assoc;
    verify_truth_t *truth; long ntruth, truth_bad;
    verify_cover_t *cv;
    const verify_xcovtab_t *xcov; /* aidnav-smooth --cross-cov rows, NULL: none given */
    const char *xcov_path;
    long xcov_bad;                /* bad lines of that file */
    int coverage_done;
    double coverage_s;            /* wall time of overlap + raster + GeoJSON */
    double cpu_build_s, cpu_overlap_s, cpu_raster_s, cpu_coverage_s; /* CPU time (process) */
    verify_solstats_t st[SOL_N];
    double improvement;           /* raw average / smoothed average (N and E averaged) */
} verify_report_t;

void verify_report_compute(verify_report_t *R);
/* The offset covariance [nn, ne, ee] of object b's pair with solution s,
 * with the cross terms where known (raw: the [raw] Markov model; smoothed:
 * the --cross-cov rows; filtered: independent).  *src (may be NULL):
 * 0 independent, 1 cross terms applied, -1 the cross terms were not
 * positive definite and are dropped, -2 smoothed pair without a row.
 * Returns 0, or -1 when the solution misses either observation. */
int verify_pair_cov(const verify_report_t *R, int s, const verify_object_t *b, double C[3], int *src);
int verify_report_write(const verify_report_t *R, const char *dir);
void verify_report_print(const verify_report_t *R, FILE *f);
void verify_report_summary(const verify_report_t *R, FILE *f);

#endif
