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
 * What ccdMPRPenetration returns (libccd 2.1, mpr.c): MPR casts the ray
 * from an interior point of the Minkowski difference A - B (center1 -
 * center2) through the origin, finds the portal (face of A - B) the ray
 * leaves through, and returns the distance from the origin to that face
 * and the face normal.  That is the penetration along the centres'
 * direction's exit face, an upper bound of the minimum translation
 * distance, equal to it whenever the exit face is the nearest one (e.g.
 * footprints that overlap by a band, the case of adjacent lines).  The test
 * oracle (tests/python/test_verify.py) computes both with shapely.
 */
#ifndef AIDNAV_VERIFY_CCD_H
#define AIDNAV_VERIFY_CCD_H

#define VERIFY_POLY_MAX 8

typedef struct {
    int n;                          /* vertices, convex (any order) */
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
/* libccd MPR penetration: 0 and depth (m) / unit direction (n, e) when they
 * intersect, -1 when not. */
int verify_ccd_penetration(const verify_poly_t *a, const verify_poly_t *b, double *depth,
                           double dir[2]);
/* Point strictly inside or on the polygon (convex, any orientation)? */
int verify_poly_contains(const verify_poly_t *p, double x, double y);
/* Polygon area (m^2), vertices in order. */
double verify_poly_area(const verify_poly_t *p);

#endif
