/*
 * smooth_encode.h — the output message (aidnav.nav_t) encoded straight from
 * its fixed wire layout, the counterpart of smooth_decode.h for the one type
 * aidnav-smooth writes (issue 17: lcm-gen's encoder makes one call per field,
 * about a fifth of the output log's cost).
 */
#ifndef AIDNAV_SMOOTH_ENCODE_H
#define AIDNAV_SMOOTH_ENCODE_H

#include <stdint.h>

#include "aidnav_nav_t.h"

/* Encoded size of a nav_t: fingerprint, int64 utime, int8 kind, 17 float64,
 * int32 flags (big-endian, fixed size). */
#define SMOOTH_NAV_SIZE 157

/* Encode *m at buf (SMOOTH_NAV_SIZE bytes): the bytes aidnav_nav_t_encode
 * writes, bit for bit (tests/c/test_smooth_encode.c); returns
 * SMOOTH_NAV_SIZE. */
int smooth_encode_nav(uint8_t *buf, const aidnav_nav_t *m);
/* 1 when lcm-gen's encoded size of nav_t is SMOOTH_NAV_SIZE (the layout
 * above still holds); 0: encode with aidnav_nav_t_encode instead. */
int smooth_encode_nav_layout_ok(void);

#endif /* AIDNAV_SMOOTH_ENCODE_H */
