/*
 * verify_io.c — aidnav-verify's inputs: the NAV log, the mission logs, the
 * picks CSV, the objects-truth CSV and the INI configuration.
 *
 * Logs are read with src/common/lcmlog (the project's resynchronising
 * reader: a damaged span is reported and skipped, never the rest of the
 * log); POSITION_FIX and HEADING are decoded by src/common/smooth_decode,
 * nav_t by its lcm-gen decoder (fixed size: no allocation).  An event whose
 * fingerprint or size does not match its channel's type is refused
 * (lcmlog_reject) and counted.
 */
#include "verify.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <ini.h>

#include "lcmlog.h"
#include "smooth_decode.h"
#include "aidnav_nav_t.h"

#define DEG (M_PI / 180.0)

const char *const verify_sol_name[SOL_N] = {"raw", "filtered", "smoothed"};

/* ------------------------------------------------------------------ geodesy */
/* docs/MODEL.md §8: WGS-84 radii at the origin latitude, zero height. */
static void radii(double lat0_deg, double *RM, double *RN)
{
    const double a = 6378137.0, f = 1.0 / 298.257223563, e2 = f * (2.0 - f);
    double s = sin(lat0_deg * DEG), w = sqrt(1.0 - e2 * s * s);
    *RM = a * (1.0 - e2) / (w * w * w);
    *RN = a / w;
}

static double wrap_deg(double d)
{
    while (d > 180.0) d -= 360.0;
    while (d <= -180.0) d += 360.0;
    return d;
}

void verify_latlon_to_local(double lat0, double lon0, double lat, double lon, double *n, double *e)
{
    double RM, RN;
    radii(lat0, &RM, &RN);
    *n = (lat - lat0) * DEG * RM;
    *e = wrap_deg(lon - lon0) * DEG * RN * cos(lat0 * DEG);
}

void verify_local_to_latlon(double lat0, double lon0, double n, double e, double *lat, double *lon)
{
    double RM, RN;
    radii(lat0, &RM, &RN);
    *lat = lat0 + n / RM / DEG;
    *lon = wrap_deg(lon0 + e / (RN * cos(lat0 * DEG)) / DEG);
}

/* ------------------------------------------------------------------ config */
void verify_config_default(verify_config_t *c)
{
    memset(c, 0, sizeof *c);
    c->lever_x = 0.0; c->lever_y = 0.0;
    c->min_range = 5.0; c->max_range = 110.0;
    c->range_sigma = 0.1; c->along_sigma = 0.2; c->altitude_sigma = 0.0;
    c->resolution = 0.2;
    c->fix_white = 1.0; c->fix_slant_k = 0.006; c->fix_colored = 1.5;
    c->compass_white = 1.0 * DEG; c->compass_colored = 2.0 * DEG;
    c->fix_tau = 600.0; c->compass_tau = 1200.0;
    c->raw_cross_cov = 1.0;
    c->declination = 0.0;
    c->min_separation = 1800.0;
    c->heading_sigma = 0.0;
    c->segment_s = 1.0;
    c->object_size = 1.0;
    c->pass_turn_rate = 0.5 * DEG;
    c->pass_min_length = 400.0;
    c->cell = 1.0;
    c->assoc_gate = 18.42; /* chi-square 2 dof, 99.99 % */
    c->prism_half_height = 1000.0;
}

typedef struct {
    const char *section, *key;
    size_t off;
    double scale;   /* file value times scale = internal value */
    double lo, hi;
    const char *doc;
} key_t_;

#define OFF(f) offsetof(verify_config_t, f)
static const key_t_ keys[] = {
    {"sonar", "lever_x_m", OFF(lever_x), 1.0, -100, 100, "sonar forward of the reference point (body x)"},
    {"sonar", "lever_y_m", OFF(lever_y), 1.0, -100, 100, "sonar to starboard of the reference point (body y)"},
    {"sonar", "min_range_m", OFF(min_range), 1.0, 0, 10000, "swath inner edge, horizontal across-track, per side"},
    {"sonar", "max_range_m", OFF(max_range), 1.0, 0.01, 10000, "swath outer edge, horizontal across-track, per side"},
    {"pick", "range_sigma_m", OFF(range_sigma), 1.0, 0, 100, "pick noise of the slant range, 1 sigma"},
    {"pick", "along_sigma_m", OFF(along_sigma), 1.0, 0, 100, "pick noise along track, 1 sigma"},
    {"pick", "altitude_sigma_m", OFF(altitude_sigma), 1.0, 0, 100, "altitude noise, 1 sigma"},
    {"pick", "resolution_m", OFF(resolution), 1.0, 0, 100, "offsets below are written < r and averaged as r/2"},
    {"raw", "fix_white_m", OFF(fix_white), 1.0, 0, 1000, "fix white sigma at zero slant range (when the message has none)"},
    {"raw", "fix_slant_k", OFF(fix_slant_k), 1.0, 0, 1, "fix white sigma grows by k times the slant range"},
    {"raw", "fix_colored_m", OFF(fix_colored), 1.0, 0, 1000, "fix colored sigma per axis"},
    {"raw", "compass_white_deg", OFF(compass_white), DEG, 0, 90, "compass white sigma"},
    {"raw", "compass_colored_deg", OFF(compass_colored), DEG, 0, 90, "compass colored sigma"},
    {"raw", "fix_tau_s", OFF(fix_tau), 1.0, 0, 1e7, "time constant of the colored fix error (first-order Markov)"},
    {"raw", "compass_tau_s", OFF(compass_tau), 1.0, 0, 1e7, "time constant of the colored compass error"},
    {"raw", "cross_cov", OFF(raw_cross_cov), 1.0, 0, 1, "1: a pair's two raw observations correlate through the colored errors; 0: independent (the paper)"},
    {"raw", "declination_deg", OFF(declination), DEG, -180, 180, "true = magnetic + declination (east positive)"},
    {"verify", "min_separation_s", OFF(min_separation), 1.0, 0, 1e7, "paired observations at least this far apart"},
    {"verify", "heading_sigma_deg", OFF(heading_sigma), DEG, 0, 90, "> 0: heading sigma of filtered/smoothed (the paper: 0.8)"},
    {"verify", "segment_s", OFF(segment_s), 1.0, 0.01, 3600, "coverage: track segment length"},
    {"verify", "object_size_m", OFF(object_size), 1.0, 0.01, 1000, "box side of an object without a known size"},
    {"verify", "pass_turn_rate_deg_s", OFF(pass_turn_rate), DEG, 0.001, 90, "turning faster than this is not a pass"},
    {"verify", "pass_min_length_m", OFF(pass_min_length), 1.0, 0, 1e6, "shorter straight runs are not passes"},
    {"verify", "cell_m", OFF(cell), 1.0, 0.05, 1000, "raster cell of the overlap fraction and holidays"},
    {"verify", "assoc_gate_chi2", OFF(assoc_gate), 1.0, 0.1, 1000, "automatic association gate (chi-square, 2 dof)"},
    {"verify", "prism_half_height_m", OFF(prism_half_height), 1.0, 1, 1e6, "half height of the extruded footprint prisms"},
};
#define NKEYS (sizeof keys / sizeof keys[0])

typedef struct {
    verify_config_t *c;
    char *err;
    size_t errlen;
    int seen[NKEYS];
} load_t;

static int handler(void *user, const char *section, const char *name, const char *value)
{
    load_t *L = user;
    for (size_t i = 0; i < NKEYS; i++) {
        if (strcmp(keys[i].section, section) || strcmp(keys[i].key, name)) continue;
        char *end;
        errno = 0;
        double v = strtod(value, &end);
        while (*end && isspace((unsigned char)*end)) end++;
        if (end == value || *end || errno || !isfinite(v) || v < keys[i].lo || v > keys[i].hi) {
            snprintf(L->err, L->errlen, "[%s] %s = %s: want a number in %g .. %g (%s)",
                     section, name, value, keys[i].lo, keys[i].hi, keys[i].doc);
            return 0;
        }
        if (L->seen[i]++) {
            snprintf(L->err, L->errlen, "[%s] %s given twice", section, name);
            return 0;
        }
        *(double *)((char *)L->c + keys[i].off) = v * keys[i].scale;
        return 1;
    }
    snprintf(L->err, L->errlen, "unknown key [%s] %s (--print-config lists every key)", section, name);
    return 0;
}

int verify_config_load(verify_config_t *c, const char *path, char *err, size_t errlen)
{
    load_t L = {.c = c, .err = err, .errlen = errlen};
    char inner[400] = "";
    L.err = inner;
    L.errlen = sizeof inner;
    int r = ini_parse(path, handler, &L);
    if (r < 0) {
        snprintf(err, errlen, "%s: cannot read: %s", path, strerror(errno));
        return -1;
    }
    if (r > 0) {
        if (inner[0]) snprintf(err, errlen, "%s: line %d: %s", path, r, inner);
        else snprintf(err, errlen, "%s: line %d: not an INI line", path, r);
        return -1;
    }
    if (!(c->min_range < c->max_range)) {
        snprintf(err, errlen, "%s: [sonar] min_range_m must be below max_range_m", path);
        return -1;
    }
    return 0;
}

void verify_config_print(const verify_config_t *c, FILE *f)
{
    const char *sec = "";
    fprintf(f, "# aidnav-verify configuration (defaults); every key optional\n");
    for (size_t i = 0; i < NKEYS; i++) {
        if (strcmp(sec, keys[i].section)) {
            fprintf(f, "\n[%s]\n", keys[i].section);
            sec = keys[i].section;
        }
        fprintf(f, "# %s\n%s = %.10g\n", keys[i].doc, keys[i].key,
                *(const double *)((const char *)c + keys[i].off) / keys[i].scale);
    }
}

/* ------------------------------------------------------------------ logs */
typedef struct {
    verify_logstats_t *st;
    FILE *msg;
} badctx_t;

static void on_bad(void *ctx, const char *path, uint64_t off, uint64_t len, const char *why)
{
    badctx_t *b = ctx;
    b->st->bad_spans++;
    b->st->bad_bytes += len;
    fprintf(b->msg, "aidnav-verify: %s: byte %llu: %s (%llu bytes skipped)\n", path,
            (unsigned long long)off, why, (unsigned long long)len);
}

static int push_rec(verify_series_t *s, const verify_rec_t *r)
{
    if (s->n == s->cap) {
        size_t cap = s->cap ? 2 * s->cap : 4096;
        verify_rec_t *p = realloc(s->r, cap * sizeof *p);
        if (!p) return -1;
        s->r = p;
        s->cap = cap;
    }
    s->r[s->n++] = *r;
    return 0;
}

static int cmp_rec(const void *a, const void *b)
{
    int64_t x = ((const verify_rec_t *)a)->utime, y = ((const verify_rec_t *)b)->utime;
    return (x > y) - (x < y);
}

/* Sort by utime (stable enough: equal times are duplicates) and drop
 * duplicates of a utime, keeping the first. */
static void sort_series(verify_series_t *s)
{
    size_t i, k = 0;
    int sorted = 1;
    for (i = 1; i < s->n; i++)
        if (s->r[i].utime < s->r[i - 1].utime) { sorted = 0; break; }
    if (!sorted) qsort(s->r, s->n, sizeof *s->r, cmp_rec);
    for (i = 0; i < s->n; i++)
        if (k == 0 || s->r[i].utime != s->r[k - 1].utime) s->r[k++] = s->r[i];
    s->n = k;
}

int verify_read_nav(const char *path, verify_series_t *filt, verify_series_t *smooth,
                    double *lat0, double *lon0, verify_logstats_t *st, char *err, size_t errlen)
{
    static lcmlog_t lg;
    lcmlog_event_t ev;
    badctx_t b = {st, stderr};
    int have_origin = 0, r;
    aidnav_nav_t m0 = {0};
    int size = aidnav_nav_t_encoded_size(&m0);
    if (lcmlog_open(&lg, path, on_bad, &b) != 0) {
        snprintf(err, errlen, "%s", lg.err);
        return -1;
    }
    while ((r = lcmlog_next(&lg, &ev)) == 1) {
        verify_series_t *s = NULL;
        if (!strcmp(ev.channel, "NAV_FILTERED")) s = filt;
        else if (!strcmp(ev.channel, "NAV_SMOOTHED")) s = smooth;
        if (!s) continue;
        st->events++;
        aidnav_nav_t m;
        if (!ev.data || (int)ev.data_len != size ||
            aidnav_nav_t_decode(ev.data, 0, (int)ev.data_len, &m) < 0) {
            st->undecodable++;
            lcmlog_reject(&lg, "not an aidnav.nav_t");
            continue;
        }
        if (!(isfinite(m.north_m) && isfinite(m.east_m) && isfinite(m.heading_rad) &&
              isfinite(m.sigma_north_m) && isfinite(m.sigma_east_m) && isfinite(m.sigma_heading_rad))) {
            st->undecodable++;
            continue;
        }
        if (!have_origin) {
            *lat0 = m.origin_latitude_deg;
            *lon0 = m.origin_longitude_deg;
            have_origin = 1;
        }
        double n = m.north_m, e = m.east_m;
        if (m.origin_latitude_deg != *lat0 || m.origin_longitude_deg != *lon0)
            verify_latlon_to_local(*lat0, *lon0, m.latitude_deg, m.longitude_deg, &n, &e);
        verify_rec_t rec = {m.utime, n, e, m.heading_rad, m.sigma_north_m, m.sigma_east_m,
                            m.sigma_heading_rad};
        if (push_rec(s, &rec)) {
            snprintf(err, errlen, "%s: out of memory", path);
            lcmlog_close(&lg);
            return -1;
        }
    }
    if (r < 0) {
        snprintf(err, errlen, "%s", lg.err);
        lcmlog_close(&lg);
        return -1;
    }
    lcmlog_close(&lg);
    sort_series(filt);
    sort_series(smooth);
    if (!have_origin) {
        snprintf(err, errlen, "%s: no NAV_FILTERED or NAV_SMOOTHED (aidnav.nav_t) record", path);
        return -1;
    }
    return 0;
}

int verify_read_raw(const char *path, const verify_config_t *c, double lat0, double lon0,
                    verify_raw_t *raw, verify_logstats_t *st, char *err, size_t errlen)
{
    static lcmlog_t lg;
    lcmlog_event_t ev;
    badctx_t b = {st, stderr};
    int r;
    int fixsize = smooth_kind_size(SK_FIX), hsize = smooth_kind_size(SK_HEADING);
    if (lcmlog_open(&lg, path, on_bad, &b) != 0) {
        snprintf(err, errlen, "%s", lg.err);
        return -1;
    }
    while ((r = lcmlog_next(&lg, &ev)) == 1) {
        int kind;
        if (!strcmp(ev.channel, "POSITION_FIX")) kind = SK_FIX;
        else if (!strcmp(ev.channel, "HEADING")) kind = SK_HEADING;
        else continue;
        st->events++;
        smooth_raw_t v;
        int want = kind == SK_FIX ? fixsize : hsize;
        if (!ev.data || (int)ev.data_len != want ||
            smooth_decode(kind, ev.data, (int)ev.data_len, &v) < 0) {
            st->undecodable++;
            lcmlog_reject(&lg, kind == SK_FIX ? "not an aidnav.position_fix_t" : "not an aidnav.heading_t");
            continue;
        }
        if (kind == SK_FIX) {
            if (!(isfinite(v.v[0]) && isfinite(v.v[1]) && fabs(v.v[0]) <= 90.0)) { st->undecodable++; continue; }
            verify_fix_t f;
            f.utime = v.utime;
            verify_latlon_to_local(lat0, lon0, v.v[0], v.v[1], &f.n, &f.e);
            /* white sigma: the message's, else sqrt(a^2 + (k * slant)^2) (DESIGN.md) */
            double slant = v.v[3] > 0 ? v.v[3] : (v.v[2] > 0 ? v.v[2] : 0.0);
            double w = sqrt(c->fix_white * c->fix_white + pow(c->fix_slant_k * slant, 2));
            f.white_n = v.v[4] > 0 ? v.v[4] : w;
            f.white_e = v.v[5] > 0 ? v.v[5] : w;
            if (raw->nfix == raw->capfix) {
                size_t cap = raw->capfix ? 2 * raw->capfix : 4096;
                verify_fix_t *p = realloc(raw->fix, cap * sizeof *p);
                if (!p) goto oom;
                raw->fix = p; raw->capfix = cap;
            }
            raw->fix[raw->nfix++] = f;
        } else {
            if (!isfinite(v.v[0])) { st->undecodable++; continue; }
            if (raw->nhdg == raw->caphdg) {
                size_t cap = raw->caphdg ? 2 * raw->caphdg : 4096;
                verify_hdg_t *p = realloc(raw->hdg, cap * sizeof *p);
                if (!p) goto oom;
                raw->hdg = p; raw->caphdg = cap;
            }
            raw->hdg[raw->nhdg].utime = v.utime;
            raw->hdg[raw->nhdg].psi = v.v[0] + c->declination;
            raw->nhdg++;
        }
    }
    if (r < 0) {
        snprintf(err, errlen, "%s", lg.err);
        lcmlog_close(&lg);
        return -1;
    }
    lcmlog_close(&lg);
    return 0;
oom:
    snprintf(err, errlen, "%s: out of memory", path);
    lcmlog_close(&lg);
    return -1;
}

static int cmp_fix(const void *a, const void *b)
{
    int64_t x = ((const verify_fix_t *)a)->utime, y = ((const verify_fix_t *)b)->utime;
    return (x > y) - (x < y);
}
static int cmp_hdg(const void *a, const void *b)
{
    int64_t x = ((const verify_hdg_t *)a)->utime, y = ((const verify_hdg_t *)b)->utime;
    return (x > y) - (x < y);
}

/* Fixes reach the vessel log seconds late and several logs may be given:
 * sort by utime, drop duplicate utimes. */
void verify_sort_raw(verify_raw_t *raw)
{
    size_t i, k;
    qsort(raw->fix, raw->nfix, sizeof *raw->fix, cmp_fix);
    qsort(raw->hdg, raw->nhdg, sizeof *raw->hdg, cmp_hdg);
    for (i = 0, k = 0; i < raw->nfix; i++)
        if (k == 0 || raw->fix[i].utime != raw->fix[k - 1].utime) raw->fix[k++] = raw->fix[i];
    raw->nfix = k;
    for (i = 0, k = 0; i < raw->nhdg; i++)
        if (k == 0 || raw->hdg[i].utime != raw->hdg[k - 1].utime) raw->hdg[k++] = raw->hdg[i];
    raw->nhdg = k;
}

/* ------------------------------------------------------------------ CSV */
/* Split one CSV line into at most `max` fields in place (no quoting: the
 * contract's fields never contain commas; a quoted field is unquoted). */
static int split_csv(char *s, char **f, int max)
{
    int n = 0;
    char *p = s;
    for (;;) {
        if (n == max) return max + 1;
        f[n++] = p;
        char *c = strchr(p, ',');
        if (!c) break;
        *c = '\0';
        p = c + 1;
    }
    for (int i = 0; i < n; i++) {
        char *a = f[i];
        while (isspace((unsigned char)*a)) a++;
        char *z = a + strlen(a);
        while (z > a && isspace((unsigned char)z[-1])) *--z = '\0';
        if (z - a >= 2 && a[0] == '"' && z[-1] == '"') { a++; z[-1] = '\0'; }
        f[i] = a;
    }
    return n;
}

/* Find the columns `names` in a header line (in place; a UTF-8 BOM
 * ignored; any order, extra columns ignored): NULL, or the first name the
 * header lacks. */
static const char *header_cols(char *line, const char *const *names, int nnames, int *col)
{
    char *fl[64];
    if (line[0] == '\xef' && line[1] == '\xbb' && line[2] == '\xbf') line += 3;
    int n = split_csv(line, fl, 63);
    for (int k = 0; k < nnames; k++) {
        col[k] = -1;
        for (int i = 0; i < n && i < 63; i++)
            if (!strcmp(fl[i], names[k])) col[k] = i;
        if (col[k] < 0) return names[k];
    }
    return NULL;
}

static int parse_double(const char *s, double *v)
{
    char *end;
    if (!*s) return -1;
    errno = 0;
    *v = strtod(s, &end);
    return (*end || errno || !isfinite(*v)) ? -1 : 0;
}

static int parse_i64(const char *s, int64_t *v)
{
    char *end;
    if (!*s) return -1;
    errno = 0;
    long long x = strtoll(s, &end, 10);
    if (*end || errno) return -1;
    *v = x;
    return 0;
}

static const char *pick_cols[] = {"object_id", "utime", "side", "slant_range_m", "altitude_m", "along_m"};

/* Read one line of any length into *buf; 1, 0 at EOF. */
static int getline_(char **buf, size_t *cap, FILE *f)
{
    ssize_t n = getline(buf, cap, f);
    if (n < 0) return 0;
    while (n > 0 && ((*buf)[n - 1] == '\n' || (*buf)[n - 1] == '\r')) (*buf)[--n] = '\0';
    return 1;
}

long verify_read_picks(const char *path, verify_pick_t **out, FILE *bad, long *nbad,
                       char *err, size_t errlen)
{
    FILE *f = fopen(path, "r");
    char *line = NULL;
    size_t cap = 0, np = 0, capp = 0;
    int lineno = 0, col[6];
    verify_pick_t *p = NULL;
    *nbad = 0;
    if (!f) {
        snprintf(err, errlen, "%s: cannot open: %s", path, strerror(errno));
        return -1;
    }
    /* header: the contract's six columns, in any order, extra columns ignored */
    for (;;) {
        if (!getline_(&line, &cap, f)) {
            snprintf(err, errlen, "%s: empty (want the header %s,%s,%s,%s,%s,%s)", path,
                     pick_cols[0], pick_cols[1], pick_cols[2], pick_cols[3], pick_cols[4], pick_cols[5]);
            goto fail;
        }
        lineno++;
        if (line[0] && line[0] != '#') break;
    }
    {
        const char *miss = header_cols(line, pick_cols, 6, col);
        if (miss) {
            snprintf(err, errlen, "%s:%d: header has no column %s (want %s,%s,%s,%s,%s,%s)", path, lineno, miss,
                     pick_cols[0], pick_cols[1], pick_cols[2], pick_cols[3], pick_cols[4], pick_cols[5]);
            goto fail;
        }
    }
    int maxcol = 0;
    for (int k = 0; k < 6; k++) if (col[k] > maxcol) maxcol = col[k];
    while (getline_(&line, &cap, f)) {
        lineno++;
        char *fl[64];
        const char *why = NULL;
        char whybuf[200];
        if (!line[0] || line[0] == '#') continue;
        int n = split_csv(line, fl, 63);
        verify_pick_t q;
        memset(&q, 0, sizeof q);
        q.line = lineno;
        if (n <= maxcol) {
            snprintf(whybuf, sizeof whybuf, "%d fields, want at least %d", n, maxcol + 1);
            why = whybuf;
        } else if (strlen(fl[col[0]]) >= sizeof q.id) {
            why = "object_id longer than 63 characters";
        } else if (parse_i64(fl[col[1]], &q.utime)) {
            why = "utime is not an integer (us)";
        } else if (!strcmp(fl[col[2]], "port")) {
            q.side = -1;
        } else if (!strcmp(fl[col[2]], "starboard")) {
            q.side = 1;
        } else {
            snprintf(whybuf, sizeof whybuf, "side '%.40s': want port or starboard", fl[col[2]]);
            why = whybuf;
        }
        if (!why) {
            strcpy(q.id, fl[col[0]]);
            if (parse_double(fl[col[3]], &q.slant)) why = "slant_range_m is not a number";
            else if (parse_double(fl[col[4]], &q.altitude)) why = "altitude_m is not a number";
            else if (!*fl[col[5]]) q.along = 0.0;
            else if (parse_double(fl[col[5]], &q.along)) why = "along_m is not a number";
        }
        if (!why) {
            if (q.slant <= 0) why = q.slant < 0 ? "negative slant range" : "slant range is zero";
            else if (q.altitude < 0) why = "negative altitude";
            else if (q.altitude > q.slant) why = "altitude above the slant range";
        }
        if (why) {
            fprintf(bad, "%s:%d: %s\n", path, lineno, why);
            (*nbad)++;
            continue;
        }
        if (np == capp) {
            capp = capp ? 2 * capp : 256;
            verify_pick_t *pp = realloc(p, capp * sizeof *pp);
            if (!pp) { snprintf(err, errlen, "%s: out of memory", path); goto fail; }
            p = pp;
        }
        p[np++] = q;
    }
    if (ferror(f)) {
        snprintf(err, errlen, "%s: read error", path);
        goto fail;
    }
    fclose(f);
    free(line);
    *out = p;
    return (long)np;
fail:
    fclose(f);
    free(line);
    free(p);
    return -1;
}

/* ------------------------------------------------------ cross-covariance */
static const char *xcov_cols[] = {"utime_a", "utime_b", "c_nn", "c_ne", "c_npsi", "c_en", "c_ee",
                                  "c_epsi", "c_psin", "c_psie", "c_psipsi"};
#define NXCOL (sizeof xcov_cols / sizeof xcov_cols[0])

static int cmp_xcov(const void *a, const void *b)
{
    const verify_xcov_t *x = a, *y = b;
    if (x->utime_a != y->utime_a) return (x->utime_a > y->utime_a) - (x->utime_a < y->utime_a);
    return (x->utime_b > y->utime_b) - (x->utime_b < y->utime_b);
}

int verify_read_xcov(const char *path, verify_xcovtab_t *t, FILE *bad, long *nbad, char *err, size_t errlen)
{
    FILE *f = fopen(path, "r");
    char *line = NULL;
    size_t cap = 0, capx = 0;
    int lineno = 0, col[NXCOL];
    t->x = NULL;
    t->n = 0;
    *nbad = 0;
    if (!f) {
        snprintf(err, errlen, "%s: cannot open: %s", path, strerror(errno));
        return -1;
    }
    for (;;) {
        if (!getline_(&line, &cap, f)) {
            snprintf(err, errlen, "%s: no header (want aidnav-smooth --cross-cov's: utime_a,utime_b,c_nn,...)",
                     path);
            goto fail;
        }
        lineno++;
        if (line[0] && line[0] != '#') break;
    }
    {
        const char *miss = header_cols(line, xcov_cols, (int)NXCOL, col);
        if (miss) {
            snprintf(err, errlen, "%s:%d: header has no column %s (not aidnav-smooth --cross-cov output?)", path,
                     lineno, miss);
            goto fail;
        }
    }
    int maxcol = 0;
    for (size_t k = 0; k < NXCOL; k++) if (col[k] > maxcol) maxcol = col[k];
    while (getline_(&line, &cap, f)) {
        lineno++;
        char *fl[64];
        const char *why = NULL;
        char whybuf[200];
        if (!line[0] || line[0] == '#') continue;
        int n = split_csv(line, fl, 63);
        verify_xcov_t q;
        if (n <= maxcol) {
            snprintf(whybuf, sizeof whybuf, "%d fields, want at least %d", n, maxcol + 1);
            why = whybuf;
        } else if (parse_i64(fl[col[0]], &q.utime_a) || parse_i64(fl[col[1]], &q.utime_b)) {
            why = "utime_a or utime_b is not an integer (us)";
        } else if (q.utime_b < q.utime_a) {
            why = "utime_b before utime_a";
        } else {
            for (size_t k = 2; k < NXCOL && !why; k++)
                if (parse_double(fl[col[k]], &q.X[k - 2])) {
                    snprintf(whybuf, sizeof whybuf, "%s is not a finite number", xcov_cols[k]);
                    why = whybuf;
                }
        }
        if (why) {
            fprintf(bad, "%s:%d: %s\n", path, lineno, why);
            (*nbad)++;
            continue;
        }
        if (t->n == capx) {
            capx = capx ? 2 * capx : 1024;
            verify_xcov_t *xx = realloc(t->x, capx * sizeof *xx);
            if (!xx) { snprintf(err, errlen, "%s: out of memory", path); goto fail; }
            t->x = xx;
        }
        t->x[t->n++] = q;
    }
    if (ferror(f)) {
        snprintf(err, errlen, "%s: read error", path);
        goto fail;
    }
    fclose(f);
    free(line);
    qsort(t->x, t->n, sizeof *t->x, cmp_xcov);
    return 0;
fail:
    fclose(f);
    free(line);
    free(t->x);
    t->x = NULL;
    t->n = 0;
    return -1;
}

const verify_xcov_t *verify_xcov_find(const verify_xcovtab_t *t, int64_t a, int64_t b)
{
    verify_xcov_t key;
    key.utime_a = a;
    key.utime_b = b;
    return t->n ? bsearch(&key, t->x, t->n, sizeof *t->x, cmp_xcov) : NULL;
}

long verify_read_truth(const char *path, double lat0, double lon0, verify_truth_t **out,
                       FILE *bad, long *nbad, char *err, size_t errlen)
{
    static const char *cols[] = {"object_id", "latitude_deg", "longitude_deg", "size_m"};
    FILE *f = fopen(path, "r");
    char *line = NULL;
    size_t cap = 0, np = 0, capp = 0;
    int lineno = 0, col[4];
    verify_truth_t *p = NULL;
    *nbad = 0;
    if (!f) {
        snprintf(err, errlen, "%s: cannot open: %s", path, strerror(errno));
        return -1;
    }
    if (!getline_(&line, &cap, f)) {
        snprintf(err, errlen, "%s: empty (want the header object_id,latitude_deg,longitude_deg,size_m)", path);
        goto fail;
    }
    lineno = 1;
    {
        const char *miss = header_cols(line, cols, 4, col);
        if (miss) {
            snprintf(err, errlen, "%s:1: header has no column %s", path, miss);
            goto fail;
        }
    }
    while (getline_(&line, &cap, f)) {
        char *fl[64];
        verify_truth_t t;
        lineno++;
        if (!line[0] || line[0] == '#') continue;
        int n = split_csv(line, fl, 63), maxcol = 0;
        for (int k = 0; k < 4; k++) if (col[k] > maxcol) maxcol = col[k];
        if (n <= maxcol || strlen(fl[col[0]]) >= sizeof t.id || !fl[col[0]][0] ||
            parse_double(fl[col[1]], &t.lat) || parse_double(fl[col[2]], &t.lon) ||
            parse_double(fl[col[3]], &t.size) || fabs(t.lat) > 90 || t.size <= 0) {
            fprintf(bad, "%s:%d: not object_id,latitude_deg,longitude_deg,size_m\n", path, lineno);
            (*nbad)++;
            continue;
        }
        strcpy(t.id, fl[col[0]]);
        verify_latlon_to_local(lat0, lon0, t.lat, t.lon, &t.n, &t.e);
        if (np == capp) {
            capp = capp ? 2 * capp : 64;
            verify_truth_t *pp = realloc(p, capp * sizeof *pp);
            if (!pp) { snprintf(err, errlen, "%s: out of memory", path); goto fail; }
            p = pp;
        }
        p[np++] = t;
    }
    fclose(f);
    free(line);
    *out = p;
    return (long)np;
fail:
    fclose(f);
    free(line);
    free(p);
    return -1;
}
