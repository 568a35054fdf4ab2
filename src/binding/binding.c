/*
 * binding.c — the C side of the Python binding (contract in binding.h).
 */
#include "binding.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stdint.h>
#if defined(__linux__)
#include <sys/mman.h>
#endif

#define LOG_2PI 1.8378770664093454836   /* log(2 pi) */

const char *bnd_status_str(int st)
{
    switch (st) {
    case BND_E_NOMEM: return "out of memory";
    case BND_E_FILE: return "cannot create the storage file";
    case BND_E_UNSORTED: return "sample array not in time order";
    case BND_E_STATE: return "call out of order";
    default: return aidnav_status_str((aidnav_status_t)st);
    }
}

/* Large arrays (the epochs, the memory store: 160 and 300 bytes an epoch)
 * in transparent huge pages where the kernel offers them on request
 * (THP "madvise" mode): one fault per 2 MiB instead of per 4 KiB page,
 * which numpy asks for its own arrays too (issue 15: the page faults of the
 * epoch array were about a tenth of a 1e6-epoch run).  Advice only: a
 * refusal changes nothing. */
static void advise_huge(void *p, size_t bytes)
{
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    const uintptr_t h = (uintptr_t)2 << 20;
    uintptr_t a = ((uintptr_t)p + h - 1) & ~(h - 1), e = ((uintptr_t)p + bytes) & ~(h - 1);
    if (e > a) (void)madvise((void *)a, e - a, MADV_HUGEPAGE);
#else
    (void)p;
    (void)bytes;
#endif
}

/* ---- storage ------------------------------------------------------------ */

/* Write-only sink for a forward pass nothing will smooth: accepts records in
 * order (lkf.h storage rule 3), keeps none, refuses every read. */
static int sink_write(void *ctx, uint64_t k, const uint8_t *rec, size_t size)
{
    bnd_t *b = ctx;
    (void)rec;
    (void)size;
    if (k > b->sink_count) return -1;
    if (k == b->sink_count) b->sink_count++;
    return 0;
}

static int sink_read(void *ctx, uint64_t k, uint8_t *rec, size_t size)
{
    (void)ctx;
    (void)k;
    (void)rec;
    (void)size;
    return -1;
}

#define MEM_FIRST_RECORDS 4096u

/* The storage of a new segment (the previous segment's records are done). */
static int store_open(bnd_t *b, lkf_storage_t *st)
{
    switch (b->store_kind) {
    case BND_STORE_MEMORY:
        if (!b->mem.buf) {
            void *p = malloc((size_t)MEM_FIRST_RECORDS * AIDNAV_RECORD_SIZE);
            if (!p) return BND_E_NOMEM;
            aidnav_mem_init(&b->mem, p, (size_t)MEM_FIRST_RECORDS * AIDNAV_RECORD_SIZE);
        } else {
            aidnav_mem_init(&b->mem, b->mem.buf, b->mem.capacity);
        }
        *st = aidnav_mem_storage(&b->mem);
        return 0;
    case BND_STORE_FILE: {
        aidnav_file_header_t h;
        if (!b->file && !(b->file = calloc(1, sizeof *b->file))) return BND_E_NOMEM;
        memset(&h, 0, sizeof h);
        h.record_size = AIDNAV_RECORD_SIZE;
        h.n = NAV7_N;
        h.user_bytes = AIDNAV_USER_BYTES;
        h.config_hash = aidnav_config_hash(&b->cfg);
        if (aidnav_file_create(b->file, b->path, &h) != 0) return BND_E_FILE;
        *st = aidnav_file_storage(b->file);
        return 0;
    }
    default:
        b->sink_count = 0;
        st->ctx = b;
        st->write = sink_write;
        st->read = sink_read;
        st->map = NULL;
        return 0;
    }
}

static void store_close(bnd_t *b)
{
    if (b->store_kind == BND_STORE_FILE && b->file && b->file->f) aidnav_file_close(b->file);
}

/* Room in the memory store for every record the next call can write: the
 * pending step, its superseded records and one more (grown here, between
 * calls: the core holds no pointer into the store across calls). */
static int store_room(bnd_t *b)
{
    size_t need, cap;
    void *p;
    if (b->store_kind != BND_STORE_MEMORY) return 0;
    need = ((size_t)b->nav.count.steps + AIDNAV_PRE_MAX + 2) * AIDNAV_RECORD_SIZE;
    if (need <= b->mem.capacity) return 0;
    cap = 2 * b->mem.capacity;
    if (cap < need) cap = need;
    if (!(p = realloc(b->mem.buf, cap))) return BND_E_NOMEM;
    advise_huge(p, cap);
    b->mem.buf = p;
    b->mem.capacity = cap;
    return 0;
}

static int grow(void **arr, size_t *cap, size_t want, size_t size)
{
    size_t c;
    void *p;
    if (want <= *cap) return 0;
    c = *cap ? 2 * *cap : 1024;
    while (c < want) c *= 2;
    if (!(p = realloc(*arr, c * size))) return BND_E_NOMEM;
    advise_huge(p, c * size);
    *arr = p;
    *cap = c;
    return 0;
}

/* Room for `want` elements reserved at once, before they are written: a
 * fresh allocation, advised into huge pages before its first touch (grow's
 * doublings copy what they move into pages faulted one by one).  Best
 * effort: on failure the array grows as it fills. */
static void reserve(void **arr, size_t *cap, size_t want, size_t size)
{
    void *p;
    if (want <= *cap || want > SIZE_MAX / size) return;
    if (!(p = realloc(*arr, want * size))) return;
    advise_huge(p, want * size);
    *arr = p;
    *cap = want;
}

/* ---- session ------------------------------------------------------------ */

int bnd_init(bnd_t *b, const aidnav_config_t *cfg, int store_kind, const char *path,
             int keep_epochs)
{
    lkf_storage_t st;
    int r;
    memset(b, 0, sizeof *b);
    if (!cfg || aidnav_config_check(cfg) != AIDNAV_OK) return AIDNAV_E_ARG;
    if (store_kind < BND_STORE_MEMORY || store_kind > BND_STORE_SINK) return AIDNAV_E_ARG;
    if (store_kind == BND_STORE_FILE) {
        if (!path || strlen(path) >= sizeof b->path) return AIDNAV_E_ARG;
        snprintf(b->path, sizeof b->path, "%s", path);
    }
    b->cfg = *cfg;
    b->store_kind = store_kind;
    b->keep_epochs = keep_epochs;
    if ((r = store_open(b, &st)) != 0) {
        bnd_free(b);
        return r;
    }
    if ((r = aidnav_init(&b->nav, cfg, &st)) != AIDNAV_OK) {
        bnd_free(b);
        return r;
    }
    return 0;
}

void bnd_free(bnd_t *b)
{
    store_close(b);
    free(b->file);
    free(b->mem.buf);
    free(b->ep);
    free(b->sm);
    b->file = NULL;
    b->mem.buf = NULL;
    b->mem.capacity = 0;
    b->ep = b->sm = NULL;
    b->nep = b->nsm = b->cap_ep = b->cap_sm = 0;
}

void bnd_release(void *p) { free(p); }

static void fill_epoch(const bnd_t *b, bnd_epoch_t *e)
{
    aidnav_solution_t s;
    if (b->smooth_in_place && b->keep_epochs) {
        /* the smoothed epochs overwrite these (on_smoothed): only what they
         * keep of the filtered epoch is taken (the step's time, the held
         * values, the segment), not the solution and its latitude and
         * longitude (issue 15: aidnav_solution was 5 % of the run) */
        memset(e, 0, sizeof *e);
        e->utime = b->nav.t_step;  /* aidnav_solution's utime */
        e->depth = b->nav.depth;
        e->roll = b->nav.roll;
        e->pitch = b->nav.pitch;
        e->segment = b->segment;
        e->depth_known = aidnav_counters(&b->nav)->depth > 0;
        return;
    }
    aidnav_solution(&b->nav, &s);
    memset(e, 0, sizeof *e);
    e->utime = s.utime;
    e->north = s.north;
    e->east = s.east;
    e->latitude = s.latitude;
    e->longitude = s.longitude;
    e->heading = s.heading;
    e->sigma_north = s.sigma_north;
    e->sigma_east = s.sigma_east;
    e->cov_north_east = s.cov_north_east;
    e->sigma_heading = s.sigma_heading;
    e->compass_error = s.compass_error;
    e->gyro_error = s.gyro_error;
    e->fix_error_north = s.fix_error_north;
    e->fix_error_east = s.fix_error_east;
    e->sigma_compass_error = s.sigma_compass_error;
    /* the held values aidnav_deadreckon reports (its o->depth = nav->depth,
     * o->roll = nav->roll, o->pitch = nav->pitch), read without the rest of
     * the dead-reckoning solution it computes (latitude/longitude, flags),
     * which no epoch field uses */
    e->depth = b->nav.depth;
    e->roll = b->nav.roll;
    e->pitch = b->nav.pitch;
    e->flags = s.flags;
    e->segment = b->segment;
    e->depth_known = aidnav_counters(&b->nav)->depth > 0;
}

static bnd_epoch_t *last_slot(bnd_t *b)
{
    return b->keep_epochs ? &b->ep[b->nep - 1] : &b->last;
}

/* Before a sample: room for its records and its epoch. */
static int before_sample(bnd_t *b)
{
    int r;
    if (b->finished) return BND_E_STATE;
    if ((r = store_room(b)) != 0) return r;
    if (b->keep_epochs &&
        (r = grow((void **)&b->ep, &b->cap_ep, b->nep + 1, sizeof(bnd_epoch_t))) != 0)
        return r;
    return 0;
}

/* After an accepted sample at t: the epoch snapshot, exactly as aidnav-smooth
 * takes its side records (src/smooth/aidnav_smooth.c, forward): a new epoch
 * when the navigator's epoch count grew, else a sample at the latest
 * epoch's own time (sharing its step) takes the snapshot again. */
static void after_sample(bnd_t *b, int64_t t)
{
    const uint64_t now = aidnav_epoch_count(&b->nav);
    if (now > b->seg_steps) {
        if (b->keep_epochs) b->nep++;
        fill_epoch(b, last_slot(b));
        b->seg_steps = now;
    } else if (b->seg_steps > 0 && t == last_slot(b)->utime) {
        fill_epoch(b, last_slot(b));
    }
}

int bnd_attitude(bnd_t *b, const aidnav_attitude_in_t *s)
{
    int r = before_sample(b);
    if (r) return r;
    if ((r = aidnav_attitude(&b->nav, s)) != AIDNAV_OK) return r;
    after_sample(b, s->utime);
    return 0;
}

int bnd_depth(bnd_t *b, const aidnav_depth_in_t *s)
{
    int r = before_sample(b);
    if (r) return r;
    if ((r = aidnav_depth(&b->nav, s)) != AIDNAV_OK) return r;
    after_sample(b, s->utime);
    return 0;
}

int bnd_dvl(bnd_t *b, const aidnav_dvl_in_t *s)
{
    int r = before_sample(b);
    if (r) return r;
    if ((r = aidnav_dvl(&b->nav, s)) != AIDNAV_OK) return r;
    after_sample(b, s->utime);
    return 0;
}

int bnd_heading(bnd_t *b, const aidnav_heading_in_t *s, aidnav_heading_result_t *res)
{
    aidnav_heading_result_t h;
    int r = before_sample(b);
    if (r) return r;
    if ((r = aidnav_heading_r(&b->nav, s, &h)) != AIDNAV_OK) return r;
    if (h.used) {
        b->ll.heading -= 0.5 * (LOG_2PI + log(h.innovation_var) +
                                h.innovation * h.innovation / h.innovation_var);
        b->ll.n_heading++;
    }
    if (res) *res = h;
    after_sample(b, s->utime);
    return 0;
}

int bnd_fix(bnd_t *b, const aidnav_fix_in_t *s, aidnav_fix_result_t *res)
{
    aidnav_fix_result_t f;
    int r = before_sample(b);
    if (r) return r;
    memset(&f, 0, sizeof f);
    if ((r = aidnav_fix(&b->nav, s, &f)) != AIDNAV_OK) return r;
    if (f.used_for_init) {
        b->ll.n_fix_init++;
    } else if (b->nav.initialised) {
        if (f.accepted && !f.recovery) {
            /* log N(nu; 0, S), 2 rows: S from the gate, nis = nu' S^-1 nu */
            const double det = f.innovation_cov[0] * f.innovation_cov[2] -
                               f.innovation_cov[1] * f.innovation_cov[1];
            b->ll.fix -= 0.5 * (2.0 * LOG_2PI + log(det) + f.nis);
            b->ll.n_fix++;
        } else {
            b->ll.n_fix_gated++;
            if (f.recovery) b->ll.n_recoveries++;
        }
    }
    if (res) *res = f;
    after_sample(b, s->utime);
    return 0;
}

int bnd_finish(bnd_t *b)
{
    int r;
    if (b->finished) return BND_E_STATE;
    if (!b->nav.initialised) return AIDNAV_E_NOT_INIT;
    if ((r = store_room(b)) != 0) return r;
    if ((r = aidnav_finish(&b->nav)) != AIDNAV_OK) return r;
    b->finished = 1;
    return 0;
}

static int on_smoothed(void *ctx, const aidnav_solution_t *s)
{
    bnd_t *b = ctx;
    const bnd_epoch_t *side;
    bnd_epoch_t *e;
    if (b->sm_k >= b->seg_steps) return 1;
    side = &b->ep[b->seg_first + b->sm_k];
    if (side->utime != s->utime) return 1;   /* cannot happen: one per epoch */
    e = b->smooth_in_place ? &b->ep[b->seg_first + b->sm_k] : &b->sm[b->nsm];
    if (e != side) *e = *side;
    e->north = s->north;
    e->east = s->east;
    e->latitude = s->latitude;
    e->longitude = s->longitude;
    e->heading = s->heading;
    e->sigma_north = s->sigma_north;
    e->sigma_east = s->sigma_east;
    e->cov_north_east = s->cov_north_east;
    e->sigma_heading = s->sigma_heading;
    e->compass_error = s->compass_error;
    e->gyro_error = s->gyro_error;
    e->fix_error_north = s->fix_error_north;
    e->fix_error_east = s->fix_error_east;
    e->sigma_compass_error = s->sigma_compass_error;
    e->flags = s->flags;
    b->nsm++;
    b->sm_k++;
    return 0;
}

int bnd_smooth(bnd_t *b)
{
    int r;
    if (!b->finished || b->smoothed || !b->keep_epochs || b->store_kind == BND_STORE_SINK)
        return BND_E_STATE;
    if (!b->smooth_in_place &&
        (r = grow((void **)&b->sm, &b->cap_sm, b->nsm + (size_t)b->seg_steps,
                  sizeof(bnd_epoch_t))) != 0)
        return r;
    b->sm_k = 0;
    b->smoothed = 1;
    r = aidnav_smooth(&b->nav, on_smoothed, b);
    if (r != AIDNAV_OK) return r;
    if (b->sm_k != b->seg_steps) return AIDNAV_E_CALLBACK;
    return 0;
}

static void add_counters(aidnav_counters_t *t, const aidnav_counters_t *c)
{
    t->attitude += c->attitude;
    t->heading += c->heading;
    t->dvl += c->dvl;
    t->depth += c->depth;
    t->fix += c->fix;
    t->fixes_used += c->fixes_used;
    t->fixes_rejected += c->fixes_rejected;
    t->gate_recoveries += c->gate_recoveries;
    t->headings_used += c->headings_used;
    t->steps += c->steps;
    t->inflations += c->inflations;
    t->gaps += c->gaps;
    t->gap_time += c->gap_time;
    if (c->gap_longest > t->gap_longest) t->gap_longest = c->gap_longest;
    t->nolock_time += c->nolock_time;
    t->consecutive_rejections = c->consecutive_rejections;
}

void bnd_counters(const bnd_t *b, aidnav_counters_t *out)
{
    *out = b->total;
    add_counters(out, &b->nav.count);
}

int bnd_next_segment(bnd_t *b, int smooth)
{
    lkf_storage_t st;
    int r;
    if (b->nav.initialised) {
        if (!b->finished && (r = bnd_finish(b)) != 0) return r;
        if (smooth && !b->smoothed && (r = bnd_smooth(b)) != 0) return r;
    }
    add_counters(&b->total, &b->nav.count);
    store_close(b);
    b->seg_first = b->nep;
    b->seg_steps = 0;
    b->sm_k = 0;
    b->segment++;
    b->finished = b->smoothed = 0;
    if ((r = store_open(b, &st)) != 0) return r;
    return aidnav_init(&b->nav, &b->cfg, &st);
}

const bnd_epoch_t *bnd_epochs(const bnd_t *b, int smoothed, size_t *n)
{
    *n = smoothed ? b->nsm : b->nep;
    return smoothed ? b->sm : b->ep;
}

int bnd_last_epoch(const bnd_t *b, bnd_epoch_t *out)
{
    if (b->seg_steps == 0) return AIDNAV_E_NOT_INIT;
    *out = b->keep_epochs ? b->ep[b->nep - 1] : b->last;
    return 0;
}

bnd_epoch_t *bnd_take_filtered(bnd_t *b, size_t *n)
{
    bnd_epoch_t *p = b->ep;
    *n = b->nep;
    b->ep = NULL;
    b->nep = b->cap_ep = 0;
    b->seg_first = 0;
    return p;
}

bnd_epoch_t *bnd_take_smoothed(bnd_t *b, size_t *n)
{
    bnd_epoch_t *p;
    if (b->smooth_in_place) {
        *n = b->nsm;
        b->nsm = 0;
        p = b->ep;
        b->ep = NULL;
        b->nep = b->cap_ep = 0;
        b->seg_first = 0;
        return p;
    }
    p = b->sm;
    *n = b->nsm;
    b->sm = NULL;
    b->nsm = b->cap_sm = 0;
    return p;
}

/* ---- batch -------------------------------------------------------------- */

static int64_t utime_of(const bnd_inputs_t *in, int kind, size_t i)
{
    switch (kind) {
    case BND_ATTITUDE: return in->attitude[i].utime;
    case BND_DEPTH: return in->depth[i].utime;
    case BND_DVL: return in->dvl[i].utime;
    case BND_HEADING: return in->heading[i].utime;
    default: return in->fix[i].utime;
    }
}

static int feed(bnd_t *b, const bnd_inputs_t *in, int kind, size_t i)
{
    switch (kind) {
    case BND_ATTITUDE: return bnd_attitude(b, &in->attitude[i]);
    case BND_DEPTH: return bnd_depth(b, &in->depth[i]);
    case BND_DVL: return bnd_dvl(b, &in->dvl[i]);
    case BND_HEADING: return bnd_heading(b, &in->heading[i], NULL);
    default: return bnd_fix(b, &in->fix[i], NULL);
    }
}

int bnd_run(bnd_t *b, const bnd_inputs_t *in, int smooth, int skip_errors, bnd_run_t *out)
{
    size_t n[BND_NKIND], pos[BND_NKIND];
    int64_t tnext[BND_NKIND];      /* utime of each kind's next sample */
    int act[BND_NKIND], na;
    int k, r;
    memset(out, 0, sizeof *out);
    n[BND_ATTITUDE] = in->attitude ? in->n_attitude : 0;
    n[BND_DEPTH] = in->depth ? in->n_depth : 0;
    n[BND_DVL] = in->dvl ? in->n_dvl : 0;
    n[BND_HEADING] = in->heading ? in->n_heading : 0;
    n[BND_FIX] = in->fix ? in->n_fix : 0;
    if (smooth && (!b->keep_epochs || b->store_kind == BND_STORE_SINK)) return BND_E_STATE;
    for (k = 0; k < BND_NKIND; k++) {
        size_t i;
        pos[k] = 0;
        for (i = 1; i < n[k]; i++)
            if (utime_of(in, k, i) < utime_of(in, k, i - 1)) {
                out->status = BND_E_UNSORTED;
                out->kind = k;
                out->index = i;
                return BND_E_UNSORTED;
            }
    }
    /* every epoch starts with a sample: at most one epoch per sample (the
     * address space reserved; only the pages the epochs fill are touched) */
    if (b->keep_epochs)
        reserve((void **)&b->ep, &b->cap_ep,
                b->nep + n[0] + n[1] + n[2] + n[3] + n[4] + 1, sizeof(bnd_epoch_t));
    for (k = 0; k < BND_NKIND; k++) tnext[k] = n[k] ? utime_of(in, k, 0) : INT64_MAX;
    /* the kinds with samples left, in kind order (a kind leaves when done) */
    for (k = 0, na = 0; k < BND_NKIND; k++)
        if (n[k]) act[na++] = k;
    for (;;) {
        int best = -1, j, ja = 0;
        int64_t tb = INT64_MAX;
        /* (utime, kind, index): the first kind with the smallest utime */
        for (j = 0; j < na; j++)
            if (best < 0 || tnext[act[j]] < tb) {
                best = act[j];
                ja = j;
                tb = tnext[best];
            }
        if (best < 0) break;
        r = feed(b, in, best, pos[best]);
        if (r == AIDNAV_E_GAP) {
            /* a gap longer than max_gap: the segment ends, the sample
             * starts the next one (aidnav-smooth does the same) */
            if ((r = bnd_next_segment(b, smooth)) != 0) goto stop;
            r = feed(b, in, best, pos[best]);
        }
        if (r != 0) {
            if (!skip_errors || r == BND_E_NOMEM || r == AIDNAV_E_STORAGE || r == BND_E_STATE ||
                r == BND_E_FILE)
                goto stop;
            if (out->refused[best]++ == 0) {
                out->first_refused_status[best] = r;
                out->first_refused_index[best] = pos[best];
            }
        }
        pos[best]++;
        if (pos[best] < n[best]) {
            tnext[best] = utime_of(in, best, pos[best]);
        } else {
            tnext[best] = INT64_MAX;
            for (j = ja; j + 1 < na; j++) act[j] = act[j + 1];
            na--;
        }
        out->samples++;
        continue;
    stop:
        out->status = r;
        out->kind = best;
        out->index = pos[best];
        out->sample = out->samples;
        return r;
    }
    if (b->nav.initialised) {
        if ((r = bnd_finish(b)) != 0 || (smooth && (r = bnd_smooth(b)) != 0)) {
            out->status = r;
            out->kind = -1;
            return r;
        }
    }
    return 0;
}

long bnd_config_ini(const smooth_config_t *c, char *buf, size_t n)
{
    FILE *m;
    long len;
    if (n < 2) return -1;
    if (!(m = fmemopen(buf, n, "w"))) return -1;
    smooth_config_print(c, m);
    fflush(m);
    len = ftell(m);
    fclose(m);
    if (len >= (long)n) len = (long)n - 1;
    buf[len] = 0;
    return len;
}
