/*
 * verify_geo.c — a solution at a pick time, and the pick georeferenced with
 * its theoretical 2x2 covariance.
 *
 * Object position (body x forward, y starboard, true heading psi):
 *     b = (lever_x + along, lever_y + side * y),   y = sqrt(slant^2 - alt^2)
 *     [n]   [p_n]   [cos psi  -sin psi] [b_x]
 *     [e] = [p_e] + [sin psi   cos psi] [b_y]
 * Covariance, first order, the error sources independent:
 *     C = diag(s_n^2, s_e^2)                       position of the solution
 *       + s_psi^2 * g g',  g = d(n,e)/d psi = (-b_n... ) = (-(R b)_e, (R b)_n)
 *                                                   heading: grows with range
 *       + R diag(s_along^2, s_y^2) R'               the pick's own noise,
 *         s_y^2 = (slant^2 s_r^2 + alt^2 s_alt^2) / y^2   (dy = (r dr - h dh)/y)
 * (Jalving & Gade: position and heading are the main contributors; the
 * paper's Section VI computes its theoretical values from these.)
 * Two observations of one object: Cov(x_a, x_b) = J_a X J_b' with the
 * solution's error cross-covariance X (verify_obs_crosscov), so the offset
 * x_b - x_a has C_a + C_b - J_a X J_b' - (J_a X J_b')'.
 */
#include "verify.h"

#include <math.h>

static size_t lower_bound(const int64_t *first, size_t stride, size_t n, int64_t t)
{
    /* first index i with utime(i) >= t; utime(i) at (char*)first + i*stride */
    size_t lo = 0, hi = n;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        int64_t u = *(const int64_t *)((const char *)first + mid * stride);
        if (u < t) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

static double wrap_pi(double a)
{
    a = fmod(a + M_PI, 2.0 * M_PI);
    if (a < 0) a += 2.0 * M_PI;
    return a - M_PI;
}

static double lerp_angle(double a, double b, double w)
{
    return a + w * wrap_pi(b - a);
}

int verify_interp(const verify_series_t *s, int64_t t, verify_rec_t *out)
{
    if (s->n == 0 || t < s->r[0].utime || t > s->r[s->n - 1].utime) return 0;
    size_t i = lower_bound(&s->r[0].utime, sizeof s->r[0], s->n, t);
    if (s->r[i].utime == t) { *out = s->r[i]; return 1; }
    const verify_rec_t *a = &s->r[i - 1], *b = &s->r[i];
    double w = (double)(t - a->utime) / (double)(b->utime - a->utime);
    out->utime = t;
    out->n = a->n + w * (b->n - a->n);
    out->e = a->e + w * (b->e - a->e);
    out->psi = lerp_angle(a->psi, b->psi, w);
    out->sn = a->sn + w * (b->sn - a->sn);
    out->se = a->se + w * (b->se - a->se);
    out->spsi = a->spsi + w * (b->spsi - a->spsi);
    return 1;
}

int verify_raw_at(const verify_raw_t *raw, const verify_config_t *c, int64_t t, verify_rec_t *out)
{
    if (raw->nfix == 0 || raw->nhdg == 0) return 0;
    if (t < raw->fix[0].utime || t > raw->fix[raw->nfix - 1].utime) return 0;
    if (t < raw->hdg[0].utime || t > raw->hdg[raw->nhdg - 1].utime) return 0;
    /* Linear interpolation of white noise between two samples leaves
     * (1-w)^2 + w^2 of its variance; the colored part is unchanged. */
    size_t i = lower_bound(&raw->fix[0].utime, sizeof raw->fix[0], raw->nfix, t);
    double w = 0.0;
    const verify_fix_t *fa = &raw->fix[i], *fb = fa;
    if (fa->utime != t) {
        fa = &raw->fix[i - 1];
        w = (double)(t - fa->utime) / (double)(fb->utime - fa->utime);
    }
    double k = (1 - w) * (1 - w) + w * w;
    out->utime = t;
    out->n = fa->n + w * (fb->n - fa->n);
    out->e = fa->e + w * (fb->e - fa->e);
    double wn2 = (1 - w) * fa->white_n * fa->white_n + w * fb->white_n * fb->white_n;
    double we2 = (1 - w) * fa->white_e * fa->white_e + w * fb->white_e * fb->white_e;
    out->sn = sqrt(k * wn2 + c->fix_colored * c->fix_colored);
    out->se = sqrt(k * we2 + c->fix_colored * c->fix_colored);
    i = lower_bound(&raw->hdg[0].utime, sizeof raw->hdg[0], raw->nhdg, t);
    const verify_hdg_t *ha = &raw->hdg[i], *hb = ha;
    w = 0.0;
    if (ha->utime != t) {
        ha = &raw->hdg[i - 1];
        w = (double)(t - ha->utime) / (double)(hb->utime - ha->utime);
    }
    k = (1 - w) * (1 - w) + w * w;
    out->psi = lerp_angle(ha->psi, hb->psi, w);
    out->spsi = sqrt(k * c->compass_white * c->compass_white + c->compass_colored * c->compass_colored);
    return 1;
}

void verify_georef(const verify_config_t *c, const verify_pick_t *p, const verify_rec_t *r,
                   double heading_sigma_override, verify_obs_t *o)
{
    double y = sqrt(fmax(p->slant * p->slant - p->altitude * p->altitude, 0.0));
    double bx = c->lever_x + p->along, by = c->lever_y + p->side * y;
    double cs = cos(r->psi), sn = sin(r->psi);
    double dn = cs * bx - sn * by, de = sn * bx + cs * by;
    o->ok = 1;
    o->psi = r->psi;
    o->n = r->n + dn;
    o->e = r->e + de;
    double spsi = heading_sigma_override > 0 ? heading_sigma_override : r->spsi;
    /* heading: g = d(n, e)/d psi = (-de, dn) */
    double gn = -de, ge = dn, s2 = spsi * spsi;
    /* pick noise in body axes, rotated: R diag(sa2, sy2) R' */
    double sa2 = c->along_sigma * c->along_sigma;
    double sy2 = y > 1e-6 ? (p->slant * p->slant * c->range_sigma * c->range_sigma +
                             p->altitude * p->altitude * c->altitude_sigma * c->altitude_sigma) / (y * y)
                          : c->range_sigma * c->range_sigma;
    o->g[0] = gn;
    o->g[1] = ge;
    o->hk = spsi == r->spsi ? 1.0 : r->spsi > 0 ? spsi / r->spsi : 0.0;
    o->C[0] = r->sn * r->sn + s2 * gn * gn + cs * cs * sa2 + sn * sn * sy2;
    o->C[1] = s2 * gn * ge + cs * sn * (sa2 - sy2);
    o->C[2] = r->se * r->se + s2 * ge * ge + sn * sn * sa2 + cs * cs * sy2;
}

void verify_obs_crosscov(const verify_obs_t *a, const verify_obs_t *b, const double X[9], double out[4])
{
    /* J_a X J_b', J = [1 0 k g_n; 0 1 k g_e] */
    double ja[2][3] = {{1, 0, a->hk * a->g[0]}, {0, 1, a->hk * a->g[1]}};
    double jb[2][3] = {{1, 0, b->hk * b->g[0]}, {0, 1, b->hk * b->g[1]}};
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++) {
            double s = 0;
            for (int k = 0; k < 3; k++)
                for (int l = 0; l < 3; l++) s += ja[i][k] * X[3 * k + l] * jb[j][l];
            out[2 * i + j] = s;
        }
}

void verify_raw_xcov(const verify_config_t *c, double dt, double X[9])
{
    for (int i = 0; i < 9; i++) X[i] = 0.0;
    if (!(c->raw_cross_cov > 0)) return;
    dt = fabs(dt);
    /* E[c(t) c(t + dt)] = s^2 exp(-dt / T); the white parts are independent */
    double rf = c->fix_tau > 0 ? exp(-dt / c->fix_tau) : 0.0;
    double rc = c->compass_tau > 0 ? exp(-dt / c->compass_tau) : 0.0;
    X[0] = X[4] = c->fix_colored * c->fix_colored * rf;
    X[8] = c->compass_colored * c->compass_colored * rc;
}
