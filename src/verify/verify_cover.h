/*
 * verify_cover.h — sidescan coverage and overlap of a track, with a uniform
 * grid broad phase and libccd's MPR narrow phase (verify_ccd.h).
 *
 * 1. The track (one solution, the smoothed one by default) is cut into
 *    segments of segment_s seconds.  A segment turning faster than
 *    pass_turn_rate belongs to no pass; a maximal run of the others is a
 *    pass when it is at least pass_min_length long (a survey line, or a
 *    long transit: the sonar records there too).
 * 2. Each pass segment has two footprints (port, starboard): the convex
 *    quadrilateral between min_range and max_range across track at its two
 *    ends (lever arm applied), extruded to a thick prism.
 * 3. Broad phase: every footprint's bounding box is entered in a uniform
 *    grid (cell about a quarter of the swath width, counting sort: linear in
 *    the number of footprints for a survey of constant line density); a
 *    pair is tested in the one cell that holds the lower-left corner of the
 *    intersection of their boxes, so each pair once.
 * 4. Narrow phase: ccdMPRIntersect, then ccdMPRPenetration for the depth.
 * Memory: the segments and footprints (about 200 B per segment) and the
 * raster of the overlap fraction (5 B per cell).
 */
#ifndef AIDNAV_VERIFY_COVER_H
#define AIDNAV_VERIFY_COVER_H

#include "verify.h"
#include "verify_ccd.h"

typedef struct {
    int64_t t0, t1;       /* utime of the ends */
    double n0, e0, n1, e1, psi0, psi1;
    int pass;             /* -1: turning, or in a run too short */
} verify_seg_t;

typedef struct {
    int64_t t0, t1;
    int seg0, seg1;       /* segment index range [seg0, seg1] */
    double psi;           /* mean heading (rad) */
    double length;        /* m */
} verify_pass_t;

typedef struct {
    verify_poly_t poly;
    int seg, side;        /* side -1 port, +1 starboard */
} verify_fp_t;

/* A pair of passes whose footprints overlap, with their segment pairs. */
typedef struct {
    int a, b;             /* pass indices, a < b */
    long pairs;           /* overlapping segment-footprint pairs */
    int64_t ta0, ta1, tb0, tb1;  /* time spans of the overlapping segments */
    double depth_max, depth_sum; /* m, penetration */
} verify_passpair_t;

typedef struct {
    verify_seg_t *seg; size_t nseg;
    verify_pass_t *pass; size_t npass;
    verify_fp_t *fp; size_t nfp;
    verify_passpair_t *pp; size_t npp, cappp;
    long seg_pairs;       /* overlapping footprint pairs of different passes */
    long broad_candidates, narrow_tests;
    FILE *pairs_csv;      /* optional: every overlapping segment pair */
    /* raster */
    double covered_m2, twice_m2, holiday_m2;
    long holiday_polys;
    double cell;
    /* grid of the broad phase */
    double gx0, gy0, gcell;
    int gnx, gny;
    int *gstart, *gitem;  /* CSR: cell c holds gitem[gstart[c] .. gstart[c+1]) */
} verify_cover_t;

/* Steps 1-2 from a solution. */
int verify_cover_build(verify_cover_t *cv, const verify_series_t *s, const verify_config_t *c);
/* Steps 3-4: pass pairs (and every segment pair to cv->pairs_csv if set). */
int verify_cover_overlap(verify_cover_t *cv);
/* The passes whose footprints meet a box of side `size` at (n, e): pass
 * indices (ascending, unique) and for each the time of the first segment
 * that does, up to max; the count. */
int verify_cover_object(const verify_cover_t *cv, double n, double e, double size,
                        double half_height, int *passes, int64_t *times, int max);
/* Pass of a time (the segment holding it), -1 if none. */
int verify_cover_pass_at(const verify_cover_t *cv, int64_t t);
/* Raster: covered area, area seen by two passes or more, holidays (gaps
 * between passes, enclosed along north or east within 2 max_range) as
 * GeoJSON (overlap and holiday polygons, lon/lat) to the two files. */
int verify_cover_raster(verify_cover_t *cv, const verify_config_t *c, double lat0, double lon0,
                        FILE *overlap_geojson, FILE *holiday_geojson);
/* Swath polygons per pass and side as GeoJSON. */
void verify_cover_passes_geojson(const verify_cover_t *cv, const verify_config_t *c,
                                 double lat0, double lon0, FILE *f);
void verify_cover_free(verify_cover_t *cv);

#endif
