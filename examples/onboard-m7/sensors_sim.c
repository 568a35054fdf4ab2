/*
 * sensors_sim.c — a simulated survey line for the onboard example: constant
 * speed and heading, level, white sensor noise (xorshift64* + Box-Muller,
 * deterministic).  Not a sensor model to test the filter with (that is
 * tests/testmission.h); just enough for the example to show a solution.
 */
#include "sensors_sim.h"

#include <math.h>
#include <string.h>

#define PI 3.14159265358979323846
#define SPEED 2.0                             /* m/s */
#define HEADING (30.0 * PI / 180.0)           /* rad, true */
#define DEPTH 50.0
#define OMEGA_E 7.292115e-5

static ring_t *ring;
static long tick;                             /* 50 Hz sensor ticks done */
static int ended;
static uint64_t rng = 0x2545F4914F6CDD1Dull;

static double uniform(void)
{
    rng ^= rng >> 12; rng ^= rng << 25; rng ^= rng >> 27;
    return ((double)((rng * 2685821657736338717ull) >> 11) + 0.5) / 9007199254740992.0;
}
static double normal(void) { return sqrt(-2.0 * log(uniform())) * cos(2.0 * PI * uniform()); }

void sensors_sim_init(ring_t *r) { ring = r; tick = 0; ended = 0; }

void sensors_sim_truth(int64_t utime, double *north, double *east)
{
    const double t = (double)(utime - SIM_T0) * 1e-6;
    *north = SPEED * cos(HEADING) * t;
    *east = SPEED * sin(HEADING) * t;
}

void sensors_sim_tick(void)
{
    const long n = (long)(SIM_DURATION * 50.0);
    const int64_t ut = SIM_T0 + (int64_t)tick * 20000;
    sample_t s;
    double north, east;
    if (ended) return;
    if (tick > n) {
        if (ring_free(ring) >= 1) { memset(&s, 0, sizeof s); s.kind = S_END; ring_push(ring, &s); ended = 1; }
        return;
    }
    if (ring_free(ring) < 5) return;          /* the whole tick or nothing */
    sensors_sim_truth(ut, &north, &east);
    memset(&s, 0, sizeof s);
    s.kind = S_ATTITUDE;                      /* level; the gyros see the earth rate */
    s.u.attitude.utime = ut;
    s.u.attitude.roll = 0.001 * normal();
    s.u.attitude.pitch = 0.001 * normal();
    s.u.attitude.rate[0] = OMEGA_E * cos(SIM_LAT0) * cos(HEADING);
    s.u.attitude.rate[1] = -OMEGA_E * cos(SIM_LAT0) * sin(HEADING);
    s.u.attitude.rate[2] = -OMEGA_E * sin(SIM_LAT0);
    ring_push(ring, &s);
    if (tick % 5 == 0) {
        memset(&s, 0, sizeof s);
        s.kind = S_HEADING;                   /* magnetic = true here (declination 0) */
        s.u.heading.utime = ut;
        s.u.heading.heading = HEADING + 0.5 * PI / 180.0 * normal();
        ring_push(ring, &s);
    }
    if (tick % 10 == 0) {
        memset(&s, 0, sizeof s);
        s.kind = S_DVL;
        s.u.dvl.utime = ut;
        s.u.dvl.velocity[0] = SPEED + 0.01 * normal();
        s.u.dvl.velocity[1] = 0.01 * normal();
        s.u.dvl.velocity[2] = 0.01 * normal();
        s.u.dvl.bottom_lock = 1;
        ring_push(ring, &s);
    }
    if (tick % 50 == 0) {
        const double a = 6378137.0, f = 1.0 / 298.257223563, e2 = f * (2.0 - f), s0 = sin(SIM_LAT0);
        const double RN = a / sqrt(1.0 - e2 * s0 * s0), RM = a * (1.0 - e2) / pow(1.0 - e2 * s0 * s0, 1.5);
        memset(&s, 0, sizeof s);
        s.kind = S_DEPTH;
        s.u.depth.utime = ut;
        s.u.depth.depth = DEPTH + 0.05 * normal();
        ring_push(ring, &s);
        memset(&s, 0, sizeof s);
        s.kind = S_FIX;                       /* HiPAP: 1 m white, slant range known */
        s.u.fix.utime = ut;
        s.u.fix.latitude = SIM_LAT0 + (north + normal()) / RM;
        s.u.fix.longitude = SIM_LON0 + (east + normal()) / (RN * cos(SIM_LAT0));
        s.u.fix.depth = DEPTH;
        s.u.fix.slant_range = sqrt(DEPTH * DEPTH + 100.0 * 100.0);
        ring_push(ring, &s);
    }
    tick++;
}
