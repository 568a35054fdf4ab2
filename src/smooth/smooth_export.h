/*
 * smooth_export.h — the exports of aidnav-smooth's smoothed navigation
 * (smooth_export.c): CSV, SBET + smrmsg + sidecars, fnv, GeoJSON; layouts,
 * units and consumers in docs/EXPORTS.md.  Fixed-size buffers, nothing grows
 * with the mission.
 */
#ifndef AIDNAV_SMOOTH_EXPORT_H
#define AIDNAV_SMOOTH_EXPORT_H

#include "smooth.h"

/* ---- exports ------------------------------------------------------------ */

/* One output epoch (smoothed, or resampled from smoothed). */
typedef struct {
    int64_t utime;                 /* us, UTC */
    double latitude, longitude;    /* rad */
    double depth;                  /* m, positive down */
    double north, east;            /* m from the origin */
    double heading;                /* rad, true, [0, 2pi) */
    double roll, pitch;            /* rad, MRU (held) */
    double velocity[3];            /* m/s NED: DVL dead reckoning, depth rate */
    double rate[3];                /* rad/s, body, MRU (held) */
    double sigma_north, sigma_east, sigma_heading;    /* m, m, rad */
    double compass_error;          /* rad */
    double gyro_error;             /* rad/s */
    double fix_error_north, fix_error_east;           /* m */
    uint32_t flags;                /* AIDNAV_F_* */
} smooth_epoch_t;

/* One GeoJSON vertex, kept in an unlinked temporary file until the close
 * writes the Feature (the geometry and its per-vertex property arrays). */
typedef struct {
    double lon, lat;               /* deg, lon in [-180, 180] */
    double depth, heading, sigma_north, sigma_east, sigma_heading;
    int64_t utime;
    uint32_t flags;
    uint32_t part_start;           /* 1: the first vertex of a LineString part */
} smooth_geo_vertex_t;

typedef struct {
    const char *csv, *sbet, *fnv, *geojson;  /* NULL: not wanted */
    FILE *fcsv, *fsbet, *fsmr, *ffnv, *fgeo, *fjson, *flog;
#define SMOOTH_EXPORT_FILES 7      /* csv, sbet, smrmsg, fnv, geojson, sbet.json, export log */
    char tmp[SMOOTH_EXPORT_FILES][1100];   /* partial names, renamed on success */
    char final_[SMOOTH_EXPORT_FILES][1100];
    int nfiles;
    uint64_t count;
    int gps_week;                  /* of the first epoch */
    int64_t week_start_us;         /* GPS-epoch utime at which gps_week starts */
    int64_t first_utime, last_utime;   /* UTC utime of the first and last epoch */
    double sigma_velocity, sigma_roll_pitch, sigma_depth;
    int leap_seconds;
    double rate_hz;                /* the output grid (0: every filter epoch) */
    /* GeoJSON: the vertices so far (unlinked temporary), the previous one */
    FILE *fgeov;
    uint64_t geo_vertices, geo_cuts;
    smooth_geo_vertex_t geo_prev;
    char err[1200];
} smooth_export_t;

/* smrmsg file name for an SBET path: "X.sbet" -> "X.smrmsg", else path + ".smrmsg". */
void smooth_smrmsg_path(const char *sbet, char *out, size_t n);
/* POSPac-style export log beside the SBET: "X.sbet" -> "X.export.log", else
 * path + ".export.log" (docs/EXPORTS.md). */
void smooth_export_log_path(const char *sbet, char *out, size_t n);
int smooth_export_open(smooth_export_t *x, const smooth_config_t *c);
int smooth_export_epoch(smooth_export_t *x, const smooth_epoch_t *e);
/* The final path of every file the exports of *x will write (the smrmsg
 * and the SBET's JSON sidecar included): up to SMOOTH_EXPORT_FILES. */
int smooth_export_paths(const smooth_export_t *x, char out[][1100], int max);
/* Finish every file (footers, sidecar), renaming nothing yet.  0 or -1. */
int smooth_export_close(smooth_export_t *x);
/* Rename every finished file into place (after everything else succeeded). */
int smooth_export_commit(smooth_export_t *x);
/* Remove every partial file (after a failure). */
void smooth_export_abort(smooth_export_t *x);

#endif /* AIDNAV_SMOOTH_EXPORT_H */
