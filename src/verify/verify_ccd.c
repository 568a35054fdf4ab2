/*
 * verify_ccd.c — libccd support and centre callbacks for extruded convex
 * polygons (verify_ccd.h says what the answers mean).
 */
#include "verify_ccd.h"

#include <math.h>
#include <ccd/ccd.h>

#if !defined(CCD_DOUBLE)
#error "libccd must be built in double precision (Debian's libccd-dev is)"
#endif

void verify_poly_finish(verify_poly_t *p)
{
    double sx = 0, sy = 0;
    p->x0 = p->x1 = p->x[0];
    p->y0 = p->y1 = p->y[0];
    for (int i = 0; i < p->n; i++) {
        sx += p->x[i];
        sy += p->y[i];
        if (p->x[i] < p->x0) p->x0 = p->x[i];
        if (p->x[i] > p->x1) p->x1 = p->x[i];
        if (p->y[i] < p->y0) p->y0 = p->y[i];
        if (p->y[i] > p->y1) p->y1 = p->y[i];
    }
    p->cx = sx / p->n;
    p->cy = sy / p->n;
}

int verify_poly_aabb_overlap(const verify_poly_t *a, const verify_poly_t *b)
{
    return a->x0 <= b->x1 && b->x0 <= a->x1 && a->y0 <= b->y1 && b->y0 <= a->y1;
}

/* Support point of the prism in direction d: the vertex farthest along
 * d's horizontal part, at the top or bottom by the sign of d.z.  libccd
 * works in absolute coordinates; the polygon is offset by its centroid so
 * that the support's arithmetic stays near zero (the footprints sit km
 * from the origin). */
static void support(const void *obj, const ccd_vec3_t *d, ccd_vec3_t *v)
{
    const verify_poly_t *p = obj;
    int best = 0;
    double bd = -INFINITY;
    for (int i = 0; i < p->n; i++) {
        double s = (p->x[i] - p->cx) * d->v[0] + (p->y[i] - p->cy) * d->v[1];
        if (s > bd) { bd = s; best = i; }
    }
    v->v[0] = p->x[best];
    v->v[1] = p->y[best];
    v->v[2] = d->v[2] >= 0 ? p->h : -p->h;
}

static void center(const void *obj, ccd_vec3_t *c)
{
    const verify_poly_t *p = obj;
    c->v[0] = p->cx;
    c->v[1] = p->cy;
    c->v[2] = 0.0;
}

static void setup(ccd_t *ccd)
{
    CCD_INIT(ccd);
    ccd->support1 = support;
    ccd->support2 = support;
    ccd->center1 = center;
    ccd->center2 = center;
    ccd->max_iterations = 200;
    ccd->mpr_tolerance = 1e-9;
}

int verify_ccd_intersect(const verify_poly_t *a, const verify_poly_t *b)
{
    ccd_t ccd;
    setup(&ccd);
    return ccdMPRIntersect(a, b, &ccd);
}

int verify_ccd_penetration(const verify_poly_t *a, const verify_poly_t *b, double *depth, double dir[2])
{
    ccd_t ccd;
    ccd_real_t dp;
    ccd_vec3_t d, pos;
    setup(&ccd);
    if (ccdMPRPenetration(a, b, &ccd, &dp, &d, &pos) != 0) return -1;
    *depth = dp;
    dir[0] = d.v[0];
    dir[1] = d.v[1];
    return 0;
}

int verify_poly_contains(const verify_poly_t *p, double x, double y)
{
    int pos = 0, neg = 0;
    for (int i = 0; i < p->n; i++) {
        int j = (i + 1) % p->n;
        double c = (p->x[j] - p->x[i]) * (y - p->y[i]) - (p->y[j] - p->y[i]) * (x - p->x[i]);
        if (c > 0) pos = 1;
        else if (c < 0) neg = 1;
        if (pos && neg) return 0;
    }
    return 1;
}

double verify_poly_area(const verify_poly_t *p)
{
    double a = 0;
    for (int i = 0; i < p->n; i++) {
        int j = (i + 1) % p->n;
        a += p->x[i] * p->y[j] - p->x[j] * p->y[i];
    }
    return fabs(a) / 2;
}
