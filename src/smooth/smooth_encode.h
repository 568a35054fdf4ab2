/*
 * smooth_encode.h — the output message (aidnav.nav_t) encoded straight from
 * its fixed wire layout, the counterpart of smooth_decode.h for the one type
 * aidnav-smooth writes (issue 17: lcm-gen's encoder makes one call per field,
 * about a fifth of the output log's cost).
 */
#ifndef AIDNAV_SMOOTH_ENCODE_H
#define AIDNAV_SMOOTH_ENCODE_H

#include <stdint.h>
#include <string.h>

#include "aidnav_nav_t.h"

/* Encoded size of a nav_t: fingerprint, int64 utime, int8 kind, 17 float64,
 * int32 flags (big-endian, fixed size). */
#define SMOOTH_NAV_SIZE 157

/* Encode *m at buf (SMOOTH_NAV_SIZE bytes): the bytes aidnav_nav_t_encode
 * writes, bit for bit (tests/c/test_smooth_encode.c); returns
 * SMOOTH_NAV_SIZE.  Inline: where *m is a local filled just before (the
 * output stage of aidnav-smooth), the compiler writes the fields straight
 * to buf, without the struct in between. */
static inline uint8_t *smooth_encode_be64_(uint8_t *p, uint64_t v)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    v = __builtin_bswap64(v);
    memcpy(p, &v, 8);
#else
    for (int i = 7; i >= 0; i--, v >>= 8) p[i] = (uint8_t)v;
#endif
    return p + 8;
}

static inline uint8_t *smooth_encode_dbl_(uint8_t *p, double d)
{
    uint64_t v;
    memcpy(&v, &d, 8);
    return smooth_encode_be64_(p, v);
}

static inline int smooth_encode_nav(uint8_t *buf, const aidnav_nav_t *m)
{
    uint8_t *p = smooth_encode_be64_(buf, (uint64_t)__aidnav_nav_t_get_hash());
    p = smooth_encode_be64_(p, (uint64_t)m->utime);
    *p++ = (uint8_t)m->kind;
    const double v[17] = {m->latitude_deg, m->longitude_deg, m->depth_m, m->north_m, m->east_m,
                          m->origin_latitude_deg, m->origin_longitude_deg, m->roll_rad,
                          m->pitch_rad, m->heading_rad, m->sigma_north_m, m->sigma_east_m,
                          m->sigma_heading_rad, m->compass_error_rad, m->gyro_error_rad_s,
                          m->fix_error_north_m, m->fix_error_east_m};
    for (int i = 0; i < 17; i++) p = smooth_encode_dbl_(p, v[i]);
    const uint32_t f = (uint32_t)m->flags;
    p[0] = (uint8_t)(f >> 24);
    p[1] = (uint8_t)(f >> 16);
    p[2] = (uint8_t)(f >> 8);
    p[3] = (uint8_t)f;
    return SMOOTH_NAV_SIZE;
}
/* 1 when lcm-gen's encoded size of nav_t is SMOOTH_NAV_SIZE (the layout
 * above still holds); 0: encode with aidnav_nav_t_encode instead. */
int smooth_encode_nav_layout_ok(void);

#endif /* AIDNAV_SMOOTH_ENCODE_H */
