/*
 * aidnav_store_mem.c — storage on a caller-provided memory array
 * (contract in aidnav_store_mem.h).
 */
#include "aidnav_store_mem.h"

#include <string.h>

void aidnav_mem_init(aidnav_mem_t *m, void *buf, size_t capacity)
{
    m->buf = (uint8_t *)buf;
    m->capacity = capacity;
    m->record_size = 0;
    m->count = 0;
}

/* Record k in place (lkf.h, storage rule 5): the array never moves, so the
 * pointer stays valid for the life of the storage. */
static uint8_t *mem_map(void *ctx, uint64_t k, size_t size, int mode)
{
    aidnav_mem_t *m = (aidnav_mem_t *)ctx;
    if (mode == LKF_MAP_WRITE) {
        if (m->record_size == 0) m->record_size = size;
        if (size != m->record_size || size == 0) return NULL;
        if (k > m->count) return NULL;                 /* in order (rule 3) */
        if (k >= m->capacity / size) return NULL;      /* full */
        if (k == m->count) m->count++;
    } else if (size != m->record_size || k >= m->count) {
        return NULL;
    }
    return m->buf + (size_t)k * size;
}

static int mem_write(void *ctx, uint64_t k, const uint8_t *rec, size_t size)
{
    uint8_t *p = mem_map(ctx, k, size, LKF_MAP_WRITE);
    if (!p) return -1;
    memcpy(p, rec, size);
    return 0;
}

static int mem_read(void *ctx, uint64_t k, uint8_t *rec, size_t size)
{
    const uint8_t *p = mem_map(ctx, k, size, LKF_MAP_READ);
    if (!p) return -1;
    memcpy(rec, p, size);
    return 0;
}

lkf_storage_t aidnav_mem_storage(aidnav_mem_t *m)
{
    lkf_storage_t s;
    s.ctx = m;
    s.write = mem_write;
    s.read = mem_read;
    s.map = mem_map;
    return s;
}
