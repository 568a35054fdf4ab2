/*
 * nav7.h — the 7-state error model of the HUGIN aided-navigation filter
 * (Gade & Jalving, Section III; docs/MODEL.md §5–6): the error-model
 * parameters, the exact discrete transition F and process noise Q of one
 * filter step, the measurement rows and the initial covariance.  Middle layer
 * of the core: it knows the sensors' error models and the lkf.h matrices,
 * nothing of samples, storage or time stamps.
 *
 * Error state (computed or measured minus true), DESIGN.md:
 *   dp_N, dp_E  error of the dead-reckoned position p_DR        (m)
 *   dpsi        error of the gyro-computed heading psi_g        (rad)
 *   b_g         colored gyro heading-rate error, 1st-order Markov (rad/s)
 *   c_psi       colored compass error, 1st-order Markov          (rad)
 *   c_N, c_E    colored position-fix error, 1st-order Markov     (m)
 *
 * The filter carries this state in *estimate form*: y = J x + [p_DR, psi_g,
 * 0, 0, 0, 0, 0] with J = diag(-1, -1, -1, 1, 1, 1, 1), i.e.
 *   y = [p_N, p_E, psi, b_g, c_psi, c_N, c_E],  p = p_DR - dp, psi = psi_g - dpsi.
 * It is an exact affine change of variables: the Kalman filter and RTS
 * smoother of y give exactly the estimates (computed minus estimated error)
 * and covariances (P_y = J P_x J) of the paper's error-state filter, while the
 * stored state already is the navigation solution.  The transition of y has
 * the offset u = [dp_DR_N, dp_DR_E, dpsi_g, 0, 0, 0, 0] (the increments of the
 * computed quantities over the step) and F_y = J F_x J, Q_y = J Q_x J; the
 * measurement rows become  fix: z = p + c + w,  heading: z = psi + c_psi + w.
 * Every matrix below is for y.
 */
#ifndef AIDNAV_NAV7_H
#define AIDNAV_NAV7_H

#include "lkf.h"

#ifdef __cplusplus
extern "C" {
#endif

#define NAV7_N 7
/* State indices. */
enum { NAV7_PN = 0, NAV7_PE = 1, NAV7_PSI = 2, NAV7_BG = 3, NAV7_CPSI = 4,
       NAV7_CN = 5, NAV7_CE = 6 };

/* Error-model parameters (SI; DESIGN.md's default table, docs/MODEL.md §9). */
typedef struct {
    double fix_colored_sigma;      /* m, 1 sigma of c_N, c_E */
    double fix_colored_tau;        /* s, their time constant */
    double compass_white_sigma;    /* rad */
    double compass_interval;       /* s, nominal compass sample interval */
    double compass_colored_sigma;  /* rad, 1 sigma of c_psi */
    double compass_colored_tau;    /* s */
    double rp_white_sigma;         /* rad, MRU roll/pitch white noise */
    double mru_interval;           /* s, nominal MRU sample interval */
    double gyro_colored_sigma;     /* rad/s, 1 sigma of b_g */
    double gyro_colored_tau;       /* s */
    double gyro_arw;               /* rad/sqrt(s), angle random walk of psi_g */
    double dvl_white_sigma;        /* m/s, per axis */
    double dvl_interval;           /* s, nominal DVL sample interval */
    double nolock_q;               /* m^2/s per axis, added without bottom lock */
} nav7_params_t;

/* Step-independent constants derived from the parameters. */
typedef struct {
    nav7_params_t p;
    double q_dp_white;             /* m^2/s: sigma_dvl^2 tau_dvl */
    double q_dp_angle;             /* rad^2 s: sigma_rp^2 tau_mru (times |v|^2) */
    double q_dp_compass;           /* rad^2 s: sigma_cw^2 tau_c (times k k') */
    double q_psi;                  /* rad^2/s: gyro_arw^2 */
} nav7_const_t;

/* The terms of a transition that depend on dt only, kept between calls so
 * that steps of equal length (the usual case) skip the exponentials. */
typedef struct {
    double dt;                     /* < 0: empty */
    double eg, ec, ef;             /* 1 - exp(-dt/T) */
    double q_dpsi, q_dpsi_bg, q_bg, q_cpsi, q_fix, q_kk_colored;
} nav7_cache_t;

void nav7_cache_init(nav7_cache_t *cache);

void nav7_params_default(nav7_params_t *p);
/* 0 when every parameter is finite and positive (nolock_q, gyro_arw >= 0). */
int nav7_params_check(const nav7_params_t *p);
void nav7_const_init(nav7_const_t *c, const nav7_params_t *p);

/*
 * Transition of y over one step of dt seconds (dt >= 0) with DR increments
 * du = (dp_DR_N, dp_DR_E, dpsi_g) and t_nolock seconds without DVL bottom
 * lock.  The step's mean velocity is du[0..1] / dt.  F is overwritten with
 * its 10 non-zeros; Q (packed, 28) and u (7) are overwritten.  `cache` may
 * be NULL; the result is bit-identical with or without it.
 */
void nav7_transition(const nav7_const_t *c, nav7_cache_t *cache, double dt,
                     const double du[3],
                     double t_nolock, lkf_sparse_t *F, double Q[LKF_NPACK(NAV7_N)],
                     double u[NAV7_N]);

/* Measurement rows: fix north/east (z = p + c + w), heading (z = psi + c_psi + w). */
void nav7_rows_fix(lkf_row_t H[2]);
void nav7_row_heading(lkf_row_t *h);

/*
 * Initial estimate and covariance (docs/MODEL.md §4) from the first fix
 * (position p0 in local metres, white sigmas sw[2]) and the first true
 * compass heading psi0.  P0 is 7 x 7 row-major.
 */
void nav7_initial(const nav7_const_t *c, const double p0[2], const double sw[2],
                  double psi0, double x0[NAV7_N], double P0[NAV7_N * NAV7_N]);

/* g(x) = x - 3/2 + 2 e^-x - e^-2x / 2, accurate for every x >= 0. */
double nav7_g(double x);

#ifdef __cplusplus
}
#endif
#endif /* AIDNAV_NAV7_H */
