/*
 * onboard.c — a minimal bare-metal integration of the aidnav core on a
 * Cortex-M7: sensor samples arrive from interrupt handlers through a ring
 * buffer, the main loop feeds them to the navigator, prints the solution,
 * and after the mission smooths the records, which live in a buffer the
 * application owns.  Runs under QEMU (mps2-an500) in make test-m7; see
 * README.md for what to replace on a real board.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "aidnav.h"
#include "aidnav_store_mem.h"
#include "ring.h"
#include "sensors_sim.h"

/* Storage: one record (AIDNAV_RECORD_SIZE, 300 B) per filter step, 10 Hz
 * here: a 300 s mission needs 3 001 records (0.9 MB).  On a real vehicle
 * this is the FRAM/SD/external RAM the application provides (through its
 * own lkf_storage_t callbacks, or aidnav_store_mem as here).  The linker
 * script puts .bss.m7big.* in the board's 16 MB PSRAM. */
#define MAX_RECORDS 3100u
static uint8_t STORE[(size_t)AIDNAV_RECORD_SIZE * MAX_RECORDS] __attribute__((section(".bss.m7big.store")));
static aidnav_t NAV;                          /* ~15 KB: static, never on the stack */
static ring_t RING;

/* ---- the interrupt side ---- */
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
void SysTick_Handler(void);
/* The "drivers": ten simulated 50 Hz sensor ticks per 1 kHz interrupt, so
 * the mission runs 200 times faster than real time if the loop keeps up
 * (if not, the simulated sensors wait for room in the ring). */
void SysTick_Handler(void)
{
    int i;
    for (i = 0; i < 10; i++) sensors_sim_tick();
}
static void start_sensors(void)
{
    sensors_sim_init(&RING);
    SYST_RVR = 25000u - 1u;                    /* 1 kHz from the 25 MHz core clock */
    SYST_CVR = 0;
    SYST_CSR = 7u;                             /* core clock, interrupt, enable */
}
static void stop_sensors(void) { SYST_CSR = 0; }

/* ---- the navigation side ---- */
static long refused, solutions_out;
static const char *KIND[] = {"attitude", "heading", "dvl", "depth", "fix"};

static void feed(const sample_t *s)
{
    aidnav_status_t rc = AIDNAV_OK;
    aidnav_fix_result_t fr;
    int64_t ut = 0;
    switch (s->kind) {
    case S_ATTITUDE: rc = aidnav_attitude(&NAV, &s->u.attitude); ut = s->u.attitude.utime; break;
    case S_HEADING: rc = aidnav_heading(&NAV, &s->u.heading); ut = s->u.heading.utime; break;
    case S_DVL: rc = aidnav_dvl(&NAV, &s->u.dvl); ut = s->u.dvl.utime; break;
    case S_DEPTH: rc = aidnav_depth(&NAV, &s->u.depth); ut = s->u.depth.utime; break;
    case S_FIX:
        rc = aidnav_fix(&NAV, &s->u.fix, &fr); ut = s->u.fix.utime;
        if (rc == AIDNAV_OK && NAV.initialised && !fr.used_for_init && !fr.accepted)
            printf("fix at %lld us rejected by the gate (NIS %.1f > %.1f)\n", (long long)ut, fr.nis, fr.threshold);
        break;
    default: return;
    }
    if (rc != AIDNAV_OK) {                     /* the sample is lost, the navigator unchanged */
        refused++;
        printf("%s sample at %lld us refused: %s\n", KIND[s->kind], (long long)ut, aidnav_status_str(rc));
    }
    /* the solution out: every 10 s here; a vehicle sends it at its own rate */
    if (s->kind == S_HEADING && NAV.initialised && (ut - SIM_T0) % 10000000 == 0) {
        aidnav_solution_t sol;
        if (aidnav_solution_now(&NAV, &sol) == AIDNAV_OK) {
            printf("t %6.1f s  N %9.2f E %9.2f m  heading %6.2f deg  sigma N %.2f E %.2f m  %.3f deg\n",
                   (double)(sol.utime - SIM_T0) * 1e-6, sol.north, sol.east, sol.heading * 57.29577951308232,
                   sol.sigma_north, sol.sigma_east, sol.sigma_heading * 57.29577951308232);
            solutions_out++;
        }
    }
}

/* After the mission: the smoothed solutions in time order. */
static double worst_z, last_sigma;
static long nsmooth;
static int smoothed(void *ctx, const aidnav_solution_t *s)
{
    double n, e;
    (void)ctx;
    sensors_sim_truth(s->utime, &n, &e);       /* metres from the start = the origin */
    worst_z = fmax(worst_z, fabs(s->north - n) / s->sigma_north);
    worst_z = fmax(worst_z, fabs(s->east - e) / s->sigma_east);
    last_sigma = s->sigma_north;
    nsmooth++;
    return 0;
}

int main(void)
{
    aidnav_config_t cfg;
    aidnav_mem_t mem;
    lkf_storage_t store;
    aidnav_status_t rc;
    sample_t s;
    int end = 0;

    aidnav_config_default(&cfg);
    cfg.model.fix_colored_sigma = 0.3;         /* this simulator's fixes have little colored error */
    cfg.use_origin = 1;                        /* positions from the survey line's start */
    cfg.origin_latitude = SIM_LAT0;
    cfg.origin_longitude = SIM_LON0;
    aidnav_mem_init(&mem, STORE, sizeof STORE);
    store = aidnav_mem_storage(&mem);
    if ((rc = aidnav_init(&NAV, &cfg, &store)) != AIDNAV_OK) { printf("init: %s\n", aidnav_status_str(rc)); return 1; }

    start_sensors();
    while (!end) {
        while (ring_pop(&RING, &s)) {
            if (s.kind == S_END) { end = 1; break; }
            feed(&s);
        }
        if (!end) __asm__ volatile("wfi");    /* sleep until the next interrupt */
    }
    stop_sensors();

    if ((rc = aidnav_finish(&NAV)) != AIDNAV_OK) { printf("finish: %s\n", aidnav_status_str(rc)); return 1; }
    if ((rc = aidnav_smooth(&NAV, smoothed, NULL)) != AIDNAV_OK) { printf("smooth: %s\n", aidnav_status_str(rc)); return 1; }
    printf("records %lu (%lu B of %lu B storage), smoothed %ld, refused %ld, dropped %lu, fixes used %lu rejected %lu\n",
           (unsigned long)aidnav_record_count(&NAV), (unsigned long)(aidnav_record_count(&NAV) * AIDNAV_RECORD_SIZE),
           (unsigned long)sizeof STORE, nsmooth, refused, (unsigned long)RING.dropped,
           (unsigned long)NAV.count.fixes_used, (unsigned long)NAV.count.fixes_rejected);
    printf("smoothed vs truth: worst |error|/sigma %.2f, last sigma N %.2f m\n", worst_z, last_sigma);
    /* the example checks itself (make test-m7 runs it) */
    if (refused || RING.dropped || nsmooth != (long)aidnav_epoch_count(&NAV) || solutions_out < 25 ||
        !(worst_z < 4.5)) {
        printf("onboard-m7: FAILED\n");
        return 1;
    }
    printf("onboard-m7: ok\n");
    return 0;
}
