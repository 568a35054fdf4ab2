/*
 * verify_ccdcheck — test helper of tests/python/test_verify.py: libccd's
 * answers through src/verify/verify_ccd.c for polygon pairs, one pair a line
 * on stdin:  nA x1 y1 ... xn yn nB x1 y1 ... (north, east, m; convex)
 * out:       intersect(0/1) depth_m dir_n dir_e mpr_depth_m  (-1 when none)
 *            intersect: verify_ccd_intersect (libccd MPR, a yes confirmed by
 *            GJK); depth: verify_ccd_penetration; mpr_depth: libccd's own.
 *            Last line: "mpr_rejected N".
 */
#include "verify_ccd.h"

#include <stdio.h>
#include <stdlib.h>

static int read_poly(verify_poly_t *p)
{
    if (scanf("%d", &p->n) != 1) return 0;
    if (p->n < 3 || p->n > VERIFY_POLY_MAX) return -1;
    for (int i = 0; i < p->n; i++)
        if (scanf("%lf %lf", &p->x[i], &p->y[i]) != 2) return -1;
    p->h = getenv("CCD_H") ? atof(getenv("CCD_H")) : 1000.0;
    verify_poly_finish(p);
    return 1;
}

int main(void)
{
    verify_poly_t a, b;
    int r;
    while ((r = read_poly(&a)) == 1) {
        if (read_poly(&b) != 1) { fprintf(stderr, "verify_ccdcheck: bad input\n"); return 1; }
        double depth = -1, dir[2] = {0, 0}, mdepth = -1, mdir[2];
        int hit = verify_ccd_intersect(&a, &b);
        if (hit && verify_ccd_penetration(&a, &b, &depth, dir) != 0) depth = -1;
        if (hit && verify_ccd_mpr_depth(&a, &b, &mdepth, mdir) != 0) mdepth = -1;
        printf("%d %.12f %.12f %.12f %.12f\n", hit, depth, dir[0], dir[1], mdepth);
    }
    printf("mpr_rejected %ld\n", verify_ccd_mpr_rejected);
    return r < 0;
}
