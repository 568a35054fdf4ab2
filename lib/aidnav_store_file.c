/*
 * aidnav_store_file.c — storage in a file of fixed-size records (contract
 * and file layout in aidnav_store_file.h).  The only translation unit of
 * the core that does I/O; it does not allocate (the block buffer is part of
 * aidnav_file_t).
 */
#include "aidnav_store_file.h"

#include <errno.h>
#include <stdarg.h>
#include <string.h>

static const char MAGIC[8] = {'A', 'I', 'D', 'N', 'A', 'V', 'S', 'T'};

static int fail(aidnav_file_t *fs, const char *fmt, ...)
{
    va_list ap;
    int n = snprintf(fs->err, sizeof fs->err, "%s: ", fs->path);
    va_start(ap, fmt);
    if (n > 0 && (size_t)n < sizeof fs->err)
        vsnprintf(fs->err + n, sizeof fs->err - (size_t)n, fmt, ap);
    va_end(ap);
    return -1;
}

const char *aidnav_file_error(const aidnav_file_t *fs) { return fs->err; }

static void put32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
}
static void put64(uint8_t *p, uint64_t v) { put32(p, (uint32_t)v); put32(p + 4, (uint32_t)(v >> 32)); }
static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}
static uint64_t get64(const uint8_t *p) { return (uint64_t)get32(p) | (uint64_t)get32(p + 4) << 32; }

static void encode_header(const aidnav_file_header_t *h, uint8_t *b)
{
    const uint32_t order = 0x01020304u;
    const double one = 1.0;
    memset(b, 0, AIDNAV_FILE_HEADER_SIZE);
    memcpy(b, MAGIC, 8);
    put32(b + 8, AIDNAV_FILE_VERSION);
    put32(b + 12, AIDNAV_FILE_HEADER_SIZE);
    put32(b + 16, h->record_size);
    put32(b + 20, h->n);
    put32(b + 24, h->user_bytes);
    memcpy(b + 28, &order, 4);
    memcpy(b + 32, &one, 8);
    put64(b + 40, h->config_hash);
    put64(b + 48, h->count);
    put32(b + 56, h->state);
    memcpy(b + 64, h->meta, AIDNAV_FILE_META_SIZE);
}

static int records_per_block(const aidnav_file_t *fs)
{
    return (int)(AIDNAV_FILE_BLOCK / fs->hdr.record_size);
}

static void reset(aidnav_file_t *fs, const char *path)
{
    int i;
    memset(fs, 0, offsetof(aidnav_file_t, blk));
    for (i = 0; i < 2; i++) {
        fs->blk[i].first = 0;
        fs->blk[i].n = 0;
        fs->blk[i].dirty = 0;
    }
    fs->cur = 0;
    fs->err[0] = '\0';
    snprintf(fs->path, sizeof fs->path, "%s", path ? path : "(null)");
}

int aidnav_file_create(aidnav_file_t *fs, const char *path,
                       const aidnav_file_header_t *hdr)
{
    uint8_t b[AIDNAV_FILE_HEADER_SIZE];
    reset(fs, path);
    if (!path || !hdr || hdr->record_size == 0 || hdr->record_size > AIDNAV_FILE_BLOCK)
        return fail(fs, "bad storage parameters");
    fs->f = fopen(path, "w+b");
    if (!fs->f) return fail(fs, "cannot create storage file: %s", strerror(errno));
    /* All I/O is by whole blocks (the buffer above): stdio's own buffer
     * would only split each block into more system calls. */
    setvbuf(fs->f, NULL, _IONBF, 0);
    fs->hdr = *hdr;
    fs->hdr.count = 0;
    fs->hdr.state = 0;
    encode_header(&fs->hdr, b);
    if (fwrite(b, 1, sizeof b, fs->f) != sizeof b) {
        fclose(fs->f);
        fs->f = NULL;
        return fail(fs, "cannot write storage header: %s", strerror(errno));
    }
    return 0;
}

int aidnav_file_open(aidnav_file_t *fs, const char *path,
                     const aidnav_file_header_t *expect)
{
    uint8_t b[AIDNAV_FILE_HEADER_SIZE];
    uint32_t order;
    double one;
    long end;
    uint64_t need;
    reset(fs, path);
    if (!path) return fail(fs, "no path");
    fs->f = fopen(path, "r+b");
    if (!fs->f) return fail(fs, "cannot open storage file: %s", strerror(errno));
    setvbuf(fs->f, NULL, _IONBF, 0);     /* whole blocks only (see create) */
#define REJECT(...) do { fclose(fs->f); fs->f = NULL; return fail(fs, __VA_ARGS__); } while (0)
    if (fread(b, 1, sizeof b, fs->f) != sizeof b)
        REJECT("not an aidnav storage file (shorter than its %u-byte header)",
               AIDNAV_FILE_HEADER_SIZE);
    if (memcmp(b, MAGIC, 8) != 0) REJECT("not an aidnav storage file (bad magic)");
    if (get32(b + 8) != AIDNAV_FILE_VERSION)
        REJECT("storage format version %u, this build reads %u%s", get32(b + 8),
               AIDNAV_FILE_VERSION, get32(b + 8) < AIDNAV_FILE_VERSION
                   ? " (written by an older aidnav: its records cannot be smoothed by this one; "
                     "run the forward pass again from the logs)" : "");
    if (get32(b + 12) != AIDNAV_FILE_HEADER_SIZE) REJECT("bad header size %u", get32(b + 12));
    memcpy(&order, b + 28, 4);
    memcpy(&one, b + 32, 8);
    if (order != 0x01020304u || one != 1.0)
        REJECT("records written with another byte order or double format");
    fs->hdr.record_size = get32(b + 16);
    fs->hdr.n = get32(b + 20);
    fs->hdr.user_bytes = get32(b + 24);
    fs->hdr.config_hash = get64(b + 40);
    fs->hdr.count = get64(b + 48);
    fs->hdr.state = get32(b + 56);
    memcpy(fs->hdr.meta, b + 64, AIDNAV_FILE_META_SIZE);
    if (fs->hdr.record_size == 0 || fs->hdr.record_size > AIDNAV_FILE_BLOCK)
        REJECT("bad record size %u", fs->hdr.record_size);
    if (expect) {
        if (expect->record_size != fs->hdr.record_size || expect->n != fs->hdr.n ||
            expect->user_bytes != fs->hdr.user_bytes)
            REJECT("records of another layout (record size %u, n %u, user bytes %u; "
                   "expected %u, %u, %u)", fs->hdr.record_size, fs->hdr.n,
                   fs->hdr.user_bytes, expect->record_size, expect->n, expect->user_bytes);
        if (expect->config_hash != fs->hdr.config_hash)
            REJECT("records written with another configuration (hash %016llx, "
                   "expected %016llx)", (unsigned long long)fs->hdr.config_hash,
                   (unsigned long long)expect->config_hash);
    }
    if (fs->hdr.state == 0) REJECT("storage file was not closed (incomplete forward pass)");
    if (fseek(fs->f, 0, SEEK_END) != 0 || (end = ftell(fs->f)) < 0)
        REJECT("cannot size storage file: %s", strerror(errno));
    need = AIDNAV_FILE_HEADER_SIZE + fs->hdr.count * fs->hdr.record_size;
    if ((uint64_t)end < need)
        REJECT("truncated: %ld bytes, the header's %llu records need %llu", end,
               (unsigned long long)fs->hdr.count, (unsigned long long)need);
#undef REJECT
    fs->count = fs->hdr.count;
    return 0;
}

void aidnav_file_set_io(aidnav_file_t *fs, const aidnav_file_io_t *io)
{
    if (io && io->write && io->barrier) fs->io = *io;
    else memset(&fs->io, 0, sizeof fs->io);
}

/* A failure of the caller's I/O (aidnav_file_io_t) as the store's error. */
static int io_fail(aidnav_file_t *fs, const aidnav_file_ioerr_t *e)
{
    const uint64_t rec = e->offset >= AIDNAV_FILE_HEADER_SIZE
        ? (e->offset - AIDNAV_FILE_HEADER_SIZE) / fs->hdr.record_size : 0;
    return fail(fs, "write failed at record %llu: %s", (unsigned long long)rec,
                e->errnum ? strerror(e->errnum) : "short write");
}

/* The caller's writes overlapping [off, off + len) complete (no-op with stdio). */
static int io_barrier(aidnav_file_t *fs, uint64_t off, uint64_t len)
{
    aidnav_file_ioerr_t e = {0, 0};
    if (!fs->io.barrier || fs->io.barrier(fs->io.ctx, fs->f, off, len, &e) == 0) return 0;
    return io_fail(fs, &e);
}

/* Write back block b if it holds changes. */
static int flush_block(aidnav_file_t *fs, aidnav_file_block_t *b)
{
    const size_t rs = fs->hdr.record_size;
    if (!b->dirty || b->n == 0) return 0;
    if (fs->io.write) {
        aidnav_file_ioerr_t e = {0, 0};
        if (fs->io.write(fs->io.ctx, fs->f, b->buf, rs * b->n,
                         AIDNAV_FILE_HEADER_SIZE + b->first * rs, &e) != 0)
            return io_fail(fs, &e);
        b->dirty = 0;
        return 0;
    }
    if (fseek(fs->f, (long)(AIDNAV_FILE_HEADER_SIZE + b->first * rs), SEEK_SET) != 0 ||
        fwrite(b->buf, rs, b->n, fs->f) != b->n)
        return fail(fs, "write failed at record %llu: %s",
                    (unsigned long long)b->first, strerror(errno));
    b->dirty = 0;
    return 0;
}

/* Make a block buffer hold record k's block and the current one (blk[cur]):
 * the one that holds it, else the other one (used longer ago), written back
 * and loaded.  Blocks are aligned to multiples of records_per_block, so a
 * reverse scan reads each block once. */
static aidnav_file_block_t *load_block(aidnav_file_t *fs, uint64_t k)
{
    const size_t rs = fs->hdr.record_size;
    const uint64_t per = (uint64_t)records_per_block(fs);
    const uint64_t first = k / per * per;
    aidnav_file_block_t *b;
    uint64_t n;
    int i;
    for (i = 0; i < 2; i++)
        if (fs->blk[i].n && fs->blk[i].first == first) {
            fs->cur = i;
            return &fs->blk[i];
        }
    i = 1 - fs->cur;
    b = &fs->blk[i];
    if (flush_block(fs, b) != 0) return NULL;
    n = fs->count > first ? fs->count - first : 0;
    if (n > per) n = per;
    b->first = first;
    b->n = 0;
    if (n) {
        if (io_barrier(fs, AIDNAV_FILE_HEADER_SIZE + first * rs, n * rs) != 0) return NULL;
        if (fseek(fs->f, (long)(AIDNAV_FILE_HEADER_SIZE + first * rs), SEEK_SET) != 0 ||
            fread(b->buf, rs, (size_t)n, fs->f) != n) {
            fail(fs, "read failed at record %llu (file truncated?)", (unsigned long long)first);
            return NULL;
        }
    }
    b->n = (uint32_t)n;                  /* 0: a new block, its first record to come */
    fs->cur = i;
    return b;
}

static uint8_t *file_map_slow(aidnav_file_t *fs, uint64_t k, size_t size, int mode)
{
    aidnav_file_block_t *b;
    uint64_t off;
    if (!fs->f || size != fs->hdr.record_size) {
        fail(fs, "bad record size %zu", size);
        return NULL;
    }
    if (mode == LKF_MAP_WRITE ? k > fs->count : k >= fs->count) {
        if (mode == LKF_MAP_WRITE)
            fail(fs, "record %llu written out of order", (unsigned long long)k);
        else
            fail(fs, "record %llu beyond the %llu records", (unsigned long long)k,
                 (unsigned long long)fs->count);
        return NULL;
    }
    if (!(b = load_block(fs, k))) return NULL;
    off = k - b->first;
    if ((off + 1) * size > AIDNAV_FILE_BLOCK || off > b->n) {
        fail(fs, "internal block error");
        return NULL;
    }
    if (mode != LKF_MAP_READ) {
        b->dirty = 1;
        if (off == b->n) b->n++;
        if (k == fs->count) fs->count++;
    }
    return b->buf + (size_t)off * size;
}

/* Record k in place (lkf.h, storage rule 5).  Fast paths: a record of the
 * block used last, and the next record appended to it. */
static uint8_t *file_map(void *ctx, uint64_t k, size_t size, int mode)
{
    aidnav_file_t *fs = (aidnav_file_t *)ctx;
    aidnav_file_block_t *b = &fs->blk[fs->cur];
    const uint64_t off = k - b->first;   /* huge when k < first */
    if (fs->f && size == fs->hdr.record_size) {
        if (off < b->n && k < fs->count) {
            if (mode != LKF_MAP_READ) b->dirty = 1;
            return b->buf + (size_t)off * size;
        }
        if (mode == LKF_MAP_WRITE && k == fs->count && off == b->n &&
            (off + 1) * size <= AIDNAV_FILE_BLOCK) {
            b->dirty = 1;
            b->n++;
            fs->count++;
            return b->buf + (size_t)off * size;
        }
    }
    return file_map_slow(fs, k, size, mode);
}

static int file_write(void *ctx, uint64_t k, const uint8_t *rec, size_t size)
{
    uint8_t *p = file_map(ctx, k, size, LKF_MAP_WRITE);
    if (!p) return -1;
    memcpy(p, rec, size);
    return 0;
}

static int file_read(void *ctx, uint64_t k, uint8_t *rec, size_t size)
{
    const uint8_t *p = file_map(ctx, k, size, LKF_MAP_READ);
    if (!p) return -1;
    memcpy(rec, p, size);
    return 0;
}

void aidnav_file_set_state(aidnav_file_t *fs, uint32_t state) { fs->hdr.state = state; }

void aidnav_file_set_meta(aidnav_file_t *fs, const void *meta, size_t size)
{
    memset(fs->hdr.meta, 0, AIDNAV_FILE_META_SIZE);
    memcpy(fs->hdr.meta, meta, size < AIDNAV_FILE_META_SIZE ? size : AIDNAV_FILE_META_SIZE);
}

int aidnav_file_close(aidnav_file_t *fs)
{
    uint8_t b[AIDNAV_FILE_HEADER_SIZE];
    int rc = 0;
    if (!fs->f) return fail(fs, "not open");
    if (flush_block(fs, &fs->blk[0]) != 0 || flush_block(fs, &fs->blk[1]) != 0) rc = -1;
    /* the caller's writes complete: a failure of theirs is the first error,
     * and nothing of f is theirs any more (aidnav_file_io_t) */
    if (fs->io.barrier) {
        aidnav_file_ioerr_t e = {0, 0};
        if (fs->io.barrier(fs->io.ctx, fs->f, 0, UINT64_MAX, &e) != 0 && rc == 0)
            rc = io_fail(fs, &e);
        memset(&fs->io, 0, sizeof fs->io);
    }
    fs->hdr.count = fs->count;
    if (fs->hdr.state == 0) fs->hdr.state = 1;
    encode_header(&fs->hdr, b);
    if (rc == 0 && (fseek(fs->f, 0, SEEK_SET) != 0 || fwrite(b, 1, sizeof b, fs->f) != sizeof b))
        rc = fail(fs, "cannot write storage header: %s", strerror(errno));
    if (fclose(fs->f) != 0 && rc == 0) rc = fail(fs, "close failed: %s", strerror(errno));
    fs->f = NULL;
    return rc;
}

lkf_storage_t aidnav_file_storage(aidnav_file_t *fs)
{
    lkf_storage_t s;
    s.ctx = fs;
    s.write = file_write;
    s.read = file_read;
    s.map = file_map;
    return s;
}
