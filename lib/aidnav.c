/*
 * aidnav.c — the navigator: held sensor values, the computed quantities
 * (dead reckoning, gyro heading), filter steps, the fix gate, records and
 * the RTS delivery.  Contract in aidnav.h; the algorithm, section by
 * section, in docs/MODEL.md (§ numbers below).
 *
 * Every entry point first validates its input and does the only operation
 * that can fail on a valid input (writing the pending record to storage);
 * only then does it change the state.  That is what makes a failed call
 * leave the navigator byte-identical.
 */
#include "aidnav.h"
#include "aidnav_trig.h"

#include <math.h>
#include <string.h>

#define PI 3.14159265358979323846
#define TWO_PI (2.0 * PI)
#define WGS84_A 6378137.0
#define WGS84_F (1.0 / 298.257223563)
#define WGS84_E2 (WGS84_F * (2.0 - WGS84_F))
#define OMEGA_E 7.292115e-5            /* rad/s, WGS-84 earth rate */
#define DT_US_MAX ((int64_t)1 << 40)   /* step length field of a record */

const char *aidnav_status_str(aidnav_status_t s)
{
    switch (s) {
    case AIDNAV_OK: return "ok";
    case AIDNAV_E_ARG: return "bad argument or configuration";
    case AIDNAV_E_NONFINITE: return "sample field is NaN or infinite";
    case AIDNAV_E_RANGE: return "sample field out of range";
    case AIDNAV_E_TIME: return "time went backwards";
    case AIDNAV_E_GAP: return "time gap longer than max_gap (or than a record can hold, 2^40 us)";
    case AIDNAV_E_STORAGE: return "storage failure";
    case AIDNAV_E_NOT_INIT: return "navigator not initialised (no fix with heading yet)";
    case AIDNAV_E_NUMERIC: return "covariance lost positive definiteness";
    case AIDNAV_E_CALLBACK: return "callback asked to stop";
    case AIDNAV_E_DUPLICATE: return "a second sample of this sensor at the same utime (duplicate)";
    }
    return "unknown status";
}

static int fin(double v) { return v - v == 0.0; }

/* fmod(a, 2 pi) is a itself for |a| < 2 pi (fmod is exact): the libm call
 * is skipped then, the result is the same. */
static double fmod_2pi(double a) { return fabs(a) < TWO_PI ? a : fmod(a, TWO_PI); }

static double wrap_pi(double a)
{
    /* (-pi, pi] */
    a = fmod_2pi(a);
    if (a > PI) a -= TWO_PI;
    else if (a <= -PI) a += TWO_PI;
    return a;
}

static double wrap_2pi(double a)
{
    a = fmod_2pi(a);
    if (a < 0.0) a += TWO_PI;
    if (a >= TWO_PI) a -= TWO_PI;
    return a;
}

/* WGS-84 meridian (M) and prime-vertical (N) radii of curvature at the
 * latitude whose sine is s. */
static void radii_s(double s, double *RM, double *RN)
{
    double w, sw;
    w = 1.0 - WGS84_E2 * s * s;
    sw = sqrt(w);
    *RN = WGS84_A / sw;
    *RM = WGS84_A * (1.0 - WGS84_E2) / (w * sw);
}

static void radii(double lat, double *RM, double *RN)
{
    double s;
    aidnav_sincos(lat, &s, NULL);
    radii_s(s, RM, RN);
}

/* R_nb = Rz(psi) Ry(theta) Rx(phi) (ZYX Euler, §2), from the sine and
 * cosine of each angle (sc[0] = sin, sc[1] = cos): the navigator holds
 * those of roll, pitch and compass heading, computed once per sample. */
static void rot_nb(const double phi_sc[2], const double theta_sc[2], const double psi_sc[2],
                   double R[3][3])
{
    const double sf = phi_sc[0], cf = phi_sc[1], st = theta_sc[0], ct = theta_sc[1];
    const double sp = psi_sc[0], cp = psi_sc[1];
    R[0][0] = cp * ct;
    R[0][1] = cp * st * sf - sp * cf;
    R[0][2] = cp * st * cf + sp * sf;
    R[1][0] = sp * ct;
    R[1][1] = sp * st * sf + cp * cf;
    R[1][2] = sp * st * cf - cp * sf;
    R[2][0] = -st;
    R[2][1] = ct * sf;
    R[2][2] = ct * cf;
}

void aidnav_config_default(aidnav_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    nav7_params_default(&cfg->model);
    cfg->fix_white_a = 1.0;
    cfg->fix_white_k = 0.006;
    cfg->gate_probability = 0.999;
    cfg->gate_reset = 5;
    cfg->max_step = 1.0;
    cfg->dvl_timeout = 2.0;
    cfg->fix_timeout = 10.0;
    cfg->attitude_timeout = 1.0;
    cfg->second_order = 1;
    cfg->gap_min = 10.0;
    cfg->gap_speed = 1.0;
    cfg->gap_rate = 0.5 * PI / 180.0;
    cfg->max_gap = 3600.0;
}

aidnav_status_t aidnav_config_check(const aidnav_config_t *c)
{
    int i;
    if (!c || nav7_params_check(&c->model) != 0) return AIDNAV_E_ARG;
    if (!fin(c->declination) || fabs(c->declination) > PI) return AIDNAV_E_ARG;
    for (i = 0; i < 3; i++)
        if (!fin(c->lever_dvl[i]) || !fin(c->lever_transponder[i]) ||
            fabs(c->lever_dvl[i]) > 100.0 || fabs(c->lever_transponder[i]) > 100.0)
            return AIDNAV_E_ARG;
    if (!fin(c->fix_white_a) || !(c->fix_white_a > 0.0) || !fin(c->fix_white_k) ||
        c->fix_white_k < 0.0)
        return AIDNAV_E_ARG;
    if (!(c->gate_probability > 0.0 && c->gate_probability < 1.0) || c->gate_reset < 1)
        return AIDNAV_E_ARG;
    if (!fin(c->max_step) || !(c->max_step > 0.0) || c->max_step > 3600.0 ||
        !fin(c->dvl_timeout) || !(c->dvl_timeout > 0.0) || !fin(c->fix_timeout) ||
        !(c->fix_timeout > 0.0) || !fin(c->attitude_timeout) ||
        !(c->attitude_timeout > 0.0))
        return AIDNAV_E_ARG;
    if (!fin(c->gap_min) || !(c->gap_min >= c->max_step) || !fin(c->gap_speed) ||
        !(c->gap_speed >= 0.0) || c->gap_speed > 100.0 || !fin(c->gap_rate) ||
        !(c->gap_rate >= 0.0) || c->gap_rate > 10.0 || !fin(c->max_gap) ||
        !(c->max_gap >= c->gap_min) || c->max_gap > 1e6)
        return AIDNAV_E_ARG;
    if (c->use_origin &&
        (!fin(c->origin_latitude) || fabs(c->origin_latitude) > 0.5 * PI - 1e-6 ||
         !fin(c->origin_longitude) || fabs(c->origin_longitude) > TWO_PI))
        return AIDNAV_E_ARG;
    return AIDNAV_OK;
}

static uint64_t fnv_bytes(uint64_t h, const void *p, size_t n)
{
    const uint8_t *b = (const uint8_t *)p;
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= b[i];
        h *= 1099511628211ull;
    }
    return h;
}

static uint64_t fnv_double(uint64_t h, double v) { return fnv_bytes(h, &v, sizeof v); }

uint64_t aidnav_config_hash(const aidnav_config_t *c)
{
    /* Field by field (never the struct's padding), with the record version. */
    const nav7_params_t *m = &c->model;
    uint64_t h = 14695981039346656037ull;
    const double d[] = {
        m->fix_colored_sigma, m->fix_colored_tau, m->compass_white_sigma,
        m->compass_interval, m->compass_colored_sigma, m->compass_colored_tau,
        m->rp_white_sigma, m->mru_interval, m->gyro_colored_sigma,
        m->gyro_colored_tau, m->gyro_arw, m->dvl_white_sigma, m->dvl_interval,
        m->nolock_q, c->declination, c->lever_dvl[0], c->lever_dvl[1],
        c->lever_dvl[2], c->lever_transponder[0], c->lever_transponder[1],
        c->lever_transponder[2], c->fix_white_a, c->fix_white_k,
        c->gate_probability, c->max_step, c->dvl_timeout, c->fix_timeout,
        c->attitude_timeout, c->origin_latitude, c->origin_longitude, c->gap_min,
        c->gap_speed, c->gap_rate, c->max_gap};
    const uint32_t v = AIDNAV_RECORD_VERSION;
    const int32_t i[] = {c->gate_reset, c->use_origin, c->second_order};
    size_t k;
    h = fnv_bytes(h, &v, sizeof v);
    for (k = 0; k < sizeof d / sizeof d[0]; k++) h = fnv_double(h, d[k]);
    h = fnv_bytes(h, i, sizeof i);
    return h;
}

aidnav_status_t aidnav_init(aidnav_t *nav, const aidnav_config_t *cfg,
                            const lkf_storage_t *store)
{
    if (!nav || !cfg || !store || !store->read || !store->write) return AIDNAV_E_ARG;
    if (aidnav_config_check(cfg) != AIDNAV_OK) return AIDNAV_E_ARG;
    memset(nav, 0, sizeof *nav);
    nav->cfg = *cfg;
    nav->store = *store;
    nav7_const_init(&nav->mc, &cfg->model);
    nav7_cache_init(&nav->cache);
    /* chi-square quantile for 2 degrees of freedom: -2 ln(1 - p) */
    nav->gate_threshold = -2.0 * log1p(-cfg->gate_probability);
    nav->t_prev = INT64_MIN;
    aidnav_sincos(nav->roll, &nav->sc_roll[0], &nav->sc_roll[1]);
    aidnav_sincos(nav->pitch, &nav->sc_pitch[0], &nav->sc_pitch[1]);
    aidnav_sincos(nav->heading_c, &nav->sc_heading_c[0], &nav->sc_heading_c[1]);
    aidnav_sincos(nav->origin_lat, NULL, &nav->cos_lat0);
    return AIDNAV_OK;
}

/* ---- records ------------------------------------------------------------ */

/* User bytes (aidnav.h): float du[3] | u64 dt_us:40, nolock:16, flags:8. */
static void user_encode(uint8_t *ub, const float du[3], int64_t dt_us,
                        uint32_t nolock16, uint32_t flags)
{
    const uint64_t w = ((uint64_t)dt_us & (DT_US_MAX - 1)) |
                       ((uint64_t)(nolock16 & 0xffffu) << 40) |
                       ((uint64_t)(flags & 0xffu) << 56);
    memcpy(ub, du, 3 * sizeof(float));
    memcpy(ub + 12, &w, 8);
}

static void user_decode(const uint8_t *ub, double du[3], int64_t *dt_us,
                        uint32_t *nolock16, uint32_t *flags)
{
    float f[3];
    uint64_t w;
    memcpy(f, ub, sizeof f);
    memcpy(&w, ub + 12, 8);
    du[0] = (double)f[0];
    du[1] = (double)f[1];
    du[2] = (double)f[2];
    *dt_us = (int64_t)(w & (DT_US_MAX - 1));
    *nolock16 = (uint32_t)((w >> 40) & 0xffffu);
    *flags = (uint32_t)(w >> 56);
}

/*
 * The one function that turns a record's user bytes into the step's F, Q, u:
 * the forward pass and the backward pass both call it, so they use
 * bit-identical matrices.
 */
static void step_matrices(const nav7_const_t *mc, nav7_cache_t *cache,
                          const uint8_t *ub, lkf_sparse_t *F, double *Q, double *u)
{
    double du[3], dt;
    int64_t dt_us;
    uint32_t nl, flags;
    user_decode(ub, du, &dt_us, &nl, &flags);
    if (dt_us == 0) {
        /* An inflation record (§5a; never record 0, which has no transition
         * into it): F = I, Q = diag(du) on p_N, p_E, psi, u = 0. */
        int i;
        F->nnz = 0;
        for (i = 0; i < NAV7_N; i++) (void)lkf_sparse_add(F, i, i, 1.0);
        for (i = 0; i < LKF_NPACK(NAV7_N); i++) Q[i] = 0.0;
        for (i = 0; i < NAV7_N; i++) u[i] = 0.0;
        Q[0] = du[0];                          /* (p_N, p_N) */
        Q[NAV7_N] = du[1];                     /* (p_E, p_E) */
        Q[2 * NAV7_N - 1] = du[2];             /* (psi, psi) */
        return;
    }
    dt = (double)dt_us * 1e-6;
    nav7_transition(mc, cache, dt, du, dt * ((double)nl / 65535.0), F, Q, u);
}

static int rts_transition(void *ctx, const uint8_t *user, lkf_sparse_t *F,
                          double *Q, double *u)
{
    aidnav_t *nav = (aidnav_t *)ctx;
    step_matrices(&nav->mc, &nav->cache, user, F, Q, u);
    return 0;
}

static uint32_t pending_flags(const aidnav_t *nav);

/* The pending step's user bytes with its flags. */
static void pending_user(const aidnav_t *nav, uint8_t ub[AIDNAV_USER_BYTES])
{
    uint64_t w;
    memcpy(ub, nav->step_user, AIDNAV_USER_BYTES);
    memcpy(&w, ub + 12, 8);
    w = (w & ~((uint64_t)0xff << 56)) | ((uint64_t)(pending_flags(nav) & 0xffu) << 56);
    memcpy(ub + 12, &w, 8);
}

/* Write the superseded records of the pending step's time and the pending
 * step itself, as records count.steps - 1 - n_pre .. count.steps - 1. */
static aidnav_status_t write_pending(const aidnav_t *nav)
{
    uint8_t ub[AIDNAV_USER_BYTES];
    const uint64_t k = nav->count.steps - 1;
    int i;
    for (i = 0; i < nav->n_pre; i++)
        if (lkf_store(&nav->pre[i].kf, &nav->store, k - (uint64_t)(nav->n_pre - i),
                      nav->pre[i].user, AIDNAV_USER_BYTES) != LKF_OK)
            return AIDNAV_E_STORAGE;
    pending_user(nav, ub);
    if (lkf_store(&nav->kf, &nav->store, k, ub, AIDNAV_USER_BYTES) != LKF_OK)
        return AIDNAV_E_STORAGE;
    return AIDNAV_OK;
}

/* The filter's prediction over the pending step, from its user bytes (the
 * same matrices as the RTS pass rebuilds); F, Q, u and F P in the
 * navigator's workspace, not on the stack. */
static void predict_step(aidnav_t *nav)
{
    step_matrices(&nav->mc, &nav->cache, nav->step_user, &nav->ws.step.F, nav->ws.step.Q,
                  nav->ws.step.u);
    lkf_predict_ws(&nav->kf, &nav->ws.step.F, nav->ws.step.Q, nav->ws.step.u,
                   nav->ws.step.G);   /* inputs finite by construction */
}

/*
 * §5a: widen the covariance of p_N, p_E, psi by add[] (rounded to float, as
 * the record keeps it) as a zero-length step of its own: the pending step
 * becomes a superseded record and an inflation record at the same time
 * becomes the pending one.  Same lkf_predict with the same F, Q as the RTS
 * pass rebuilds from the record, so both passes see bit-identical
 * matrices.  No failure is possible (the records are written with the next
 * step); at most AIDNAV_PRE_MAX per step (one gap, one recovery), beyond
 * which the widening is merged into the pending inflation record.
 */
static void inflate(aidnav_t *nav, const double add[3], uint32_t why)
{
    float a[3];
    int i;
    for (i = 0; i < 3; i++) a[i] = (float)add[i];
    if (nav->n_pre < AIDNAV_PRE_MAX) {
        pending_user(nav, nav->pre[nav->n_pre].user);
        nav->pre[nav->n_pre].kf = nav->kf;
        nav->n_pre++;
        nav->count.steps++;
        nav->count.inflations++;
        nav->step_flags &= (uint32_t)AIDNAV_F_NO_ATTITUDE;
    } else {
        /* Unreachable by the count above; kept memory-safe and exact: the
         * widening is added to the pending inflation record, which restarts
         * from the record it supersedes (an update applied since would be
         * dropped). */
        double du[3];
        int64_t dt_us;
        uint32_t nl, fl;
        user_decode(nav->step_user, du, &dt_us, &nl, &fl);
        for (i = 0; i < 3; i++) a[i] = (float)((double)a[i] + du[i]);
        why |= nl;
        nav->kf = nav->pre[nav->n_pre - 1].kf;
    }
    user_encode(nav->step_user, a, 0, why, 0);
    predict_step(nav);
}

/* ---- computed quantities (§2, §3) --------------------------------------- */

static void update_velocity(aidnav_t *nav)
{
    double R[3][3];
    int i;
    rot_nb(nav->sc_roll, nav->sc_pitch, nav->sc_heading_c, R);
    for (i = 0; i < 2; i++)
        nav->v_n[i] = R[i][0] * nav->vel_b[0] + R[i][1] * nav->vel_b[1] +
                      R[i][2] * nav->vel_b[2];
}

static void update_psi_dot(aidnav_t *nav)
{
    double R[3][3], w_in[3], w_nb[3], RM, RN, sL, cL, sc_psi[2];
    const double L = nav->origin_lat + nav->p_dr[0] / nav->RM0;
    const double h = -nav->depth;
    int i;
    if (!nav->initialised) {
        nav->psi_dot = 0.0;
        return;
    }
    aidnav_sincos(L, &sL, &cL);
    radii_s(sL, &RM, &RN);
    /* w_in = w_ie + w_en (NED); tan L as sin L / cos L (|L| < pi/2) */
    w_in[0] = OMEGA_E * cL + nav->v_n[1] / (RN + h);
    w_in[1] = -nav->v_n[0] / (RM + h);
    w_in[2] = -OMEGA_E * sL - nav->v_n[1] * (sL / cL) / (RN + h);
    aidnav_sincos(nav->psi_g, &sc_psi[0], &sc_psi[1]);
    rot_nb(nav->sc_roll, nav->sc_pitch, sc_psi, R);
    /* w_nb = w_ib - R_nb' w_in */
    for (i = 0; i < 3; i++)
        w_nb[i] = nav->rate[i] - (R[0][i] * w_in[0] + R[1][i] * w_in[1] + R[2][i] * w_in[2]);
    nav->psi_dot = (w_nb[1] * nav->sc_roll[0] + w_nb[2] * nav->sc_roll[1]) / nav->sc_pitch[1];
}

static uint32_t attitude_flag(const aidnav_t *nav, int64_t t)
{
    return (!nav->have_attitude ||
            (double)(t - nav->t_attitude) * 1e-6 > nav->cfg.attitude_timeout)
               ? (uint32_t)AIDNAV_F_NO_ATTITUDE : 0u;
}

static int no_lock_at(const aidnav_t *nav, int64_t t)
{
    return !nav->have_dvl || !nav->dvl_lock ||
           (double)(t - nav->t_dvl) * 1e-6 > nav->cfg.dvl_timeout;
}

/* §1 step 1: integrate from t_prev to t with the held values.  The interval
 * is without bottom lock when the DVL has none at its end (§2): an interval
 * longer than dvl_timeout with no DVL sample in it counts whole. */
static void integrate(aidnav_t *nav, int64_t t)
{
    double h;
    if (!nav->initialised || t <= nav->t_prev) return;
    h = (double)(t - nav->t_prev) * 1e-6;
    nav->p_dr[0] += nav->v_n[0] * h;
    nav->p_dr[1] += nav->v_n[1] * h;
    nav->psi_g += nav->psi_dot * h;
    if (no_lock_at(nav, t)) {
        nav->nolock_step += h;
        nav->count.nolock_time += h;
    }
}

enum { S_ATT = 0, S_HEAD, S_DVL, S_DEPTH, S_FIX };

/* ---- steps (§5) --------------------------------------------------------- */

/*
 * Does a sample at t start a new filter step?  Heading and fix samples always
 * do (unless at the pending step's own time); others after max_step.
 */
static int needs_step(const aidnav_t *nav, int64_t t, int aiding)
{
    if (!nav->initialised || t <= nav->t_step) return 0;
    return aiding || (double)(t - nav->t_step) * 1e-6 > nav->cfg.max_step;
}

/* Checks and the storage write of a new step at t; no state change. */
static aidnav_status_t step_prepare(const aidnav_t *nav, int64_t t)
{
    if (t - nav->t_step >= DT_US_MAX) return AIDNAV_E_GAP;
    return write_pending(nav);
}

/* After integrate(nav, t): propagate the filter to t (the new pending step). */
static void step_commit(aidnav_t *nav, int64_t t)
{
    float du[3];
    const int64_t dt_us = t - nav->t_step;
    const double dt = (double)dt_us * 1e-6;
    double share;
    uint32_t nl16;
    uint32_t flags = 0;

    /* Increments of the computed quantities, rounded to float for the record
     * and fed back so that the model's sums track p_DR, psi_g within one
     * float rounding of a single increment. */
    /* Second-order compass term (§5): the DR runs along the measured
     * heading psi + c, so the true motion is shorter along the DR track by
     * the factor cos c; with E[c^2] = c_hat^2 + P_cc + sigma_cw^2 at the
     * start of the step the expected increment is scaled by
     * 1 - E[c^2] / 2.  A known input: it goes into u and the record. */
    {
        const double c = nav->kf.x[NAV7_CPSI];
        const double sw = nav->cfg.model.compass_white_sigma;
        const double scale = nav->cfg.second_order
            ? 1.0 - 0.5 * (c * c + nav->kf.P[NAV7_CPSI][NAV7_CPSI] + sw * sw) : 1.0;
        const double t0 = (nav->p_dr[0] - nav->p_dr_step[0]) * scale + nav->carry[0];
        const double t1 = (nav->p_dr[1] - nav->p_dr_step[1]) * scale + nav->carry[1];
        const double t2 = (nav->psi_g - nav->psi_g_step) + nav->carry[2];
        /* The rounded values pass through a volatile object.  GCC 12.2's SLP
         * vectorizer (x86-64, -O2 and -O3) pairs the north/east lines, and
         * its folding then takes (vector double)(vector float)t for t: the
         * residue became t - t = 0 (`subpd %xmm0,%xmm0`), so the host lost
         * the carry that the M7 computed (issue 14).  A value read from a
         * volatile is one no compiler may assume, so the residue is computed
         * as written whatever the compiler and its flags; three float stores
         * and loads per step.  tests/test_carry.c checks it on every build
         * variant of the core. */
        volatile float r[3];
        r[0] = (float)t0;
        r[1] = (float)t1;
        r[2] = (float)t2;
        du[0] = r[0];
        du[1] = r[1];
        du[2] = r[2];
        nav->carry[0] = t0 - (double)du[0];
        nav->carry[1] = t1 - (double)du[1];
        nav->carry[2] = t2 - (double)du[2];
    }

    share = dt > 0.0 ? nav->nolock_step / dt : 0.0;
    if (share > 1.0) share = 1.0;
    nl16 = (uint32_t)floor(share * 65535.0 + 0.5);
    if (nl16) flags |= AIDNAV_F_NO_BOTTOM_LOCK;
    flags |= attitude_flag(nav, t);   /* at the step's own time */

    nav->count.steps++;
    nav->n_pre = 0;                   /* written by step_prepare */
    user_encode(nav->step_user, du, dt_us, nl16, 0);
    predict_step(nav);

    nav->t_step = t;
    nav->nolock_step = 0.0;
    nav->step_flags = flags;
    nav->p_dr_step[0] = nav->p_dr[0];
    nav->p_dr_step[1] = nav->p_dr[1];
    nav->psi_g_step = nav->psi_g;
}

/*
 * Common front of every sample: time order, then (if a step starts) the
 * storage write.  Returns with nothing changed on failure; on success the
 * caller calls sample_advance.
 */
static aidnav_status_t sample_check(const aidnav_t *nav, int sensor, int64_t t,
                                    int aiding, int *step)
{
    if (t <= -AIDNAV_UTIME_LIMIT || t >= AIDNAV_UTIME_LIMIT) return AIDNAV_E_RANGE;
    if (nav->t_prev != INT64_MIN && t < nav->t_prev) return AIDNAV_E_TIME;
    if (nav->initialised && (double)(t - nav->t_prev) * 1e-6 > nav->cfg.max_gap)
        return AIDNAV_E_GAP;
    /* a zero time step: a second sample of one sensor at the same utime */
    if (nav->n_sensor[sensor] && t == nav->t_sensor[sensor]) return AIDNAV_E_DUPLICATE;
    if (nav->n_sensor[sensor] && t < nav->t_sensor[sensor]) return AIDNAV_E_TIME;
    *step = needs_step(nav, t, aiding);
    if (*step) return step_prepare(nav, t);
    return AIDNAV_OK;
}

static void sample_advance(aidnav_t *nav, int sensor, int64_t t, int step)
{
    const double gap = nav->initialised ? (double)(t - nav->t_prev) * 1e-6 : 0.0;
    integrate(nav, t);
    if (step) step_commit(nav, t);
    if (step && gap > nav->cfg.gap_min) {
        /* §5a data gap: nothing was measured for `gap` seconds; the motion
         * in it is unknown beyond the held values.  (A gap longer than
         * gap_min >= max_step always opens a step.) */
        double add[3], sp = nav->cfg.gap_rate * gap;
        if (sp > PI) sp = PI;
        add[0] = add[1] = (nav->cfg.gap_speed * gap) * (nav->cfg.gap_speed * gap);
        add[2] = sp * sp;
        inflate(nav, add, AIDNAV_INFL_GAP);
        nav->count.gaps++;
        nav->count.gap_time += gap;
        if (gap > nav->count.gap_longest) nav->count.gap_longest = gap;
    }
    nav->t_prev = t;
    nav->t_sensor[sensor] = t;
    nav->n_sensor[sensor] = 1;
}

/* ---- samples ------------------------------------------------------------ */

aidnav_status_t aidnav_attitude(aidnav_t *nav, const aidnav_attitude_in_t *s)
{
    aidnav_status_t st;
    int step, i;
    if (!nav || !s) return AIDNAV_E_ARG;
    if (!fin(s->roll) || !fin(s->pitch) || !fin(s->rate[0]) || !fin(s->rate[1]) ||
        !fin(s->rate[2]))
        return AIDNAV_E_NONFINITE;
    if (fabs(s->roll) >= PI || fabs(s->pitch) >= 0.5 * PI - 0.01)
        return AIDNAV_E_RANGE;
    for (i = 0; i < 3; i++)
        if (fabs(s->rate[i]) > 10.0) return AIDNAV_E_RANGE;
    if ((st = sample_check(nav, S_ATT, s->utime, 0, &step)) != AIDNAV_OK) return st;
    sample_advance(nav, S_ATT, s->utime, step);
    nav->roll = s->roll;
    nav->pitch = s->pitch;
    aidnav_sincos(nav->roll, &nav->sc_roll[0], &nav->sc_roll[1]);
    aidnav_sincos(nav->pitch, &nav->sc_pitch[0], &nav->sc_pitch[1]);
    for (i = 0; i < 3; i++) nav->rate[i] = s->rate[i];
    nav->have_attitude = 1;
    nav->t_attitude = s->utime;
    nav->count.attitude++;
    update_velocity(nav);
    update_psi_dot(nav);
    return AIDNAV_OK;
}

aidnav_status_t aidnav_dvl(aidnav_t *nav, const aidnav_dvl_in_t *s)
{
    aidnav_status_t st;
    const double *r;
    int step, i;
    if (!nav || !s) return AIDNAV_E_ARG;
    for (i = 0; i < 3; i++)
        if (!fin(s->velocity[i])) return AIDNAV_E_NONFINITE;
    if (s->bottom_lock)
        for (i = 0; i < 3; i++)
            if (fabs(s->velocity[i]) > 20.0) return AIDNAV_E_RANGE;
    if ((st = sample_check(nav, S_DVL, s->utime, 0, &step)) != AIDNAV_OK) return st;
    sample_advance(nav, S_DVL, s->utime, step);
    nav->have_dvl = 1;
    nav->t_dvl = s->utime;
    nav->dvl_lock = s->bottom_lock ? 1 : 0;
    if (s->bottom_lock) {
        /* v_b = v_d - w x r_dvl (§2) */
        r = nav->cfg.lever_dvl;
        nav->vel_b[0] = s->velocity[0] - (nav->rate[1] * r[2] - nav->rate[2] * r[1]);
        nav->vel_b[1] = s->velocity[1] - (nav->rate[2] * r[0] - nav->rate[0] * r[2]);
        nav->vel_b[2] = s->velocity[2] - (nav->rate[0] * r[1] - nav->rate[1] * r[0]);
    }
    nav->count.dvl++;
    update_velocity(nav);
    return AIDNAV_OK;
}

aidnav_status_t aidnav_depth(aidnav_t *nav, const aidnav_depth_in_t *s)
{
    aidnav_status_t st;
    int step;
    if (!nav || !s) return AIDNAV_E_ARG;
    if (!fin(s->depth)) return AIDNAV_E_NONFINITE;
    if (s->depth <= -100.0 || s->depth >= 12000.0) return AIDNAV_E_RANGE;
    if ((st = sample_check(nav, S_DEPTH, s->utime, 0, &step)) != AIDNAV_OK) return st;
    sample_advance(nav, S_DEPTH, s->utime, step);
    nav->depth = s->depth;
    nav->have_depth = 1;
    nav->count.depth++;
    return AIDNAV_OK;
}

aidnav_status_t aidnav_heading(aidnav_t *nav, const aidnav_heading_in_t *s)
{
    return aidnav_heading_r(nav, s, NULL);
}

aidnav_status_t aidnav_heading_r(aidnav_t *nav, const aidnav_heading_in_t *s,
                                 aidnav_heading_result_t *res)
{
    aidnav_status_t st;
    lkf_row_t h;
    lkf_update_info_t info;
    double pred, z;
    int step;
    if (!nav || !s) return AIDNAV_E_ARG;
    if (!fin(s->heading)) return AIDNAV_E_NONFINITE;
    if (fabs(s->heading) > 100.0) return AIDNAV_E_RANGE;
    if ((st = sample_check(nav, S_HEAD, s->utime, 1, &step)) != AIDNAV_OK) return st;
    sample_advance(nav, S_HEAD, s->utime, step);
    nav->heading_c = wrap_2pi(s->heading + nav->cfg.declination);
    aidnav_sincos(nav->heading_c, &nav->sc_heading_c[0], &nav->sc_heading_c[1]);
    nav->have_heading = 1;
    nav->count.heading++;
    update_velocity(nav);
    if (res) memset(res, 0, sizeof *res);
    if (!nav->initialised) return AIDNAV_OK;
    /* §6 heading: z = psi_c = psi + c_psi + w; the measurement is unwrapped
     * next to its prediction. */
    nav7_row_heading(&h);
    pred = nav->kf.x[NAV7_PSI] + nav->kf.x[NAV7_CPSI];
    z = pred + wrap_pi(nav->heading_c - pred);
    lkf_update_scalar(&nav->kf, &h, z, 0.0,
                      nav->cfg.model.compass_white_sigma * nav->cfg.model.compass_white_sigma,
                      res ? &info : NULL);
    if (res) {
        res->used = 1;
        res->innovation = info.innovation;
        res->innovation_var = info.innovation_var;
    }
    nav->step_flags |= AIDNAV_F_HEADING_USED;
    nav->count.headings_used++;
    return AIDNAV_OK;
}

/* The fix's reference-point position in local metres and its white sigmas. */
static void fix_local(const aidnav_t *nav, const aidnav_fix_in_t *s, double lat0,
                      double lon0, double RM0, double RN0, double c0 /* cos lat0 */,
                      double p[2], double sw[2])
{
    double R[3][3], slant, sig;
    const double *r = nav->cfg.lever_transponder;
    int i;
    p[0] = (s->latitude - lat0) * RM0;
    p[1] = wrap_pi(s->longitude - lon0) * RN0 * c0;
    /* transponder at p + R_nb r_tp (§6), with held attitude and compass */
    rot_nb(nav->sc_roll, nav->sc_pitch, nav->sc_heading_c, R);
    for (i = 0; i < 2; i++) p[i] -= R[i][0] * r[0] + R[i][1] * r[1] + R[i][2] * r[2];
    slant = s->slant_range > 0.0 ? s->slant_range
            : s->depth > 0.0     ? s->depth
            : nav->depth > 0.0   ? nav->depth
                                 : 0.0;
    sig = sqrt(nav->cfg.fix_white_a * nav->cfg.fix_white_a +
               nav->cfg.fix_white_k * slant * nav->cfg.fix_white_k * slant);
    sw[0] = s->sigma_north > 0.0 ? s->sigma_north : sig;
    sw[1] = s->sigma_east > 0.0 ? s->sigma_east : sig;
}

/* (Not inlined into aidnav_fix: its x0, P0 would stay in aidnav_fix's
 * frame under every later update.) */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static aidnav_status_t initialise(aidnav_t *nav, const aidnav_fix_in_t *s,
                                  aidnav_fix_result_t *res)
{
    double lat0 = s->latitude, lon0 = s->longitude, RM0, RN0, c0, p[2], sw[2];
    double x0[NAV7_N], P0[NAV7_N * NAV7_N];
    if (nav->cfg.use_origin) {
        lat0 = nav->cfg.origin_latitude;
        lon0 = nav->cfg.origin_longitude;
    }
    radii(lat0, &RM0, &RN0);
    aidnav_sincos(lat0, NULL, &c0);
    fix_local(nav, s, lat0, lon0, RM0, RN0, c0, p, sw);
    nav7_initial(&nav->mc, p, sw, nav->heading_c, x0, P0);
    if (lkf_init(&nav->kf, NAV7_N, x0, P0) != LKF_OK) return AIDNAV_E_NUMERIC;
    nav->origin_lat = lat0;
    nav->origin_lon = lon0;
    nav->RM0 = RM0;
    nav->RN0 = RN0;
    nav->cos_lat0 = c0;
    nav->initialised = 1;
    nav->t_init = nav->t_step = nav->t_prev = s->utime;
    nav->t_last_fix_used = s->utime;
    nav->p_dr[0] = nav->p_dr_step[0] = p[0];
    nav->p_dr[1] = nav->p_dr_step[1] = p[1];
    nav->psi_g = nav->psi_g_step = nav->heading_c;
    nav->count.steps = 1;
    {
        const float zero[3] = {0.0f, 0.0f, 0.0f};
        user_encode(nav->step_user, zero, 0, 0, 0);
    }
    nav->step_flags = attitude_flag(nav, s->utime);
    update_psi_dot(nav);
    if (res) {
        res->used_for_init = 1;
        res->sigma[0] = sw[0];
        res->sigma[1] = sw[1];
    }
    return AIDNAV_OK;
}

aidnav_status_t aidnav_fix(aidnav_t *nav, const aidnav_fix_in_t *s,
                           aidnav_fix_result_t *res)
{
    aidnav_fix_result_t r;
    aidnav_status_t st;
    lkf_row_t H[2];
    double p[2], sw[2], R[4], nu[2], S[4], nis;
    int step;
    if (!nav || !s) return AIDNAV_E_ARG;
    if (!fin(s->latitude) || !fin(s->longitude) || !fin(s->depth) ||
        !fin(s->slant_range) || !fin(s->sigma_north) || !fin(s->sigma_east))
        return AIDNAV_E_NONFINITE;
    if (fabs(s->latitude) > 0.5 * PI - 1e-6 || fabs(s->longitude) > TWO_PI ||
        s->depth > 12000.0 || s->slant_range > 20000.0 || s->sigma_north > 1e4 ||
        s->sigma_east > 1e4)
        return AIDNAV_E_RANGE;
    memset(&r, 0, sizeof r);
    r.threshold = nav->gate_threshold;
    if (!nav->initialised) {
        if (s->utime <= -AIDNAV_UTIME_LIMIT || s->utime >= AIDNAV_UTIME_LIMIT)
            return AIDNAV_E_RANGE;
        if (nav->t_prev != INT64_MIN && s->utime < nav->t_prev) return AIDNAV_E_TIME;
        if (nav->n_sensor[S_FIX] && s->utime == nav->t_sensor[S_FIX]) return AIDNAV_E_DUPLICATE;
        if (nav->n_sensor[S_FIX] && s->utime < nav->t_sensor[S_FIX]) return AIDNAV_E_TIME;
        if (nav->have_heading && nav->have_attitude) {
            if ((st = initialise(nav, s, &r)) != AIDNAV_OK) return st;
        } else {
            nav->t_prev = s->utime;
        }
        nav->t_sensor[S_FIX] = s->utime;
        nav->n_sensor[S_FIX] = 1;
        nav->count.fix++;
        if (res) *res = r;
        return AIDNAV_OK;
    }
    if ((st = sample_check(nav, S_FIX, s->utime, 1, &step)) != AIDNAV_OK) return st;
    sample_advance(nav, S_FIX, s->utime, step);
    nav->count.fix++;

    fix_local(nav, s, nav->origin_lat, nav->origin_lon, nav->RM0, nav->RN0, nav->cos_lat0, p, sw);
    nav7_rows_fix(H);
    R[0] = sw[0] * sw[0];
    R[1] = R[2] = 0.0;
    R[3] = sw[1] * sw[1];
    r.sigma[0] = sw[0];
    r.sigma[1] = sw[1];
    /* §6 gate: NIS = nu' S^-1 nu against the chi-square 2-dof quantile. */
    if (lkf_innovation(&nav->kf, 2, H, p, NULL, R, nu, S, &nis) != LKF_OK)
        return AIDNAV_E_NUMERIC;
    r.nis = nis;
    r.innovation_cov[0] = S[0];
    r.innovation_cov[1] = S[1];
    r.innovation_cov[2] = S[3];
    r.innovation[0] = nu[0];
    r.innovation[1] = nu[1];
    if (nis > nav->gate_threshold) {
        nav->count.consecutive_rejections++;
        if (nav->count.consecutive_rejections <= nav->cfg.gate_reset) {
            nav->count.fixes_rejected++;
            nav->step_flags |= AIDNAV_F_FIX_REJECTED;
            if (res) *res = r;
            return AIDNAV_OK;
        }
        /* Recovery (§6): after gate_reset consecutive rejections the next
         * rejected fix is applied — a run of rejections means the filter,
         * not the fixes, is off.  Widen the position covariance by the
         * innovation first, as an inflation record (§5a) so that the RTS
         * pass puts the jump here and not over the mission before it. */
        {
            const double add[3] = {nu[0] * nu[0], nu[1] * nu[1], 0.0};
            inflate(nav, add, AIDNAV_INFL_RECOVERY);
        }
        r.recovery = 1;
        nav->count.gate_recoveries++;
        nav->step_flags |= AIDNAV_F_RECOVERY;
    }
    lkf_update(&nav->kf, 2, H, p, NULL, R);
    nav->count.consecutive_rejections = 0;
    nav->count.fixes_used++;
    nav->step_flags |= AIDNAV_F_FIX_USED;
    nav->t_last_fix_used = s->utime;
    r.accepted = 1;
    if (res) *res = r;
    return AIDNAV_OK;
}

/* ---- outputs ------------------------------------------------------------ */

void aidnav_to_latlon(const aidnav_t *nav, double north, double east,
                      double *lat, double *lon)
{
    *lat = nav->origin_lat + north / nav->RM0;
    *lon = wrap_pi(nav->origin_lon + east / (nav->RN0 * nav->cos_lat0));
}

static void fill_solution(const aidnav_t *nav, int64_t t, const double *x,
                          const double *Pm /* rows `stride` doubles apart */, int stride,
                          uint32_t flags, aidnav_solution_t *o)
{
#define P(i, j) Pm[(i) * stride + (j)]
    memset(o, 0, sizeof *o);
    o->utime = t;
    o->north = x[NAV7_PN];
    o->east = x[NAV7_PE];
    aidnav_to_latlon(nav, o->north, o->east, &o->latitude, &o->longitude);
    o->heading = wrap_2pi(x[NAV7_PSI]);
    o->sigma_north = sqrt(P(NAV7_PN, NAV7_PN));
    o->sigma_east = sqrt(P(NAV7_PE, NAV7_PE));
    o->cov_north_east = P(NAV7_PN, NAV7_PE);
    o->sigma_heading = sqrt(P(NAV7_PSI, NAV7_PSI));
    o->compass_error = x[NAV7_CPSI];
    o->gyro_error = x[NAV7_BG];
    o->fix_error_north = x[NAV7_CN];
    o->fix_error_east = x[NAV7_CE];
    o->sigma_compass_error = sqrt(P(NAV7_CPSI, NAV7_CPSI));
    o->flags = flags;
#undef P
}

static uint32_t status_flags(const aidnav_t *nav, int64_t t)
{
    uint32_t f = attitude_flag(nav, t);
    if ((double)(t - nav->t_last_fix_used) * 1e-6 > nav->cfg.fix_timeout)
        f |= AIDNAV_F_NO_FIX;
    return f;
}

/* Flags of the pending step: NO_ATTITUDE was decided when the step opened
 * (step_flags), NO_FIX after its updates; the initialisation (record 0)
 * used the first fix and compass sample and is no propagate-only step. */
static uint32_t pending_flags(const aidnav_t *nav)
{
    uint32_t f = nav->step_flags;
    if ((double)(nav->t_step - nav->t_last_fix_used) * 1e-6 > nav->cfg.fix_timeout)
        f |= AIDNAV_F_NO_FIX;
    if (nav->count.steps > 1 &&
        !(f & (AIDNAV_F_FIX_USED | AIDNAV_F_FIX_REJECTED | AIDNAV_F_HEADING_USED)))
        f |= AIDNAV_F_PROPAGATE_ONLY;
    return f;
}

/* The flags of one epoch: the union of its records' (§5a: a record
 * superseded by an inflation record of its own time belongs to the same
 * epoch), PROPAGATE_ONLY only when none of them had a measurement. */
static uint32_t epoch_flags(uint32_t a, uint32_t b)
{
    const uint32_t upd = AIDNAV_F_FIX_USED | AIDNAV_F_FIX_REJECTED | AIDNAV_F_HEADING_USED;
    uint32_t f = (a | b) & ~(uint32_t)AIDNAV_F_PROPAGATE_ONLY;
    if (((a | b) & AIDNAV_F_PROPAGATE_ONLY) && !(f & upd)) f |= AIDNAV_F_PROPAGATE_ONLY;
    return f;
}

aidnav_status_t aidnav_solution(const aidnav_t *nav, aidnav_solution_t *out)
{
    uint32_t flags;
    int i;
    if (!nav || !out) return AIDNAV_E_ARG;
    if (!nav->initialised) return AIDNAV_E_NOT_INIT;
    flags = pending_flags(nav);
    for (i = 0; i < nav->n_pre; i++) {
        uint64_t w;
        memcpy(&w, nav->pre[i].user + 12, 8);
        flags = epoch_flags(flags, (uint32_t)(w >> 56));
    }
    fill_solution(nav, nav->t_step, nav->kf.x, &nav->kf.P[0][0], LKF_NMAX, flags, out);
    return AIDNAV_OK;
}

aidnav_status_t aidnav_solution_now(const aidnav_t *nav, aidnav_solution_t *out)
{
    aidnav_status_t st = aidnav_solution(nav, out);
    if (st != AIDNAV_OK) return st;
    /* Carry the step's estimate forward with the dead reckoning since the
     * step; sigmas stay those of the step (the extrapolation is at most
     * max_step long). */
    out->utime = nav->t_prev;
    out->north += nav->p_dr[0] - nav->p_dr_step[0];
    out->east += nav->p_dr[1] - nav->p_dr_step[1];
    aidnav_to_latlon(nav, out->north, out->east, &out->latitude, &out->longitude);
    out->heading = wrap_2pi(nav->kf.x[NAV7_PSI] + (nav->psi_g - nav->psi_g_step));
    out->flags = (out->flags & ~(uint32_t)(AIDNAV_F_NO_FIX | AIDNAV_F_NO_ATTITUDE)) |
                 status_flags(nav, nav->t_prev);
    return AIDNAV_OK;
}

aidnav_status_t aidnav_deadreckon(const aidnav_t *nav, aidnav_deadreckon_t *o)
{
    if (!nav || !o) return AIDNAV_E_ARG;
    if (!nav->initialised) return AIDNAV_E_NOT_INIT;
    memset(o, 0, sizeof *o);
    o->utime = nav->t_prev;
    o->north = nav->p_dr[0];
    o->east = nav->p_dr[1];
    aidnav_to_latlon(nav, o->north, o->east, &o->latitude, &o->longitude);
    o->heading_compass = nav->heading_c;
    o->heading_gyro = wrap_2pi(nav->psi_g);
    o->roll = nav->roll;
    o->pitch = nav->pitch;
    o->depth = nav->depth;
    o->velocity_north = nav->v_n[0];
    o->velocity_east = nav->v_n[1];
    o->flags = status_flags(nav, nav->t_prev) |
               (no_lock_at(nav, nav->t_prev) ? AIDNAV_F_NO_BOTTOM_LOCK : 0u);
    return AIDNAV_OK;
}

const aidnav_counters_t *aidnav_counters(const aidnav_t *nav)
{
    return nav ? &nav->count : (const aidnav_counters_t *)0;
}

uint64_t aidnav_record_count(const aidnav_t *nav)
{
    return nav && nav->initialised ? nav->count.steps : 0;
}

uint64_t aidnav_epoch_count(const aidnav_t *nav)
{
    return nav && nav->initialised ? nav->count.steps - nav->count.inflations : 0;
}

aidnav_status_t aidnav_finish(aidnav_t *nav)
{
    aidnav_status_t st;
    if (!nav) return AIDNAV_E_ARG;
    if (!nav->initialised) return AIDNAV_E_NOT_INIT;
    if (nav->finished) return AIDNAV_E_ARG;
    if ((st = write_pending(nav)) != AIDNAV_OK) return st;
    nav->n_pre = 0;
    nav->finished = 1;
    return AIDNAV_OK;
}

/* The smoothed records forward, as solutions through cb: utime from the
 * step lengths.  A solution is held until the next record shows it is not
 * superseded by an inflation record of its own time (§5a); those merge
 * their flags.  (A frame of its own, not under lkf_smooth's.) */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static aidnav_status_t deliver(const aidnav_t *nav, aidnav_solution_fn cb, void *ctx)
{
    aidnav_solution_t sol;
    double x[NAV7_N], P[NAV7_N * NAV7_N];
    uint8_t ub[AIDNAV_USER_BYTES];
    int64_t t = nav->t_init;
    uint64_t k;
    memset(&sol, 0, sizeof sol);
    for (k = 0; k < nav->count.steps; k++) {
        double du[3];
        int64_t dt_us;
        uint32_t nl, flags;
        if (lkf_load(&nav->store, NAV7_N, AIDNAV_USER_BYTES, k, x, P, ub) != LKF_OK)
            return AIDNAV_E_STORAGE;
        user_decode(ub, du, &dt_us, &nl, &flags);
        t += dt_us;
        if (k > 0 && dt_us == 0) {
            uint32_t merged = epoch_flags(sol.flags, flags);
            if (nl & AIDNAV_INFL_GAP) merged |= AIDNAV_F_GAP;
            fill_solution(nav, t, x, P, NAV7_N, merged, &sol);
            continue;
        }
        if (k > 0 && cb(ctx, &sol) != 0) return AIDNAV_E_CALLBACK;
        fill_solution(nav, t, x, P, NAV7_N, flags | AIDNAV_F_SMOOTHED, &sol);
    }
    if (nav->count.steps > 0 && cb(ctx, &sol) != 0) return AIDNAV_E_CALLBACK;
    return AIDNAV_OK;
}

aidnav_status_t aidnav_smooth(aidnav_t *nav, aidnav_solution_fn cb, void *ctx)
{
    lkf_status_t ls;
    if (!nav || !cb) return AIDNAV_E_ARG;
    if (!nav->finished || nav->smoothed) return AIDNAV_E_ARG;
    ls = lkf_smooth(&nav->ws.rts, &nav->store, NAV7_N, AIDNAV_USER_BYTES,
                    nav->count.steps, rts_transition, nav);
    nav->smoothed = 1;
    if (ls == LKF_E_STORAGE) return AIDNAV_E_STORAGE;
    if (ls != LKF_OK) return AIDNAV_E_NUMERIC;
    return deliver(nav, cb, ctx);
}

/* The hook of aidnav_smooth_hook, between lkf's and the caller's: the
 * record's time (backwards from the last record's by the step lengths) and
 * whether it is its epoch's delivered record. */
typedef struct {
    aidnav_rts_hook_fn hook;
    void *ctx;
    int64_t t;                     /* time of the record the next call gets */
    int next_is_inflation;         /* the record after it is an inflation record */
    uint64_t calls;
    int stopped;                   /* the caller's hook asked to stop */
} rts_hook_ctx_t;

static int rts_hook(void *hctx, uint64_t k, const uint8_t *user, const double *G,
                    const double *Ps)
{
    rts_hook_ctx_t *h = (rts_hook_ctx_t *)hctx;
    aidnav_rts_step_t s;
    double du[3];
    int64_t dt_us;
    uint32_t nl, flags;
    user_decode(user, du, &dt_us, &nl, &flags);
    s.record = k;
    s.utime = h->t;
    s.delivered = !h->next_is_inflation;
    s.inflation = k > 0 && dt_us == 0;
    s.G = G;
    s.P = Ps;
    h->t -= dt_us;
    h->next_is_inflation = s.inflation;
    h->calls++;
    if (h->hook(h->ctx, &s) != 0) {
        h->stopped = 1;
        return 1;
    }
    return 0;
}

aidnav_status_t aidnav_smooth_hook(aidnav_t *nav, aidnav_solution_fn cb, void *ctx,
                                   aidnav_rts_hook_fn hook, void *hook_ctx)
{
    rts_hook_ctx_t h;
    lkf_status_t ls;
    uint64_t k;
    if (!hook) return aidnav_smooth(nav, cb, ctx);
    if (!nav || !cb) return AIDNAV_E_ARG;
    if (!nav->finished || nav->smoothed) return AIDNAV_E_ARG;
    memset(&h, 0, sizeof h);
    h.hook = hook;
    h.ctx = hook_ctx;
    /* the last record's time: t_init plus every step length (a navigator
     * of aidnav_resume knows no more; for one of the forward pass this
     * equals t_step) */
    h.t = nav->t_init;
    for (k = 1; k < nav->count.steps; k++) {
        uint8_t ub[AIDNAV_USER_BYTES];
        double du[3];
        int64_t dt_us;
        uint32_t nl, flags;
        if (lkf_load(&nav->store, NAV7_N, AIDNAV_USER_BYTES, k, NULL, NULL, ub) != LKF_OK)
            return AIDNAV_E_STORAGE;
        user_decode(ub, du, &dt_us, &nl, &flags);
        h.t += dt_us;
    }
    ls = lkf_smooth_hook(&nav->ws.rts, &nav->store, NAV7_N, AIDNAV_USER_BYTES,
                         nav->count.steps, rts_transition, nav, rts_hook, &h);
    nav->smoothed = 1;
    if (ls == LKF_E_STORAGE) return AIDNAV_E_STORAGE;
    if (h.stopped) return AIDNAV_E_CALLBACK;
    if (ls != LKF_OK) return AIDNAV_E_NUMERIC;
    /* every record seen once, and the step lengths read in the pass add up
     * to those of the scan above (records that changed under us: storage) */
    if (h.calls != nav->count.steps || h.t != nav->t_init) return AIDNAV_E_STORAGE;
    return deliver(nav, cb, ctx);
}

aidnav_status_t aidnav_resume(aidnav_t *nav, const aidnav_config_t *cfg,
                              const lkf_storage_t *store, uint64_t nrec, int64_t t_init,
                              double origin_latitude, double origin_longitude)
{
    aidnav_status_t st;
    if (nrec == 0 || !fin(origin_latitude) || !fin(origin_longitude) ||
        fabs(origin_latitude) > 0.5 * PI - 1e-6 || fabs(origin_longitude) > TWO_PI)
        return AIDNAV_E_ARG;
    if ((st = aidnav_init(nav, cfg, store)) != AIDNAV_OK) return st;
    nav->origin_lat = origin_latitude;
    nav->origin_lon = origin_longitude;
    radii(origin_latitude, &nav->RM0, &nav->RN0);
    aidnav_sincos(origin_latitude, NULL, &nav->cos_lat0);
    nav->initialised = 1;
    nav->finished = 1;
    nav->t_init = t_init;
    nav->count.steps = nrec;
    return AIDNAV_OK;
}

/* Snapshot: a 32-byte header (magic, version, size of aidnav_t, hash of the
 * configuration) and the navigator's bytes. */
#define SNAP_HEADER 32u
static const char SNAP_MAGIC[8] = {'A', 'I', 'D', 'N', 'S', 'N', 'A', 'P'};

size_t aidnav_snapshot_size(void) { return SNAP_HEADER + sizeof(aidnav_t); }

aidnav_status_t aidnav_snapshot(const aidnav_t *nav, void *buf, size_t size)
{
    uint8_t *b = (uint8_t *)buf;
    const uint32_t ver = AIDNAV_RECORD_VERSION, sz = (uint32_t)sizeof(aidnav_t);
    uint64_t h;
    if (!nav || !buf || size < aidnav_snapshot_size()) return AIDNAV_E_ARG;
    h = aidnav_config_hash(&nav->cfg);
    memset(b, 0, SNAP_HEADER);
    memcpy(b, SNAP_MAGIC, 8);
    memcpy(b + 8, &ver, 4);
    memcpy(b + 12, &sz, 4);
    memcpy(b + 16, &h, 8);
    memcpy(b + SNAP_HEADER, nav, sizeof *nav);
    return AIDNAV_OK;
}

aidnav_status_t aidnav_restore(aidnav_t *nav, const void *buf, size_t size,
                               const aidnav_config_t *cfg, const lkf_storage_t *store)
{
    const uint8_t *b = (const uint8_t *)buf;
    uint32_t ver, sz;
    uint64_t h;
    if (!nav || !buf || !cfg || !store || !store->read || !store->write ||
        size < aidnav_snapshot_size())
        return AIDNAV_E_ARG;
    memcpy(&ver, b + 8, 4);
    memcpy(&sz, b + 12, 4);
    memcpy(&h, b + 16, 8);
    if (memcmp(b, SNAP_MAGIC, 8) != 0 || ver != AIDNAV_RECORD_VERSION ||
        sz != (uint32_t)sizeof(aidnav_t) || h != aidnav_config_hash(cfg))
        return AIDNAV_E_ARG;
    memcpy(nav, b + SNAP_HEADER, sizeof *nav);
    nav->store = *store;   /* callbacks are pointers of the process that wrote it */
    return AIDNAV_OK;
}
