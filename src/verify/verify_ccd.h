/*
 * verify_ccd.h — convex footprints and object boxes as libccd objects.
 *
 * A 2-D convex polygon (north, east) extruded vertically to a prism of
 * half height h (a "thick" prism: FIELD-NOTES.md — MPR on thick prisms;
 * GJK/EPA's penetration depth was wrong on thin and rotated prisms).
 * libccd sees the geometry only through the support and center callbacks
 * below.  With h much larger than the polygons, the penetration found is
 * horizontal, and it is the 2-D one of the polygons.
 *
 * Measured against shapely on 20 000 random footprint/box pairs (the test
 * tests/python/test_verify.py repeats it):
 *  - ccdMPRIntersect: 2 false positives in 20 000 (footprints 5-10 cm
 *    apart) when a footprint reached it as its raw, not always convex,
 *    vertex set (centre: the mean of all vertices); none in 60 000 since
 *    the polygons are reduced to their convex hull (verify_poly_finish).
 *    ccdGJKIntersect: none either way.  verify_ccd_intersect takes MPR's
 *    answer and confirms a yes with GJK, as a guard (the count of refused
 *    yeses is kept and reported).
 *  - ccdMPRPenetration's depth equals the minimum translation distance in
 *    only 67 % of the intersecting pairs (EPA: 53 %): MPR reports the
 *    distance to the portal its ray from the centres reaches, which for a
 *    thin footprint crossing another is often not the nearest face.  So
 *    verify_ccd_penetration computes the minimum translation distance
 *    exactly (separating axes of the two convex polygons), and
 *    verify_ccd_mpr_depth keeps libccd's for comparison (overlap_pairs.csv
 *    has both).
 */
#ifndef AIDNAV_VERIFY_CCD_H
#define AIDNAV_VERIFY_CCD_H

#define VERIFY_POLY_MAX 8

typedef struct {
    int n;                          /* vertices; verify_poly_finish keeps their
                                       convex hull, counter-clockwise */
    double x[VERIFY_POLY_MAX];      /* m, north */
    double y[VERIFY_POLY_MAX];      /* m, east */
    double cx, cy;                  /* vertex centroid (interior point) */
    double x0, y0, x1, y1;          /* bounding box */
    double h;                       /* m, half height of the prism */
} verify_poly_t;

/* Fill centroid and bounding box after setting n, x, y, h. */
void verify_poly_finish(verify_poly_t *p);
/* Boxes of the two overlap (closed)? */
int verify_poly_aabb_overlap(const verify_poly_t *a, const verify_poly_t *b);
/* libccd MPR: 1 when the prisms intersect (touching counts as either). */
int verify_ccd_intersect(const verify_poly_t *a, const verify_poly_t *b);
/* Penetration: 0 and the minimum translation distance (m) with its unit
 * direction (n, e: translate b by depth * dir to separate), -1 when disjoint. */
int verify_ccd_penetration(const verify_poly_t *a, const verify_poly_t *b, double *depth,
                           double dir[2]);
/* libccd's ccdMPRPenetration depth and direction (see above), -1 if none. */
int verify_ccd_mpr_depth(const verify_poly_t *a, const verify_poly_t *b, double *depth, double dir[2]);
/* MPR yeses that GJK refused, since the start of the process. */
extern long verify_ccd_mpr_rejected;
/* Point strictly inside or on the polygon (convex, any orientation)? */
int verify_poly_contains(const verify_poly_t *p, double x, double y);
/* Polygon area (m^2), vertices in order. */
double verify_poly_area(const verify_poly_t *p);

#endif
