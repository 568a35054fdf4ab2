/*
 * aidnav_trig.h — the core's sine and cosine (internal to lib/, not
 * installed).
 *
 * Why the core has its own: libm's are not the same function everywhere.
 * glibc's sin/cos are correctly rounded in nearly all cases, newlib's (the
 * Cortex-M7 build) are 1 ulp off in 1.4-3.2 % of the core's calls (issue
 * 14), so the host and the M7 gave different records from the same samples.
 * This one uses only +, -, * and comparisons on doubles (no table, no libm,
 * no integer tricks beyond a double-to-integer conversion), so under one FP
 * contract (docs/MODEL.md "Floating-point contract") it returns the same bits
 * on every IEEE-754 binary64 target.
 *
 * Accuracy (tests/test_trig.c, against x87 long double over 2.6 million
 * arguments): error below 1 ulp for |x| <= AIDNAV_TRIG_MAX, i.e. the result
 * is one of the two doubles around the exact value (faithful rounding); the
 * measured maximum and the share of correctly rounded results are printed by
 * the test.  Beyond AIDNAV_TRIG_MAX the argument reduction is no longer
 * exact: the results are still the same on every target and within [-1, 1],
 * but carry no accuracy bound.  The core's arguments are angles (roll,
 * pitch, wrapped headings, latitude; the gyro heading psi_g unwrapped,
 * 1e6 rad would be 160 000 turns).  Non-finite x gives NaN.
 */
#ifndef AIDNAV_TRIG_H
#define AIDNAV_TRIG_H

/* |x| up to which the reduction modulo pi/2 is exact: 2^20 * pi/2. */
#define AIDNAV_TRIG_MAX 1647099.0

/* *s = sin(x), *c = cos(x) (either may be NULL). */
void aidnav_sincos(double x, double *s, double *c);

#endif /* AIDNAV_TRIG_H */
