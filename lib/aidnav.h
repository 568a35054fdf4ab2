/*
 * aidnav.h — the navigator: HUGIN-style aided navigation for an underwater
 * vehicle (Gade & Jalving, FFI), the top layer of aidnav's C99 core.
 *
 * Feed it the vehicle's sensor samples (MRU attitude and rates, compass, DVL,
 * depth) and the position fixes (DGPS + HiPAP), one call per sample, in
 * non-decreasing time order and in any interleaving.  It integrates the two
 * computed quantities (dead-reckoned position, gyro heading), runs the
 * 7-state error-state Kalman filter of the paper, saves one fixed-size record
 * per filter step to the storage the caller provides, and after the mission
 * runs the Rauch–Tung–Striebel pass and delivers the smoothed solutions in
 * time order through a callback.  docs/MODEL.md states the algorithm
 * exactly; nav7.h holds the model's matrices.
 *
 * Memory and I/O: aidnav_t is a complete struct of fixed size
 * (sizeof(aidnav_t), about 15 KB with the smoother's workspace); the caller
 * allocates it.  The core never allocates, never does I/O and has no global
 * state; storage is reached only through the lkf_storage_t callbacks (memory:
 * aidnav_store_mem.h, file: aidnav_store_file.h).  Not thread-safe per
 * object; distinct objects are independent.
 *
 * Failure: every function returns an aidnav_status_t (AIDNAV_OK = 0).  A call
 * that fails — a non-finite or out-of-range sample, time going backwards,
 * storage failure — leaves the aidnav_t byte-identical to what it was before
 * the call (tested).  A fix rejected by the innovation gate is not a failure:
 * it returns AIDNAV_OK and reports its NIS in aidnav_fix_result_t.
 *
 * DVL without bottom lock (a sample with bottom_lock = 0, or no DVL sample
 * for dvl_timeout, counted from the last DVL sample on): the dead reckoning
 * holds the last bottom-locked body velocity (zero before any), the position
 * error grows by the extra random walk model.nolock_q (m^2/s per axis) for
 * the time without lock, and the step is flagged AIDNAV_F_NO_BOTTOM_LOCK
 * (docs/MODEL.md §2, §5).
 *
 * Covariance changes outside F P F' + Q (docs/MODEL.md §5a).  A gate
 * recovery and a data gap (no sample at all for more than gap_min) widen
 * the covariance; each widening is its own *inflation record*, a
 * zero-length step (F = I, Q = the added variances, u = 0) at the time of
 * the step it widens, so the RTS pass sees exactly what the filter did and
 * puts the jump where it happened.  aidnav_smooth delivers one solution per
 * epoch: a record followed by inflation records at its own time is
 * superseded by the last of them (flags merged).  A sample more than
 * max_gap after the previous one is refused with AIDNAV_E_GAP (state
 * unchanged): the caller ends the segment there (aidnav_finish,
 * aidnav_smooth) and starts a new navigator with that sample.
 *
 * Units: SI, angles in radians, latitude/longitude in radians, time as int64
 * microseconds (utime, the time of validity of the sample).  Frames: NED
 * navigation frame, body x forward, y starboard, z down.  Positions are
 * metres north/east of the mission origin.
 *
 * Storage record (300 bytes, AIDNAV_RECORD_SIZE, format
 * AIDNAV_RECORD_VERSION): the lkf record of lkf.h with n = 7 and 20 user
 * bytes.  The state stored is the *estimate form* of
 * the paper's error state (an exact affine change of variables, see
 * nav7.h): x = [p_N, p_E, psi, b_g, c_psi, c_N, c_E] with p = p_DR - dp,
 * psi = psi_g - dpsi, so that smoothing needs no dead-reckoning history.  User
 * bytes of record k (little-endian as the machine writes them):
 *     float    u[3]    transition offset from step k-1 to k: the increments
 *                      of p_DR north, east (m) and psi_g (rad), as rounded
 *                      to float and used by the filter itself
 *     uint64   word    bits 0-39: dt_us, the step length t_k - t_{k-1} (us);
 *                      bits 40-55: the share of the step without DVL bottom
 *                      lock, in 1/65535; bits 56-63: AIDNAV_F_* flags & 0xff
 * Record 0 is the initialisation (dt_us = 0; not flagged PROPAGATE_ONLY).
 * A record k > 0 with dt_us = 0 is an inflation record: u[3] are then the
 * variances added to p_N, p_E (m^2) and psi (rad^2), as rounded to float
 * and used by the filter itself, and bits 40-55 say why (AIDNAV_INFL_*).
 * NO_ATTITUDE is decided at the step's own time, NO_FIX after its updates.
 */
#ifndef AIDNAV_AIDNAV_H
#define AIDNAV_AIDNAV_H

#include <stdint.h>
#include "lkf.h"
#include "nav7.h"

#ifdef __cplusplus
extern "C" {
#endif

#define AIDNAV_USER_BYTES 20
#define AIDNAV_RECORD_SIZE LKF_RECORD_SIZE(NAV7_N, AIDNAV_USER_BYTES)
/* Format of the storage records; bumped whenever their meaning changes
 * (2: inflation records). */
#define AIDNAV_RECORD_VERSION 2u
/* Why an inflation record widened the covariance (bits 40-55 of its word). */
#define AIDNAV_INFL_GAP 1u         /* a data gap */
#define AIDNAV_INFL_RECOVERY 2u    /* a gate recovery */
/* Inflation records one step can carry before the next step is written. */
#define AIDNAV_PRE_MAX 2
/* |utime| must stay below this (2^62 us, 146 000 years): every difference
 * of two accepted times then fits in an int64. */
#define AIDNAV_UTIME_LIMIT ((int64_t)1 << 62)

typedef enum {
    AIDNAV_OK = 0,
    AIDNAV_E_ARG,          /* NULL pointer or bad configuration */
    AIDNAV_E_NONFINITE,    /* a sample field is NaN or infinite */
    AIDNAV_E_RANGE,        /* a sample field is out of its physical range */
    AIDNAV_E_TIME,         /* utime earlier than the previous sample's */
    AIDNAV_E_GAP,          /* more than max_gap after the previous sample
                              (or a step longer than 2^40 us): end the segment */
    AIDNAV_E_STORAGE,      /* the storage callback failed */
    AIDNAV_E_NOT_INIT,     /* no filter yet (no fix with heading seen) */
    AIDNAV_E_NUMERIC,      /* a covariance lost positive definiteness */
    AIDNAV_E_CALLBACK,     /* the solution callback asked to stop */
    AIDNAV_E_DUPLICATE     /* a second sample of one sensor at the same utime */
} aidnav_status_t;

const char *aidnav_status_str(aidnav_status_t s);

/* Solution and record flags (the low 8 are also kept in each record). */
enum {
    AIDNAV_F_NO_BOTTOM_LOCK = 1u << 0, /* DVL without bottom lock in this step */
    AIDNAV_F_FIX_USED       = 1u << 1, /* a fix was applied in this step */
    AIDNAV_F_FIX_REJECTED   = 1u << 2, /* a fix was rejected by the gate */
    AIDNAV_F_RECOVERY       = 1u << 3, /* gate recovery after a run of rejections */
    AIDNAV_F_HEADING_USED   = 1u << 4, /* a compass heading was applied */
    AIDNAV_F_NO_FIX         = 1u << 5, /* no fix applied for > fix_timeout */
    AIDNAV_F_NO_ATTITUDE    = 1u << 6, /* no MRU sample for > attitude_timeout */
    AIDNAV_F_PROPAGATE_ONLY = 1u << 7, /* step without any measurement */
    AIDNAV_F_SMOOTHED       = 1u << 8, /* solution from the RTS pass */
    AIDNAV_F_GAP            = 1u << 9  /* the first epoch after a data gap
                                          (smoothed solutions only) */
};

/* Every parameter; aidnav_config_default() gives docs/MODEL.md §9. */
typedef struct {
    nav7_params_t model;           /* error model (nav7.h) */
    double declination;            /* rad, east positive: true = magnetic + decl */
    double lever_dvl[3];           /* m, body: DVL from the reference point */
    double lever_transponder[3];   /* m, body: HiPAP transponder */
    double fix_white_a;            /* m: fix white sigma = sqrt(a^2 + (k*slant)^2) */
    double fix_white_k;            /* per m of slant range */
    double gate_probability;       /* chi-square quantile of the fix gate, (0,1) */
    int gate_reset;                /* consecutive rejections before recovery, >= 1 */
    double max_step;               /* s: longest step without a measurement */
    double dvl_timeout;            /* s: DVL older than this = no bottom lock */
    double fix_timeout;            /* s: flag AIDNAV_F_NO_FIX after this */
    double attitude_timeout;       /* s: flag AIDNAV_F_NO_ATTITUDE after this */
    int second_order;              /* 1: second-order compass term of the DR
                                      (docs/MODEL.md §5); 0: purely linear */
    double gap_min;                /* s: no sample at all for longer than this
                                      is a data gap (>= max_step) */
    double gap_speed;              /* m/s: 1-sigma speed per axis of the motion
                                      nobody saw in a gap (position sigma
                                      grows by gap_speed * gap) */
    double gap_rate;               /* rad/s: the same for the heading (its
                                      sigma grows by gap_rate * gap, <= pi) */
    double max_gap;                /* s: a longer gap ends the segment
                                      (AIDNAV_E_GAP), <= 1e6 */
    int use_origin;                /* 1: origin below; 0: the first fix */
    double origin_latitude;        /* rad */
    double origin_longitude;       /* rad */
} aidnav_config_t;

/* Samples (plain C structs; the tools convert LCM messages to these). */
typedef struct {
    int64_t utime;
    double roll;                   /* rad, Euler ZYX, |roll| < pi */
    double pitch;                  /* rad, |pitch| < pi/2 - 0.01 */
    double rate[3];                /* rad/s, body rate relative inertial space */
} aidnav_attitude_in_t;

typedef struct {
    int64_t utime;
    double heading;                /* rad, magnetic, any value (wrapped) */
} aidnav_heading_in_t;

typedef struct {
    int64_t utime;
    double velocity[3];            /* m/s, body frame, over ground, |v| < 20 */
    int bottom_lock;               /* 0: no bottom lock (velocity ignored) */
} aidnav_dvl_in_t;

typedef struct {
    int64_t utime;
    double depth;                  /* m, positive down, -100 < d < 12000 */
} aidnav_depth_in_t;

typedef struct {
    int64_t utime;
    double latitude;               /* rad, of the transponder */
    double longitude;              /* rad */
    double depth;                  /* m, <= 0: unknown */
    double slant_range;            /* m, <= 0: unknown (then depth is used) */
    double sigma_north;            /* m, white 1-sigma; <= 0: use the model */
    double sigma_east;             /* m */
} aidnav_fix_in_t;

/* What happened to a fix. */
typedef struct {
    int used_for_init;             /* 1: it initialised the filter */
    int accepted;                  /* 1: applied (also after a recovery) */
    int recovery;                  /* 1: applied by the gate recovery */
    double nis;                    /* normalised innovation squared (2 dof) */
    double threshold;              /* gate threshold it was tested against */
    double innovation[2];          /* m, north/east: measured - predicted */
    double sigma[2];               /* m, white sigma used, north/east */
    double innovation_cov[3];      /* m^2: S = H P H' + R of the gate (the
                                      covariance before this fix's update,
                                      after any heading update of the same
                                      step): S_NN, S_NE, S_EE; zero for the
                                      fix that initialised the filter */
} aidnav_fix_result_t;

/* What happened to a compass heading (aidnav_heading_r). */
typedef struct {
    int used;                      /* 1: applied as a filter update (0 before
                                      the filter is initialised) */
    double innovation;             /* rad: measured - predicted (wrapped) */
    double innovation_var;         /* rad^2: S = h P h' + r before the update */
} aidnav_heading_result_t;

typedef struct {
    int64_t utime;
    double north, east;            /* m from the origin */
    double latitude, longitude;    /* rad */
    double heading;                /* rad, true, [0, 2pi) */
    double sigma_north, sigma_east;/* m, 1 sigma */
    double cov_north_east;         /* m^2 */
    double sigma_heading;          /* rad */
    double compass_error;          /* rad: estimated colored compass error */
    double gyro_error;             /* rad/s: estimated colored gyro error */
    double fix_error_north;        /* m: estimated colored fix error */
    double fix_error_east;         /* m */
    double sigma_compass_error;    /* rad */
    uint32_t flags;                /* AIDNAV_F_* */
} aidnav_solution_t;

/* Dead reckoning (the computed quantities, no filter correction). */
typedef struct {
    int64_t utime;
    double north, east;            /* m: p_DR */
    double latitude, longitude;    /* rad */
    double heading_compass;        /* rad, true, held compass heading */
    double heading_gyro;           /* rad, true, psi_g wrapped to [0, 2pi) */
    double roll, pitch;            /* rad, held MRU values */
    double depth;                  /* m, held */
    double velocity_north, velocity_east; /* m/s, held v_n */
    uint32_t flags;
} aidnav_deadreckon_t;

typedef struct {
    uint64_t attitude, heading, dvl, depth, fix;   /* samples accepted */
    uint64_t fixes_used, fixes_rejected, gate_recoveries;
    uint64_t headings_used;
    uint64_t steps;                /* records written so far (incl. pending) */
    uint64_t inflations;           /* inflation records among them */
    uint64_t gaps;                 /* data gaps crossed */
    double gap_time;               /* s in those gaps */
    double gap_longest;            /* s, the longest of them */
    double nolock_time;            /* s without DVL bottom lock since init */
    int consecutive_rejections;
} aidnav_counters_t;

/* Callback receiving smoothed solutions in time order; non-zero stops. */
typedef int (*aidnav_solution_fn)(void *ctx, const aidnav_solution_t *s);

/* The navigator.  Treat as opaque; read it through the functions below. */
typedef struct {
    aidnav_config_t cfg;
    double gate_threshold;
    nav7_const_t mc;               /* step-independent model constants */
    nav7_cache_t cache;            /* dt-only terms of the last transition */
    lkf_storage_t store;
    int initialised, finished, smoothed;
    int have_attitude, have_heading, have_dvl, have_depth;
    int dvl_lock;                  /* latest DVL sample had bottom lock */
    int64_t t_prev;                /* time of the latest sample */
    int64_t t_step;                /* time of the current (pending) step */
    int64_t t_init;
    int64_t t_attitude, t_dvl, t_last_fix_used;
    int64_t t_sensor[5];           /* latest utime per sensor (zero-step check) */
    int n_sensor[5];
    double origin_lat, origin_lon;
    double RM0, RN0;               /* WGS-84 radii at the origin */
    double cos_lat0;               /* cos(origin_lat) */
    /* held sensor values */
    double roll, pitch, rate[3], heading_c, vel_b[3], depth;
    /* their sines and cosines, computed once per sample that sets them */
    double sc_roll[2], sc_pitch[2], sc_heading_c[2];
    double v_n[2], psi_dot;
    /* computed quantities */
    double p_dr[2], psi_g;
    double carry[3];               /* rounding residue of the float increments */
    double p_dr_step[2], psi_g_step; /* p_DR, psi_g at the pending step */
    double nolock_step;            /* s without bottom lock in this step */
    uint32_t step_flags;           /* flags of the pending step */
    uint8_t step_user[AIDNAV_USER_BYTES]; /* user bytes of the pending step */
    /* records of the pending step's time superseded by inflation records
     * (written, in order before the pending one, with it) */
    int n_pre;
    struct {
        lkf_t kf;
        uint8_t user[AIDNAV_USER_BYTES];  /* flags byte final */
    } pre[AIDNAV_PRE_MAX];
    lkf_t kf;
    aidnav_counters_t count;
    /* Workspace, none of it carried from one call to the next: the RTS
     * pass's (aidnav_smooth), and until then the forward pass's scratch for
     * a step's F, Q, u and F P (lkf_predict_ws), kept off the stack of a
     * small target (docs/ONBOARD.md).  sizeof(aidnav_t) is that of the RTS
     * workspace alone. */
    union {
        lkf_rts_t rts;
        struct {
            lkf_sparse_t F;
            double Q[LKF_NPACK(LKF_NMAX)], u[LKF_NMAX];
            double G[LKF_NMAX][LKF_NMAX];
        } step;
    } ws;
} aidnav_t;

void aidnav_config_default(aidnav_config_t *cfg);
/* Checks a configuration; AIDNAV_OK or AIDNAV_E_ARG. */
aidnav_status_t aidnav_config_check(const aidnav_config_t *cfg);

/* Start a navigator writing its records through `store` (copied). */
aidnav_status_t aidnav_init(aidnav_t *nav, const aidnav_config_t *cfg,
                            const lkf_storage_t *store);

aidnav_status_t aidnav_attitude(aidnav_t *nav, const aidnav_attitude_in_t *s);
aidnav_status_t aidnav_heading(aidnav_t *nav, const aidnav_heading_in_t *s);
/* The same, reporting the update's innovation in *res (may be NULL; filled
 * only on AIDNAV_OK).  aidnav_heading is aidnav_heading_r with res = NULL. */
aidnav_status_t aidnav_heading_r(aidnav_t *nav, const aidnav_heading_in_t *s,
                                 aidnav_heading_result_t *res);
aidnav_status_t aidnav_dvl(aidnav_t *nav, const aidnav_dvl_in_t *s);
aidnav_status_t aidnav_depth(aidnav_t *nav, const aidnav_depth_in_t *s);
/* res may be NULL. */
aidnav_status_t aidnav_fix(aidnav_t *nav, const aidnav_fix_in_t *s,
                           aidnav_fix_result_t *res);

/* Current filtered solution at the latest filter step. */
aidnav_status_t aidnav_solution(const aidnav_t *nav, aidnav_solution_t *out);
/* Filtered solution extrapolated with the dead reckoning to the latest
 * sample time (what an onboard consumer wants between steps). */
aidnav_status_t aidnav_solution_now(const aidnav_t *nav, aidnav_solution_t *out);
aidnav_status_t aidnav_deadreckon(const aidnav_t *nav, aidnav_deadreckon_t *out);
const aidnav_counters_t *aidnav_counters(const aidnav_t *nav);

/* Number of records the mission will have after aidnav_finish. */
uint64_t aidnav_record_count(const aidnav_t *nav);
/* Number of solutions aidnav_smooth will deliver (records less inflation
 * records): one per distinct step time.  Steps the navigator took so far,
 * the pending one included. */
uint64_t aidnav_epoch_count(const aidnav_t *nav);

/* Write the pending (last) record.  Call once after the last sample. */
aidnav_status_t aidnav_finish(aidnav_t *nav);

/*
 * After aidnav_finish: the RTS pass over the records (in place), then the
 * smoothed solutions in time order through `cb`.  The records then hold
 * smoothed estimates; calling it twice is AIDNAV_E_ARG.
 */
aidnav_status_t aidnav_smooth(aidnav_t *nav, aidnav_solution_fn cb, void *ctx);

/*
 * aidnav_smooth with a hook into the RTS pass (lkf_smooth_hook), for a
 * caller that carries matrices of its own backwards, e.g. the smoothed
 * cross-covariance of two epochs (aidnav-smooth --cross-cov):
 *     Cov(err_s(a), err_s(b)) = G_a G_{a+1} ... G_{b-1} P_s(b)   (records a < b)
 * over every record between them, inflation records included (their G is
 * that of F = I).  hook(hook_ctx, s) is called once per record during the
 * backward pass, last record first, before any solution is delivered; s
 * (valid during the call) gives the record, its utime, whether it is the
 * record whose smoothed solution aidnav_smooth delivers for its epoch (the
 * last record of its time: delivered = 1) and whether it is an inflation
 * record, the gain G_k (NULL for the last record) and P_s(k), 7 x 7 in the
 * state order of nav7.h (NAV7_PN, NAV7_PE, NAV7_PSI: the north, east and
 * heading of the delivered solution), rows LKF_NMAX doubles apart.  A
 * non-zero return stops the pass: AIDNAV_E_CALLBACK (the records are then
 * unusable).  The smoothed solutions are bit-identical with and without a
 * hook; hook = NULL is aidnav_smooth.  Cost: one extra read of every
 * record's user bytes (the last record's time for a resumed navigator),
 * the hook's own work, and about 2 n^2 copies per record.
 */
typedef struct {
    uint64_t record;               /* k */
    int64_t utime;                 /* us, the record's time */
    int delivered;                 /* 1: the epoch's delivered record */
    int inflation;                 /* 1: an inflation record (§5a) */
    const double *G;               /* G_k (NULL for the last record) */
    const double *P;               /* P_s(k) */
} aidnav_rts_step_t;
typedef int (*aidnav_rts_hook_fn)(void *hook_ctx, const aidnav_rts_step_t *s);
aidnav_status_t aidnav_smooth_hook(aidnav_t *nav, aidnav_solution_fn cb, void *ctx,
                                   aidnav_rts_hook_fn hook, void *hook_ctx);

/* Hash of every configuration field (and the record version): storage
 * files record it, so records are never smoothed with another model. */
uint64_t aidnav_config_hash(const aidnav_config_t *cfg);

/*
 * A navigator for records written by another process (aidnav-navd: the
 * forward pass ran onboard): records 0..nrec-1 in `store`, written with
 * `cfg`, starting at t_init (us) with the given origin (rad).  Only
 * aidnav_smooth (and aidnav_to_latlon) may be called on it.
 */
aidnav_status_t aidnav_resume(aidnav_t *nav, const aidnav_config_t *cfg,
                              const lkf_storage_t *store, uint64_t nrec, int64_t t_init,
                              double origin_latitude, double origin_longitude);

/*
 * Checkpoints.  aidnav_snapshot writes aidnav_snapshot_size() bytes (a
 * header with magic, version, sizeof(aidnav_t) and the configuration hash,
 * then the navigator); aidnav_restore brings a navigator back from them in
 * a later process, pointed at `store` (the records written so far), and
 * refuses (AIDNAV_E_ARG, nav untouched) a snapshot of another build, version
 * or configuration.  Snapshots are native-endian and for the same build.
 */
size_t aidnav_snapshot_size(void);
aidnav_status_t aidnav_snapshot(const aidnav_t *nav, void *buf, size_t size);
aidnav_status_t aidnav_restore(aidnav_t *nav, const void *buf, size_t size,
                               const aidnav_config_t *cfg, const lkf_storage_t *store);

/* Local metres <-> latitude/longitude about the navigator's origin. */
void aidnav_to_latlon(const aidnav_t *nav, double north, double east,
                      double *lat, double *lon);

#ifdef __cplusplus
}
#endif
#endif /* AIDNAV_AIDNAV_H */
