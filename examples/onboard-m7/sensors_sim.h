/*
 * sensors_sim.h — stands in for the vehicle's sensor drivers: called from
 * the SysTick interrupt, it pushes the samples of one 50 Hz sensor
 * tick of a simulated survey line (MRU every tick, compass 10 Hz, DVL
 * 5 Hz, depth and position fixes 1 Hz) into the ring.  Replace it with the
 * real drivers, which push what they receive.
 */
#ifndef ONBOARD_SENSORS_SIM_H
#define ONBOARD_SENSORS_SIM_H
#include "ring.h"

#define SIM_DURATION 300.0                    /* s of mission */
#define SIM_LAT0 (63.4 * 3.14159265358979323846 / 180.0)
#define SIM_LON0 (10.4 * 3.14159265358979323846 / 180.0)
#define SIM_T0 1780300800000000LL             /* utime of the start */

void sensors_sim_init(ring_t *r);
/* One interrupt: pushes the next tick's samples if the ring has room for
 * all of them (a simulated sensor waits; a real one would be dropped and
 * counted in ring->dropped), S_END after the last tick. */
void sensors_sim_tick(void);
/* Truth at a utime (the simulator's straight line), metres from the start. */
void sensors_sim_truth(int64_t utime, double *north, double *east);
#endif
