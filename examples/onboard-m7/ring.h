/*
 * ring.h — a single-producer single-consumer ring of sensor samples: the
 * drivers (interrupt handlers) push, the navigation loop pops.  Lock-free
 * on a single core: the producer writes only `head`, the consumer only
 * `tail`, each after its data (a Cortex-M7 needs the barriers: it may
 * reorder stores to normal memory).  Capacity RING_N - 1 samples.
 */
#ifndef ONBOARD_RING_H
#define ONBOARD_RING_H

#include <stdint.h>
#include "aidnav.h"

enum { S_ATTITUDE, S_HEADING, S_DVL, S_DEPTH, S_FIX, S_END };
typedef struct {
    uint8_t kind;                             /* S_* */
    union {
        aidnav_attitude_in_t attitude;
        aidnav_heading_in_t heading;
        aidnav_dvl_in_t dvl;
        aidnav_depth_in_t depth;
        aidnav_fix_in_t fix;
    } u;
} sample_t;

#define RING_N 64u                            /* a power of two */
typedef struct {
    sample_t slot[RING_N];
    volatile uint32_t head;                   /* next slot the producer writes */
    volatile uint32_t tail;                   /* next slot the consumer reads */
    volatile uint32_t dropped;                /* pushes refused because full */
} ring_t;

static inline uint32_t ring_free(const ring_t *r) { return RING_N - 1u - ((r->head - r->tail) & (RING_N - 1u)); }

/* Producer (interrupt) side: 0 if full (counted in `dropped`). */
static inline int ring_push(ring_t *r, const sample_t *s)
{
    const uint32_t h = r->head;
    if (((h + 1u) & (RING_N - 1u)) == r->tail) { r->dropped++; return 0; }
    r->slot[h] = *s;
    __asm__ volatile("dmb" ::: "memory");     /* the sample before the index */
    r->head = (h + 1u) & (RING_N - 1u);
    return 1;
}

/* Consumer (main loop) side: 0 if empty. */
static inline int ring_pop(ring_t *r, sample_t *s)
{
    const uint32_t t = r->tail;
    if (t == r->head) return 0;
    __asm__ volatile("dmb" ::: "memory");     /* the index before the sample */
    *s = r->slot[t];
    __asm__ volatile("dmb" ::: "memory");     /* the copy before freeing the slot */
    r->tail = (t + 1u) & (RING_N - 1u);
    return 1;
}
#endif
