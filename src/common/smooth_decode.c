/*
 * smooth_decode.c — decoding of the input messages with the lcm-gen C code
 * (smooth_decode.h says why it is a unit of its own).  The generated
 * *_decode functions read the 8-byte fingerprint first and return -1 when it
 * is not their type's; fixed-size arrays decode without allocation.
 */
#include "smooth_decode.h"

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

int smooth_decode(int k, const void *data, int len, smooth_raw_t *o)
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
