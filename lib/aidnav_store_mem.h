/*
 * aidnav_store_mem.h — storage backend on a caller-provided memory array.
 *
 * The caller owns the buffer (static array, mmap, anything); records are
 * packed back to back, record k at byte k * size.  Writing beyond the buffer
 * fails (the navigator then returns AIDNAV_E_STORAGE and keeps its state).
 * Capacity for N records of the navigator: N * AIDNAV_RECORD_SIZE bytes.
 */
#ifndef AIDNAV_STORE_MEM_H
#define AIDNAV_STORE_MEM_H

#include <stddef.h>
#include <stdint.h>
#include "lkf.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint8_t *buf;
    size_t capacity;               /* bytes */
    size_t record_size;            /* set by the first write; 0 before */
    uint64_t count;                /* records written (highest k + 1) */
} aidnav_mem_t;

void aidnav_mem_init(aidnav_mem_t *m, void *buf, size_t capacity);
/* The lkf_storage_t that reads and writes `m`. */
lkf_storage_t aidnav_mem_storage(aidnav_mem_t *m);

#ifdef __cplusplus
}
#endif
#endif /* AIDNAV_STORE_MEM_H */
