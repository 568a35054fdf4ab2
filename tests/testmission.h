/*
 * testmission.h — a small deterministic mission generator for the C tests
 * and the core benchmark (header-only).  Its truth and sensor error models
 * are written here, independently of lib/: a vehicle at constant speed with
 * an optional heading ramp (the paper's 45 degree turn), roll/pitch
 * oscillation, a depth ramp; sensors with the white + first-order Markov
 * errors of DESIGN.md; the gyro rates include the earth rate.
 *
 * It drives an aidnav_t directly through the public API and reports every
 * sample to an optional observer, so tests can keep the truth they need.
 */
#ifndef AIDNAV_TESTMISSION_H
#define AIDNAV_TESTMISSION_H

#include <math.h>
#include <stdint.h>
#include <string.h>

#include "aidnav.h"

#define TM_PI 3.14159265358979323846
#define TM_DEG (TM_PI / 180.0)
/* sensor error magnitudes (overridable for experiments) */
#ifndef TM_FC
#define TM_FC 1.5
#endif
#ifndef TM_DVL
#define TM_DVL 0.015
#endif
#ifndef TM_CW
#define TM_CW 1.0
#endif
#ifndef TM_CC
#define TM_CC 2.0
#endif

typedef struct {
    uint64_t seed;
    double duration;          /* s */
    double speed;             /* m/s */
    double heading0;          /* rad, true */
    double turn_start;        /* s; < 0: no turn */
    double turn_angle;        /* rad */
    double turn_rate;         /* rad/s */
    double depth0, depth1;    /* m at start and end */
    double lat0, lon0;        /* rad */
    int tick_hz;              /* base rate (MRU) */
    int compass_div, dvl_div, depth_div, fix_div; /* samples every N ticks */
    double dropout_start, dropout_len;            /* s; len 0: none */
    double outlier_time, outlier_size;            /* s; size 0: none */
    double jump_time, jump_north;                 /* fixes offset from then on */
    double nolock_start, nolock_len;              /* DVL without bottom lock */
    double gap_start, gap_len;                    /* no sample at all (a logger outage) */
    int noise;                /* 0: noise-free sensors (exactness tests) */
    int roll_pitch_motion;
} tm_config_t;

typedef struct {
    double t;                 /* s since start */
    int64_t utime;
    double north, east, heading, depth;   /* truth */
    int kind;                 /* 0 att 1 heading 2 dvl 3 depth 4 fix */
    aidnav_status_t status;
    aidnav_fix_result_t fix;
} tm_event_t;

typedef void (*tm_observer_fn)(void *ctx, const aidnav_t *nav, const tm_event_t *ev);

static inline void tm_config_default(tm_config_t *c)
{
    memset(c, 0, sizeof *c);
    c->seed = 1;
    c->duration = 1600.0;
    c->speed = 2.1;
    c->heading0 = 90.0 * TM_DEG;
    c->turn_start = 800.0;
    c->turn_angle = -45.0 * TM_DEG;
    c->turn_rate = 1.0 * TM_DEG;
    c->depth0 = 100.0;
    c->depth1 = 400.0;
    c->lat0 = 63.4 * TM_DEG;
    c->lon0 = 10.4 * TM_DEG;
    c->tick_hz = 50;
    c->compass_div = 5;
    c->dvl_div = 10;
    c->depth_div = 50;
    c->fix_div = 50;
    c->noise = 1;
    c->roll_pitch_motion = 1;
}

/* xorshift64* with Box-Muller: deterministic on every platform. */
typedef struct { uint64_t s; int have; double spare; } tm_rng_t;
static inline double tm_uniform(tm_rng_t *r)
{
    r->s ^= r->s >> 12; r->s ^= r->s << 25; r->s ^= r->s >> 27;
    return ((double)((r->s * 2685821657736338717ull) >> 11) + 0.5) / 9007199254740992.0;
}
static inline double tm_normal(tm_rng_t *r)
{
    double u, v;
    if (r->have) { r->have = 0; return r->spare; }
    u = tm_uniform(r); v = tm_uniform(r);
    r->spare = sqrt(-2.0 * log(u)) * sin(2.0 * TM_PI * v);
    r->have = 1;
    return sqrt(-2.0 * log(u)) * cos(2.0 * TM_PI * v);
}
/* exact discrete first-order Markov step */
static inline double tm_markov(tm_rng_t *r, double c, double sigma, double tau, double dt)
{
    const double a = exp(-dt / tau);
    return a * c + sqrt(1.0 - a * a) * sigma * tm_normal(r);
}

static inline double tm_heading_at(const tm_config_t *c, double t)
{
    double d;
    if (c->turn_start < 0.0 || t <= c->turn_start) return c->heading0;
    d = (t - c->turn_start) * c->turn_rate;
    if (d > fabs(c->turn_angle)) d = fabs(c->turn_angle);
    return c->heading0 + (c->turn_angle < 0 ? -d : d);
}

/*
 * Run the mission into `nav` (already aidnav_init'ed).  Returns the number
 * of samples the navigator refused (should be 0).
 */
static inline int tm_run(const tm_config_t *c, aidnav_t *nav, tm_observer_fn obs, void *ctx)
{
    const double dt = 1.0 / c->tick_hz;
    const int64_t t0 = 1780300800000000LL;   /* 2026-06-01T08:00:00Z */
    const double Om = 7.292115e-5;
    const double a = 6378137.0, f = 1.0 / 298.257223563, e2 = f * (2.0 - f);
    const double s0 = sin(c->lat0);
    const double RN0 = a / sqrt(1.0 - e2 * s0 * s0);
    const double RM0 = a * (1.0 - e2) / pow(1.0 - e2 * s0 * s0, 1.5);
    /* defaults of the filter's error model (DESIGN.md) */
    const double cw = TM_CW * TM_DEG, cc = TM_CC * TM_DEG, ctau = 1200.0;
    const double rp = 0.07 * TM_DEG, gs = 10.0 * TM_DEG / 3600.0, gtau = 3600.0;
    const double dvl = TM_DVL, fc = TM_FC, ftau = 600.0;
    tm_rng_t rng = {0, 0, 0.0};
    double N = 0.0, E = 0.0, cpsi = 0.0, bg = 0.0, cN = 0.0, cE = 0.0;
    double prev_psi = c->heading0;
    const double ns = c->noise ? 1.0 : 0.0;
    long i, n = (long)floor(c->duration * c->tick_hz + 0.5);
    int refused = 0;
    rng.s = c->seed * 0x9E3779B97F4A7C15ull + 1;
    if (c->noise) {
        cpsi = cc * tm_normal(&rng);
        bg = gs * tm_normal(&rng);
        cN = fc * tm_normal(&rng);
        cE = fc * tm_normal(&rng);
    }
    for (i = 0; i <= n; i++) {
        const double t = i * dt;
        const int64_t ut = t0 + (int64_t)llround(t * 1e6);
        const double psi = tm_heading_at(c, t);
        const double psidot = (psi - prev_psi) / dt;
        const double depth = c->depth0 + (c->depth1 - c->depth0) * t / c->duration;
        const double ddepth = (c->depth1 - c->depth0) / c->duration;
        const double wr = 2.0 * TM_PI / 8.0, wp = 2.0 * TM_PI / 11.0;
        const double phi = c->roll_pitch_motion ? 2.0 * TM_DEG * sin(wr * t) : 0.0;
        const double th = c->roll_pitch_motion ? 1.0 * TM_DEG * sin(wp * t + 0.3) : 0.0;
        const double phid = c->roll_pitch_motion ? 2.0 * TM_DEG * wr * cos(wr * t) : 0.0;
        const double thd = c->roll_pitch_motion ? 1.0 * TM_DEG * wp * cos(wp * t + 0.3) : 0.0;
        double Rnb[3][3], vn[3], vb[3], wnb[3], win[3], wib[3];
        double lat = c->lat0 + N / RM0, cf, sf, ct, st, cp, sp;
        tm_event_t ev;
        int r, k;
        /* truth kinematics: constant speed along the heading (rectangle
         * rule on the 50 Hz grid, so the DVL sees exactly this velocity) */
        if (i > 0) {
            N += c->speed * cos(prev_psi) * dt;
            E += c->speed * sin(prev_psi) * dt;
        }
        prev_psi = psi;
        if (c->noise) {
            cpsi = tm_markov(&rng, cpsi, cc, ctau, dt);
            bg = tm_markov(&rng, bg, gs, gtau, dt);
            cN = tm_markov(&rng, cN, fc, ftau, dt);
            cE = tm_markov(&rng, cE, fc, ftau, dt);
        }
        cf = cos(phi); sf = sin(phi); ct = cos(th); st = sin(th); cp = cos(psi); sp = sin(psi);
        Rnb[0][0] = cp * ct; Rnb[0][1] = cp * st * sf - sp * cf; Rnb[0][2] = cp * st * cf + sp * sf;
        Rnb[1][0] = sp * ct; Rnb[1][1] = sp * st * sf + cp * cf; Rnb[1][2] = sp * st * cf - cp * sf;
        Rnb[2][0] = -st;     Rnb[2][1] = ct * sf;                Rnb[2][2] = ct * cf;
        vn[0] = c->speed * cos(psi); vn[1] = c->speed * sin(psi); vn[2] = ddepth;
        for (k = 0; k < 3; k++) vb[k] = Rnb[0][k] * vn[0] + Rnb[1][k] * vn[1] + Rnb[2][k] * vn[2];
        /* body rate relative navigation frame from the Euler rates, plus
         * the colored heading-rate error expressed as a body vector */
        wnb[0] = phid - (psidot + bg) * st;
        wnb[1] = thd * cf + (psidot + bg) * ct * sf;
        wnb[2] = -thd * sf + (psidot + bg) * ct * cf;
        win[0] = Om * cos(lat) + vn[1] / (RN0 - depth);
        win[1] = -vn[0] / (RM0 - depth);
        win[2] = -Om * sin(lat) - vn[1] * tan(lat) / (RN0 - depth);
        for (k = 0; k < 3; k++)
            wib[k] = wnb[k] + Rnb[0][k] * win[0] + Rnb[1][k] * win[1] + Rnb[2][k] * win[2];

        memset(&ev, 0, sizeof ev);
        ev.t = t; ev.utime = ut; ev.north = N; ev.east = E; ev.heading = psi; ev.depth = depth;
        if (c->gap_len > 0 && t >= c->gap_start && t < c->gap_start + c->gap_len) continue;

        {   /* MRU every tick */
            aidnav_attitude_in_t m;
            m.utime = ut;
            m.roll = phi + ns * rp * tm_normal(&rng);
            m.pitch = th + ns * rp * tm_normal(&rng);
            for (k = 0; k < 3; k++) m.rate[k] = wib[k];
            ev.kind = 0; ev.status = aidnav_attitude(nav, &m);
            refused += ev.status != AIDNAV_OK;
            if (obs) obs(ctx, nav, &ev);
        }
        if (i % c->compass_div == 0) {
            aidnav_heading_in_t h;
            h.utime = ut;
            h.heading = fmod(psi + ns * (cpsi + cw * tm_normal(&rng)) + 4.0 * TM_PI, 2.0 * TM_PI);
            ev.kind = 1; ev.status = aidnav_heading(nav, &h);
            refused += ev.status != AIDNAV_OK;
            if (obs) obs(ctx, nav, &ev);
        }
        if (i % c->dvl_div == 0) {
            aidnav_dvl_in_t d;
            const int nolock = c->nolock_len > 0 && t >= c->nolock_start &&
                               t < c->nolock_start + c->nolock_len;
            d.utime = ut;
            for (k = 0; k < 3; k++) d.velocity[k] = vb[k] + ns * dvl * tm_normal(&rng);
            d.bottom_lock = !nolock;
            if (nolock) d.velocity[0] = d.velocity[1] = d.velocity[2] = 0.0;
            ev.kind = 2; ev.status = aidnav_dvl(nav, &d);
            refused += ev.status != AIDNAV_OK;
            if (obs) obs(ctx, nav, &ev);
        }
        if (i % c->depth_div == 0) {
            aidnav_depth_in_t d;
            d.utime = ut;
            d.depth = depth + ns * 0.1 * tm_normal(&rng);
            ev.kind = 3; ev.status = aidnav_depth(nav, &d);
            refused += ev.status != AIDNAV_OK;
            if (obs) obs(ctx, nav, &ev);
        }
        if (i % c->fix_div == 0 &&
            !(c->dropout_len > 0 && t >= c->dropout_start && t < c->dropout_start + c->dropout_len)) {
            aidnav_fix_in_t fx;
            const double slant = sqrt(depth * depth + 100.0 * 100.0);
            const double sw = sqrt(1.0 + (0.006 * slant) * (0.006 * slant));
            double fn = N + ns * (cN + sw * tm_normal(&rng));
            double fe = E + ns * (cE + sw * tm_normal(&rng));
            if (c->outlier_size != 0 && fabs(t - c->outlier_time) < 0.5 * dt) fn += c->outlier_size;
            if (c->jump_north != 0 && t >= c->jump_time) fn += c->jump_north;
            fx.utime = ut;
            fx.latitude = c->lat0 + fn / RM0;
            fx.longitude = c->lon0 + fe / (RN0 * cos(c->lat0));
            fx.depth = depth;
            fx.slant_range = slant;
            fx.sigma_north = sw;
            fx.sigma_east = sw;
            ev.kind = 4; ev.status = aidnav_fix(nav, &fx, &ev.fix);
            refused += ev.status != AIDNAV_OK;
            if (obs) obs(ctx, nav, &ev);
        }
        (void)r;
    }
    return refused;
}

#endif /* AIDNAV_TESTMISSION_H */
