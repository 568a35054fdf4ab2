/*
 * smooth_crosscov.h — aidnav-smooth --picks PICKS.csv --cross-cov OUT.csv
 * (issue 12): the cross-covariance of the smoothed errors at the epochs of
 * two sonar picks, for aidnav-verify's offset covariance
 * Pa + Pb - Cab - Cab' (docs/VERIFY.md, "Cross-covariance").
 *
 * For picks a < b (by utime) in one segment, at the smoothed epochs nearest
 * their utimes (ties: the earlier epoch),
 *     Cab = Cov(err_s(a), err_s(b)) = G_a G_{a+1} ... G_{b-1} P_s(b)
 * (RTS gains of every record between them, lib/aidnav.h aidnav_smooth_hook).
 * During the backward pass each pick b that has an earlier pick at least
 * min_sep before it carries M = the (p_N, p_E, psi) columns of P_s(b), 7 x 3,
 * M <- G_k M at every earlier record, and at the epoch of every earlier pick
 * a with utime_b - utime_a >= min_sep the (p_N, p_E, psi) rows of M are one
 * row of the file.  The products are grouped: between two pick epochs the
 * gains are multiplied into one 7 x 7 Phi = G_k ... G_{j-1} (343 multiply-
 * adds per record, however many carries), and the carries are updated
 * M <- Phi M only at pick epochs.  Carries live within one segment (pairs across a reset
 * are uncorrelated: not written) and are at most one per pick: memory does
 * not grow with the mission.  Retirement (retire > 0): a carry whose 21
 * correlation coefficients M_ij / sqrt(P_s(k)_ii P_s(b)_jj) are all below
 * `retire` at a pick epoch k (after its rows are written) is dropped; its later pairs are not written
 * (negligible) and are counted.  retire = 0: exact, never dropped.
 *
 * Picks are read with aidnav-verify's parser (src/verify/verify_io.c): a bad
 * line is reported as PICKS:LINE: reason, skipped and counted.  A pick
 * outside every segment's smoothed span (the epochs written as NAV_SMOOTHED:
 * a segment's epochs before its first DEPTH sample are not) is skipped and
 * counted.  Both are faults of the run (exit 3).
 *
 * The file (written as OUT.partial, renamed when the run succeeds):
 *   # aidnav-smooth cross-covariance of smoothed errors (...)
 *   utime_a,utime_b,epoch_utime_a,epoch_utime_b,c_nn,c_ne,c_npsi,c_en,c_ee,c_epsi,c_psin,c_psie,c_psipsi
 * one row per pair, c_xy = Cov(error of x at epoch a, error of y at epoch b),
 * x, y in n (north, m), e (east, m), psi (heading, rad); %.17g.
 */
#ifndef AIDNAV_SMOOTH_CROSSCOV_H
#define AIDNAV_SMOOTH_CROSSCOV_H

#include <stdint.h>
#include <stdio.h>

#include "aidnav.h"

#define SMOOTH_XCOV_MIN_SEP_DEFAULT 1800.0   /* s: aidnav-verify's --min-separation */
#define SMOOTH_XCOV_RETIRE_DEFAULT 1e-6      /* correlation below which a carry is dropped */

typedef struct {
    int64_t epoch;                 /* us: the smoothed epoch nearest the pick */
    int seg;                       /* its segment (0-based); -1 not (yet) in one */
    int done;                      /* its epoch has been met in the backward pass */
} smooth_xcov_pick_t;

typedef struct {
    int active;                    /* --cross-cov given */
    const char *picks_path, *out_path;
    double min_sep_s, retire;
    int64_t min_sep_us;
    char tmp[1100];                /* OUT.partial */
    /* the picks, sorted by (utime, line) */
    void *pk;                      /* verify_pick_t[np] (src/verify/verify.h) */
    smooth_xcov_pick_t *st;
    long np, nbad;
    long cursor;                   /* the first pick not yet given an epoch */
    /* the carries of the segment being smoothed: M as 7 rows of 3 * cap
     * columns (carry c in columns 3c .. 3c+2), T the product's scratch */
    long cap, nc;
    double *M, *T;
    long *cpick;                   /* the pick of carry c */
    double *cvar;                  /* P_s(b) of its 3 columns' states (3 per carry) */
    double Phi[NAV7_N * NAV7_N];   /* G_k ... G_{j-1} since the last pick epoch j */
    int phi_set;                   /* 0: Phi is the identity */
    long hi;                       /* backward pass: the latest pick not yet met */
    int seg;                       /* segments smoothed so far */
    long seg_first, seg_last;      /* picks [seg_first, seg_last] in this segment */
    FILE *rows;                    /* rows so far (unlinked temporary) */
    /* counts */
    uint64_t pairs, self_pairs, retired, pairs_retired, outside, carries_max;
    char err[1400];
} smooth_xcov_t;

/* Read the picks (bad lines to `bad`, counted) and prepare.  0, or -1 with
 * xc->err set (unreadable file, no header, no valid pick). */
int smooth_xcov_open(smooth_xcov_t *xc, const char *picks, const char *out, double min_sep_s,
                     double retire, FILE *bad);
/* The backward pass of one segment: aidnav_smooth (xc inactive) or
 * aidnav_smooth_hook carrying the picks' matrices.  side: the segment's
 * side file at its start (one navd_side_t per epoch, for the epochs' times;
 * left at its start again).  AIDNAV_E_CALLBACK with xc->err set on a
 * failure of the cross-covariance (and cb's own AIDNAV_E_CALLBACK). */
aidnav_status_t smooth_xcov_smooth(smooth_xcov_t *xc, aidnav_t *nav, FILE *side,
                                   aidnav_solution_fn cb, void *ctx);
/* After the last segment: count the picks outside, write OUT.partial.  0/-1. */
int smooth_xcov_close(smooth_xcov_t *xc);
/* Rename OUT.partial into place.  0/-1. */
int smooth_xcov_commit(smooth_xcov_t *xc);
/* Remove OUT.partial (failure). */
void smooth_xcov_abort(smooth_xcov_t *xc);
/* Fault lines of the run (bad pick lines, picks outside): how many, into
 * lines[max][200]. */
int smooth_xcov_faults(const smooth_xcov_t *xc, char lines[][200], int max);
/* One summary line. */
void smooth_xcov_summary(const smooth_xcov_t *xc, FILE *f);

#endif /* AIDNAV_SMOOTH_CROSSCOV_H */
