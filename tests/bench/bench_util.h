/*
 * bench_util.h — what every benchmark program shares: a monotonic clock,
 * the deterministic noise sequence (so the C and C++ programs see the same
 * measurements), and the peak resident set of the program image.
 */
#ifndef AIDNAV_BENCH_UTIL_H
#define AIDNAV_BENCH_UTIL_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static inline double bench_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* Unit-variance noise: a sum of 4 xorshift uniforms, scaled (cheap and
 * identical on every platform). */
static uint64_t bench_rs = 0x2545F4914F6CDD1Dull;
static inline double bench_nrand(void)
{
    double s = 0;
    int i;
    for (i = 0; i < 4; i++) {
        bench_rs ^= bench_rs << 13; bench_rs ^= bench_rs >> 7; bench_rs ^= bench_rs << 17;
        s += (double)(bench_rs >> 11) / 9007199254740992.0;
    }
    return (s - 2.0) * 1.7320508075688772;
}

/* Peak resident set of this program image: VmHWM from /proc/self/status
 * (getrusage's ru_maxrss would include the parent's pages when started by
 * fork + exec, e.g. from Python). -1 where /proc is missing. */
static inline long bench_peak_rss_kb(void)
{
    char line[256];
    long kb = -1;
    FILE *f = fopen("/proc/self/status", "r");
    if (!f) return -1;
    while (fgets(line, sizeof line, f))
        if (strncmp(line, "VmHWM:", 6) == 0) { kb = atol(line + 6); break; }
    fclose(f);
    return kb;
}

#endif
