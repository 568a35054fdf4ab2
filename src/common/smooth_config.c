/*
 * smooth_config.c — aidnav-smooth's INI configuration (inih).
 *
 * One table lists every parameter: section, key (named with the unit the
 * file uses), the factor from the file's unit to SI, and where it lives.
 * Angles are written in degrees where a human writes degrees
 * (declination_deg, compass_white_sigma_deg, gyro_colored_sigma_deg_h...);
 * everything else is SI.  --print-config prints this table with the
 * defaults, which is itself a valid config file; unknown sections or keys
 * and unparsable values are errors naming the file and line.
 */
#include "smooth.h"

#include <errno.h>
#include <ini.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define DEG (M_PI / 180.0)

enum { T_DOUBLE, T_INT, T_VEC3, T_ORIGIN };

typedef struct {
    const char *section, *key;
    int type;
    double scale;                  /* SI value = file value * scale */
    size_t off;                    /* offset in smooth_config_t */
    double lo, hi;                 /* plausible range, in the file's unit */
    const char *doc;
} key_t_;

#define NAV(f) (offsetof(smooth_config_t, nav) + offsetof(aidnav_config_t, f))
#define MOD(f) (offsetof(smooth_config_t, nav) + offsetof(aidnav_config_t, model) + \
                offsetof(nav7_params_t, f))
#define TOP(f) offsetof(smooth_config_t, f)

static const key_t_ keys[] = {
    {"model", "fix_colored_sigma_m", T_DOUBLE, 1.0, MOD(fix_colored_sigma), 0.001, 1000.0,
     "1 sigma of the colored (1st-order Markov) position-fix error, per axis"},
    {"model", "fix_colored_tau_s", T_DOUBLE, 1.0, MOD(fix_colored_tau), 1.0, 1000000.0,
     "time constant of the colored position-fix error"},
    {"model", "compass_white_sigma_deg", T_DOUBLE, DEG, MOD(compass_white_sigma), 0.001, 30.0,
     "compass white noise, 1 sigma"},
    {"model", "compass_interval_s", T_DOUBLE, 1.0, MOD(compass_interval), 0.001, 60.0,
     "nominal compass sample interval"},
    {"model", "compass_colored_sigma_deg", T_DOUBLE, DEG, MOD(compass_colored_sigma), 0.001, 30.0,
     "1 sigma of the colored compass error"},
    {"model", "compass_colored_tau_s", T_DOUBLE, 1.0, MOD(compass_colored_tau), 1.0, 1000000.0,
     "time constant of the colored compass error"},
    {"model", "rp_white_sigma_deg", T_DOUBLE, DEG, MOD(rp_white_sigma), 0.0001, 10.0,
     "MRU roll/pitch white noise, 1 sigma"},
    {"model", "mru_interval_s", T_DOUBLE, 1.0, MOD(mru_interval), 0.0001, 10.0,
     "nominal MRU sample interval"},
    {"model", "gyro_colored_sigma_deg_h", T_DOUBLE, DEG / 3600.0, MOD(gyro_colored_sigma), 0.0001, 3600.0,
     "1 sigma of the colored gyro heading-rate error (deg/h)"},
    {"model", "gyro_colored_tau_s", T_DOUBLE, 1.0, MOD(gyro_colored_tau), 1.0, 1000000.0,
     "time constant of the colored gyro error"},
    {"model", "gyro_arw_deg_sqrt_h", T_DOUBLE, DEG / 60.0, MOD(gyro_arw), 0.0, 100.0,
     "angle random walk of the integrated gyro heading (deg/sqrt(h))"},
    {"model", "dvl_white_sigma_m_s", T_DOUBLE, 1.0, MOD(dvl_white_sigma), 1e-05, 10.0,
     "DVL white noise per axis, 1 sigma (m/s)"},
    {"model", "dvl_interval_s", T_DOUBLE, 1.0, MOD(dvl_interval), 0.001, 60.0,
     "nominal DVL sample interval"},
    {"model", "nolock_q_m2_s", T_DOUBLE, 1.0, MOD(nolock_q), 0.0, 10000.0,
     "position random-walk density per axis added without DVL bottom lock (m^2/s)"},

    {"navigator", "declination_deg", T_DOUBLE, DEG, NAV(declination), -180.0, 180.0,
     "magnetic declination, east positive: true heading = magnetic + declination"},
    {"navigator", "lever_dvl_m", T_VEC3, 1.0, NAV(lever_dvl), -100.0, 100.0,
     "DVL position from the reference point, body axes x fwd, y stbd, z down"},
    {"navigator", "lever_transponder_m", T_VEC3, 1.0, NAV(lever_transponder), -100.0, 100.0,
     "HiPAP transponder position from the reference point, body axes"},
    {"navigator", "fix_white_a_m", T_DOUBLE, 1.0, NAV(fix_white_a), 0.001, 10000.0,
     "fix white sigma = sqrt(a^2 + (k * slant_range)^2) when the fix has no sigma: a"},
    {"navigator", "fix_white_k", T_DOUBLE, 1.0, NAV(fix_white_k), 0.0, 1.0,
     "... and k (per metre of slant range)"},
    {"navigator", "gate_probability", T_DOUBLE, 1.0, NAV(gate_probability), 0.5, 0.999999999,
     "chi-square quantile of the fix innovation gate, in (0, 1)"},
    {"navigator", "gate_reset", T_INT, 1.0, NAV(gate_reset), 1.0, 1000.0,
     "consecutive gate rejections before a recovery update (>= 1)"},
    {"navigator", "max_step_s", T_DOUBLE, 1.0, NAV(max_step), 0.01, 3600.0,
     "longest filter step without a measurement (propagate-only steps beyond)"},
    {"navigator", "dvl_timeout_s", T_DOUBLE, 1.0, NAV(dvl_timeout), 0.01, 3600.0,
     "a DVL sample older than this counts as no bottom lock"},
    {"navigator", "fix_timeout_s", T_DOUBLE, 1.0, NAV(fix_timeout), 0.1, 1000000.0,
     "flag NO_FIX when no fix was applied for this long"},
    {"navigator", "attitude_timeout_s", T_DOUBLE, 1.0, NAV(attitude_timeout), 0.01, 3600.0,
     "flag NO_ATTITUDE when no MRU sample came for this long"},
    {"navigator", "gap_min_s", T_DOUBLE, 1.0, NAV(gap_min), 0.01, 1000000.0,
     "no sample at all for longer than this is a data gap (>= max_step_s)"},
    {"navigator", "gap_speed_m_s", T_DOUBLE, 1.0, NAV(gap_speed), 0.0, 100.0,
     "1-sigma speed per axis of the motion nobody saw in a gap: sigma += speed * gap"},
    {"navigator", "gap_rate_deg_s", T_DOUBLE, DEG, NAV(gap_rate), 0.0, 500.0,
     "the same for the heading: heading sigma += rate * gap (at most 180 deg)"},
    {"navigator", "max_gap_s", T_DOUBLE, 1.0, NAV(max_gap), 1.0, 1000000.0,
     "a longer gap ends the segment: the filter starts anew after it (<= 1e6 s)"},
    {"navigator", "origin_deg", T_ORIGIN, DEG, NAV(use_origin), -180.0, 180.0,
     "origin of north/east: first_fix, or LAT,LON in degrees"},

    {"smooth", "reorder_window_s", T_DOUBLE, 1.0, TOP(reorder_window), 0.0, 3600.0,
     "how much later than its log's newest sample a sample may appear (fixes arrive late)"},
    {"smooth", "rate_hz", T_DOUBLE, 1.0, TOP(rate_hz), 0.0, 1000.0,
     "smoothed output and exports on a regular grid of this rate; 0: every filter epoch"},
    {"smooth", "depth_sigma_m", T_DOUBLE, 1.0, TOP(depth_sigma), 0.0, 1000.0,
     "depth 1 sigma written to the SBET smrmsg file"},
    {"smooth", "leap_seconds", T_INT, 1.0, TOP(leap_seconds), 0.0, 100.0,
     "GPS - UTC in seconds, for SBET time (18 since 2017-01-01)"},
    {"smooth", "max_discard", T_DOUBLE, 1.0, TOP(max_discard), 0.0, 1.0,
     "share of a stream's samples that may be discarded before the result is untrusted (exit 4)"},
    {"smooth", "fix_step_split", T_INT, 1.0, TOP(fix_step_split), 0.0, 1.0,
     "1: a detected fix step starts a new fix-error regime (later fixes corrected); 0: reported only"},
};
#define NKEYS (sizeof keys / sizeof keys[0])

void smooth_config_default(smooth_config_t *c)
{
    memset(c, 0, sizeof *c);
    aidnav_config_default(&c->nav);
    c->reorder_window = 30.0;
    c->rate_hz = 0.0;
    c->depth_sigma = 0.1;
    c->leap_seconds = 18;
    c->max_discard = 0.01;
    c->fix_step_split = 0;
}

typedef struct {
    smooth_config_t *c;
    const char *path;
    char err[600];
    int seen[NKEYS];
    FILE *f;
    int line;                      /* lines read so far */
    int err_line;
} load_ctx_t;

static int parse_double(const char *s, double *v)
{
    char *end;
    while (*s == ' ' || *s == '\t') s++;
    if (!*s) return -1;
    *v = strtod(s, &end);
    while (*end == ' ' || *end == '\t') end++;
    return (*end == 0 && isfinite(*v)) ? 0 : -1;
}

/* "a,b,c" (count values) */
static int parse_list(const char *s, double *v, int count)
{
    char buf[256];
    snprintf(buf, sizeof buf, "%s", s);
    char *save = NULL, *tok = strtok_r(buf, ",", &save);
    int i = 0;
    for (; tok && i < count; i++, tok = strtok_r(NULL, ",", &save))
        if (parse_double(tok, &v[i]) != 0) return -1;
    return (i == count && tok == NULL) ? 0 : -1;
}

/* inih (Debian's build) passes no line number to the handler: the reader
 * below counts lines, and the handler reads the count. */
static char *reader(char *str, int num, void *stream)
{
    load_ctx_t *L = stream;
    char *r = fgets(str, num, L->f);
    if (r) L->line++;
    return r;
}

static int handler(void *user, const char *section, const char *name, const char *value)
{
    load_ctx_t *L = user;
    if (L->err[0]) return 1;       /* keep the first error only */
    L->err_line = L->line;
    for (size_t i = 0; i < NKEYS; i++) {
        const key_t_ *k = &keys[i];
        if (strcmp(k->section, section) != 0 || strcmp(k->key, name) != 0) continue;
        char *base = (char *)L->c + k->off;
        double v[3];
        int ok = 0;
        switch (k->type) {
        case T_DOUBLE:
            ok = parse_double(value, &v[0]) == 0;
            if (ok) *(double *)base = v[0] * k->scale;
            break;
        case T_INT: {
            char *end;
            long n = strtol(value, &end, 10);
            ok = *value && *end == 0 && n >= -1000000 && n <= 1000000;
            if (ok) *(int *)base = (int)n;
            break;
        }
        case T_VEC3:
            ok = parse_list(value, v, 3) == 0;
            if (ok)
                for (int j = 0; j < 3; j++) ((double *)base)[j] = v[j] * k->scale;
            break;
        case T_ORIGIN:
            if (strcmp(value, "first_fix") == 0) {
                L->c->nav.use_origin = 0;
                ok = 1;
            } else if (parse_list(value, v, 2) == 0 && fabs(v[0]) <= 90.0 &&
                       fabs(v[1]) <= 180.0) {
                L->c->nav.use_origin = 1;
                L->c->nav.origin_latitude = v[0] * DEG;
                L->c->nav.origin_longitude = v[1] * DEG;
                ok = 1;
            }
            break;
        }
        /* physical plausibility, in the file's unit (the table's lo..hi) */
        if (ok) {
            const int nv = k->type == T_VEC3 ? 3 : k->type == T_ORIGIN ? 0 : 1;
            double fv[3];
            if (k->type == T_INT) fv[0] = (double)*(int *)base;
            else for (int j = 0; j < nv; j++) fv[j] = v[j];
            for (int j = 0; j < nv; j++)
                if (!(fv[j] >= k->lo && fv[j] <= k->hi)) {
                    snprintf(L->err, sizeof L->err, "[%s] %s = %s: outside its plausible range "
                             "%.10g .. %.10g (%s)", section, name, value, k->lo, k->hi, k->doc);
                    return 0;
                }
        }
        if (!ok) {
            snprintf(L->err, sizeof L->err, "[%s] %s: cannot parse \"%s\"%s",
                     section, name, value,
                     k->type == T_VEC3 ? " (want x,y,z)" :
                     k->type == T_ORIGIN ? " (want first_fix or LAT,LON in degrees)" : "");
            return 0;
        }
        if (L->seen[i]) {
            snprintf(L->err, sizeof L->err, "[%s] %s given twice", section, name);
            return 0;
        }
        L->seen[i] = 1;
        return 1;
    }
    snprintf(L->err, sizeof L->err, "unknown key [%s] %s (--print-config lists every key)",
             section, name);
    return 0;
}

int smooth_config_load(smooth_config_t *c, const char *path, char *err, size_t errlen)
{
    load_ctx_t L;
    memset(&L, 0, sizeof L);
    L.c = c;
    L.path = path;
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(err, errlen, "%s: cannot open config: %s", path, strerror(errno));
        return -1;
    }
    struct stat st;
    if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode)) {
        snprintf(err, errlen, "%s: not a config file (%s)", path,
                 S_ISDIR(st.st_mode) ? "a directory" : "not a regular file");
        fclose(f);
        return -1;
    }
    L.f = f;
    int r = ini_parse_stream(reader, &L, handler, &L);
    const int rerr = ferror(f);
    fclose(f);
    if (rerr) {
        snprintf(err, errlen, "%s: read error after line %d", path, L.line);
        return -1;
    }
    if (L.err[0] && (r == 0 || r >= L.err_line)) {
        snprintf(err, errlen, "%s: line %d: %s", path, L.err_line, L.err);
        return -1;
    }
    if (r != 0) {
        snprintf(err, errlen, "%s: line %d: not an INI line (want key = value or [section])",
                 path, r);
        return -1;
    }
    return smooth_config_check(c, path, err, errlen);
}

int smooth_config_check(const smooth_config_t *c, const char *what, char *err, size_t errlen)
{
    if (aidnav_config_check(&c->nav) != AIDNAV_OK) {
        /* every key is within its range: a relation between keys failed */
        snprintf(err, errlen, "%s: the navigator refuses the combination (gap_min_s must be at "
                 "least max_step_s, max_gap_s at least gap_min_s)", what);
        return -1;
    }
    if (!(c->reorder_window >= 0.0 && c->reorder_window <= 3600.0) ||
        !(c->rate_hz == 0.0 || (c->rate_hz >= 1e-6 && c->rate_hz <= 1000.0)) || !(c->depth_sigma >= 0.0) ||
        c->leap_seconds < 0 || c->leap_seconds > 100 || !(c->max_discard >= 0.0 &&
        c->max_discard <= 1.0) || c->fix_step_split < 0 || c->fix_step_split > 1) {
        snprintf(err, errlen, "%s: [smooth] out of range (reorder_window_s 0..3600, "
                 "rate_hz 0 or 1e-6..1000, depth_sigma_m >= 0, leap_seconds 0..100, max_discard 0..1, "
                 "fix_step_split 0 or 1)", what);
        return -1;
    }
    return 0;
}

int smooth_config_set(smooth_config_t *c, const char *section, const char *key,
                      const char *value, char *err, size_t errlen)
{
    load_ctx_t L;
    memset(&L, 0, sizeof L);
    L.c = c;
    if (handler(&L, section, key, value)) return 0;
    snprintf(err, errlen, "%s", L.err);
    return -1;
}

int smooth_config_key(size_t i, const char **section, const char **key, const char **doc)
{
    if (i >= NKEYS) return 0;
    *section = keys[i].section;
    *key = keys[i].key;
    *doc = keys[i].doc;
    return 1;
}

int smooth_config_key_range(size_t i, double *lo, double *hi)
{
    if (i >= NKEYS) return 0;
    *lo = keys[i].lo;
    *hi = keys[i].hi;
    return 1;
}

void smooth_config_print(const smooth_config_t *c, FILE *f)
{
    fprintf(f, "; aidnav-smooth configuration (INI).  Every key is listed with its\n"
               "; default; units are in the key names (deg where a human writes degrees,\n"
               "; otherwise SI).  Keys left out keep their defaults.\n");
    const char *sec = "";
    for (size_t i = 0; i < NKEYS; i++) {
        const key_t_ *k = &keys[i];
        const char *base = (const char *)c + k->off;
        if (strcmp(sec, k->section) != 0) {
            fprintf(f, "\n[%s]\n", k->section);
            sec = k->section;
        }
        fprintf(f, "; %s\n%s = ", k->doc, k->key);
        switch (k->type) {
        case T_DOUBLE: fprintf(f, "%.15g\n", *(const double *)base / k->scale); break;
        case T_INT: fprintf(f, "%d\n", *(const int *)base); break;
        case T_VEC3:
            fprintf(f, "%.15g,%.15g,%.15g\n", ((const double *)base)[0] / k->scale,
                    ((const double *)base)[1] / k->scale, ((const double *)base)[2] / k->scale);
            break;
        case T_ORIGIN:
            if (c->nav.use_origin)
                fprintf(f, "%.12f,%.12f\n", c->nav.origin_latitude / DEG,
                        c->nav.origin_longitude / DEG);
            else
                fprintf(f, "first_fix\n");
            break;
        }
    }
}

uint64_t smooth_config_hash(const smooth_config_t *c)
{
    char buf[16384];
    FILE *m = fmemopen(buf, sizeof buf, "w");
    uint64_t h = 1469598103934665603ull;
    if (!m) return h;
    smooth_config_print(c, m);
    long n = ftell(m);
    fclose(m);
    for (long i = 0; i < n && i < (long)sizeof buf; i++) {
        h ^= (uint8_t)buf[i];
        h *= 1099511628211ull;
    }
    return h;
}
