/*
 * smooth_decode.h — the one translation unit that includes the lcm-gen C
 * headers of the input types.
 *
 * Why separate: lcm-gen names package aidnav's struct attitude_t
 * "aidnav_attitude_t"; the core's sample structs were renamed
 * aidnav_*_in_t so both can now meet in one translation unit, but keeping
 * the wire decoding in one place still keeps the rest of the tool free of
 * lcm-gen types.  This unit decodes into neutral plain values (directly
 * from the fixed wire layout, checked against lcm-gen's decoders),
 * smooth_merge.c builds the core's samples from them.
 */
#ifndef AIDNAV_SMOOTH_DECODE_H
#define AIDNAV_SMOOTH_DECODE_H

#include <stdint.h>

/* Kinds, in tie-break order (see smooth_merge.c). */
enum { SK_ATTITUDE = 0, SK_DEPTH, SK_DVL, SK_HEADING, SK_FIX, SK_N };

typedef struct {
    int64_t utime;                 /* us, as in the message */
    double v[6];                   /* the fields in .lcm order, as decoded:
                                      attitude: roll, pitch, rate x, y, z (rad, rad/s)
                                      depth:    depth (m)
                                      dvl:      velocity x, y, z (m/s)
                                      heading:  heading (rad, magnetic)
                                      fix:      lat (deg), lon (deg), depth, slant,
                                                sigma north, sigma east (m) */
    int flag;                      /* dvl: bottom_lock */
} smooth_raw_t;

/* lcm-gen fingerprint (the first 8 bytes of every message) of a kind. */
int64_t smooth_kind_hash(int kind);
/* Encoded size in bytes (every input type is fixed-size). */
int smooth_kind_size(int kind);
/* LCM type name, e.g. "aidnav.dvl_t". */
const char *smooth_kind_type(int kind);
/* Decode (fingerprint checked): bytes consumed, or < 0 (too short, another
 * fingerprint, unknown kind), as lcm-gen's *_decode; reads the wire layout
 * directly (smooth_decode.c), the same values bit for bit. */
int smooth_decode(int kind, const void *data, int len, smooth_raw_t *out);
/* The same with the lcm-gen decoders (the reference, for the tests). */
int smooth_decode_lcmgen(int kind, const void *data, int len, smooth_raw_t *out);
/* 1 when the direct decoder's layout has lcm-gen's size for every kind. */
int smooth_decode_layout_ok(void);

#endif /* AIDNAV_SMOOTH_DECODE_H */
