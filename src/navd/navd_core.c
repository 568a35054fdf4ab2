/*
 * navd_core.c — fixed-lag feeding, real-time extrapolation, records and
 * checkpoint of aidnav-navd (contract in navd.h, design in docs/NAVD.md).
 *
 * Why the lagged filter equals the post-processing forward pass: the
 * navigator (lib/aidnav.h) is a deterministic function of the sequence of
 * samples it is fed.  aidnav-smooth feeds the merged logs in the order
 * (utime, kind, arrival) (src/common/smooth_merge.c).  navd keeps every received
 * sample in a ring sorted by the same key and feeds a sample only once it is
 * older than now - L; any sample that arrives with a utime at or below what
 * was already fed is dropped and counted.  So when no sample is dropped
 * (every fix arrives less than L after its time of validity) both programs
 * feed the identical sequence and the records, filtered solutions and side
 * records are bit-identical (tested: tests/python/test_navd.py).
 *
 * The real-time solution: a byte copy of the lagged navigator (aidnav_t is
 * a complete, pointer-free struct apart from the storage callbacks, which
 * point at our own navd_store_t) is fed the buffered samples up to the
 * wanted utime, with the storage switched to discard, and then carried to
 * that utime by one synthetic depth sample repeating the held depth: the
 * core's own dead reckoning (held DVL velocity rotated with held attitude
 * and compass, gyro heading) and its own propagate-only steps every
 * max_step, so sigmas grow during silence exactly as the model says.
 */
#include "navd.h"

#include <errno.h>
#include <fcntl.h>
#include <sys/file.h>
#include <inttypes.h>
#include <stddef.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "utime_judge.h"

#define CKPT_MAGIC "NAVDCKPT"
#define CKPT_VERSION 1u

/* ---- storage wrapper ---------------------------------------------------- */

static int st_write(void *ctx, uint64_t k, const uint8_t *rec, size_t size)
{
    navd_store_t *s = ctx;
    if (s->discard || !s->fs || s->failed) return 0;
    lkf_storage_t f = aidnav_file_storage(s->fs);
    return f.write(f.ctx, k, rec, size);
}

static int st_read(void *ctx, uint64_t k, uint8_t *rec, size_t size)
{
    navd_store_t *s = ctx;
    if (!s->fs || s->failed) return -1;
    lkf_storage_t f = aidnav_file_storage(s->fs);
    return f.read(f.ctx, k, rec, size);
}

/* Initialised navigator: it has records (aidnav.h has no other public test). */
static int inited(const aidnav_t *n) { return aidnav_record_count(n) > 0; }

static lkf_storage_t wrapper(navd_t *d)
{
    lkf_storage_t st;
    st.ctx = &d->store;
    st.write = st_write;
    st.read = st_read;
    st.map = NULL;                       /* through st_write: it may discard */
    return st;
}

static void records_failed(navd_t *d, const char *why)
{
    if (d->store.failed) return;
    d->store.failed = 1;
    fprintf(stderr, "aidnav-navd: records stopped (navigation continues): %s\n", why);
}

/* ---- samples ------------------------------------------------------------ */

static int before(const navd_sample_t *a, const navd_sample_t *b)
{
    if (a->utime != b->utime) return a->utime < b->utime;
    if (a->kind != b->kind) return a->kind < b->kind;
    return a->seq < b->seq;
}

static navd_sample_t *ring_at(navd_t *d, uint32_t i)
{
    return &d->ring[(d->ring_head + i) % NAVD_RING_CAP];
}

static aidnav_status_t feed(aidnav_t *nav, const navd_sample_t *s, aidnav_fix_result_t *res)
{
    switch (s->kind) {
    case SK_ATTITUDE: return aidnav_attitude(nav, &s->u.att);
    case SK_DEPTH: return aidnav_depth(nav, &s->u.depth);
    case SK_DVL: return aidnav_dvl(nav, &s->u.dvl);
    case SK_HEADING: return aidnav_heading(nav, &s->u.heading);
    default: return aidnav_fix(nav, &s->u.fix, res);
    }
}

static void snapshot(navd_t *d, navd_side_t *sd)
{
    memset(sd, 0, sizeof *sd);
    aidnav_solution(&d->nav, &sd->filt);
    aidnav_deadreckon(&d->nav, &sd->dr);
    if (aidnav_counters(&d->nav)->depth == 0) sd->dr.flags |= NAVD_SIDE_NO_DEPTH;
    sd->utime = sd->filt.utime;
    for (int i = 0; i < 3; i++) sd->rate[i] = d->rate_held[i];
}

static int side_write(navd_t *d, uint64_t k, const navd_side_t *sd)
{
    if (d->side_fd < 0 || d->store.failed) return 0;
    ssize_t n = pwrite(d->side_fd, sd, sizeof *sd, (off_t)(k * sizeof *sd));
    if (n != (ssize_t)sizeof *sd) {
        char why[1300];
        snprintf(why, sizeof why, "%s/%s: write error at record %" PRIu64 ": %s", d->dir,
                 NAVD_SIDE_NAME, k, n < 0 ? strerror(errno) : "short write");
        records_failed(d, why);
        return -1;
    }
    return 0;
}

/* Feed one sample to the lagged navigator, exactly as aidnav-smooth's
 * forward pass does (side snapshots included). */
static void feed_lagged(navd_t *d, const navd_sample_t *s)
{
    aidnav_fix_result_t res;
    memset(&res, 0, sizeof res);
    aidnav_status_t st = feed(&d->nav, s, &res);
    if (st == AIDNAV_E_STORAGE) {
        char why[800];
        snprintf(why, sizeof why, "%s", aidnav_file_error(&d->fs));
        records_failed(d, why);
        st = feed(&d->nav, s, &res);   /* the failed call changed nothing */
    }
    if (st == AIDNAV_E_NOT_INIT) return;
    if (st != AIDNAV_OK) {
        d->count.refused++;
        return;
    }
    if (s->kind == SK_ATTITUDE)
        for (int i = 0; i < 3; i++) d->rate_held[i] = s->u.att.rate[i];
    if (s->kind == SK_FIX && (res.accepted || res.used_for_init)) d->last_fix_used_utime = s->utime;
    /* one side record per epoch: the records less their inflation records
     * (docs/MODEL.md §5a), so d->steps counts epochs */
    uint64_t now = aidnav_epoch_count(&d->nav);
    if (now > d->steps) {
        if (d->have_pending) {
            side_write(d, d->steps - 1, &d->pending);
            d->count.epochs++;
            if (d->on_epoch) d->on_epoch(d->on_epoch_ctx, &d->pending);
        }
        snapshot(d, &d->pending);
        if (!d->have_pending) d->t_init = d->pending.utime;
        d->have_pending = 1;
        d->steps = now;
    } else if (d->have_pending && s->utime == d->pending.utime) {
        snapshot(d, &d->pending);       /* a sample sharing the epoch */
    }
}

void navd_push(navd_t *d, const navd_sample_t *s0)
{
    navd_sample_t s = *s0;
    s.seq = d->seq++;
    if (s.kind >= SK_N) return;
    d->count.messages[s.kind]++;
    if (s.kind == SK_FIX && (d->last_fix_utime == INT64_MIN || s.utime > d->last_fix_utime))
        d->last_fix_utime = s.utime;
    if (d->have_cutoff && s.utime <= d->cutoff) {
        d->count.late[s.kind]++;
        return;
    }
    if (d->ring_n == NAVD_RING_CAP) {
        /* full: the oldest goes to the filter now (the lag shrinks) */
        navd_sample_t *o = ring_at(d, 0);
        if (before(&s, o)) {            /* older than everything held: feed it directly */
            d->count.overflow++;
            if (!d->have_cutoff || s.utime > d->cutoff) d->cutoff = s.utime;
            d->have_cutoff = 1;
            feed_lagged(d, &s);
            return;
        }
        navd_sample_t old = *o;
        d->ring_head = (d->ring_head + 1) % NAVD_RING_CAP;
        d->ring_n--;
        d->count.overflow++;
        if (!d->have_cutoff || old.utime > d->cutoff) d->cutoff = old.utime;
        d->have_cutoff = 1;
        feed_lagged(d, &old);
    }
    /* insertion from the tail: samples come almost in order, fixes a few
     * hundred places late */
    uint32_t i = d->ring_n;
    while (i > 0 && before(&s, ring_at(d, i - 1))) {
        *ring_at(d, i) = *ring_at(d, i - 1);
        i--;
    }
    *ring_at(d, i) = s;
    d->ring_n++;
}

static void feed_upto(navd_t *d, int64_t c, int all)
{
    while (d->ring_n > 0) {
        navd_sample_t *s = ring_at(d, 0);
        if (!all && s->utime > c) break;
        navd_sample_t x = *s;
        d->ring_head = (d->ring_head + 1) % NAVD_RING_CAP;
        d->ring_n--;
        feed_lagged(d, &x);
        if (all && (!d->have_cutoff || x.utime > d->cutoff)) {
            d->cutoff = x.utime;
            d->have_cutoff = 1;
        }
    }
}

void navd_advance(navd_t *d, int64_t now)
{
    const int64_t c = uj_sub_sat(now, d->lag_us);
    if (d->have_cutoff && c <= d->cutoff) return;
    feed_upto(d, c, 0);
    d->cutoff = c;
    d->have_cutoff = 1;
}

void navd_drain(navd_t *d) { feed_upto(d, 0, 1); }

int navd_solution_at(navd_t *d, int64_t t, aidnav_solution_t *sol, aidnav_deadreckon_t *dr,
                     int64_t *newest)
{
    aidnav_t *sc = &d->scratch;
    aidnav_deadreckon_t held;
    int64_t last = INT64_MIN;
    memcpy(sc, &d->nav, sizeof *sc);
    d->store.discard = 1;
    if (inited(&d->nav) && aidnav_deadreckon(&d->nav, &held) == AIDNAV_OK) last = held.utime;
    for (uint32_t i = 0; i < d->ring_n; i++) {
        const navd_sample_t *s = ring_at(d, i);
        if (s->utime > t) break;
        aidnav_fix_result_t res;
        if (feed(sc, s, &res) == AIDNAV_OK && inited(sc)) last = s->utime;
    }
    if (!inited(sc) || aidnav_deadreckon(sc, &held) != AIDNAV_OK) {
        d->store.discard = 0;
        return -1;
    }
    if (held.utime < t) {
        /* carry to t with the held values: a depth sample repeating the held
         * depth changes nothing but time (DR, gyro heading, max_step steps) */
        aidnav_depth_in_t z;
        z.utime = t;
        z.depth = held.depth;
        aidnav_depth(sc, &z);
    }
    aidnav_status_t st = aidnav_solution_now(sc, sol);
    if (st == AIDNAV_OK) st = aidnav_deadreckon(sc, dr);
    d->store.discard = 0;
    if (newest) *newest = last;
    d->count.published++;
    return st == AIDNAV_OK ? 0 : -1;
}

uint64_t navd_records(const navd_t *d) { return aidnav_record_count(&d->nav); }

/* ---- files ------------------------------------------------------------- */

static void path_of(const navd_t *d, const char *name, char *out, size_t n)
{
    snprintf(out, n, "%s/%s", d->dir, name);
}

static uint64_t fnv(uint64_t h, const void *p, size_t n)
{
    const uint8_t *b = p;
    for (size_t i = 0; i < n; i++) {
        h ^= b[i];
        h *= 1099511628211ull;
    }
    return h;
}

/* Layout fingerprint of this build's checkpointed structs. */
static uint64_t layout_hash(void)
{
    const uint64_t v[] = {sizeof(aidnav_t), offsetof(aidnav_t, kf), offsetof(aidnav_t, count),
                          offsetof(aidnav_t, ws), sizeof(navd_sample_t), sizeof(navd_side_t),
                          sizeof(navd_counts_t), AIDNAV_RECORD_VERSION, NAVD_RING_CAP,
                          CKPT_VERSION};
    return fnv(14695981039346656037ull, v, sizeof v);
}

/* Scalars of the daemon that a restart needs besides the navigator and ring. */
typedef struct {
    int32_t have_cutoff, have_pending;
    int64_t cutoff, t_init;
    uint64_t steps, seq;
    double rate_held[3];
    int64_t last_fix_utime, last_fix_used_utime;
    navd_counts_t count;
    navd_side_t pending;
    uint32_t ring_n;
} ckpt_state_t;

typedef struct {
    char magic[8];
    uint32_t version;
    uint32_t pad;
    uint64_t layout, config_hash, body_len, body_hash;
} ckpt_head_t;

static int fsync_path(const char *path)
{
    int fd = open(path, O_RDONLY);
    if (fd < 0) return -1;
    int r = fsync(fd);
    close(fd);
    return r;
}

static void fill_meta(navd_t *d, uint32_t state, uint64_t records)
{
    navd_meta_t m;
    memset(&m, 0, sizeof m);
    memcpy(m.magic, NAVD_META_MAGIC, 8);
    m.version = NAVD_META_VERSION;
    m.state = state;
    m.t_init = d->t_init;
    if (inited(&d->nav)) aidnav_to_latlon(&d->nav, 0.0, 0.0, &m.origin_lat, &m.origin_lon);
    m.records = records;
    m.side_size = (uint32_t)sizeof(navd_side_t);
    m.record_version = AIDNAV_RECORD_VERSION;
    m.t_last = d->have_pending ? d->pending.utime : INT64_MIN;
    m.config_hash = aidnav_config_hash(&d->cfg);
    aidnav_file_set_meta(&d->fs, &m, sizeof m);
}

static void store_header(const navd_t *d, aidnav_file_header_t *h)
{
    memset(h, 0, sizeof *h);
    h->record_size = AIDNAV_RECORD_SIZE;
    h->n = NAV7_N;
    h->user_bytes = AIDNAV_USER_BYTES;
    h->config_hash = aidnav_config_hash(&d->cfg);
}

/* Close the store (header with count and meta written) and, unless
 * `final`, open it again for the records that follow. */
static int store_cycle(navd_t *d, uint32_t state, int final)
{
    char p[1000];
    aidnav_file_header_t h;
    if (!d->store.fs) return 0;
    fill_meta(d, state, d->fs.count);
    if (aidnav_file_close(&d->fs) != 0) {
        records_failed(d, aidnav_file_error(&d->fs));
        d->store.fs = NULL;
        return -1;
    }
    path_of(d, NAVD_STORE_NAME, p, sizeof p);
    fsync_path(p);
    if (final) {
        d->store.fs = NULL;
        return 0;
    }
    store_header(d, &h);
    if (aidnav_file_open(&d->fs, p, &h) != 0) {
        records_failed(d, aidnav_file_error(&d->fs));
        d->store.fs = NULL;
        return -1;
    }
    return 0;
}

/* The pending epoch into the files as record K-1 (rewritten later). */
static void write_pending(navd_t *d)
{
    if (!d->have_pending || !inited(&d->nav)) return;
    side_write(d, d->steps - 1, &d->pending);
    if (d->store.fs && !d->store.failed) {
        memcpy(&d->scratch, &d->nav, sizeof d->scratch);
        if (aidnav_finish(&d->scratch) != AIDNAV_OK)
            records_failed(d, aidnav_file_error(&d->fs));
    }
}

/* The navigator's snapshot (aidnav_snapshot_size() bytes: a header and the
 * aidnav_t), written and read through this buffer. */
static uint8_t SNAPBUF[sizeof(aidnav_t) + 256];

int navd_checkpoint(navd_t *d)
{
    char p[1000], tmp[1100];
    if (!d->dir[0] || d->resume_pending) return 0;   /* nothing new to keep yet */
    write_pending(d);
    if (d->side_fd >= 0 && !d->store.failed && fdatasync(d->side_fd) != 0)
        records_failed(d, "side file: fdatasync failed");
    store_cycle(d, NAVD_META_RUNNING, 0);

    ckpt_state_t cs;
    memset(&cs, 0, sizeof cs);
    cs.have_cutoff = d->have_cutoff;
    cs.have_pending = d->have_pending;
    cs.cutoff = d->cutoff;
    cs.t_init = d->t_init;
    cs.steps = d->steps;
    cs.seq = d->seq;
    memcpy(cs.rate_held, d->rate_held, sizeof cs.rate_held);
    cs.last_fix_utime = d->last_fix_utime;
    cs.last_fix_used_utime = d->last_fix_used_utime;
    cs.count = d->count;
    cs.pending = d->pending;
    cs.ring_n = d->ring_n;

    ckpt_head_t h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, CKPT_MAGIC, 8);
    h.version = CKPT_VERSION;
    h.layout = layout_hash();
    h.config_hash = aidnav_config_hash(&d->cfg);
    /* the navigator through the core's own checkpoint (aidnav_snapshot) */
    const size_t snap_n = aidnav_snapshot_size();
    if (snap_n > sizeof SNAPBUF || aidnav_snapshot(&d->nav, SNAPBUF, sizeof SNAPBUF) != AIDNAV_OK) {
        fprintf(stderr, "aidnav-navd: cannot snapshot the navigator (%zu bytes)\n", snap_n);
        return -1;
    }
    h.body_len = snap_n + sizeof cs + (uint64_t)d->ring_n * sizeof(navd_sample_t);
    uint64_t hh = fnv(14695981039346656037ull, SNAPBUF, snap_n);
    hh = fnv(hh, &cs, sizeof cs);
    for (uint32_t i = 0; i < d->ring_n; i++) hh = fnv(hh, ring_at(d, i), sizeof(navd_sample_t));
    h.body_hash = hh;

    path_of(d, NAVD_CKPT_NAME, p, sizeof p);
    snprintf(tmp, sizeof tmp, "%s.tmp", p);
    FILE *f = fopen(tmp, "wb");
    int ok = f != NULL;
    if (ok) {
        ok = fwrite(&h, sizeof h, 1, f) == 1 && fwrite(SNAPBUF, snap_n, 1, f) == 1 &&
             fwrite(&cs, sizeof cs, 1, f) == 1;
        for (uint32_t i = 0; ok && i < d->ring_n; i++)
            ok = fwrite(ring_at(d, i), sizeof(navd_sample_t), 1, f) == 1;
        ok = (fflush(f) == 0) && ok;
        ok = (fsync(fileno(f)) == 0) && ok;
        ok = (fclose(f) == 0) && ok;
    }
    if (!ok || rename(tmp, p) != 0) {
        fprintf(stderr, "aidnav-navd: %s: cannot write the checkpoint: %s\n", tmp,
                strerror(errno));
        unlink(tmp);
        return -1;
    }
    return 0;
}

/* Read and check the checkpoint; 1 restored, 0 none, -1 unusable (d->err). */
static int ckpt_load(navd_t *d)
{
    char p[1000];
    path_of(d, NAVD_CKPT_NAME, p, sizeof p);
    FILE *f = fopen(p, "rb");
    if (!f) {
        if (errno == ENOENT) return 0;
        snprintf(d->err, sizeof d->err, "%s: cannot open: %s", p, strerror(errno));
        return -1;
    }
    ckpt_head_t h;
    ckpt_state_t cs;
    const size_t snap_n = aidnav_snapshot_size();
    int r = -1;
    if (snap_n > sizeof SNAPBUF)
        snprintf(d->err, sizeof d->err, "%s: navigator snapshot larger than its buffer", p);
    else if (fread(&h, sizeof h, 1, f) != 1 || memcmp(h.magic, CKPT_MAGIC, 8) != 0)
        snprintf(d->err, sizeof d->err, "%s: byte 0: not an aidnav-navd checkpoint", p);
    else if (h.version != CKPT_VERSION || h.layout != layout_hash())
        snprintf(d->err, sizeof d->err, "%s: byte 8: checkpoint of another aidnav-navd build "
                 "(version %u, layout %016" PRIx64 "; this build %u, %016" PRIx64 ")", p,
                 h.version, h.layout, CKPT_VERSION, layout_hash());
    else if (h.config_hash != aidnav_config_hash(&d->cfg))
        snprintf(d->err, sizeof d->err, "%s: byte 24: checkpoint written with another "
                 "navigator configuration (hash %016" PRIx64 ", now %016" PRIx64 ")", p,
                 h.config_hash, aidnav_config_hash(&d->cfg));
    else if (fread(SNAPBUF, snap_n, 1, f) != 1 || fread(&cs, sizeof cs, 1, f) != 1 ||
             cs.ring_n > NAVD_RING_CAP ||
             h.body_len != snap_n + sizeof cs + (uint64_t)cs.ring_n * sizeof(navd_sample_t))
        snprintf(d->err, sizeof d->err, "%s: byte %zu: truncated or corrupt checkpoint", p,
                 sizeof h);
    else {
        uint32_t i;
        d->ring_head = 0;
        for (i = 0; i < cs.ring_n; i++)
            if (fread(&d->ring[i], sizeof d->ring[i], 1, f) != 1) break;
        uint64_t hh = fnv(14695981039346656037ull, SNAPBUF, snap_n);
        hh = fnv(hh, &cs, sizeof cs);
        for (uint32_t j = 0; j < i; j++) hh = fnv(hh, &d->ring[j], sizeof d->ring[j]);
        const lkf_storage_t store = wrapper(d);
        if (i != cs.ring_n || hh != h.body_hash)
            snprintf(d->err, sizeof d->err, "%s: byte %zu: checkpoint corrupt (hash mismatch "
                     "or truncated ring)", p, sizeof h + snap_n + sizeof cs);
        else if (aidnav_restore(&d->nav, SNAPBUF, snap_n, &d->cfg, &store) != AIDNAV_OK)
            snprintf(d->err, sizeof d->err, "%s: byte %zu: the core refuses the navigator "
                     "snapshot (another build or configuration)", p, sizeof h);
        else
            r = 1;
    }
    fclose(f);
    if (r != 1) {
        memset(&d->nav, 0, sizeof d->nav);
        return -1;
    }
    d->ring_n = cs.ring_n;
    d->have_cutoff = cs.have_cutoff;
    d->have_pending = cs.have_pending;
    d->cutoff = cs.cutoff;
    d->t_init = cs.t_init;
    d->steps = cs.steps;
    d->seq = cs.seq;
    memcpy(d->rate_held, cs.rate_held, sizeof cs.rate_held);
    d->last_fix_utime = cs.last_fix_utime;
    d->last_fix_used_utime = cs.last_fix_used_utime;
    d->count = cs.count;
    d->pending = cs.pending;
    return 1;
}

/* Cut DIR/nav.store back to `records` (documented header layout: u64 count at
 * byte 48, little-endian) and DIR/nav.side to `epochs` side records (one per
 * epoch: fewer than records when there are inflation records). */
static int cut_records(navd_t *d, uint64_t records, uint64_t epochs)
{
    char p[1000];
    uint8_t b[8];
    path_of(d, NAVD_STORE_NAME, p, sizeof p);
    int fd = open(p, O_RDWR);
    if (fd < 0) {
        snprintf(d->err, sizeof d->err, "%s: cannot open to resume: %s", p, strerror(errno));
        return -1;
    }
    for (int i = 0; i < 8; i++) b[i] = (uint8_t)(records >> (8 * i));
    int ok = ftruncate(fd, (off_t)(AIDNAV_FILE_HEADER_SIZE + records * AIDNAV_RECORD_SIZE)) == 0 &&
             pwrite(fd, b, 8, 48) == 8;
    close(fd);
    if (!ok) {
        snprintf(d->err, sizeof d->err, "%s: cannot cut back to %" PRIu64 " records: %s", p,
                 records, strerror(errno));
        return -1;
    }
    path_of(d, NAVD_SIDE_NAME, p, sizeof p);
    fd = open(p, O_RDWR | O_CREAT, 0644);
    if (fd < 0 || ftruncate(fd, (off_t)(epochs * sizeof(navd_side_t))) != 0) {
        snprintf(d->err, sizeof d->err, "%s: cannot cut back to %" PRIu64 " side records: %s", p,
                 epochs, strerror(errno));
        if (fd >= 0) close(fd);
        return -1;
    }
    d->side_fd = fd;
    return 0;
}

static void move_aside(navd_t *d, const char *name)
{
    char p[1000], q[1100];
    path_of(d, name, p, sizeof p);
    snprintf(q, sizeof q, "%s.prev", p);
    if (rename(p, q) == 0) fprintf(stderr, "aidnav-navd: kept the previous %s as %s\n", p, q);
}

int navd_open(navd_t *d, const aidnav_config_t *cfg, double lag_s, const char *dir, int fresh)
{
    memset(d, 0, sizeof *d);
    d->cfg = *cfg;
    d->lag_us = (int64_t)(lag_s * 1e6 + 0.5);
    d->side_fd = -1;
    d->lock_fd = -1;
    d->last_fix_utime = d->last_fix_used_utime = INT64_MIN;
    d->t_init = INT64_MIN;
    lkf_storage_t st = wrapper(d);
    if (aidnav_init(&d->nav, cfg, &st) != AIDNAV_OK) {
        snprintf(d->err, sizeof d->err, "navigator configuration refused");
        return -1;
    }
    if (!dir) return 0;
    snprintf(d->dir, sizeof d->dir, "%s", dir);
    if (mkdir(dir, 0755) != 0 && errno != EEXIST) {
        snprintf(d->err, sizeof d->err, "%s: cannot create the records directory: %s", dir,
                 strerror(errno));
        return -1;
    }
    /* One daemon per records directory: an exclusive lock on the directory
     * itself, held until the process ends (released by the kernel even
     * after a crash), taken before any file in it is read or moved. */
    d->lock_fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (d->lock_fd < 0) {
        snprintf(d->err, sizeof d->err, "%s: cannot open the records directory: %s", dir,
                 strerror(errno));
        return -1;
    }
    if (flock(d->lock_fd, LOCK_EX | LOCK_NB) != 0) {
        snprintf(d->err, sizeof d->err, "%s: records directory in use by another aidnav-navd "
                 "(locked: %s)", dir, errno == EWOULDBLOCK ? "held" : strerror(errno));
        close(d->lock_fd);
        d->lock_fd = -1;
        return -1;
    }
    char p[1000];
    aidnav_file_header_t h;
    store_header(d, &h);
    int r = fresh ? 0 : ckpt_load(d);
    if (r < 0) {
        char e[1200];
        snprintf(e, sizeof e, "%.1100s (start a new mission with --fresh, or use another "
                 "--records directory)", d->err);
        snprintf(d->err, sizeof d->err, "%s", e);
        return -1;
    }
    if (r == 1) {
        d->resume_pending = 1;          /* the first messages decide (navd.h) */
        return 0;
    }
    if (fresh) move_aside(d, NAVD_CKPT_NAME);
    move_aside(d, NAVD_STORE_NAME);
    move_aside(d, NAVD_SIDE_NAME);
    path_of(d, NAVD_STORE_NAME, p, sizeof p);
    if (aidnav_file_create(&d->fs, p, &h) != 0) {
        snprintf(d->err, sizeof d->err, "%s", aidnav_file_error(&d->fs));
        return -1;
    }
    d->store.fs = &d->fs;
    path_of(d, NAVD_SIDE_NAME, p, sizeof p);
    d->side_fd = open(p, O_RDWR | O_CREAT | O_TRUNC, 0644);
    if (d->side_fd < 0) {
        snprintf(d->err, sizeof d->err, "%s: cannot create: %s", p, strerror(errno));
        return -1;
    }
    /* the first checkpoint: the directory is resumable from the start */
    return navd_checkpoint(d) == 0 ? 0 : (snprintf(d->err, sizeof d->err,
                                                   "%s: cannot write the checkpoint", d->dir), -1);
}

int64_t navd_ckpt_clock(const navd_t *d)
{
    return d->have_cutoff ? uj_add_sat(d->cutoff, d->lag_us) : INT64_MIN;
}

int navd_resume(navd_t *d)
{
    char p[1000];
    aidnav_file_header_t h;
    if (!d->resume_pending) return 0;
    store_header(d, &h);
    if (cut_records(d, aidnav_record_count(&d->nav), aidnav_epoch_count(&d->nav)) != 0) return -1;
    path_of(d, NAVD_STORE_NAME, p, sizeof p);
    if (aidnav_file_open(&d->fs, p, &h) != 0) {
        snprintf(d->err, sizeof d->err, "%s", aidnav_file_error(&d->fs));
        return -1;
    }
    d->store.fs = &d->fs;
    d->resumed = 1;
    d->resume_pending = 0;
    return 0;
}

int navd_new_mission(navd_t *d, char *where, size_t where_len)
{
    static const char *const names[] = {NAVD_STORE_NAME, NAVD_SIDE_NAME, NAVD_CKPT_NAME};
    char sub[1000], p[1000], q[1300];
    char stamp[40] = "unknown";
    if (d->t_init > UJ_T_MIN && d->t_init < UJ_T_MAX) {
        time_t sec = (time_t)(d->t_init / 1000000);
        struct tm tm;
        if (gmtime_r(&sec, &tm)) strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &tm);
    }
    int made = 0;
    for (int i = 1; i < 1000 && !made; i++) {
        if (i == 1) snprintf(sub, sizeof sub, "%s/mission-%s", d->dir, stamp);
        else snprintf(sub, sizeof sub, "%s/mission-%s-%d", d->dir, stamp, i);
        if (mkdir(sub, 0755) == 0) made = 1;
        else if (errno != EEXIST) break;
    }
    if (!made) {
        snprintf(d->err, sizeof d->err, "%s: cannot create a subdirectory for the previous "
                 "mission's records: %s", sub, strerror(errno));
        return -1;
    }
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        path_of(d, names[i], p, sizeof p);
        snprintf(q, sizeof q, "%s/%s", sub, names[i]);
        if (rename(p, q) != 0 && errno != ENOENT) {
            snprintf(d->err, sizeof d->err, "%.500s: cannot move into %.500s: %s", p, sub,
                     strerror(errno));
            return -1;
        }
    }
    snprintf(where, where_len, "%s", sub);
    const aidnav_config_t cfg = d->cfg;
    const double lag_s = (double)d->lag_us * 1e-6;
    char dir[sizeof d->dir];
    snprintf(dir, sizeof dir, "%s", d->dir);
    navd_epoch_fn fn = d->on_epoch;
    void *ctx = d->on_epoch_ctx;
    /* navd_open takes the directory's lock anew: a second descriptor could
     * not lock it while this one holds it */
    if (d->lock_fd >= 0) close(d->lock_fd);
    d->lock_fd = -1;
    const int rc = navd_open(d, &cfg, lag_s, dir, 1);
    d->on_epoch = fn;
    d->on_epoch_ctx = ctx;
    return rc;
}

int navd_close(navd_t *d)
{
    int rc = 0;
    if (d->resume_pending) {           /* nothing received: the files stay as they were */
        if (d->lock_fd >= 0) close(d->lock_fd);
        d->lock_fd = -1;
        return 0;
    }
    if (d->dir[0]) {
        /* 1. the resume point: undrained, so fixes still in flight at the
         *    restart can be inserted in order */
        if (navd_checkpoint(d) != 0) rc = -1;
    }
    /* 2. the forward pass up to the last sample received */
    navd_drain(d);
    if (d->have_pending) {             /* the last epoch is complete now */
        d->count.epochs++;
        if (d->on_epoch) d->on_epoch(d->on_epoch_ctx, &d->pending);
    }
    if (d->dir[0]) {
        write_pending(d);
        if (d->side_fd >= 0) {
            if (fdatasync(d->side_fd) != 0 && !d->store.failed) rc = -1;
            close(d->side_fd);
            d->side_fd = -1;
        }
        if (store_cycle(d, NAVD_META_STOPPED, 1) != 0) rc = -1;
        if (d->store.failed) rc = -1;
    }
    if (d->lock_fd >= 0) {
        close(d->lock_fd);             /* the records directory is free again */
        d->lock_fd = -1;
    }
    return rc;
}
