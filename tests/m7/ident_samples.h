/*
 * ident_samples.h — the sample file the bit-identity program reads: the
 * host writes it (ident_gen.c), the host and the M7 read it (ident.c), so
 * both navigators see the same bits whatever their libm does.
 *
 * File: "AIDNVSMP" (8 bytes), then events of 4 + 64 bytes: uint32 kind
 * (0 attitude, 1 heading, 2 dvl, 3 depth, 4 fix), then the aidnav_*_in_t
 * struct as the machine lays it out, zero padded to 64 bytes.  x86-64 and
 * ARM EABI lay these structs out alike (little-endian, 8-aligned int64 and
 * double; checked by the sizes below and by the byte compare itself).
 */
#ifndef AIDNAV_M7_IDENT_SAMPLES_H
#define AIDNAV_M7_IDENT_SAMPLES_H
#include "aidnav.h"

#define IDENT_MAGIC "AIDNVSMP"
#define IDENT_PAYLOAD 64
typedef char ident_sizes_ok[(sizeof(aidnav_attitude_in_t) == 48 && sizeof(aidnav_heading_in_t) == 16 &&
                             sizeof(aidnav_dvl_in_t) == 40 && sizeof(aidnav_depth_in_t) == 16 &&
                             sizeof(aidnav_fix_in_t) == 56) ? 1 : -1];

/* The missions: the paper run (tests/testmission.h defaults, 1600 s) and a
 * shorter run through the filter's other paths (an outlier, a 60 m fix
 * jump and its gate recovery, a logging gap, DVL without bottom lock). */
#define IDENT_MISSIONS "paper", "paths"
#define IDENT_NMISSIONS 2
#endif
