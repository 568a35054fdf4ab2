/*
 * smooth_export.c — the exports of aidnav-smooth, streamed epoch by epoch
 * (constant memory), each written to "NAME.partial" and renamed into place
 * only when the run succeeds, so a failed run leaves nothing that looks
 * complete.
 *
 *  CSV      header row, SI units (angles rad, lat/lon deg as in nav_t), one
 *           row per epoch.
 *  SBET     Applanix SBET: 17 little-endian float64 per record, no header:
 *           time, lat, lon (rad), altitude (m, = -depth), velocity north,
 *           east, down (m/s: the DVL dead-reckoning velocity and the depth
 *           rate), roll, pitch, platform heading, wander angle (rad; 0, so
 *           platform heading = true heading), acceleration x, y, z (m/s^2:
 *           not observed by this sensor set, written as 0), angular rate x,
 *           y, z (rad/s, MRU body rates).
 *           Time: GPS seconds of the week in which the mission starts,
 *           GPS = UTC + leap_seconds (18 s since 2017-01-01; configurable).
 *           It keeps counting past 604800 when a mission crosses a week
 *           boundary.  The altitude is -depth (m, up, from the sea
 *           surface), not an ellipsoidal height.  Sidecars: SBET.json (GPS
 *           week, datum, axes) and a POSPac-style export log X.export.log
 *           (the lines NOAA's Kluster reads: get_export_info_from_log in
 *           noaa-ocs-hydrography/drivers, HSTB/drivers/sbet.py).
 *  smrmsg   beside the SBET (X.sbet -> X.smrmsg): 10 float64 per record:
 *           time, north/east/down position RMS (m; down = depth_sigma_m),
 *           north/east/down velocity RMS (m/s; the DVL white sigma), roll,
 *           pitch, heading RMS in ARC-MINUTES (roll/pitch = the MRU white
 *           sigma).  Units as POSPac writes them and as Kluster's reader
 *           takes them (HSTB/drivers/sbet.py, _smrmsg_convert: columns 7-9
 *           "arc minutes", times 1/60 to degrees).
 *  fnv      MB-System navigation (mbprocess NAVFORMAT 9):
 *           yyyy mm dd hh mm ss.ssssss time_d lon lat heading speed depth
 *           roll pitch heave, UTC, degrees, speed in km/h, heave 0.
 *  GeoJSON  one Feature (RFC 7946): a LineString of [lon, lat], or a
 *           MultiLineString cut at every antimeridian crossing (§3.1.9:
 *           the part ends on +-180 at the interpolated crossing and the
 *           next starts on -+180 there); its properties carry per-vertex
 *           arrays (utime, depth, heading, sigmas, flags) in the order and
 *           nesting of the coordinates, so the track can be replayed.  The
 *           vertices wait in an unlinked temporary file (constant memory)
 *           until the close writes the Feature.
 * Layouts, units, axes and the consumers checked: docs/EXPORTS.md.
 */
#include "smooth_export.h"

#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

/* The streamed files are this process's own (one thread writes them):
 * glibc's unlocked stdio skips a lock per record. */
#if defined(__GLIBC__)
#define FWRITE fwrite_unlocked
#else
#define FWRITE fwrite
#endif

#define RAD2DEG (180.0 / M_PI)
#define RAD2ARCMIN (60.0 * 180.0 / M_PI)
#define GPS_EPOCH_UNIX 315964800LL      /* 1980-01-06T00:00:00Z */
#define WEEK_S 604800LL

enum { X_CSV, X_SBET, X_SMR, X_FNV, X_GEO, X_JSON, X_LOG };

void smooth_smrmsg_path(const char *sbet, char *out, size_t n)
{
    size_t len = strlen(sbet);
    if (len > 5 && strcmp(sbet + len - 5, ".sbet") == 0)
        snprintf(out, n, "%.*s.smrmsg", (int)(len - 5), sbet);
    else
        snprintf(out, n, "%s.smrmsg", sbet);
}

void smooth_export_log_path(const char *sbet, char *out, size_t n)
{
    size_t len = strlen(sbet);
    if (len > 5 && strcmp(sbet + len - 5, ".sbet") == 0)
        snprintf(out, n, "%.*s.export.log", (int)(len - 5), sbet);
    else
        snprintf(out, n, "%s.export.log", sbet);
}

/* The streamed files are written in 256 kB blocks, not stdio's 4 kB: the
 * buffers of one export object at a time (aidnav-smooth has one), taken at
 * its open and given back by its close or abort; another object opened
 * meanwhile gets stdio's default buffers. */
static char io_bufs[X_GEO + 1][256 << 10];
static const smooth_export_t *io_owner;

static FILE *open_one(smooth_export_t *x, int slot, const char *path, const char *mode)
{
    snprintf(x->final_[slot], sizeof x->final_[slot], "%s", path);
    snprintf(x->tmp[slot], sizeof x->tmp[slot], "%s.partial", path);
    FILE *f = fopen(x->tmp[slot], mode);
    if (!f) snprintf(x->err, sizeof x->err, "%s: cannot create: %s", x->tmp[slot], strerror(errno));
    else if (slot <= X_GEO && io_owner == x) setvbuf(f, io_bufs[slot], _IOFBF, sizeof io_bufs[slot]);
    return f;
}

int smooth_export_open(smooth_export_t *x, const smooth_config_t *c)
{
    for (int i = 0; i < SMOOTH_EXPORT_FILES; i++) x->tmp[i][0] = x->final_[i][0] = 0;
    x->count = 0;
    x->err[0] = 0;
    x->sigma_velocity = c->nav.model.dvl_white_sigma;
    x->sigma_roll_pitch = c->nav.model.rp_white_sigma;
    x->sigma_depth = c->depth_sigma;
    x->leap_seconds = c->leap_seconds;
    x->rate_hz = c->rate_hz;
    if (!io_owner) io_owner = x;
    if (x->csv) {
        if (!(x->fcsv = open_one(x, X_CSV, x->csv, "w"))) return -1;
        fprintf(x->fcsv, "utime,latitude_deg,longitude_deg,depth_m,north_m,east_m,heading_rad,"
                "roll_rad,pitch_rad,sigma_north_m,sigma_east_m,sigma_heading_rad,"
                "compass_error_rad,gyro_error_rad_s,fix_error_north_m,fix_error_east_m,flags\n");
    }
    if (x->sbet) {
        char smr[1100];
        smooth_smrmsg_path(x->sbet, smr, sizeof smr);
        if (!(x->fsbet = open_one(x, X_SBET, x->sbet, "wb"))) return -1;
        if (!(x->fsmr = open_one(x, X_SMR, smr, "wb"))) return -1;
        char side[1200];
        snprintf(side, sizeof side, "%s.json", x->sbet);
        if (!(x->fjson = open_one(x, X_JSON, side, "w"))) return -1;
        smooth_export_log_path(x->sbet, side, sizeof side);
        if (!(x->flog = open_one(x, X_LOG, side, "w"))) return -1;
    }
    if (x->fnv && !(x->ffnv = open_one(x, X_FNV, x->fnv, "w"))) return -1;
    x->geo_vertices = x->geo_cuts = 0;
    if (x->geojson) {
        if (!(x->fgeo = open_one(x, X_GEO, x->geojson, "w"))) return -1;
        /* the vertices until the close: a file without a name (removed
         * however the run ends) beside the output */
        char vt[sizeof x->tmp[0] + 2];
        snprintf(vt, sizeof vt, "%s.v", x->tmp[X_GEO]);
        if (!(x->fgeov = fopen(vt, "w+b"))) {
            snprintf(x->err, sizeof x->err, "%.1101s: cannot create: %.60s", vt, strerror(errno));
            return -1;
        }
        unlink(vt);
    }
    return 0;
}

static void put_le(FILE *f, const double *v, int n)
{
    /* little-endian float64 regardless of the host */
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    FWRITE(v, 8, (size_t)n, f);
#else
    uint8_t b[17 * 8];
    for (int i = 0; i < n; i++) {
        uint64_t u;
        memcpy(&u, &v[i], 8);
        for (int j = 0; j < 8; j++) b[i * 8 + j] = (uint8_t)(u >> (8 * j));
    }
    FWRITE(b, 8, (size_t)n, f);
#endif
}

/*
 * Fixed-point decimal with `dec` decimals, as printf("%.*f") but about ten
 * times faster (the CSV is most of the output time of a long mission):
 * the value is rounded once, llround(v * 10^dec), then printed as an
 * integer.  Ties can round differently from printf's exact-binary rounding
 * in the last digit; the CSV is defined by this function.  Values too large
 * for the integer path and non-finite ones go through snprintf.
 * The rounding is llround's (halves away from zero) computed inline: below
 * 9e15 < 2^53 the truncation and the remainder sc - trunc(sc) are exact.
 * The digits go straight to their places, two at a time: the integer part
 * (at least one digit), then exactly `dec` decimals (issue 17: the
 * digit-by-digit copies were the CSV's largest cost).
 */
static const char d2[] = "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
                         "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
                         "8081828384858687888990919293949596979899";

static char *put_fixed(char *p, double v, int dec)
{
    static const double p10[] = {1, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12};
    static const unsigned long long p10u[] = {1ull, 10ull, 100ull, 1000ull, 10000ull, 100000ull,
                                              1000000ull, 10000000ull, 100000000ull, 1000000000ull,
                                              10000000000ull, 100000000000ull, 1000000000000ull,
                                              10000000000000ull, 100000000000000ull,
                                              1000000000000000ull, 10000000000000000ull};
    double sc = v * p10[dec];
    if (!isfinite(sc) || fabs(sc) >= 9e15) return p + sprintf(p, "%.*f", dec, v);
    long long n = (long long)sc;   /* truncated toward zero, exact */
    const double rest = sc - (double)n;
    if (rest >= 0.5) n++;
    else if (rest <= -0.5) n--;
    if (n < 0) {
        *p++ = '-';
        n = -n;
    } else if (n == 0 && signbit(v) && sc <= -0.5) {
        *p++ = '-';
    }
    const unsigned long long u = (unsigned long long)n;
    unsigned long long ip = u / p10u[dec], fp = u % p10u[dec];
    int nd = 1;
    while (nd < 16 && ip >= p10u[nd]) nd++;
    char *q = p + nd;
    p = q;
    while (ip >= 100) {
        const unsigned r = (unsigned)(ip % 100);
        ip /= 100;
        q -= 2;
        memcpy(q, d2 + 2 * r, 2);
    }
    if (ip >= 10) {
        q -= 2;
        memcpy(q, d2 + 2 * ip, 2);
    } else {
        *--q = (char)('0' + ip);
    }
    if (dec > 0) {
        *p++ = '.';
        q = p + dec;
        p = q;
        int k = dec;
        if (k > 8) {              /* the last 8 decimals in 32-bit arithmetic */
            uint32_t lo = (uint32_t)(fp % 100000000u);
            fp /= 100000000u;
            for (int i = 0; i < 4; i++) {
                q -= 2;
                memcpy(q, d2 + 2 * (lo % 100), 2);
                lo /= 100;
            }
            k -= 8;
        }
        uint32_t f32 = (uint32_t)fp;   /* < 10^8 */
        for (; k >= 2; k -= 2) {
            q -= 2;
            memcpy(q, d2 + 2 * (f32 % 100), 2);
            f32 /= 100;
        }
        if (k) *--q = (char)('0' + f32);
    }
    return p;
}

/* Decimal integers, as printf's %llu / %lld (the CSV's utime and flags:
 * two sprintf calls were a fifth of its formatting time). */
static char *put_u64(char *p, unsigned long long u)
{
    char tmp[24], *q = tmp + sizeof tmp;
    while (u >= 100) {
        q -= 2;
        memcpy(q, d2 + 2 * (u % 100), 2);
        u /= 100;
    }
    if (u >= 10) {
        q -= 2;
        memcpy(q, d2 + 2 * u, 2);
    } else {
        *--q = (char)('0' + u);
    }
    const size_t n = (size_t)(tmp + sizeof tmp - q);
    memcpy(p, q, n);
    return p + n;
}

static char *put_i64(char *p, int64_t v)
{
    if (v < 0) {
        *p++ = '-';
        return put_u64(p, 0ull - (unsigned long long)v);
    }
    return put_u64(p, (unsigned long long)v);
}

static double wrap_pi(double a)
{
    a = fmod(a + M_PI, 2.0 * M_PI);
    if (a < 0) a += 2.0 * M_PI;
    return a - M_PI;
}

int smooth_export_epoch(smooth_export_t *x, const smooth_epoch_t *e)
{
    double lat = e->latitude * RAD2DEG, lon = e->longitude * RAD2DEG;
    if (x->fcsv) {
        /* resolution: 1e-9 deg (0.1 mm), 0.1 mm, 1e-7 rad, 1e-11 rad/s */
        char line[512], *p = line;
        p = put_i64(p, e->utime);
        const double v[15] = {lat, lon, e->depth, e->north, e->east, e->heading, e->roll,
                              e->pitch, e->sigma_north, e->sigma_east, e->sigma_heading,
                              e->compass_error, e->gyro_error, e->fix_error_north,
                              e->fix_error_east};
        static const int dec[15] = {9, 9, 4, 4, 4, 7, 7, 7, 4, 4, 7, 7, 11, 4, 4};
        for (int i = 0; i < 15; i++) {
            *p++ = ',';
            p = put_fixed(p, v[i], dec[i]);
        }
        *p++ = ',';
        p = put_u64(p, e->flags);
        *p++ = '\n';
        FWRITE(line, 1, (size_t)(p - line), x->fcsv);
    }
    if (x->fsbet) {
        /* GPS time: integer microseconds first, then seconds of the start week */
        int64_t gps_us = e->utime + ((int64_t)x->leap_seconds - GPS_EPOCH_UNIX) * 1000000LL;
        if (x->count == 0) {
            x->gps_week = (int)(gps_us >= 0 ? gps_us / (WEEK_S * 1000000LL)
                                            : -((-gps_us + WEEK_S * 1000000LL - 1) / (WEEK_S * 1000000LL)));
            x->week_start_us = (int64_t)x->gps_week * WEEK_S * 1000000LL;
        }
        double t = (double)(gps_us - x->week_start_us) * 1e-6;
        double rec[17] = {t, e->latitude, e->longitude, -e->depth,
                          e->velocity[0], e->velocity[1], e->velocity[2],
                          e->roll, e->pitch, wrap_pi(e->heading), 0.0,
                          0.0, 0.0, 0.0, e->rate[0], e->rate[1], e->rate[2]};
        put_le(x->fsbet, rec, 17);
        /* attitude RMS in arc-minutes (POSPac's unit; Kluster divides by 60) */
        double rms[10] = {t, e->sigma_north, e->sigma_east, x->sigma_depth,
                          x->sigma_velocity, x->sigma_velocity, x->sigma_velocity,
                          x->sigma_roll_pitch * RAD2ARCMIN, x->sigma_roll_pitch * RAD2ARCMIN,
                          e->sigma_heading * RAD2ARCMIN};
        put_le(x->fsmr, rms, 10);
    }
    if (x->ffnv) {
        time_t sec = (time_t)(e->utime >= 0 ? e->utime / 1000000 : (e->utime - 999999) / 1000000);
        double frac = (double)(e->utime - (int64_t)sec * 1000000) * 1e-6;
        struct tm tm;
        gmtime_r(&sec, &tm);
        double speed_kmh = hypot(e->velocity[0], e->velocity[1]) * 3.6;
        fprintf(x->ffnv, "%04d %02d %02d %02d %02d %09.6f\t%.6f\t%.9f\t%.9f\t%.3f\t%.3f\t%.3f\t"
                "%.3f\t%.3f\t%.3f\n",
                tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min,
                tm.tm_sec + frac, (double)e->utime * 1e-6, lon, lat, e->heading * RAD2DEG,
                speed_kmh, e->depth, e->roll * RAD2DEG, e->pitch * RAD2DEG, 0.0);
    }
    if (x->fgeo) {
        smooth_geo_vertex_t v = {lon, lat, e->depth, e->heading, e->sigma_north, e->sigma_east,
                                 e->sigma_heading, e->utime, e->flags, x->geo_vertices == 0};
        if (x->geo_vertices > 0 && fabs(lon - x->geo_prev.lon) > 180.0) {
            /* the shorter way crosses the antimeridian: cut there */
            const smooth_geo_vertex_t *a = &x->geo_prev;
            const double dl = lon - a->lon;
            const double lon2 = a->lon + (dl > 0 ? dl - 360.0 : dl + 360.0);   /* unwrapped */
            const double edge = lon2 > a->lon ? 180.0 : -180.0;
            const double w = (edge - a->lon) / (lon2 - a->lon);
            smooth_geo_vertex_t c;
#define GLIN(f) c.f = a->f + w * (v.f - a->f)
            GLIN(lat); GLIN(depth); GLIN(sigma_north); GLIN(sigma_east); GLIN(sigma_heading);
#undef GLIN
            c.heading = a->heading + w * wrap_pi(v.heading - a->heading);
            if (c.heading < 0) c.heading += 2.0 * M_PI;
            if (c.heading >= 2.0 * M_PI) c.heading -= 2.0 * M_PI;
            c.utime = a->utime + llround(w * (double)(v.utime - a->utime));
            c.flags = v.flags;
            c.lon = edge;
            c.part_start = 0;
            if (fwrite(&c, sizeof c, 1, x->fgeov) != 1) goto geo_err;
            c.lon = -edge;
            c.part_start = 1;
            if (fwrite(&c, sizeof c, 1, x->fgeov) != 1) goto geo_err;
            x->geo_vertices += 2;
            x->geo_cuts++;
        }
        if (fwrite(&v, sizeof v, 1, x->fgeov) != 1) goto geo_err;
        x->geo_vertices++;
        x->geo_prev = v;
    }
    if (x->count == 0) x->first_utime = e->utime;
    x->last_utime = e->utime;
    x->count++;
    return 0;
geo_err:
    snprintf(x->err, sizeof x->err, "%s: write error (its vertices): %s", x->tmp[X_GEO],
             strerror(errno));
    return -1;
}

/* One per-vertex array (field < 0: the coordinates) in the nesting of the
 * geometry: [a, b, ...] for a LineString, [[a, ...], [b, ...]] for a
 * MultiLineString. */
static int geo_array(smooth_export_t *x, int field, int multi)
{
    FILE *f = x->fgeo;
    smooth_geo_vertex_t v;
    uint64_t n = 0;
    rewind(x->fgeov);
    fputs(multi ? "[[" : "[", f);
    while (fread(&v, sizeof v, 1, x->fgeov) == 1) {
        if (n > 0) {
            if (multi && v.part_start) fputs("],\n   [", f);
            else if (field < 0 || n % 8 == 0) fputs(",\n   ", f);
            else fputs(", ", f);
        }
        switch (field) {
        case -1: fprintf(f, "[%.9f, %.9f]", v.lon, v.lat); break;
        case 0: fprintf(f, "%" PRId64, v.utime); break;
        case 1: fprintf(f, "%.4f", v.depth); break;
        case 2: fprintf(f, "%.7f", v.heading); break;
        case 3: fprintf(f, "%.4f", v.sigma_north); break;
        case 4: fprintf(f, "%.4f", v.sigma_east); break;
        case 5: fprintf(f, "%.7f", v.sigma_heading); break;
        default: fprintf(f, "%" PRIu32, v.flags); break;
        }
        n++;
    }
    fputs(multi ? "]]" : "]", f);
    if (ferror(x->fgeov) || n != x->geo_vertices) {
        snprintf(x->err, sizeof x->err, "%s: cannot read back its vertices (%" PRIu64 " of %" PRIu64
                 ")", x->tmp[X_GEO], n, x->geo_vertices);
        return -1;
    }
    return 0;
}

/* The GeoJSON document: the Feature's properties (per-vertex arrays), then
 * its geometry. */
static int geo_write(smooth_export_t *x)
{
    static const char *const names[] = {"utime", "depth_m", "heading_rad", "sigma_north_m",
                                        "sigma_east_m", "sigma_heading_rad", "flags"};
    const int multi = x->geo_cuts > 0;
    FILE *f = x->fgeo;
    fprintf(f, "{\"type\": \"FeatureCollection\", \"features\": [{\"type\": \"Feature\",\n"
            " \"properties\": {\"name\": \"aidnav smoothed track\",\n"
            "  \"vertices\": %" PRIu64 ", \"antimeridian_cuts\": %" PRIu64 ",\n"
            "  \"vertex_arrays\": [", x->geo_vertices, x->geo_cuts);
    for (int k = 0; k < 7; k++) fprintf(f, "%s\"%s\"", k ? ", " : "", names[k]);
    fprintf(f, "],\n  \"convention\": \"each name in vertex_arrays is an array in the order and "
            "nesting of the coordinates; utime: UTC microseconds since 1970-01-01; a part after a "
            "cut starts, and the part before it ends, on the antimeridian at the interpolated "
            "crossing (RFC 7946 3.1.9; time, depth, heading and sigmas interpolated there, flags "
            "of the later epoch)\"");
    for (int k = 0; k < 7; k++) {
        fprintf(f, ",\n  \"%s\": ", names[k]);
        if (geo_array(x, k, multi) != 0) return -1;
    }
    fprintf(f, "},\n \"geometry\": {\"type\": \"%s\", \"coordinates\": ",
            multi ? "MultiLineString" : "LineString");
    if (geo_array(x, -1, multi) != 0) return -1;
    fprintf(f, "}}]}\n");
    return 0;
}

static int finish_one(smooth_export_t *x, int slot, FILE **f)
{
    if (!*f) return 0;
    int bad = ferror(*f);
    if (fclose(*f) != 0) bad = 1;
    *f = NULL;
    if (bad) {
        snprintf(x->err, sizeof x->err, "%s: write error: %s", x->tmp[slot], strerror(errno));
        return -1;
    }
    return 0;
}

int smooth_export_close(smooth_export_t *x)
{
    int r = 0;
    if (x->fgeo) {
        const int g = geo_write(x);
        fclose(x->fgeov);
        x->fgeov = NULL;
        if (g != 0) {
            fclose(x->fgeo);
            x->fgeo = NULL;
            return -1;
        }
    }
    r |= finish_one(x, X_CSV, &x->fcsv);
    r |= finish_one(x, X_SBET, &x->fsbet);
    r |= finish_one(x, X_SMR, &x->fsmr);
    r |= finish_one(x, X_FNV, &x->ffnv);
    r |= finish_one(x, X_GEO, &x->fgeo);
    if (io_owner == x) io_owner = NULL;    /* every file with one of its buffers is closed */
    if (r) return -1;
    if (x->fjson) {
        char smr[1100], lg[1100], day[16];
        smooth_smrmsg_path(x->sbet, smr, sizeof smr);
        smooth_export_log_path(x->sbet, lg, sizeof lg);
        /* the date on which the GPS week starts (Sunday 00:00 GPS time) */
        const int64_t ws = x->week_start_us / 1000000 + GPS_EPOCH_UNIX;
        time_t tws = (time_t)ws, t0 = (time_t)(x->first_utime / 1000000);
        struct tm tm;
        gmtime_r(&tws, &tm);
        strftime(day, sizeof day, "%Y-%m-%d", &tm);
        const double ts0 = (double)(x->first_utime + ((int64_t)x->leap_seconds - GPS_EPOCH_UNIX) * 1000000LL -
                                    x->week_start_us) * 1e-6;
        const double ts1 = ts0 + (double)(x->last_utime - x->first_utime) * 1e-6;
        fprintf(x->fjson, "{\"format\": \"Applanix SBET, 17 little-endian float64 per record\",\n"
                " \"time\": \"GPS seconds since the start of gps_week (GPS = UTC + leap_seconds)\",\n"
                " \"gps_week\": %d, \"gps_week_start\": \"%sT00:00:00 GPS\", \"leap_seconds\": %d,\n"
                " \"records\": %" PRIu64 ", \"first_time_s\": %.6f, \"last_time_s\": %.6f,\n"
                " \"datum\": \"WGS84\", \"ellipsoid\": \"WGS 84\",\n"
                " \"latitude_longitude\": \"rad, geodetic WGS84 (the datum of the position fixes)\",\n"
                " \"altitude\": \"-depth: m, positive up, from the sea surface (the depth sensor); "
                "NOT an ellipsoidal height\",\n"
                " \"velocity\": \"x, y, z = north, east, down (m/s): DVL dead-reckoning velocity, "
                "depth rate; wander angle 0\",\n"
                " \"attitude\": \"roll, pitch (rad, MRU), platform heading (rad, true, -pi..pi)\",\n"
                " \"acceleration\": \"not observed: 0\", \"angular_rate\": \"rad/s, MRU body rates x, y, z\",\n"
                " \"smrmsg\": \"%s\", \"smrmsg_units\": \"time s; position RMS m; velocity RMS m/s; "
                "roll, pitch, heading RMS arc-minutes\",\n"
                " \"export_log\": \"%s\"}\n", x->gps_week, day, x->leap_seconds, x->count, ts0, ts1,
                smr, lg);
        if (finish_one(x, X_JSON, &x->fjson) != 0) return -1;
        /* POSPac's EXPORT utility log: Kluster (HSTB/drivers/sbet.py,
         * get_export_info_from_log) reads "Mission date" (m/d/Y: the GPS
         * week from its ISO week), "Output file", "Datum" and "Ellipsoid",
         * each "Name<spaces> : value" */
        gmtime_r(&t0, &tm);
        fprintf(x->flog,
                "--------------------------------------------------------------------------------\n"
                "EXPORT Data Export Utility: aidnav-smooth (POSPac-style export log of its SBET)\n"
                "--------------------------------------------------------------------------------\n"
                "Mission date        : %02d/%02d/%04d\n"
                "Output file         : %s\n"
                "Output Rate Type    : %s\n"
                "Start time          : %.3f\n"
                "End time            : %.3f\n"
                "GPS week            : %d (starts %s 00:00:00 GPS)\n"
                "UTC offset          : %d.000\n"
                "Lat/Lon units       : Radians\n"
                "Height              : -depth from the sea surface (m, up), NOT ellipsoidal\n"
                "Velocity            : north, east, down (m/s), wander angle 0\n"
                "Grid                : None (geographic)\n"
                "Datum               : WGS84\n"
                "Ellipsoid           : WGS 84\n"
                "RMS file            : %s (roll, pitch, heading RMS in arc-minutes)\n"
                "--------------------------------------------------------------------------------\n"
                "Processing completed.\n",
                tm.tm_mon + 1, tm.tm_mday, tm.tm_year + 1900, x->sbet,
                x->rate_hz > 0 ? "Specified Time Interval" : "Every filter epoch", ts0, ts1,
                x->gps_week, day, x->leap_seconds, smr);
        if (finish_one(x, X_LOG, &x->flog) != 0) return -1;
    }
    return 0;
}

int smooth_export_paths(const smooth_export_t *x, char out[][1100], int max)
{
    int n = 0;
    char smr[1100];
    if (x->csv && n < max) snprintf(out[n++], 1100, "%s", x->csv);
    if (x->sbet) {
        smooth_smrmsg_path(x->sbet, smr, sizeof smr);
        if (n < max) snprintf(out[n++], 1100, "%s", x->sbet);
        if (n < max) snprintf(out[n++], 1100, "%s", smr);
        if (n < max) snprintf(out[n++], 1100, "%.1094s.json", x->sbet);
        smooth_export_log_path(x->sbet, smr, sizeof smr);
        if (n < max) snprintf(out[n++], 1100, "%s", smr);
    }
    if (x->fnv && n < max) snprintf(out[n++], 1100, "%s", x->fnv);
    if (x->geojson && n < max) snprintf(out[n++], 1100, "%s", x->geojson);
    return n;
}

int smooth_export_commit(smooth_export_t *x)
{
    for (int i = 0; i < SMOOTH_EXPORT_FILES; i++)
        if (x->tmp[i][0] && rename(x->tmp[i], x->final_[i]) != 0) {
            snprintf(x->err, sizeof x->err, "%s: cannot rename into place: %s", x->final_[i],
                     strerror(errno));
            return -1;
        }
    return 0;
}

void smooth_export_abort(smooth_export_t *x)
{
    FILE **fs[SMOOTH_EXPORT_FILES] = {&x->fcsv, &x->fsbet, &x->fsmr, &x->ffnv, &x->fgeo,
                                      &x->fjson, &x->flog};
    if (x->fgeov) fclose(x->fgeov);
    x->fgeov = NULL;
    for (int i = 0; i < SMOOTH_EXPORT_FILES; i++) {
        if (*fs[i]) fclose(*fs[i]);
        *fs[i] = NULL;
        if (x->tmp[i][0]) unlink(x->tmp[i]);
    }
    if (io_owner == x) io_owner = NULL;
}
