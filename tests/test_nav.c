#define _POSIX_C_SOURCE 200809L
/*
 * test_nav.c — the navigator on a small built-in simulated run (fixed
 * seed, tests/testmission.h): the paper's results (Section V.B), the gate,
 * recovery, bad input and storage failures leaving the state byte-identical.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "aidnav.h"
#include "aidnav_store_file.h"
#include "aidnav_store_mem.h"
#include "testmission.h"

/* The M7 build (24 MB of RAM) sets -DMAXREC=16001: the longest run here
 * is the paper run, 16 001 records. */
#ifndef MAXREC
#define MAXREC 40000
#endif
static uint8_t BUF[(size_t)AIDNAV_RECORD_SIZE * MAXREC];
static aidnav_t NAV;
static aidnav_solution_t FILT[MAXREC], SMOO[MAXREC];
static double TRN[MAXREC];
static long NF, NS;
static int outlier_rejected, recovered;

static void observe(void *ctx, const aidnav_t *nav, const tm_event_t *ev)
{
    (void)ctx;
    if (ev->kind == 4 && ev->fix.recovery) recovered = 1;
    if (ev->kind == 4 && nav->initialised && !ev->fix.used_for_init && !ev->fix.accepted && ev->fix.nis > ev->fix.threshold)
        outlier_rejected++;
    /* one filtered solution per step: steps are at heading samples (and the
     * initialising fix) */
    if ((ev->kind == 1 && nav->initialised) || (ev->kind == 4 && ev->fix.used_for_init)) {
        if (NF > 0 && FILT[NF - 1].utime == nav->t_step) { aidnav_solution(nav, &FILT[NF - 1]); return; }
        aidnav_solution(nav, &FILT[NF]);
        TRN[NF] = ev->north;
        NF++;
    } else if (ev->kind == 4 && NF > 0) {
        aidnav_solution(nav, &FILT[NF - 1]);
    }
}
static int collect(void *ctx, const aidnav_solution_t *s) { (void)ctx; if (NS < MAXREC) SMOO[NS] = *s; NS++; return 0; }

static void run(tm_config_t *tc, aidnav_config_t *cfg)
{
    aidnav_mem_t m; lkf_storage_t st;
    aidnav_mem_init(&m, BUF, sizeof BUF); st = aidnav_mem_storage(&m);
    NF = NS = 0; outlier_rejected = 0; recovered = 0;
    assert_int_equal(aidnav_init(&NAV, cfg, &st), AIDNAV_OK);
    assert_int_equal(tm_run(tc, &NAV, observe, NULL), 0);
    assert_int_equal(aidnav_finish(&NAV), AIDNAV_OK);
    assert_int_equal(aidnav_smooth(&NAV, collect, NULL), AIDNAV_OK);
    assert_int_equal(NS, (long)aidnav_epoch_count(&NAV));
    assert_int_equal(NS, NF);
}

static void paper_run_shows_the_papers_characteristics(void **st)
{
    tm_config_t tc; aidnav_config_t cfg; long k; double fix0, compass;
    (void)st;
    tm_config_default(&tc); aidnav_config_default(&cfg);
    run(&tc, &cfg);
    /* filtered sigma starts at the fix sigma (white + colored) ... */
    fix0 = sqrt(cfg.model.fix_colored_sigma * cfg.model.fix_colored_sigma + 1.0 + pow(0.006 * sqrt(100.0 * 100.0 + 100.0 * 100.0), 2));
    assert_true(fabs(FILT[0].sigma_north - fix0) < 1e-9);
    /* ... and converges below it */
    assert_true(FILT[NF / 2].sigma_north < 0.9 * fix0);
    compass = sqrt(pow(cfg.model.compass_white_sigma, 2) + pow(cfg.model.compass_colored_sigma, 2));
    for (k = 0; k < NS; k++) {
        assert_int_equal(SMOO[k].utime, FILT[k].utime);
        assert_true(SMOO[k].sigma_north <= FILT[k].sigma_north * (1 + 1e-12));
        assert_true(SMOO[k].sigma_east <= FILT[k].sigma_east * (1 + 1e-12));
        assert_true(SMOO[k].sigma_heading <= FILT[k].sigma_heading * (1 + 1e-12));
    }
    /* smoothed heading sigma at least 10x smaller than the compass's (Fig. 7) */
    for (k = NS / 10; k < NS; k++) assert_true(SMOO[k].sigma_heading * 10 < compass);
    /* the last smoothed estimate equals the last filtered */
    assert_true(SMOO[NS - 1].north == FILT[NF - 1].north && SMOO[NS - 1].heading == FILT[NF - 1].heading &&
                SMOO[NS - 1].sigma_north == FILT[NF - 1].sigma_north);
}

static void smoothed_sigma_peaks_in_the_middle_of_a_fix_dropout(void **st)
{
    tm_config_t tc; aidnav_config_t cfg; long k, kmax = -1; double smax = 0, t, t0, tpk;
    (void)st;
    tm_config_default(&tc); aidnav_config_default(&cfg);
    tc.dropout_start = 600; tc.dropout_len = 400;
    run(&tc, &cfg);
    t0 = (double)SMOO[0].utime;
    for (k = 0; k < NS; k++) {
        t = ((double)SMOO[k].utime - t0) * 1e-6;
        if (t >= 600 && t < 1000 && SMOO[k].sigma_east > smax) { smax = SMOO[k].sigma_east; kmax = k; }
    }
    assert_true(kmax >= 0);
    tpk = ((double)SMOO[kmax].utime - t0) * 1e-6;
    assert_true(tpk > 600 + 400 / 3.0 && tpk < 1000 - 400 / 3.0);
    /* the filtered sigma instead grows to the end of the gap */
    for (k = 0; k < NF; k++) if (((double)FILT[k].utime - t0) * 1e-6 >= 999.0) break;
    assert_true(FILT[k].sigma_east > smax);
}

static void gross_outlier_is_rejected_and_counted(void **st)
{
    tm_config_t tc; aidnav_config_t cfg;
    (void)st;
    tm_config_default(&tc); aidnav_config_default(&cfg);
    tc.outlier_time = 500; tc.outlier_size = 40;
    run(&tc, &cfg);
    assert_int_equal(outlier_rejected, 1);
    assert_int_equal(NAV.count.fixes_rejected, 1);
    assert_int_equal(NAV.count.gate_recoveries, 0);
}

static void filter_recovers_after_a_run_of_rejections(void **st)
{
    tm_config_t tc; aidnav_config_t cfg; long k;
    (void)st;
    tm_config_default(&tc); aidnav_config_default(&cfg);
    tc.duration = 1200; tc.jump_time = 600; tc.jump_north = 60;   /* fixes jump 60 m and stay */
    run(&tc, &cfg);
    assert_true(recovered);
    assert_int_equal(NAV.count.fixes_rejected, (uint64_t)cfg.gate_reset);
    /* at the end the filter follows the (jumped) fixes again */
    k = NF - 1;
    assert_true(fabs(FILT[k].north - (TRN[k] + 60)) < 5.0);
}

/* Truth at every heading sample (the filter's epochs), looked up by utime. */
#define TT_MAX 40000
static int64_t TT_ut[TT_MAX];
static double TT_n[TT_MAX], TT_e[TT_MAX];
static long TT_k;
static void truth_observe(void *ctx, const aidnav_t *nav, const tm_event_t *ev)
{
    observe(ctx, nav, ev);
    if (ev->kind == 1 && TT_k < TT_MAX) {
        TT_ut[TT_k] = ev->utime; TT_n[TT_k] = ev->north; TT_e[TT_k] = ev->east; TT_k++;
    }
}
static long truth_at(int64_t ut)
{
    long lo = 0, hi = TT_k;
    while (lo < hi) { long mid = (lo + hi) / 2; if (TT_ut[mid] < ut) lo = mid + 1; else hi = mid; }
    return lo < TT_k && TT_ut[lo] == ut ? lo : -1;
}

/* Run with truth; smoothed solutions in SMOO (NS), epochs checked. */
static void run_truth(tm_config_t *tc, aidnav_config_t *cfg)
{
    aidnav_mem_t m; lkf_storage_t st;
    aidnav_mem_init(&m, BUF, sizeof BUF); st = aidnav_mem_storage(&m);
    NF = NS = 0; outlier_rejected = 0; recovered = 0; TT_k = 0;
    assert_int_equal(aidnav_init(&NAV, cfg, &st), AIDNAV_OK);
    assert_int_equal(tm_run(tc, &NAV, truth_observe, NULL), 0);
    assert_int_equal(aidnav_finish(&NAV), AIDNAV_OK);
    assert_int_equal(aidnav_smooth(&NAV, collect, NULL), AIDNAV_OK);
    assert_int_equal(NS, (long)aidnav_epoch_count(&NAV));
    assert_int_equal(NS + (long)NAV.count.inflations, (long)aidnav_record_count(&NAV));
}

/* RMS horizontal error of SMOO against the truth over [t0, t1) s. */
static double smoothed_rms(double t0, double t1)
{
    double sum = 0.0; long k, n = 0;
    for (k = 0; k < NS; k++) {
        const double ts = (double)(SMOO[k].utime - NAV.t_init) * 1e-6;
        const long j = truth_at(SMOO[k].utime);
        if (ts < t0 || ts >= t1 || j < 0) continue;
        sum += pow(SMOO[k].north - TT_n[j], 2) + pow(SMOO[k].east - TT_e[j], 2);
        n++;
    }
    assert_true(n > 100);
    return sqrt(sum / (double)n);
}

/* Issue 10, fix step: the recovery's widening is an inflation record, so the
 * RTS pass puts the jump at the recovery.  Before the jump, where every fix
 * was right, the smoothed track is as good as without the jump (it moved by
 * the whole jump when the smoother did not see the widening) and does not
 * depend on the jump's size. */
static aidnav_solution_t SMOO_REF[MAXREC];
static void smoothed_track_before_a_fix_jump_is_not_moved_by_it(void **st)
{
    tm_config_t tc; aidnav_config_t cfg; long k, nref, nflag = 0;
    double rms_ref, rms_jump, worst = 0.0;
    (void)st;
    tm_config_default(&tc); aidnav_config_default(&cfg);
    tc.duration = 1200;
    run_truth(&tc, &cfg);
    rms_ref = smoothed_rms(0.0, 590.0);
    tc.jump_time = 600; tc.jump_north = 60;
    run_truth(&tc, &cfg);
    assert_true(recovered);
    assert_int_equal(NAV.count.inflations, 1);
    rms_jump = smoothed_rms(0.0, 590.0);
    nref = NS;
    memcpy(SMOO_REF, SMOO, sizeof(aidnav_solution_t) * (size_t)nref);
    for (k = 0; k < NS; k++) if (SMOO[k].flags & AIDNAV_F_RECOVERY) nflag++;
    assert_int_equal(nflag, 1);
    tc.jump_north = 600;
    run_truth(&tc, &cfg);
    assert_int_equal(NS, nref);
    for (k = 0; k < NS; k++) {
        if (SMOO[k].utime - NAV.t_init >= (int64_t)590e6) break;
        assert_true(SMOO[k].utime == SMOO_REF[k].utime);
        worst = fmax(worst, hypot(SMOO[k].north - SMOO_REF[k].north, SMOO[k].east - SMOO_REF[k].east));
    }
    assert_true(rms_jump <= 1.2 * rms_ref);
    assert_true(worst < 0.05);             /* a 60 m or a 600 m jump: the same track */
}

/* Issue 10, logging gap: 300 s without any sample, the turn inside it.  The
 * gap is dead-reckoned without bottom lock, widened by the unseen motion
 * (one inflation record, AIDNAV_F_GAP on the first epoch after it); the
 * track before the gap is as good as without it, and after the gap the
 * sigmas cover the errors. */
static void a_data_gap_is_without_bottom_lock_widened_and_leaves_the_track_before_it(void **st)
{
    tm_config_t tc; aidnav_config_t cfg; long k, ngap = 0;
    double rms_ref, worst_z = 0.0;
    (void)st;
    tm_config_default(&tc); aidnav_config_default(&cfg);
    tc.duration = 1200;
    run_truth(&tc, &cfg);
    rms_ref = smoothed_rms(0.0, 690.0);
    tc.gap_start = 700; tc.gap_len = 300;
    run_truth(&tc, &cfg);
    assert_int_equal(NAV.count.gaps, 1);
    assert_true(fabs(NAV.count.gap_time - 300.0) < 0.1 && fabs(NAV.count.gap_longest - 300.0) < 0.1);
    assert_true(NAV.count.nolock_time > 299.9);        /* was 2 s: checked at the last sample */
    assert_int_equal(NAV.count.gate_recoveries, 0);   /* the widening covers the turn */
    assert_true(smoothed_rms(0.0, 690.0) <= 1.2 * rms_ref);
    for (k = 0; k < NS; k++) {
        const double ts = (double)(SMOO[k].utime - NAV.t_init) * 1e-6;
        const long j = truth_at(SMOO[k].utime);
        if (SMOO[k].flags & AIDNAV_F_GAP) {
            ngap++;
            assert_true(ts >= 1000.0 && ts < 1000.1);
        }
        assert_false(ts > 700.0 && ts < 1000.0);      /* no epoch inside the gap */
        if (ts >= 1000.0 && j >= 0) {
            worst_z = fmax(worst_z, fabs(SMOO[k].north - TT_n[j]) / SMOO[k].sigma_north);
            worst_z = fmax(worst_z, fabs(SMOO[k].east - TT_e[j]) / SMOO[k].sigma_east);
        }
    }
    assert_int_equal(ngap, 1);
    assert_true(worst_z < 4.0);
}

/* A gap longer than max_gap ends the segment: refused with AIDNAV_E_GAP,
 * state unchanged; and a utime beyond +-2^62 us is out of range. */
static void gap_beyond_max_gap_and_utime_extremes_are_refused_unchanged(void **st)
{
    static aidnav_t before;
    tm_config_t tc; aidnav_config_t cfg; aidnav_mem_t m; lkf_storage_t s;
    aidnav_attitude_in_t a = {0}; aidnav_fix_in_t f = {0};
    (void)st;
    tm_config_default(&tc); tc.duration = 60; aidnav_config_default(&cfg);
    cfg.max_gap = 100.0;
    aidnav_mem_init(&m, BUF, sizeof BUF); s = aidnav_mem_storage(&m);
    assert_int_equal(aidnav_init(&NAV, &cfg, &s), AIDNAV_OK);
    assert_int_equal(tm_run(&tc, &NAV, NULL, NULL), 0);
    memcpy(&before, &NAV, sizeof NAV);
    a.utime = NAV.t_prev + (int64_t)100000001;   assert_int_equal(aidnav_attitude(&NAV, &a), AIDNAV_E_GAP);
    a.utime = INT64_MAX;                         assert_int_equal(aidnav_attitude(&NAV, &a), AIDNAV_E_RANGE);
    f.latitude = tc.lat0; f.longitude = tc.lon0;
    f.utime = INT64_MAX;                         assert_int_equal(aidnav_fix(&NAV, &f, NULL), AIDNAV_E_RANGE);
    assert_memory_equal(&NAV, &before, sizeof NAV);
    a.utime = NAV.t_prev + (int64_t)99000000;    assert_int_equal(aidnav_attitude(&NAV, &a), AIDNAV_OK);
    assert_int_equal(NAV.count.gaps, 1);
    /* before initialisation the extremes are refused too */
    assert_int_equal(aidnav_init(&NAV, &cfg, &s), AIDNAV_OK);
    f.utime = INT64_MIN;                         assert_int_equal(aidnav_fix(&NAV, &f, NULL), AIDNAV_E_RANGE);
    a.utime = INT64_MIN;                         assert_int_equal(aidnav_attitude(&NAV, &a), AIDNAV_E_RANGE);
    /* config: a gap shorter than a step, or max_gap beyond a record */
    cfg.gap_min = 0.5;                           assert_int_equal(aidnav_config_check(&cfg), AIDNAV_E_ARG);
    cfg.gap_min = 10; cfg.max_gap = 2e6;         assert_int_equal(aidnav_config_check(&cfg), AIDNAV_E_ARG);
}

/* Exact discretisation: asking for more outputs (propagate-only steps
 * every 0.1 s between 1 Hz measurements) changes no estimate at the
 * measurement times beyond rounding. */
typedef struct { int64_t t[4000]; double n[4000], e[4000], h[4000], sn[4000], sh[4000]; long k; } meas_sol_t;
static meas_sol_t MS[2];
static int ms_run;
static void at_measurements(void *ctx, const aidnav_t *nav, const tm_event_t *ev)
{
    meas_sol_t *m = &MS[ms_run];
    aidnav_solution_t s;
    (void)ctx;
    if (ev->kind != 4 || !nav->initialised || m->k >= 4000) return;
    aidnav_solution(nav, &s);
    m->t[m->k] = s.utime; m->n[m->k] = s.north; m->e[m->k] = s.east; m->h[m->k] = s.heading;
    m->sn[m->k] = s.sigma_north; m->sh[m->k] = s.sigma_heading; m->k++;
}

static void compare_output_rates(int second_order, double tol_abs, double tol_per_m, double tol_heading)
{
    tm_config_t tc; aidnav_config_t cfg; aidnav_mem_t m; lkf_storage_t s; long k;
    uint64_t steps[2];
    for (ms_run = 0; ms_run < 2; ms_run++) {
        tm_config_default(&tc); aidnav_config_default(&cfg);
        tc.duration = 1200; tc.noise = 0; tc.roll_pitch_motion = 0;    /* constant velocity per leg */
        tc.compass_div = 50;                                            /* compass and fixes at 1 Hz */
        cfg.model.compass_interval = 1.0;
        cfg.second_order = second_order;
        cfg.max_step = ms_run == 0 ? 10.0 : 0.09;                       /* B: a step at every 0.1 s between */
        memset(&MS[ms_run], 0, sizeof MS[ms_run]);
        aidnav_mem_init(&m, BUF, sizeof BUF); s = aidnav_mem_storage(&m);
        aidnav_init(&NAV, &cfg, &s);
        assert_int_equal(tm_run(&tc, &NAV, at_measurements, NULL), 0);
        steps[ms_run] = NAV.count.steps;
    }
    assert_true(steps[1] > 4 * steps[0]);         /* B really took the extra steps */
    assert_int_equal(MS[0].k, MS[1].k);
    for (k = 0; k < MS[0].k; k++) {
        const double dist = tc.speed * (double)(MS[0].t[k] - MS[0].t[0]) * 1e-6;
        const double tol = tol_abs + tol_per_m * dist;
        if (getenv("AIDNAV_TEST_VERBOSE") && (k < 4 || k % 100 == 0))
            printf("second_order %d k %ld dn %.3g de %.3g dh %.3g dsn %.3g dsh %.3g\n", second_order, k,
                   MS[0].n[k] - MS[1].n[k], MS[0].e[k] - MS[1].e[k], MS[0].h[k] - MS[1].h[k],
                   MS[0].sn[k] / MS[1].sn[k] - 1.0, MS[0].sh[k] / MS[1].sh[k] - 1.0);
        assert_true(MS[0].t[k] == MS[1].t[k]);
        assert_true(fabs(MS[0].n[k] - MS[1].n[k]) < tol && fabs(MS[0].e[k] - MS[1].e[k]) < tol);
        assert_true(fabs(remainder(MS[0].h[k] - MS[1].h[k], 2 * TM_PI)) < tol_heading);
        assert_true(fabs(MS[0].sn[k] / MS[1].sn[k] - 1.0) < 1e-6 && fabs(MS[0].sh[k] / MS[1].sh[k] - 1.0) < 1e-6);
    }
}

static void results_do_not_depend_on_how_often_outputs_are_requested(void **st)
{
    (void)st;
    /* The linear model is exact for any step grid: only the float32
     * increments differ (measured: 7e-9 m per metre travelled, the float
     * rounding of the 0.1 s sub-step increments); bounded at 1e-7 m/m. */
    compare_output_rates(0, 1e-6, 1e-7, 1e-8);
    /* The second-order compass term (MODEL.md §5) is evaluated with E[c^2]
     * at the start of each step, which drifts by about Q_cc between
     * sub-steps: a grid dependence of (1/2) dP_cc per metre travelled,
     * about 2e-7 m/m here; bounded at 1e-6 m per metre.  Through the fixes
     * and the heading/position correlations after the turn it reaches the
     * heading at about 2e-7 rad over the run; bounded at 1e-6 rad. */
    compare_output_rates(1, 1e-6, 1e-6, 1e-6);
}

/* Checkpoints and records from another process: a navigator restored from
 * a snapshot taken mid-mission, fed the rest of the samples, and a
 * navigator resumed on the finished forward records give the smoothed
 * solutions of the uninterrupted run, bit for bit. */
static uint8_t SNAP[sizeof(aidnav_t) + 64];
static uint8_t BUF2[(size_t)AIDNAV_RECORD_SIZE * MAXREC];
static uint64_t snap_records;
static int snap_taken;
static void take_snapshot(void *ctx, const aidnav_t *nav, const tm_event_t *ev)
{
    aidnav_mem_t *m = (aidnav_mem_t *)ctx;
    if (snap_taken || ev->t < 300.0 || ev->kind != 2) return;
    assert_int_equal(aidnav_snapshot(nav, SNAP, sizeof SNAP), AIDNAV_OK);
    memcpy(BUF2, BUF, (size_t)m->count * AIDNAV_RECORD_SIZE);   /* the records so far */
    snap_records = m->count;
    snap_taken = 1;
}

static void a_restored_or_resumed_navigator_smooths_like_the_uninterrupted_run(void **st)
{
    static aidnav_t nav2;
    static aidnav_solution_t ref[MAXREC];
    tm_config_t tc; aidnav_config_t cfg, other; aidnav_mem_t m, m2; lkf_storage_t s, s2;
    long nref, k, refused;
    (void)st;
    tm_config_default(&tc); aidnav_config_default(&cfg);
    tc.duration = 600;
    /* uninterrupted, with a snapshot at t = 300 s */
    aidnav_mem_init(&m, BUF, sizeof BUF); s = aidnav_mem_storage(&m);
    snap_taken = 0;
    aidnav_init(&NAV, &cfg, &s);
    assert_int_equal(tm_run(&tc, &NAV, take_snapshot, &m), 0);
    assert_true(snap_taken);
    assert_int_equal(aidnav_finish(&NAV), AIDNAV_OK);
    NS = 0;
    assert_int_equal(aidnav_smooth(&NAV, collect, NULL), AIDNAV_OK);
    nref = NS;
    memcpy(ref, SMOO, (size_t)nref * sizeof ref[0]);
    /* restored from the snapshot, on the records written up to it */
    aidnav_mem_init(&m2, BUF2, sizeof BUF2); s2 = aidnav_mem_storage(&m2);
    m2.count = snap_records; m2.record_size = AIDNAV_RECORD_SIZE;
    other = cfg; other.gate_probability = 0.99;
    assert_int_equal(aidnav_restore(&nav2, SNAP, sizeof SNAP, &other, &s2), AIDNAV_E_ARG);
    assert_int_equal(aidnav_restore(&nav2, SNAP, 8, &cfg, &s2), AIDNAV_E_ARG);
    {
        /* a snapshot of a build with another aidnav_t (its size field; e.g.
         * one before the held sines of issue 14): refused, not misread */
        uint32_t sz;
        memcpy(&sz, SNAP + 12, 4);
        assert_int_equal(sz, (uint32_t)sizeof(aidnav_t));
        sz -= 56;
        memcpy(SNAP + 12, &sz, 4);
        assert_int_equal(aidnav_restore(&nav2, SNAP, sizeof SNAP, &cfg, &s2), AIDNAV_E_ARG);
        sz += 56;
        memcpy(SNAP + 12, &sz, 4);
    }
    assert_int_equal(aidnav_restore(&nav2, SNAP, sizeof SNAP, &cfg, &s2), AIDNAV_OK);
    /* the samples up to the snapshot are refused as already seen (time) */
    refused = tm_run(&tc, &nav2, NULL, NULL);
    assert_true(refused > 0);
    assert_int_equal(aidnav_finish(&nav2), AIDNAV_OK);
    assert_int_equal(aidnav_record_count(&nav2), (uint64_t)nref);
    NS = 0;
    assert_int_equal(aidnav_smooth(&nav2, collect, NULL), AIDNAV_OK);
    assert_int_equal(NS, nref);
    for (k = 0; k < nref; k++) assert_memory_equal(&SMOO[k], &ref[k], sizeof ref[k]);
    /* resumed on the forward records of the restored run (BUF2 now holds
     * its smoothed records: run the forward pass once more to get them) */
    aidnav_mem_init(&m, BUF, sizeof BUF); s = aidnav_mem_storage(&m);
    aidnav_init(&NAV, &cfg, &s);
    assert_int_equal(tm_run(&tc, &NAV, NULL, NULL), 0);
    assert_int_equal(aidnav_finish(&NAV), AIDNAV_OK);
    assert_int_equal(aidnav_resume(&nav2, &cfg, &s, aidnav_record_count(&NAV), NAV.t_init,
                                   NAV.origin_lat, NAV.origin_lon), AIDNAV_OK);
    NS = 0;
    assert_int_equal(aidnav_smooth(&nav2, collect, NULL), AIDNAV_OK);
    assert_int_equal(NS, nref);
    for (k = 0; k < nref; k++) assert_memory_equal(&SMOO[k], &ref[k], sizeof ref[k]);
}

/* Issue 12: aidnav_smooth_hook (the smoothed cross-covariance's entry): one
 * call per record in step order, the times and delivered flags of the
 * epochs aidnav_smooth delivers, inflation records flagged, P_s of a
 * delivered record that of its solution, G only before the last record;
 * the solutions bit-identical with and without the hook, also for a
 * resumed navigator (whose last time the hook finds from the records). */
typedef struct {
    long calls, delivered, inflations, bad_order, g_null_wrong, sigma_wrong, stop_at;
    uint64_t next_k;
} hook_log_t;
static hook_log_t HL;
static int log_hook(void *ctx, const aidnav_rts_step_t *s)
{
    hook_log_t *h = (hook_log_t *)ctx;
    if (s->record != h->next_k) h->bad_order++;
    h->next_k = s->record - 1;
    if ((s->G == NULL) != (h->calls == 0)) h->g_null_wrong++;
    h->calls++;
    if (s->inflation) h->inflations++;
    if (s->delivered) {
        /* the epochs backwards: SMOO (the run without a hook) forwards */
        const long j = NS - 1 - h->delivered;
        if (j < 0 || SMOO[j].utime != s->utime ||
            sqrt(s->P[NAV7_PN * LKF_NMAX + NAV7_PN]) != SMOO[j].sigma_north ||
            sqrt(s->P[NAV7_PSI * LKF_NMAX + NAV7_PSI]) != SMOO[j].sigma_heading ||
            s->P[NAV7_PN * LKF_NMAX + NAV7_PE] != SMOO[j].cov_north_east ||
            s->P[NAV7_PE * LKF_NMAX + NAV7_PN] != SMOO[j].cov_north_east)
            h->sigma_wrong++;
        h->delivered++;
    }
    return h->stop_at >= 0 && h->calls > h->stop_at;
}
static aidnav_solution_t SMOO_HOOK[MAXREC];
static long NSH;
static int collect_hook(void *ctx, const aidnav_solution_t *s) { (void)ctx; if (NSH < MAXREC) SMOO_HOOK[NSH] = *s; NSH++; return 0; }

static void smooth_hook_sees_every_record_and_leaves_the_solutions_bit_identical(void **st)
{
    static aidnav_t nav2;
    tm_config_t tc; aidnav_config_t cfg; aidnav_mem_t m; lkf_storage_t s;
    long k, pass;
    (void)st;
    tm_config_default(&tc); aidnav_config_default(&cfg);
    tc.duration = 1200;
    tc.gap_start = 700; tc.gap_len = 300;        /* an inflation record */
    run_truth(&tc, &cfg);                        /* SMOO: without a hook */
    assert_true(NAV.count.inflations >= 1);
    for (pass = 0; pass < 3; pass++) {
        aidnav_t *nv = &NAV;
        aidnav_mem_init(&m, BUF, sizeof BUF); s = aidnav_mem_storage(&m);
        assert_int_equal(aidnav_init(&NAV, &cfg, &s), AIDNAV_OK);
        assert_int_equal(tm_run(&tc, &NAV, NULL, NULL), 0);
        assert_int_equal(aidnav_finish(&NAV), AIDNAV_OK);
        if (pass == 1) {                         /* resumed: the scan finds the times */
            assert_int_equal(aidnav_resume(&nav2, &cfg, &s, aidnav_record_count(&NAV), NAV.t_init,
                                           NAV.origin_lat, NAV.origin_lon), AIDNAV_OK);
            nv = &nav2;
        }
        memset(&HL, 0, sizeof HL);
        HL.next_k = aidnav_record_count(nv) - 1;
        HL.stop_at = pass == 2 ? 10 : -1;
        NSH = 0;
        if (pass == 2) {                         /* the hook asks to stop */
            assert_int_equal(aidnav_smooth_hook(nv, collect_hook, NULL, log_hook, &HL), AIDNAV_E_CALLBACK);
            assert_int_equal(HL.calls, 11);
            assert_int_equal(NSH, 0);
            continue;
        }
        assert_int_equal(aidnav_smooth_hook(nv, collect_hook, NULL, log_hook, &HL), AIDNAV_OK);
        assert_int_equal(HL.calls, (long)aidnav_record_count(nv));
        assert_int_equal(HL.bad_order, 0);
        assert_int_equal(HL.g_null_wrong, 0);
        assert_int_equal(HL.delivered, NS);
        assert_int_equal(HL.inflations, (long)NAV.count.inflations);
        assert_int_equal(HL.sigma_wrong, 0);
        assert_int_equal(NSH, NS);
        for (k = 0; k < NS; k++) assert_memory_equal(&SMOO_HOOK[k], &SMOO[k], sizeof SMOO[k]);
    }
}

static void bad_samples_return_a_status_and_leave_the_state_byte_identical(void **st)
{
    static aidnav_t before;
    tm_config_t tc; aidnav_config_t cfg; aidnav_mem_t m; lkf_storage_t s;
    aidnav_attitude_in_t a = {0}; aidnav_heading_in_t h = {0}; aidnav_dvl_in_t d = {0}; aidnav_depth_in_t dp = {0}; aidnav_fix_in_t f = {0};
    int64_t t;
    (void)st;
    tm_config_default(&tc); tc.duration = 60; aidnav_config_default(&cfg);
    aidnav_mem_init(&m, BUF, sizeof BUF); s = aidnav_mem_storage(&m);
    aidnav_init(&NAV, &cfg, &s);
    assert_int_equal(tm_run(&tc, &NAV, NULL, NULL), 0);
    t = NAV.t_prev;
    memcpy(&before, &NAV, sizeof NAV);
    a.utime = t + 1000; a.roll = NAN;               assert_int_equal(aidnav_attitude(&NAV, &a), AIDNAV_E_NONFINITE);
    a.roll = 0; a.rate[2] = INFINITY;               assert_int_equal(aidnav_attitude(&NAV, &a), AIDNAV_E_NONFINITE);
    a.rate[2] = 0; a.pitch = 1.6;                    assert_int_equal(aidnav_attitude(&NAV, &a), AIDNAV_E_RANGE);
    h.utime = t + 1000; h.heading = NAN;            assert_int_equal(aidnav_heading(&NAV, &h), AIDNAV_E_NONFINITE);
    h.utime = t - 1; h.heading = 1.0;               assert_int_equal(aidnav_heading(&NAV, &h), AIDNAV_E_TIME);
    h.utime = NAV.t_sensor[1];                       assert_int_equal(aidnav_heading(&NAV, &h), AIDNAV_E_DUPLICATE);
    d.utime = t + 1000; d.velocity[0] = NAN; d.bottom_lock = 1; assert_int_equal(aidnav_dvl(&NAV, &d), AIDNAV_E_NONFINITE);
    d.velocity[0] = 50;                              assert_int_equal(aidnav_dvl(&NAV, &d), AIDNAV_E_RANGE);
    dp.utime = t + 1000; dp.depth = -INFINITY;      assert_int_equal(aidnav_depth(&NAV, &dp), AIDNAV_E_NONFINITE);
    f.utime = t + 1000; f.latitude = NAN;           assert_int_equal(aidnav_fix(&NAV, &f, NULL), AIDNAV_E_NONFINITE);
    f.latitude = 2.0;                                assert_int_equal(aidnav_fix(&NAV, &f, NULL), AIDNAV_E_RANGE);
    f.latitude = tc.lat0; f.longitude = tc.lon0; f.utime = t - 5; assert_int_equal(aidnav_fix(&NAV, &f, NULL), AIDNAV_E_TIME);
    assert_memory_equal(&NAV, &before, sizeof NAV);
}

static int fail_write(void *ctx, uint64_t k, const uint8_t *r, size_t n) { (void)ctx; (void)k; (void)r; (void)n; return -1; }

static void storage_failure_returns_a_status_and_leaves_the_state_byte_identical(void **st)
{
    static aidnav_t before;
    tm_config_t tc; aidnav_config_t cfg; aidnav_mem_t m; lkf_storage_t s; aidnav_heading_in_t h;
    (void)st;
    tm_config_default(&tc); tc.duration = 30; aidnav_config_default(&cfg);
    aidnav_mem_init(&m, BUF, sizeof BUF); s = aidnav_mem_storage(&m);
    aidnav_init(&NAV, &cfg, &s);
    tm_run(&tc, &NAV, NULL, NULL);
    NAV.store.write = fail_write;
    NAV.store.map = NULL;                /* through write, which fails */
    memcpy(&before, &NAV, sizeof NAV);
    h.utime = NAV.t_prev + 100000; h.heading = 1.0;
    assert_int_equal(aidnav_heading(&NAV, &h), AIDNAV_E_STORAGE);
    assert_int_equal(aidnav_finish(&NAV), AIDNAV_E_STORAGE);
    assert_memory_equal(&NAV, &before, sizeof NAV);
}

static void foreign_truncated_or_other_config_storage_files_are_rejected(void **st)
{
    static aidnav_file_t fs;
    char path[] = "/tmp/aidnav-test-store-XXXXXX";
    aidnav_file_header_t hdr = {0}, other;
    uint8_t rec[AIDNAV_RECORD_SIZE] = {0};
    lkf_storage_t s; FILE *f; int fd, k;
    (void)st;
    fd = mkstemp(path); assert_true(fd >= 0); close(fd);
    hdr.record_size = AIDNAV_RECORD_SIZE; hdr.n = NAV7_N; hdr.user_bytes = AIDNAV_USER_BYTES; hdr.config_hash = 7;
    assert_int_equal(aidnav_file_create(&fs, path, &hdr), 0);
    s = aidnav_file_storage(&fs);
    for (k = 0; k < 1000; k++) assert_int_equal(s.write(s.ctx, (uint64_t)k, rec, sizeof rec), 0);
    assert_int_equal(aidnav_file_close(&fs), 0);
    assert_int_equal(aidnav_file_open(&fs, path, &hdr), 0);
    assert_int_equal(fs.count, 1000);
    aidnav_file_close(&fs);
    other = hdr; other.config_hash = 8;
    assert_int_equal(aidnav_file_open(&fs, path, &other), -1);
    assert_non_null(strstr(aidnav_file_error(&fs), "another configuration"));
    {   /* a store of format 1 (before inflation records) is refused as such */
        const uint8_t v1[4] = {1, 0, 0, 0}, v2[4] = {(uint8_t)AIDNAV_FILE_VERSION, 0, 0, 0};
        f = fopen(path, "r+b"); fseek(f, 8, SEEK_SET); fwrite(v1, 1, 4, f); fclose(f);
        assert_int_equal(aidnav_file_open(&fs, path, &hdr), -1);
        assert_non_null(strstr(aidnav_file_error(&fs), "storage format version 1, this build reads 2"));
        assert_non_null(strstr(aidnav_file_error(&fs), "run the forward pass again"));
        f = fopen(path, "r+b"); fseek(f, 8, SEEK_SET); fwrite(v2, 1, 4, f); fclose(f);
        assert_int_equal(aidnav_file_open(&fs, path, &hdr), 0);
        aidnav_file_close(&fs);
    }
    assert_int_equal(truncate(path, 256 + 999 * AIDNAV_RECORD_SIZE + 10), 0);
    assert_int_equal(aidnav_file_open(&fs, path, &hdr), -1);
    assert_non_null(strstr(aidnav_file_error(&fs), "truncated"));
    f = fopen(path, "r+b"); fwrite("NOTAIDNV", 1, 8, f); fclose(f);
    assert_int_equal(aidnav_file_open(&fs, path, &hdr), -1);
    assert_non_null(strstr(aidnav_file_error(&fs), "not an aidnav storage file"));
    unlink(path);
}

static int discard_write(void *ctx, uint64_t k, const uint8_t *r, size_t n) { (void)ctx; (void)k; (void)r; (void)n; return 0; }
static int no_read(void *ctx, uint64_t k, uint8_t *r, size_t n) { (void)ctx; (void)k; (void)r; (void)n; return -1; }
static int pd_checks, pd_fail;
static void pd_check(void *ctx, const aidnav_t *nav, const tm_event_t *ev)
{
    lkf_t kf; int i, j;
    (void)ctx;
    if (ev->kind != 1 || !nav->initialised || fmod(ev->t, 3600.0) != 0.0) return;
    kf = nav->kf;
    for (i = 0; i < NAV7_N; i++) for (j = 0; j < NAV7_N; j++) if (kf.P[i][j] != kf.P[j][i]) pd_fail++;
    if (lkf_cholesky(kf.P, NAV7_N) != LKF_OK) pd_fail++;
    pd_checks++;
}

static void covariance_stays_positive_definite_over_24_hours_with_long_dropouts(void **st)
{
    tm_config_t tc; aidnav_config_t cfg; aidnav_mem_t m; lkf_storage_t s; lkf_t kf;
    int i, j;
    (void)st;
    tm_config_default(&tc); aidnav_config_default(&cfg);
    tc.duration = 86400; tc.tick_hz = 5; tc.compass_div = 5; tc.dvl_div = 1; tc.depth_div = 5; tc.fix_div = 10;
    tc.turn_start = -1; tc.dropout_start = 20000; tc.dropout_len = 7200; tc.roll_pitch_motion = 0;
    tc.depth1 = 300;
    cfg.model.compass_interval = 1.0; cfg.model.mru_interval = 0.2;
    /* 86 400 steps: a storage that accepts and discards the records is
     * enough to watch the covariance. */
    (void)m;
    s.ctx = NULL; s.write = discard_write; s.read = no_read; s.map = NULL;
    aidnav_init(&NAV, &cfg, &s);
    assert_int_equal(tm_run(&tc, &NAV, pd_check, NULL), 0);
    assert_true(NAV.count.steps > 86000);
    assert_true(pd_checks >= 24);
    kf = NAV.kf;
    for (i = 0; i < NAV7_N; i++) for (j = 0; j < NAV7_N; j++) assert_true(kf.P[i][j] == kf.P[j][i]);
    assert_int_equal(lkf_cholesky(kf.P, NAV7_N), LKF_OK);
    assert_int_equal(pd_fail, 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(paper_run_shows_the_papers_characteristics),
        cmocka_unit_test(smoothed_sigma_peaks_in_the_middle_of_a_fix_dropout),
        cmocka_unit_test(gross_outlier_is_rejected_and_counted),
        cmocka_unit_test(filter_recovers_after_a_run_of_rejections),
        cmocka_unit_test(smoothed_track_before_a_fix_jump_is_not_moved_by_it),
        cmocka_unit_test(a_data_gap_is_without_bottom_lock_widened_and_leaves_the_track_before_it),
        cmocka_unit_test(gap_beyond_max_gap_and_utime_extremes_are_refused_unchanged),
        cmocka_unit_test(results_do_not_depend_on_how_often_outputs_are_requested),
        cmocka_unit_test(a_restored_or_resumed_navigator_smooths_like_the_uninterrupted_run),
        cmocka_unit_test(smooth_hook_sees_every_record_and_leaves_the_solutions_bit_identical),
        cmocka_unit_test(bad_samples_return_a_status_and_leave_the_state_byte_identical),
        cmocka_unit_test(storage_failure_returns_a_status_and_leaves_the_state_byte_identical),
        cmocka_unit_test(foreign_truncated_or_other_config_storage_files_are_rejected),
        cmocka_unit_test(covariance_stays_positive_definite_over_24_hours_with_long_dropouts),
    };
    return cmocka_run_group_tests_name("nav", tests, NULL, NULL);
}
