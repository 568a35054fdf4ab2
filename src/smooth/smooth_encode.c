/*
 * smooth_encode.c — aidnav.nav_t written from its fixed wire layout
 * (smooth_encode.h); lcm-gen's aidnav_nav_t_encode is the reference
 * (tests/c/test_smooth_encode.c compares them on random messages).
 */
#include "smooth_encode.h"

#include <string.h>

int smooth_encode_nav_layout_ok(void)
{
    aidnav_nav_t m;
    memset(&m, 0, sizeof m);
    return aidnav_nav_t_encoded_size(&m) == SMOOTH_NAV_SIZE;
}
