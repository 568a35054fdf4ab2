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

static int mem_write(void *ctx, uint64_t k, const uint8_t *rec, size_t size)
{
    aidnav_mem_t *m = (aidnav_mem_t *)ctx;
    if (m->record_size == 0) m->record_size = size;
    if (size != m->record_size || size == 0) return -1;
    if (k > m->count) return -1;                       /* in order (rule 3) */
    if (k >= m->capacity / size) return -1;            /* full */
    memcpy(m->buf + (size_t)k * size, rec, size);
    if (k == m->count) m->count++;
    return 0;
}

static int mem_read(void *ctx, uint64_t k, uint8_t *rec, size_t size)
{
    aidnav_mem_t *m = (aidnav_mem_t *)ctx;
    if (size != m->record_size || k >= m->count) return -1;
    memcpy(rec, m->buf + (size_t)k * size, size);
    return 0;
}

lkf_storage_t aidnav_mem_storage(aidnav_mem_t *m)
{
    lkf_storage_t s;
    s.ctx = m;
    s.write = mem_write;
    s.read = mem_read;
    return s;
}
