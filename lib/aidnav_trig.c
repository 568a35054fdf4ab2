/*
 * aidnav_trig.c — sine and cosine for the core, the same bits on every
 * IEEE-754 binary64 target (aidnav_trig.h says why and how accurate).
 *
 * Method.  x = k pi/2 + r, |r| <= pi/4 (plus rounding), with r as an
 * unevaluated sum hi + lo; then sin and cos of r by their Taylor series
 * (to r^17 and r^18: the first omitted terms are below 1.2e-19 and 2.1e-19
 * relative at |r| = pi/4, far below an ulp), and the quadrant k mod 4
 * selects and signs the two.
 *
 * Reduction.  pi/2 = P1 + P2 + P3 + P4 (P1..P3 with 33 significant bits,
 * P4 the rounded rest: pi/2 to about 2^-155).  For |k| <= 2^20 each of k P1,
 * k P2, k P3 is exact (33 + 20 bits), x - k P1 is exact (Sterbenz: k P1 is
 * within a factor 2 of x), and the other two are subtracted with TwoSum,
 * which keeps their rounding errors exactly; so hi + lo = x - k pi/2 to
 * about 2^-100 relative even for the doubles closest to a multiple of pi/2.
 * Only k P4 and the final sums round.
 *
 * Every operation is a plain double +, -, *; an FMA contraction of the
 * products with exact results changes nothing, so the results depend on the
 * FP contract (docs/MODEL.md) only through the polynomials, k P4 and the
 * rounding of x 2/pi to k (a different k in a near tie still reduces
 * exactly, to |r| a hair above pi/4).
 */
#include "aidnav_trig.h"

#include <math.h>

/* pi/2 in four parts (P1, P2, P3: 33 bits each) and 2/pi. */
#define P1 0x1.921fb544p+0
#define P2 0x1.0b4611a6p-34
#define P3 0x1.3198a2ep-69
#define P4 0x1.b839a252049c1p-104
#define INV_PIO2 0x1.45f306dc9c883p-1
/* 1.5 * 2^52: adding and subtracting it rounds to the nearest integer */
#define ROUND_MAGIC 0x1.8p52

/* Taylor coefficients 1/n!, rounded to double. */
#define F3 0x1.5555555555555p-3
#define F4 0x1.5555555555555p-5
#define F5 0x1.1111111111111p-7
#define F6 0x1.6c16c16c16c17p-10
#define F7 0x1.a01a01a01a01ap-13
#define F8 0x1.a01a01a01a01ap-16
#define F9 0x1.71de3a556c734p-19
#define F10 0x1.27e4fb7789f5cp-22
#define F11 0x1.ae64567f544e4p-26
#define F12 0x1.1eed8eff8d898p-29
#define F13 0x1.6124613a86d09p-33
#define F14 0x1.93974a8c07c9dp-37
#define F15 0x1.ae7f3e733b81fp-41
#define F16 0x1.ae7f3e733b81fp-45
#define F17 0x1.952c77030ad4ap-49
#define F18 0x1.6827863b97d97p-53

/* s + *e = a + b exactly (Knuth's TwoSum; any magnitudes). */
static double two_sum(double a, double b, double *e)
{
    const double s = a + b;
    const double bv = s - a;
    const double av = s - bv;
    *e = (a - av) + (b - bv);
    return s;
}

void aidnav_sincos(double x, double *s, double *c)
{
    double hi, lo, z, ps, pc, hz, w, sn, cs;
    unsigned q = 0;
    if (x - x != 0.0) {                  /* inf or NaN */
        if (s) *s = x - x;
        if (c) *c = x - x;
        return;
    }
    if (x > -0x1p-27 && x < 0x1p-27) {  /* x^2/6 below half an ulp: exact */
        if (s) *s = x;                   /* (and -0 stays -0) */
        if (c) *c = 1.0;
        return;
    }
    if (x >= -0x1.921fb54442d18p-1 && x <= 0x1.921fb54442d18p-1) {   /* |x| <= pi/4 */
        hi = x;
        lo = 0.0;
    } else {
        double k, e1, e2, a;
        /* outside the exact range: 2 pi as a double first (fmod is exact
         * in every libm), the same bits everywhere but no accuracy bound */
        if (x > AIDNAV_TRIG_MAX || x < -AIDNAV_TRIG_MAX) x = fmod(x, 0x1.921fb54442d18p+2);
        k = (x * INV_PIO2 + ROUND_MAGIC) - ROUND_MAGIC;
        q = (unsigned)((unsigned long long)(long long)k & 3u);
        a = x - k * P1;                  /* exact */
        a = two_sum(a, -(k * P2), &e1);  /* k P2 exact */
        a = two_sum(a, -(k * P3), &e2);  /* k P3 exact */
        e1 = (e1 + e2) - k * P4;
        hi = two_sum(a, e1, &lo);
    }
    z = hi * hi;
    /* sin r = hi + hi z (-1/3! + z (1/5! - ...)) + lo (1 - z/2) */
    ps = F15 - z * F17;
    ps = F13 - z * ps;
    ps = F11 - z * ps;
    ps = F9 - z * ps;
    ps = F7 - z * ps;
    ps = F5 - z * ps;
    ps = F3 - z * ps;
    sn = hi + ((lo - 0.5 * z * lo) - hi * z * ps);
    /* cos r = 1 - z/2 + z^2 (1/4! - z (1/6! - ...)) - hi lo; w = 1 - z/2
     * and its rounding error ((1 - w) - z/2, exact by Sterbenz) kept */
    pc = F16 - z * F18;
    pc = F14 - z * pc;
    pc = F12 - z * pc;
    pc = F10 - z * pc;
    pc = F8 - z * pc;
    pc = F6 - z * pc;
    pc = F4 - z * pc;
    hz = 0.5 * z;
    w = 1.0 - hz;
    cs = w + (((1.0 - w) - hz) + (z * z * pc - hi * lo));
    switch (q) {
    case 0: if (s) *s = sn; if (c) *c = cs; break;
    case 1: if (s) *s = cs; if (c) *c = -sn; break;
    case 2: if (s) *s = -sn; if (c) *c = -cs; break;
    default: if (s) *s = -cs; if (c) *c = sn; break;
    }
}
