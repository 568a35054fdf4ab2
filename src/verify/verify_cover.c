/*
 * verify_cover.c — passes, footprints, the grid broad phase, libccd's
 * narrow phase, the raster of the overlap fraction and the holidays
 * (verify_cover.h states the method).
 */
#include "verify_cover.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static double wrap_pi(double a)
{
    a = fmod(a + M_PI, 2.0 * M_PI);
    if (a < 0) a += 2.0 * M_PI;
    return a - M_PI;
}

/* ------------------------------------------------------------ steps 1-2 */
static void footprint_(verify_poly_t *p, const verify_seg_t *s, const verify_config_t *c, int side);

/* Corners of a segment's footprint on one side, as a ring: end 0 inner,
 * end 0 outer, end 1 outer, end 1 inner. */
static void footprint_corners(const verify_seg_t *s, const verify_config_t *c, int side, double x[4], double y[4])
{
    verify_poly_t p;
    footprint_(&p, s, c, side);
    for (int i = 0; i < 4; i++) { x[i] = p.x[i]; y[i] = p.y[i]; }
}

static void footprint(verify_poly_t *p, const verify_seg_t *s, const verify_config_t *c, int side)
{
    footprint_(p, s, c, side);
    p->h = c->prism_half_height;
    verify_poly_finish(p);
}

static void footprint_(verify_poly_t *p, const verify_seg_t *s, const verify_config_t *c, int side)
{
    /* sonar position and starboard unit vector (-sin psi, cos psi) at both ends */
    double ends[2][3] = {{s->n0, s->e0, s->psi0}, {s->n1, s->e1, s->psi1}};
    p->n = 4;
    for (int k = 0; k < 2; k++) {
        double cs = cos(ends[k][2]), sn = sin(ends[k][2]);
        double on = ends[k][0] + cs * c->lever_x - sn * c->lever_y;
        double oe = ends[k][1] + sn * c->lever_x + cs * c->lever_y;
        double r_in = side * c->min_range, r_out = side * c->max_range;
        /* order: end0 inner, end0 outer, end1 outer, end1 inner (a ring) */
        int i_in = k == 0 ? 0 : 3, i_out = k == 0 ? 1 : 2;
        p->x[i_in] = on - sn * r_in;
        p->y[i_in] = oe + cs * r_in;
        p->x[i_out] = on - sn * r_out;
        p->y[i_out] = oe + cs * r_out;
    }
}

int verify_cover_build(verify_cover_t *cv, const verify_series_t *s, const verify_config_t *c)
{
    memset(cv, 0, sizeof *cv);
    if (s->n < 2) return -1;
    int64_t dt = (int64_t)llround(c->segment_s * 1e6);
    int64_t t0 = s->r[0].utime, t1 = s->r[s->n - 1].utime;
    size_t nseg = (size_t)((t1 - t0) / dt);
    if (nseg == 0) return -1;
    cv->seg = calloc(nseg, sizeof *cv->seg);
    cv->pass = calloc(nseg / 2 + 1, sizeof *cv->pass);
    if (!cv->seg || !cv->pass) return -1;
    cv->nseg = nseg;
    verify_rec_t a, b;
    verify_interp(s, t0, &a);
    for (size_t k = 0; k < nseg; k++) {
        int64_t tb = t0 + (int64_t)(k + 1) * dt;
        verify_interp(s, tb, &b);
        verify_seg_t *g = &cv->seg[k];
        g->t0 = a.utime; g->t1 = b.utime;
        g->n0 = a.n; g->e0 = a.e; g->psi0 = a.psi;
        g->n1 = b.n; g->e1 = b.e; g->psi1 = b.psi;
        double rate = fabs(wrap_pi(b.psi - a.psi)) / ((double)(b.utime - a.utime) * 1e-6);
        g->pass = rate <= c->pass_turn_rate ? 0 : -1;
        a = b;
    }
    /* passes: runs of straight segments, long enough */
    size_t k = 0;
    while (k < nseg) {
        if (cv->seg[k].pass < 0) { k++; continue; }
        size_t j = k;
        double len = 0, sx = 0, sy = 0;
        while (j < nseg && cv->seg[j].pass >= 0) {
            verify_seg_t *g = &cv->seg[j];
            len += hypot(g->n1 - g->n0, g->e1 - g->e0);
            sx += cos(g->psi0);
            sy += sin(g->psi0);
            j++;
        }
        int id = -1;
        if (len >= c->pass_min_length) {
            id = (int)cv->npass++;
            verify_pass_t *p = &cv->pass[id];
            p->seg0 = (int)k; p->seg1 = (int)j - 1;
            p->t0 = cv->seg[k].t0; p->t1 = cv->seg[j - 1].t1;
            p->psi = atan2(sy, sx);
            p->length = len;
        }
        for (size_t i = k; i < j; i++) cv->seg[i].pass = id;
        k = j;
    }
    /* footprints of pass segments */
    size_t nfp = 0;
    for (k = 0; k < nseg; k++) if (cv->seg[k].pass >= 0) nfp += 2;
    cv->fp = malloc((nfp ? nfp : 1) * sizeof *cv->fp);
    if (!cv->fp) return -1;
    for (k = 0; k < nseg; k++) {
        if (cv->seg[k].pass < 0) continue;
        for (int side = -1; side <= 1; side += 2) {
            verify_fp_t *f = &cv->fp[cv->nfp++];
            footprint(&f->poly, &cv->seg[k], c, side);
            f->seg = (int)k;
            f->side = side;
        }
    }
    /* broad-phase grid: cell a quarter of the swath width (>= 2 m) */
    if (cv->nfp) {
        double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
        for (size_t i = 0; i < cv->nfp; i++) {
            const verify_poly_t *p = &cv->fp[i].poly;
            x0 = fmin(x0, p->x0); y0 = fmin(y0, p->y0);
            x1 = fmax(x1, p->x1); y1 = fmax(y1, p->y1);
        }
        double cell = fmax((c->max_range - c->min_range) / 4.0, 2.0);
        /* bound the grid's size: at most 1e7 cells */
        while (((x1 - x0) / cell + 2) * ((y1 - y0) / cell + 2) > 1e7) cell *= 2;
        cv->gx0 = x0; cv->gy0 = y0; cv->gcell = cell;
        cv->gnx = (int)((x1 - x0) / cell) + 1;
        cv->gny = (int)((y1 - y0) / cell) + 1;
        size_t ncell = (size_t)cv->gnx * (size_t)cv->gny;
        cv->gstart = calloc(ncell + 1, sizeof *cv->gstart);
        if (!cv->gstart) return -1;
        size_t total = 0;
        for (int pass = 0; pass < 2; pass++) {
            for (size_t i = 0; i < cv->nfp; i++) {
                const verify_poly_t *p = &cv->fp[i].poly;
                int ix0 = (int)((p->x0 - x0) / cell), ix1 = (int)((p->x1 - x0) / cell);
                int iy0 = (int)((p->y0 - y0) / cell), iy1 = (int)((p->y1 - y0) / cell);
                for (int ix = ix0; ix <= ix1; ix++)
                    for (int iy = iy0; iy <= iy1; iy++) {
                        size_t cidx = (size_t)ix * (size_t)cv->gny + (size_t)iy;
                        if (pass == 0) { cv->gstart[cidx + 1]++; total++; }
                        else cv->gitem[cv->gstart[cidx]++] = (int)i;
                    }
            }
            if (pass == 0) {
                for (size_t ci = 0; ci < ncell; ci++) cv->gstart[ci + 1] += cv->gstart[ci];
                cv->gitem = malloc((total ? total : 1) * sizeof *cv->gitem);
                if (!cv->gitem) return -1;
            } else {
                /* the fill advanced each start to the next cell's: shift back */
                for (size_t ci = ncell; ci > 0; ci--) cv->gstart[ci] = cv->gstart[ci - 1];
                cv->gstart[0] = 0;
            }
        }
    }
    return 0;
}

int verify_cover_pass_at(const verify_cover_t *cv, int64_t t)
{
    if (!cv->nseg || t < cv->seg[0].t0 || t > cv->seg[cv->nseg - 1].t1) return -1;
    int64_t dt = cv->seg[0].t1 - cv->seg[0].t0;
    size_t k = (size_t)((t - cv->seg[0].t0) / dt);
    if (k >= cv->nseg) k = cv->nseg - 1;
    return cv->seg[k].pass;
}

/* ------------------------------------------------------------ steps 3-4 */
static verify_passpair_t *passpair(verify_cover_t *cv, int a, int b)
{
    /* pairs arrive grouped loosely; a linear probe of the last few is
     * enough most of the time, else a full scan (pass pairs are few) */
    for (size_t i = cv->npp; i-- > 0;)
        if (cv->pp[i].a == a && cv->pp[i].b == b) return &cv->pp[i];
    if (cv->npp == cv->cappp) {
        size_t cap = cv->cappp ? 2 * cv->cappp : 256;
        verify_passpair_t *p = realloc(cv->pp, cap * sizeof *p);
        if (!p) return NULL;
        cv->pp = p;
        cv->cappp = cap;
    }
    verify_passpair_t *p = &cv->pp[cv->npp++];
    memset(p, 0, sizeof *p);
    p->a = a;
    p->b = b;
    p->ta0 = p->tb0 = INT64_MAX;
    p->ta1 = p->tb1 = INT64_MIN;
    return p;
}

int verify_cover_overlap(verify_cover_t *cv)
{
    int *last = NULL;   /* per pass pair lookup cache: pass b -> pp index, per a */
    (void)last;
    for (int ix = 0; ix < cv->gnx; ix++)
        for (int iy = 0; iy < cv->gny; iy++) {
            size_t cidx = (size_t)ix * (size_t)cv->gny + (size_t)iy;
            int s0 = cv->gstart[cidx], s1 = cv->gstart[cidx + 1];
            double cx0 = cv->gx0 + ix * cv->gcell, cy0 = cv->gy0 + iy * cv->gcell;
            for (int i = s0; i < s1; i++) {
                const verify_fp_t *fa = &cv->fp[cv->gitem[i]];
                int pa = cv->seg[fa->seg].pass;
                for (int j = i + 1; j < s1; j++) {
                    const verify_fp_t *fb = &cv->fp[cv->gitem[j]];
                    int pb = cv->seg[fb->seg].pass;
                    if (pa == pb) continue;
                    cv->broad_candidates++;
                    if (!verify_poly_aabb_overlap(&fa->poly, &fb->poly)) continue;
                    /* test the pair only in the cell holding the lower corner
                     * of the boxes' intersection */
                    double lx = fmax(fa->poly.x0, fb->poly.x0), ly = fmax(fa->poly.y0, fb->poly.y0);
                    int jx = (int)((lx - cv->gx0) / cv->gcell), jy = (int)((ly - cv->gy0) / cv->gcell);
                    if (jx != ix || jy != iy) {
                        (void)cx0; (void)cy0;
                        continue;
                    }
                    cv->narrow_tests++;
                    if (!verify_ccd_intersect(&fa->poly, &fb->poly)) continue;
                    double depth = 0, dir[2] = {0, 0}, mdepth = -1, mdir[2];
                    if (verify_ccd_penetration(&fa->poly, &fb->poly, &depth, dir) != 0) depth = 0;
                    if (cv->pairs_csv && verify_ccd_mpr_depth(&fa->poly, &fb->poly, &mdepth, mdir) != 0) mdepth = -1;
                    cv->seg_pairs++;
                    const verify_fp_t *f1 = pa < pb ? fa : fb, *f2 = pa < pb ? fb : fa;
                    int a = pa < pb ? pa : pb, b = pa < pb ? pb : pa;
                    verify_passpair_t *pp = passpair(cv, a, b);
                    if (!pp) return -1;
                    const verify_seg_t *g1 = &cv->seg[f1->seg], *g2 = &cv->seg[f2->seg];
                    pp->pairs++;
                    if (g1->t0 < pp->ta0) pp->ta0 = g1->t0;
                    if (g1->t1 > pp->ta1) pp->ta1 = g1->t1;
                    if (g2->t0 < pp->tb0) pp->tb0 = g2->t0;
                    if (g2->t1 > pp->tb1) pp->tb1 = g2->t1;
                    if (depth > pp->depth_max) pp->depth_max = depth;
                    pp->depth_sum += depth;
                    if (cv->pairs_csv)
                        fprintf(cv->pairs_csv, "%d,%lld,%s,%d,%lld,%s,%.6f,%.6f\n", a, (long long)g1->t0,
                                f1->side < 0 ? "port" : "starboard", b, (long long)g2->t0,
                                f2->side < 0 ? "port" : "starboard", depth, mdepth);
                }
            }
        }
    return 0;
}

int verify_cover_object(const verify_cover_t *cv, double n, double e, double size,
                        double half_height, int *passes, int64_t *times, int max)
{
    verify_poly_t box;
    double h = size / 2;
    box.n = 4;
    box.x[0] = n - h; box.y[0] = e - h;
    box.x[1] = n + h; box.y[1] = e - h;
    box.x[2] = n + h; box.y[2] = e + h;
    box.x[3] = n - h; box.y[3] = e + h;
    box.h = half_height;
    verify_poly_finish(&box);
    int cnt = 0;
    if (!cv->gnx) return 0;
    int ix0 = (int)floor((box.x0 - cv->gx0) / cv->gcell), ix1 = (int)floor((box.x1 - cv->gx0) / cv->gcell);
    int iy0 = (int)floor((box.y0 - cv->gy0) / cv->gcell), iy1 = (int)floor((box.y1 - cv->gy0) / cv->gcell);
    if (ix0 < 0) ix0 = 0;
    if (iy0 < 0) iy0 = 0;
    if (ix1 >= cv->gnx) ix1 = cv->gnx - 1;
    if (iy1 >= cv->gny) iy1 = cv->gny - 1;
    for (int ix = ix0; ix <= ix1; ix++)
        for (int iy = iy0; iy <= iy1; iy++) {
            size_t cidx = (size_t)ix * (size_t)cv->gny + (size_t)iy;
            for (int i = cv->gstart[cidx]; i < cv->gstart[cidx + 1]; i++) {
                const verify_fp_t *f = &cv->fp[cv->gitem[i]];
                int p = cv->seg[f->seg].pass, k;
                if (!verify_poly_aabb_overlap(&box, &f->poly)) continue;
                for (k = 0; k < cnt; k++) if (passes[k] == p) break;
                if (k < cnt && times[k] <= cv->seg[f->seg].t0) continue;
                if (!verify_ccd_intersect(&box, &f->poly)) continue;
                if (k < cnt) { times[k] = cv->seg[f->seg].t0; continue; }
                if (cnt < max) {
                    passes[cnt] = p;
                    times[cnt] = cv->seg[f->seg].t0;
                    cnt++;
                }
            }
        }
    /* ascending pass order */
    for (int i = 1; i < cnt; i++)
        for (int j = i; j > 0 && passes[j] < passes[j - 1]; j--) {
            int tp = passes[j]; passes[j] = passes[j - 1]; passes[j - 1] = tp;
            int64_t tt = times[j]; times[j] = times[j - 1]; times[j - 1] = tt;
        }
    return cnt;
}

/* ------------------------------------------------------------ raster */
typedef struct {
    FILE *f;
    int first;
    double lat0, lon0;
    long n;
} gj_t;

static void gj_rect(gj_t *g, double n0, double e0, double n1, double e1, const char *kind)
{
    double la[4], lo[4];
    double pn[4] = {n0, n0, n1, n1}, pe[4] = {e0, e1, e1, e0};
    for (int i = 0; i < 4; i++) verify_local_to_latlon(g->lat0, g->lon0, pn[i], pe[i], &la[i], &lo[i]);
    fprintf(g->f, "%s{\"type\":\"Feature\",\"properties\":{\"kind\":\"%s\",\"north_m\":[%.2f,%.2f],"
            "\"east_m\":[%.2f,%.2f]},\"geometry\":{\"type\":\"Polygon\",\"coordinates\":[[",
            g->first ? "" : ",\n", kind, n0, n1, e0, e1);
    for (int i = 0; i <= 4; i++)
        fprintf(g->f, "%s[%.8f,%.8f]", i ? "," : "", lo[i % 4], la[i % 4]);
    fprintf(g->f, "]]}}");
    g->first = 0;
    g->n++;
}

/* Emit the cells of a mask as rectangles: runs along east in each row
 * (north index), a run merged with the identical run of the rows above. */
static long mask_polys(const uint8_t *mask, int nx, int ny, double x0, double y0, double cell, gj_t *g,
                       const char *kind)
{
    long count = 0;
    /* open runs of the previous row: start, end, first row */
    int *open_s = malloc(sizeof(int) * (size_t)(ny + 1)), *open_e = malloc(sizeof(int) * (size_t)(ny + 1));
    int *open_r = malloc(sizeof(int) * (size_t)(ny + 1));
    int *new_s = malloc(sizeof(int) * (size_t)(ny + 1)), *new_e = malloc(sizeof(int) * (size_t)(ny + 1));
    int *new_r = malloc(sizeof(int) * (size_t)(ny + 1));
    int nopen = 0;
    if (!open_s || !open_e || !open_r || !new_s || !new_e || !new_r) goto out;
    for (int ix = 0; ix <= nx; ix++) {
        int nnew = 0;
        if (ix < nx) {
            const uint8_t *row = mask + (size_t)ix * (size_t)ny;
            int iy = 0;
            while (iy < ny) {
                if (!row[iy]) { iy++; continue; }
                int s = iy;
                while (iy < ny && row[iy]) iy++;
                new_s[nnew] = s; new_e[nnew] = iy; new_r[nnew] = ix;
                nnew++;
            }
        }
        /* continue open runs that reappear identically; close the others */
        int a = 0;
        for (int k = 0; k < nopen; k++) {
            while (a < nnew && new_s[a] < open_s[k]) a++;
            if (a < nnew && new_s[a] == open_s[k] && new_e[a] == open_e[k]) {
                new_r[a] = open_r[k];
                continue;
            }
            gj_rect(g, x0 + open_r[k] * cell, y0 + open_s[k] * cell, x0 + ix * cell, y0 + open_e[k] * cell,
                    kind);
            count++;
        }
        memcpy(open_s, new_s, sizeof(int) * (size_t)nnew);
        memcpy(open_e, new_e, sizeof(int) * (size_t)nnew);
        memcpy(open_r, new_r, sizeof(int) * (size_t)nnew);
        nopen = nnew;
    }
out:
    free(open_s); free(open_e); free(open_r); free(new_s); free(new_e); free(new_r);
    return count;
}

int verify_cover_raster(verify_cover_t *cv, const verify_config_t *c, double lat0, double lon0,
                        FILE *overlap_geojson, FILE *holiday_geojson)
{
    if (!cv->nfp) return 0;
    double cell = c->cell;
    double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
    for (size_t i = 0; i < cv->nfp; i++) {
        const verify_poly_t *p = &cv->fp[i].poly;
        x0 = fmin(x0, p->x0); y0 = fmin(y0, p->y0);
        x1 = fmax(x1, p->x1); y1 = fmax(y1, p->y1);
    }
    /* at most 4e8 cells (2 GB): coarser cells for huge surveys, said in the output */
    while (((x1 - x0) / cell + 1) * ((y1 - y0) / cell + 1) > 4e8) cell *= 2;
    cv->cell = cell;
    int nx = (int)ceil((x1 - x0) / cell) + 1, ny = (int)ceil((y1 - y0) / cell) + 1;
    size_t ncell = (size_t)nx * (size_t)ny;
    uint8_t *count = calloc(ncell, 1);
    int32_t *lastp = malloc(ncell * sizeof *lastp);
    if (!count || !lastp) { free(count); free(lastp); return -1; }
    memset(lastp, 0xff, ncell * sizeof *lastp);
    for (size_t i = 0; i < cv->nfp; i++) {
        const verify_poly_t *p = &cv->fp[i].poly;
        int32_t pass = cv->seg[cv->fp[i].seg].pass;
        int ix0 = (int)floor((p->x0 - x0) / cell), ix1 = (int)floor((p->x1 - x0) / cell);
        int iy0 = (int)floor((p->y0 - y0) / cell), iy1 = (int)floor((p->y1 - y0) / cell);
        for (int ix = ix0; ix <= ix1; ix++) {
            double px = x0 + (ix + 0.5) * cell;
            for (int iy = iy0; iy <= iy1; iy++) {
                size_t ci = (size_t)ix * (size_t)ny + (size_t)iy;
                if (lastp[ci] == pass) continue;
                if (!verify_poly_contains(p, px, y0 + (iy + 0.5) * cell)) continue;
                lastp[ci] = pass;
                if (count[ci] < 255) count[ci]++;
            }
        }
    }
    free(lastp);
    size_t cov = 0, twice = 0;
    for (size_t ci = 0; ci < ncell; ci++) {
        cov += count[ci] > 0;
        twice += count[ci] > 1;
    }
    cv->covered_m2 = (double)cov * cell * cell;
    cv->twice_m2 = (double)twice * cell * cell;
    /* holidays: uncovered cells with covered cells on both sides within
     * 2 max_range, along north or along east */
    uint8_t *hol = calloc(ncell, 1);
    uint8_t *two = malloc(ncell);
    if (!hol || !two) { free(count); free(hol); free(two); return -1; }
    int reach = (int)ceil(2.0 * c->max_range / cell);
    /* along east (within a row ix) */
    for (int ix = 0; ix < nx; ix++) {
        const uint8_t *row = count + (size_t)ix * (size_t)ny;
        int last = -1;
        for (int iy = 0; iy < ny; iy++) {
            if (!row[iy]) continue;
            if (last >= 0 && iy - last > 1 && iy - last - 1 <= reach)
                for (int k = last + 1; k < iy; k++) hol[(size_t)ix * (size_t)ny + (size_t)k] = 1;
            last = iy;
        }
    }
    /* along north (within a column iy) */
    for (int iy = 0; iy < ny; iy++) {
        int last = -1;
        for (int ix = 0; ix < nx; ix++) {
            if (!count[(size_t)ix * (size_t)ny + (size_t)iy]) continue;
            if (last >= 0 && ix - last > 1 && ix - last - 1 <= reach)
                for (int k = last + 1; k < ix; k++) hol[(size_t)k * (size_t)ny + (size_t)iy] = 1;
            last = ix;
        }
    }
    size_t nh = 0;
    for (size_t ci = 0; ci < ncell; ci++) {
        nh += hol[ci];
        two[ci] = count[ci] > 1;
    }
    cv->holiday_m2 = (double)nh * cell * cell;
    free(count);
    gj_t g = {overlap_geojson, 1, lat0, lon0, 0};
    if (overlap_geojson) {
        fprintf(overlap_geojson, "{\"type\":\"FeatureCollection\",\"properties\":{\"cell_m\":%g,"
                "\"covered_m2\":%.1f,\"twice_or_more_m2\":%.1f},\"features\":[\n", cell, cv->covered_m2,
                cv->twice_m2);
        mask_polys(two, nx, ny, x0, y0, cell, &g, "seen twice or more");
        fprintf(overlap_geojson, "\n]}\n");
    }
    if (holiday_geojson) {
        gj_t h = {holiday_geojson, 1, lat0, lon0, 0};
        fprintf(holiday_geojson, "{\"type\":\"FeatureCollection\",\"properties\":{\"cell_m\":%g,"
                "\"holiday_m2\":%.1f},\"features\":[\n", cell, cv->holiday_m2);
        cv->holiday_polys = mask_polys(hol, nx, ny, x0, y0, cell, &h, "holiday");
        fprintf(holiday_geojson, "\n]}\n");
    } else {
        cv->holiday_polys = 0;
    }
    free(hol);
    free(two);
    return 0;
}

void verify_cover_passes_geojson(const verify_cover_t *cv, const verify_config_t *c,
                                 double lat0, double lon0, FILE *f)
{
    fprintf(f, "{\"type\":\"FeatureCollection\",\"features\":[\n");
    int first = 1;
    for (size_t p = 0; p < cv->npass; p++) {
        const verify_pass_t *ps = &cv->pass[p];
        for (int side = -1; side <= 1; side += 2) {
            /* the ring: inner edge forward, outer edge backward (decimated to
             * about 100 vertices per edge) */
            int nseg = ps->seg1 - ps->seg0 + 1, step = nseg > 100 ? nseg / 100 : 1;
            fprintf(f, "%s{\"type\":\"Feature\",\"properties\":{\"kind\":\"swath\",\"pass\":%zu,"
                    "\"side\":\"%s\",\"utime_start\":%lld,\"utime_end\":%lld,\"heading_deg\":%.2f},"
                    "\"geometry\":{\"type\":\"Polygon\",\"coordinates\":[[",
                    first ? "" : ",\n", p, side < 0 ? "port" : "starboard", (long long)ps->t0,
                    (long long)ps->t1, fmod(ps->psi * 180 / M_PI + 360, 360));
            first = 0;
            int nv = 0;
            double la, lo, fla = 0, flo = 0;
            for (int pass = 0; pass < 2; pass++) {
                /* pass 0: inner edge (vertices 0 and 3), pass 1: outer edge backward */
                int nk = (nseg + step - 1) / step;
                for (int t = 0; t <= nk; t++) {
                    int s = t * step < nseg ? t * step : nseg;
                    int k = pass == 0 ? s : nseg - s;
                    int seg = ps->seg0 + (k < nseg ? k : nseg - 1);
                    int vi = pass == 0 ? (k < nseg ? 0 : 3) : (k < nseg ? 1 : 2);
                    double qx[4], qy[4];
                    footprint_corners(&cv->seg[seg], c, side, qx, qy);
                    verify_local_to_latlon(lat0, lon0, qx[vi], qy[vi], &la, &lo);
                    if (!nv) { fla = la; flo = lo; }
                    fprintf(f, "%s[%.8f,%.8f]", nv ? "," : "", lo, la);
                    nv++;
                }
            }
            fprintf(f, ",[%.8f,%.8f]]]}}", flo, fla);
        }
    }
    fprintf(f, "\n]}\n");
}

void verify_cover_free(verify_cover_t *cv)
{
    free(cv->seg);
    free(cv->pass);
    free(cv->fp);
    free(cv->pp);
    free(cv->gstart);
    free(cv->gitem);
    memset(cv, 0, sizeof *cv);
}
