/*
 * aidnav_store_file.h — storage backend in a file of fixed-size records.
 *
 * The one place of the core that does I/O (stdio), in its own translation
 * unit; it never allocates.  Layout:
 *
 *   header (AIDNAV_FILE_HEADER_SIZE = 256 bytes, little-endian integers)
 *     0   char[8]  magic "AIDNAVST"
 *     8   u32      format version (AIDNAV_FILE_VERSION)
 *     12  u32      header size (256)
 *     16  u32      record size in bytes
 *     20  u32      state dimension n
 *     24  u32      user bytes per record
 *     28  u32      0x01020304 written natively (byte order of the records)
 *     32  f64      1.0 written natively (double format of the records)
 *     40  u64      configuration hash (the writer's; checked on open)
 *     48  u64      number of records (written by aidnav_file_close)
 *     56  u32      state: 0 open for writing, 1 closed after the forward
 *                  pass, 2 records smoothed in place
 *     60  u32      reserved (0)
 *     64  u8[128]  caller metadata (e.g. aidnav_meta_t), opaque here
 *     192 u8[64]   reserved (0)
 *   record k at byte 256 + k * record size.
 *
 * Reads and writes go through two block buffers inside aidnav_file_t (512
 * KiB each, so the struct is about 1 MiB: allocate it statically), so the
 * backward pass (records read in reverse) costs one read per block, not per
 * record (1e6 records of 300 bytes, forward + backward + reading back, min
 * of 8 runs: 128 KiB 0.48 s, 256-512 KiB 0.46-0.47 s, 1 MiB 0.48 s, 2 MiB
 * 0.49 s; 64 KiB measured 0.05 s slower than 1 MiB); two, so that the
 * backward pass, which reads up to LKF_RTS_LANES records ahead of its
 * rewrites (lkf.h), never evicts a block it still rewrites.
 * The storage maps records in place (lkf_storage_t.map): a pointer stays
 * valid until a record of a third block is used.
 * An opened file is rejected with a clear message (aidnav_file_error)
 * when it is not an aidnav storage file, of another version, record size,
 * byte order or configuration, or shorter than its header says (truncated).
 */
#ifndef AIDNAV_STORE_FILE_H
#define AIDNAV_STORE_FILE_H

#include <stdint.h>
#include <stdio.h>
#include "lkf.h"

#ifdef __cplusplus
extern "C" {
#endif

/* 2: the records of aidnav.h's AIDNAV_RECORD_VERSION 2 (inflation records);
 * a version-1 file holds records whose transitions the RTS pass would
 * misread, so it is refused (re-run the forward pass). */
#define AIDNAV_FILE_VERSION 2u
#define AIDNAV_FILE_HEADER_SIZE 256u
#define AIDNAV_FILE_META_SIZE 128u
#define AIDNAV_FILE_BLOCK 524288u

typedef struct {
    uint32_t record_size;
    uint32_t n;
    uint32_t user_bytes;
    uint64_t config_hash;
    uint64_t count;
    uint32_t state;
    uint8_t meta[AIDNAV_FILE_META_SIZE];
} aidnav_file_header_t;

/* One block buffer: records [first, first + n) of the file. */
typedef struct {
    uint8_t buf[AIDNAV_FILE_BLOCK];
    uint64_t first;
    uint32_t n;                    /* 0: empty */
    int dirty;
} aidnav_file_block_t;

/*
 * Caller I/O (optional; aidnav_file_set_io).  By default the store writes
 * its blocks itself with stdio, in the calling thread.  A caller may take
 * the block WRITES instead (e.g. to a writer thread, so that the filter
 * thread does not wait for write(2)); the store still does everything else
 * itself with stdio (header, reads, close), and stays C99 with no thread,
 * heap or global of its own:
 *
 *   write(ctx, f, buf, len, offset, err)
 *       called for every block written back (a dirty block evicted, or at
 *       close): len bytes at byte `offset` of the store's file f (the FILE
 *       the store opened: a caller that writes from another thread uses
 *       pwrite(fileno(f), ...) and never the FILE; in the calling thread,
 *       during write or barrier, the FILE may be used: the store seeks
 *       before each read and write of its own).  buf is the store's
 *       block buffer, valid only during the call: copy it.  The write may
 *       complete later, but the caller's writes must reach the file in the
 *       order they were handed over.  0, or -1 when this write or an
 *       earlier one handed over failed: *err says which (its offset, as
 *       passed) and why (errnum, an errno value; 0: unknown/short write).
 *   barrier(ctx, f, offset, len, err)
 *       called before the store reads bytes [offset, offset + len) of f:
 *       every write handed over that overlaps them must be complete when it
 *       returns (a caller may simply wait for all of them).  Called with
 *       offset 0, len UINT64_MAX at aidnav_file_close, before the header is
 *       written and f closed: afterwards the caller must hold nothing of f.
 *       0, or -1 as write (the first failure, if any, of every write handed
 *       over so far; a write failure is reported again by later calls).
 *
 * A failure either returns becomes the store's error, as its own would:
 * the storage call fails (lkf/aidnav report a storage error) and
 * aidnav_file_error says "path: write failed at record K: reason", K the
 * first record of the block whose write failed.  So an asynchronous write
 * error surfaces at the next store call that writes back or reads a block,
 * or at aidnav_file_close, whichever comes first.
 */
typedef struct {
    uint64_t offset;               /* byte offset of the write that failed */
    int errnum;                    /* its errno value (0: unknown, a short write) */
} aidnav_file_ioerr_t;

typedef struct {
    void *ctx;
    int (*write)(void *ctx, FILE *f, const void *buf, size_t len, uint64_t offset,
                 aidnav_file_ioerr_t *err);
    int (*barrier)(void *ctx, FILE *f, uint64_t offset, uint64_t len,
                   aidnav_file_ioerr_t *err);
} aidnav_file_io_t;

typedef struct {
    FILE *f;
    aidnav_file_io_t io;           /* io.write NULL: stdio (the default) */
    aidnav_file_header_t hdr;
    uint64_t count;                /* records in the file (highest k + 1) */
    int cur;                       /* blk[cur]: the block used last */
    aidnav_file_block_t blk[2];    /* the two blocks last used */
    char path[512];
    char err[640];
} aidnav_file_t;

/* Create (truncate) `path` for writing records described by `hdr`
 * (record_size, n, user_bytes, config_hash, meta).  0 or -1 (see error). */
int aidnav_file_create(aidnav_file_t *fs, const char *path,
                       const aidnav_file_header_t *hdr);
/* Open an existing file for reading and rewriting.  When `expect` is not
 * NULL its record_size, n, user_bytes and config_hash must match. 0 or -1. */
int aidnav_file_open(aidnav_file_t *fs, const char *path,
                     const aidnav_file_header_t *expect);
/* Give the block writes to the caller (see aidnav_file_io_t above): after
 * aidnav_file_create or aidnav_file_open (each resets the store to stdio),
 * before the first record is used.  io NULL: back to stdio (only when no
 * write is outstanding).  Both functions must be set. */
void aidnav_file_set_io(aidnav_file_t *fs, const aidnav_file_io_t *io);
/* Set the header state / metadata (written at close). */
void aidnav_file_set_state(aidnav_file_t *fs, uint32_t state);
void aidnav_file_set_meta(aidnav_file_t *fs, const void *meta, size_t size);
/* Flush the block buffers, write the header with the record count, close.
 * 0 or -1. */
int aidnav_file_close(aidnav_file_t *fs);
/* The lkf_storage_t reading and writing this file. */
lkf_storage_t aidnav_file_storage(aidnav_file_t *fs);
/* The last error as one line "path: reason". */
const char *aidnav_file_error(const aidnav_file_t *fs);

#ifdef __cplusplus
}
#endif
#endif /* AIDNAV_STORE_FILE_H */
