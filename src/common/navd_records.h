/*
 * navd_records.h — the records directory aidnav-navd writes and
 * `aidnav-smooth --records DIR` reads (docs/NAVD.md, "Records").
 *
 *   DIR/nav.store   aidnav_store_file.h file: one 300-byte forward-pass
 *                   record per filter epoch (lib/aidnav.h), configuration
 *                   hash = aidnav_config_hash() of the navigator config,
 *                   header count = records valid in the file; the header's
 *                   128-byte meta area is a navd_meta_t (below).
 *   DIR/nav.side    navd_side_t per epoch k at byte k * sizeof(navd_side_t),
 *                   no header: the filtered solution, dead reckoning and
 *                   held MRU rate of epoch k (what the smoother's outputs
 *                   need besides the smoothed state).  Same layout as
 *                   aidnav-smooth's private side record (checked at compile
 *                   time in src/smooth/aidnav_smooth.c).
 *   DIR/navd.ckpt   the daemon's checkpoint (src/navd/navd_core.c), for a
 *                   restart only; the smoother never reads it.
 *
 * Byte order and double format: native, as the store's header records them
 * (its byte-order and 1.0 checks also guard the meta and side files).
 */
#ifndef AIDNAV_NAVD_RECORDS_H
#define AIDNAV_NAVD_RECORDS_H

#include <stdint.h>
#include "aidnav.h"

#define NAVD_STORE_NAME "nav.store"
#define NAVD_SIDE_NAME "nav.side"
#define NAVD_CKPT_NAME "navd.ckpt"

#define NAVD_META_MAGIC "NAVDMETA"
#define NAVD_META_VERSION 1u

/* navd_meta_t.state */
enum {
    NAVD_META_RUNNING = 1,   /* written by a periodic checkpoint: the daemon
                                was running; records up to `records` valid */
    NAVD_META_STOPPED = 2    /* written at SIGTERM after draining the input
                                ring: the forward pass up to the last sample */
};

/*
 * The store header's 128-byte meta area (offsets in bytes, native order):
 *   0   char[8] magic "NAVDMETA"
 *   8   u32     version (NAVD_META_VERSION)
 *   12  u32     state (NAVD_META_*)
 *   16  i64     t_init: utime of record 0 (us)
 *   24  f64     origin latitude (rad): north/east of the records are about it
 *   32  f64     origin longitude (rad)
 *   40  u64     records: equals the header's count when written
 *   48  u32     sizeof(navd_side_t)
 *   52  u32     AIDNAV_RECORD_VERSION of the writer
 *   56  i64     utime of the last record (us)
 *   64  u64     aidnav_config_hash() of the writer's navigator config
 *   72  u8[56]  zero
 */
typedef struct {
    char magic[8];
    uint32_t version;
    uint32_t state;
    int64_t t_init;
    double origin_lat, origin_lon;
    uint64_t records;
    uint32_t side_size;
    uint32_t record_version;
    int64_t t_last;
    uint64_t config_hash;
    uint8_t zero[56];
} navd_meta_t;

typedef char navd_meta_size_check[sizeof(navd_meta_t) == 128 ? 1 : -1];

/* Bit of a side record's dr.flags (above the core's AIDNAV_F_*, never in an
 * output): no DEPTH sample had reached the navigator at this epoch, so its
 * depth (the core's initial 0) is unknown; aidnav-smooth holds such epochs
 * out of every output (docs/EXPORTS.md). */
#define NAVD_SIDE_NO_DEPTH (1u << 11)

/* One side record (see above). */
typedef struct {
    int64_t utime;                 /* us, the epoch's time */
    aidnav_solution_t filt;        /* aidnav_solution() after the epoch's samples */
    aidnav_deadreckon_t dr;        /* aidnav_deadreckon() at the same moment */
    double rate[3];                /* rad/s, body rate of the latest MRU sample */
} navd_side_t;

#endif /* AIDNAV_NAVD_RECORDS_H */
