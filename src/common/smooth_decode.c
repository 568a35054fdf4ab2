/*
 * smooth_decode.c — decoding of the input messages with the lcm-gen C code
 * (smooth_decode.h says why it is a unit of its own).  The generated
 * *_decode functions read the 8-byte fingerprint first and return -1 when it
 * is not their type's; fixed-size arrays decode without allocation.
 */
#include "smooth_decode.h"

#include <stdatomic.h>
#include <string.h>

#include "aidnav_attitude_t.h"
#include "aidnav_depth_t.h"
#include "aidnav_dvl_t.h"
#include "aidnav_heading_t.h"
#include "aidnav_position_fix_t.h"

int64_t smooth_kind_hash(int k)
{
    switch (k) {
    case SK_ATTITUDE: return __aidnav_attitude_t_get_hash();
    case SK_DEPTH: return __aidnav_depth_t_get_hash();
    case SK_DVL: return __aidnav_dvl_t_get_hash();
    case SK_HEADING: return __aidnav_heading_t_get_hash();
    default: return __aidnav_position_fix_t_get_hash();
    }
}

int smooth_kind_size(int k)
{
    switch (k) {
    case SK_ATTITUDE: { aidnav_attitude_t m = {0}; return aidnav_attitude_t_encoded_size(&m); }
    case SK_DEPTH: { aidnav_depth_t m = {0}; return aidnav_depth_t_encoded_size(&m); }
    case SK_DVL: { aidnav_dvl_t m = {0}; return aidnav_dvl_t_encoded_size(&m); }
    case SK_HEADING: { aidnav_heading_t m = {0}; return aidnav_heading_t_encoded_size(&m); }
    default: { aidnav_position_fix_t m = {0}; return aidnav_position_fix_t_encoded_size(&m); }
    }
}

const char *smooth_kind_type(int k)
{
    static const char *const names[SK_N] = {"aidnav.attitude_t", "aidnav.depth_t",
                                            "aidnav.dvl_t", "aidnav.heading_t",
                                            "aidnav.position_fix_t"};
    return (k >= 0 && k < SK_N) ? names[k] : "?";
}

/* The wire layout of every input type (lcmtypes/, one .lcm each): the fingerprint,
 * int64 utime, n_double float64 fields in .lcm order, then (dvl_t only) the
 * boolean bottom_lock; all big-endian, fixed size.  smooth_decode reads it
 * directly (no per-field calls); tests/c/test_smooth_decode.c checks it
 * against the lcm-gen decoders on random messages, and smooth_decode itself
 * checks the layout's sizes against lcm-gen's encoded sizes once: should a
 * changed .lcm not match them, it decodes with lcm-gen's code instead. */
static const int n_double[SK_N] = {5, 1, 3, 1, 6};

static int layout_size(int k)
{
    return 16 + 8 * n_double[k] + (k == SK_DVL);
}

int smooth_decode_layout_ok(void)
{
    for (int k = 0; k < SK_N; k++)
        if (layout_size(k) != smooth_kind_size(k)) return 0;
    return 1;
}

static uint64_t be64u(const uint8_t *p)
{
    uint64_t v;
    memcpy(&v, p, 8);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    v = __builtin_bswap64(v);
#elif !(defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__)
    v = 0;
    for (int i = 0; i < 8; i++) v = (v << 8) | p[i];
#endif
    return v;
}

int smooth_decode(int k, const void *data, int len, smooth_raw_t *o)
{
    static _Atomic int layout;         /* 0 not checked yet, 1 ok, -1 not lcm-gen's */
    static _Atomic int64_t hash[SK_N]; /* smooth_kind_hash, set before layout (one call each) */
    const uint8_t *p = data;
    int i, lay = atomic_load_explicit(&layout, memory_order_acquire);
    if (lay == 0) {
        for (i = 0; i < SK_N; i++) atomic_store_explicit(&hash[i], smooth_kind_hash(i), memory_order_relaxed);
        lay = smooth_decode_layout_ok() ? 1 : -1;
        atomic_store_explicit(&layout, lay, memory_order_release);
    }
    if (lay < 0) return smooth_decode_lcmgen(k, data, len, o);
    o->flag = 0;
    for (i = 0; i < 6; i++) o->v[i] = 0.0;
    if (k < 0 || k >= SK_N) return -1;
    const int size = layout_size(k);
    /* as lcm-gen's *_decode: too short or another fingerprint: -1 */
    if (len < size || (int64_t)be64u(p) != atomic_load_explicit(&hash[k], memory_order_relaxed))
        return -1;
    o->utime = (int64_t)be64u(p + 8);
    for (i = 0; i < n_double[k]; i++) {
        uint64_t u = be64u(p + 16 + 8 * i);
        memcpy(&o->v[i], &u, 8);
    }
    if (k == SK_DVL) o->flag = p[16 + 8 * 3] != 0;
    return size;
}

/* The lcm-gen decoders, the reference of smooth_decode (the tests). */
int smooth_decode_lcmgen(int k, const void *data, int len, smooth_raw_t *o)
{
    int r = -1, i;
    o->flag = 0;
    for (i = 0; i < 6; i++) o->v[i] = 0.0;
    switch (k) {
    case SK_ATTITUDE: {
        aidnav_attitude_t m;
        if ((r = aidnav_attitude_t_decode(data, 0, len, &m)) < 0) return r;
        o->utime = m.utime;
        o->v[0] = m.roll_rad;
        o->v[1] = m.pitch_rad;
        for (i = 0; i < 3; i++) o->v[2 + i] = m.rate_rad_s[i];
        break;
    }
    case SK_DEPTH: {
        aidnav_depth_t m;
        if ((r = aidnav_depth_t_decode(data, 0, len, &m)) < 0) return r;
        o->utime = m.utime;
        o->v[0] = m.depth_m;
        break;
    }
    case SK_DVL: {
        aidnav_dvl_t m;
        if ((r = aidnav_dvl_t_decode(data, 0, len, &m)) < 0) return r;
        o->utime = m.utime;
        for (i = 0; i < 3; i++) o->v[i] = m.velocity_m_s[i];
        o->flag = m.bottom_lock != 0;
        break;
    }
    case SK_HEADING: {
        aidnav_heading_t m;
        if ((r = aidnav_heading_t_decode(data, 0, len, &m)) < 0) return r;
        o->utime = m.utime;
        o->v[0] = m.heading_rad;
        break;
    }
    case SK_FIX: {
        aidnav_position_fix_t m;
        if ((r = aidnav_position_fix_t_decode(data, 0, len, &m)) < 0) return r;
        o->utime = m.utime;
        o->v[0] = m.latitude_deg;
        o->v[1] = m.longitude_deg;
        o->v[2] = m.depth_m;
        o->v[3] = m.slant_range_m;
        o->v[4] = m.sigma_north_m;
        o->v[5] = m.sigma_east_m;
        break;
    }
    }
    return r;
}
