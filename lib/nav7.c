/*
 * nav7.c — the 7-state error model: exact discrete transition, process
 * noise, measurement rows, initial covariance.  Contract in nav7.h, the
 * equations in docs/MODEL.md §4–6 (numbers below refer to it).
 */
#include "nav7.h"

#include <math.h>
#include <string.h>

#define DEG (3.14159265358979323846 / 180.0)

void nav7_params_default(nav7_params_t *p)
{
    /* DESIGN.md's default error model (the paper's Tables 1-2), §9. */
    p->fix_colored_sigma = 1.5;
    p->fix_colored_tau = 600.0;
    p->compass_white_sigma = 1.0 * DEG;
    p->compass_interval = 0.1;
    p->compass_colored_sigma = 2.0 * DEG;
    p->compass_colored_tau = 1200.0;
    p->rp_white_sigma = 0.07 * DEG;
    p->mru_interval = 0.02;
    p->gyro_colored_sigma = 10.0 * DEG / 3600.0;
    p->gyro_colored_tau = 3600.0;
    p->gyro_arw = 0.05 * DEG / 60.0;          /* 0.05 deg/sqrt(h) */
    p->dvl_white_sigma = 0.015;
    p->dvl_interval = 0.2;
    p->nolock_q = 0.25;
}

static int pos(double v) { return v - v == 0.0 && v > 0.0; }
static int nonneg(double v) { return v - v == 0.0 && v >= 0.0; }

int nav7_params_check(const nav7_params_t *p)
{
    if (!p) return -1;
    if (!pos(p->fix_colored_sigma) || !pos(p->fix_colored_tau) ||
        !pos(p->compass_white_sigma) || !pos(p->compass_interval) ||
        !pos(p->compass_colored_sigma) || !pos(p->compass_colored_tau) ||
        !nonneg(p->rp_white_sigma) || !pos(p->mru_interval) ||
        !pos(p->gyro_colored_sigma) || !pos(p->gyro_colored_tau) ||
        !nonneg(p->gyro_arw) || !nonneg(p->dvl_white_sigma) ||
        !pos(p->dvl_interval) || !nonneg(p->nolock_q))
        return -1;
    return 0;
}

void nav7_const_init(nav7_const_t *c, const nav7_params_t *p)
{
    memset(c, 0, sizeof *c);
    c->p = *p;
    /* A white error of std s on a sensor sampled every tau enters the
     * integrated quantity as a random walk of density s^2 tau (§5). */
    c->q_dp_white = p->dvl_white_sigma * p->dvl_white_sigma * p->dvl_interval;
    c->q_dp_angle = p->rp_white_sigma * p->rp_white_sigma * p->mru_interval;
    c->q_dp_compass = p->compass_white_sigma * p->compass_white_sigma *
                      p->compass_interval;
    c->q_psi = p->gyro_arw * p->gyro_arw;
}

double nav7_g(double x)
{
    /* g(x) = x - 3/2 + 2 e^-x - e^-2x / 2 = sum_{n>=3} (-1)^n (2 - 2^(n-1)) x^n / n!
     * (§5).  The closed form cancels catastrophically for small x (g ~ x^3/3),
     * so below 0.1 the series is summed; its terms fall by a factor of about
     * 2x/n, 20 terms reach double precision. */
    if (x < 0.1) {
        double term = x * x * x / 6.0;     /* x^n / n! at n = 3 */
        double p2 = 4.0;                   /* 2^(n-1) */
        double sum = 0.0;
        int n;
        for (n = 3; n < 24; n++) {
            const double c = (n & 1) ? -(2.0 - p2) : (2.0 - p2);
            const double add = c * term;
            sum += add;
            if (fabs(add) <= 1e-17 * fabs(sum)) break;
            term *= x / (double)(n + 1);
            p2 *= 2.0;
        }
        return sum;
    }
    return x - 1.5 + 2.0 * exp(-x) - 0.5 * exp(-2.0 * x);
}

/* Index of (i, j), i <= j, in a packed upper triangle of size n. */
#define PK(i, j) ((i) * NAV7_N - (i) * ((i) - 1) / 2 + ((j) - (i)))

void nav7_cache_init(nav7_cache_t *cache)
{
    memset(cache, 0, sizeof *cache);
    cache->dt = -1.0;
}

static void dt_terms(const nav7_const_t *c, double dt, nav7_cache_t *t)
{
    const nav7_params_t *p = &c->p;
    const double Tg = p->gyro_colored_tau, Tc = p->compass_colored_tau;
    const double sg2 = p->gyro_colored_sigma * p->gyro_colored_sigma;
    const double sc2 = p->compass_colored_sigma * p->compass_colored_sigma;
    const double sf2 = p->fix_colored_sigma * p->fix_colored_sigma;
    t->dt = dt;
    /* e = 1 - exp(-dt/T) (expm1: exact for small dt/T) */
    t->eg = -expm1(-dt / Tg);
    t->ec = -expm1(-dt / Tc);
    t->ef = -expm1(-dt / p->fix_colored_tau);
    t->q_dpsi = c->q_psi * dt + 2.0 * sg2 * Tg * Tg * nav7_g(dt / Tg);
    t->q_dpsi_bg = sg2 * Tg * t->eg * t->eg;
    t->q_bg = sg2 * t->eg * (2.0 - t->eg);
    t->q_cpsi = sc2 * t->ec * (2.0 - t->ec);
    t->q_fix = sf2 * t->ef * (2.0 - t->ef);
    t->q_kk_colored = 2.0 * sc2 * Tc * Tc * nav7_g(dt / Tc);
}

void nav7_transition(const nav7_const_t *c, nav7_cache_t *cache, double dt,
                     const double du[3], double t_nolock, lkf_sparse_t *F,
                     double Q[LKF_NPACK(NAV7_N)], double u[NAV7_N])
{
    const nav7_params_t *p = &c->p;
    nav7_cache_t local;
    const nav7_cache_t *t;
    const double Tg = p->gyro_colored_tau, Tc = p->compass_colored_tau;
    const double sc2 = p->compass_colored_sigma * p->compass_colored_sigma;
    double vn = 0.0, ve = 0.0, k[2], qiso, qkk, fk;

    if (cache) {
        if (cache->dt != dt) dt_terms(c, dt, cache);
        t = cache;
    } else {
        dt_terms(c, dt, &local);
        t = &local;
    }
    if (dt > 0.0) {
        vn = du[0] / dt;
        ve = du[1] / dt;
    }
    /* dp' = k c_psi: a heading error c rotates v by c, k = (-v_E, v_N). */
    k[0] = -ve;
    k[1] = vn;

    /* F_y = J F_x J: the off-diagonals linking p, psi to their drivers flip
     * sign (nav7.h). 10 non-zeros, in a fixed order. */
    {
        static const uint8_t rows[10] = {NAV7_PN, NAV7_PE, NAV7_PSI, NAV7_BG, NAV7_CPSI,
                                         NAV7_CN, NAV7_CE, NAV7_PSI, NAV7_PN, NAV7_PE};
        static const uint8_t cols[10] = {NAV7_PN, NAV7_PE, NAV7_PSI, NAV7_BG, NAV7_CPSI,
                                         NAV7_CN, NAV7_CE, NAV7_BG, NAV7_CPSI, NAV7_CPSI};
        fk = Tc * t->ec;
        memcpy(F->row, rows, sizeof rows);
        memcpy(F->col, cols, sizeof cols);
        F->val[0] = 1.0;
        F->val[1] = 1.0;
        F->val[2] = 1.0;
        F->val[3] = 1.0 - t->eg;
        F->val[4] = 1.0 - t->ec;
        F->val[5] = 1.0 - t->ef;
        F->val[6] = 1.0 - t->ef;
        F->val[7] = -Tg * t->eg;
        F->val[8] = -k[0] * fk;
        F->val[9] = -k[1] * fk;
        F->nnz = 10;
    }

    /* Q_y = J Q_x J, exact integrals of docs/MODEL.md §5.  Every packed
     * element written, in order (straight-line stores, no memset). */
    qiso = (c->q_dp_white + c->q_dp_angle * (vn * vn + ve * ve)) * dt +
           p->nolock_q * t_nolock;
    qkk = t->q_kk_colored + c->q_dp_compass * dt;
    /* row p_N: (PN,PN) (PN,PE) (PN,PSI) (PN,BG) (PN,CPSI) (PN,CN) (PN,CE) */
    Q[0] = qkk * k[0] * k[0] + qiso; Q[1] = qkk * k[0] * k[1]; Q[2] = 0.0; Q[3] = 0.0;
    Q[4] = -k[0] * sc2 * Tc * t->ec * t->ec; Q[5] = 0.0; Q[6] = 0.0;
    /* row p_E: (PE,PE) (PE,PSI) (PE,BG) (PE,CPSI) (PE,CN) (PE,CE) */
    Q[7] = qkk * k[1] * k[1] + qiso; Q[8] = 0.0; Q[9] = 0.0; Q[10] = -k[1] * sc2 * Tc * t->ec * t->ec;
    Q[11] = 0.0; Q[12] = 0.0;
    /* row psi: (PSI,PSI) (PSI,BG) (PSI,CPSI) (PSI,CN) (PSI,CE) */
    Q[13] = t->q_dpsi; Q[14] = -t->q_dpsi_bg; Q[15] = 0.0; Q[16] = 0.0; Q[17] = 0.0;
    /* rows b_g, c_psi, c_N, c_E */
    Q[18] = t->q_bg; Q[19] = 0.0; Q[20] = 0.0; Q[21] = 0.0;
    Q[22] = t->q_cpsi; Q[23] = 0.0; Q[24] = 0.0;
    Q[25] = t->q_fix; Q[26] = 0.0;
    Q[27] = t->q_fix;

    u[NAV7_PN] = du[0];
    u[NAV7_PE] = du[1];
    u[NAV7_PSI] = du[2];
    u[NAV7_BG] = 0.0;
    u[NAV7_CPSI] = 0.0;
    u[NAV7_CN] = 0.0;
    u[NAV7_CE] = 0.0;
}

/* The packed indices above are those of PK (checked at compile time). */
typedef char nav7_pk_check[(PK(NAV7_PN, NAV7_CPSI) == 4 && PK(NAV7_PE, NAV7_PE) == 7 &&
                            PK(NAV7_PE, NAV7_CPSI) == 10 && PK(NAV7_PSI, NAV7_PSI) == 13 &&
                            PK(NAV7_PSI, NAV7_BG) == 14 && PK(NAV7_BG, NAV7_BG) == 18 &&
                            PK(NAV7_CPSI, NAV7_CPSI) == 22 && PK(NAV7_CN, NAV7_CN) == 25 &&
                            PK(NAV7_CE, NAV7_CE) == 27) ? 1 : -1];

void nav7_rows_fix(lkf_row_t H[2])
{
    /* z = p_fix = p + c + w  (error form: p_fix - p_DR = c - dp + w) */
    memset(H, 0, 2 * sizeof *H);
    lkf_row_add(&H[0], NAV7_PN, 1.0);
    lkf_row_add(&H[0], NAV7_CN, 1.0);
    lkf_row_add(&H[1], NAV7_PE, 1.0);
    lkf_row_add(&H[1], NAV7_CE, 1.0);
}

void nav7_row_heading(lkf_row_t *h)
{
    /* z = psi_c = psi + c_psi + w  (error form: psi_c - psi_g = c_psi - dpsi + w) */
    memset(h, 0, sizeof *h);
    lkf_row_add(h, NAV7_PSI, 1.0);
    lkf_row_add(h, NAV7_CPSI, 1.0);
}

void nav7_initial(const nav7_const_t *c, const double p0[2], const double sw[2],
                  double psi0, double x0[NAV7_N], double P0[NAV7_N * NAV7_N])
{
    const nav7_params_t *p = &c->p;
    const double sf2 = p->fix_colored_sigma * p->fix_colored_sigma;
    const double sc2 = p->compass_colored_sigma * p->compass_colored_sigma;
    const double sw2 = p->compass_white_sigma * p->compass_white_sigma;
    int i;
    for (i = 0; i < NAV7_N; i++) x0[i] = 0.0;
    for (i = 0; i < NAV7_N * NAV7_N; i++) P0[i] = 0.0;
    x0[NAV7_PN] = p0[0];
    x0[NAV7_PE] = p0[1];
    x0[NAV7_PSI] = psi0;
#define P_(i, j) P0[(i) * NAV7_N + (j)]
    /* dp = c + w at the first fix, dpsi = c_psi + w at the first compass
     * sample (§4); in estimate form the cross terms change sign. */
    P_(NAV7_PN, NAV7_PN) = sf2 + sw[0] * sw[0];
    P_(NAV7_PE, NAV7_PE) = sf2 + sw[1] * sw[1];
    P_(NAV7_PN, NAV7_CN) = P_(NAV7_CN, NAV7_PN) = -sf2;
    P_(NAV7_PE, NAV7_CE) = P_(NAV7_CE, NAV7_PE) = -sf2;
    P_(NAV7_CN, NAV7_CN) = sf2;
    P_(NAV7_CE, NAV7_CE) = sf2;
    P_(NAV7_PSI, NAV7_PSI) = sc2 + sw2;
    P_(NAV7_PSI, NAV7_CPSI) = P_(NAV7_CPSI, NAV7_PSI) = -sc2;
    P_(NAV7_CPSI, NAV7_CPSI) = sc2;
    P_(NAV7_BG, NAV7_BG) = p->gyro_colored_sigma * p->gyro_colored_sigma;
#undef P_
}
