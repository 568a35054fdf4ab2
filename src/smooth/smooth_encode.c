/*
 * smooth_encode.c — aidnav.nav_t written from its fixed wire layout
 * (smooth_encode.h); lcm-gen's aidnav_nav_t_encode is the reference
 * (tests/c/test_smooth_encode.c compares them on random messages).
 */
#include "smooth_encode.h"

#include <string.h>

static uint8_t *be64(uint8_t *p, uint64_t v)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    v = __builtin_bswap64(v);
    memcpy(p, &v, 8);
#else
    for (int i = 7; i >= 0; i--, v >>= 8) p[i] = (uint8_t)v;
#endif
    return p + 8;
}

static uint8_t *dbl(uint8_t *p, double d)
{
    uint64_t v;
    memcpy(&v, &d, 8);
    return be64(p, v);
}

int smooth_encode_nav(uint8_t *buf, const aidnav_nav_t *m)
{
    uint8_t *p = be64(buf, (uint64_t)__aidnav_nav_t_get_hash());
    p = be64(p, (uint64_t)m->utime);
    *p++ = (uint8_t)m->kind;
    const double v[17] = {m->latitude_deg, m->longitude_deg, m->depth_m, m->north_m, m->east_m,
                          m->origin_latitude_deg, m->origin_longitude_deg, m->roll_rad,
                          m->pitch_rad, m->heading_rad, m->sigma_north_m, m->sigma_east_m,
                          m->sigma_heading_rad, m->compass_error_rad, m->gyro_error_rad_s,
                          m->fix_error_north_m, m->fix_error_east_m};
    for (int i = 0; i < 17; i++) p = dbl(p, v[i]);
    const uint32_t f = (uint32_t)m->flags;
    p[0] = (uint8_t)(f >> 24);
    p[1] = (uint8_t)(f >> 16);
    p[2] = (uint8_t)(f >> 8);
    p[3] = (uint8_t)f;
    return SMOOTH_NAV_SIZE;
}

int smooth_encode_nav_layout_ok(void)
{
    aidnav_nav_t m;
    memset(&m, 0, sizeof m);
    return aidnav_nav_t_encoded_size(&m) == SMOOTH_NAV_SIZE;
}
