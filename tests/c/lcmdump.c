/*
 * lcmdump — test helper: read an LCM log with src/common/lcmlog.c and print every
 * event decoded with the lcm-gen C code, one line each, for the Python tests
 * (round trip Python-encoded -> C-decoded, reader offsets).
 *
 *   lcmdump LOG
 *   bad OFFSET LENGTH REASON                      a skipped span
 *   ev OFFSET CHANNEL DATA_LEN utime=... f=...    an input type, fields %.17g
 *   nav OFFSET CHANNEL DATA_LEN utime=... kind=... (every nav_t field)
 *   raw OFFSET CHANNEL DATA_LEN                   anything else / refused
 * Exit 0, or 1 when the log cannot be read.
 */
#include <inttypes.h>
#include <stdio.h>
#include <string.h>

#include "lcmlog.h"
#include "smooth_decode.h"
#include "aidnav_nav_t.h"

static const char *const chan[SK_N] = {"ATTITUDE", "DEPTH", "DVL", "HEADING", "POSITION_FIX"};

static void on_bad(void *ctx, const char *path, uint64_t off, uint64_t len, const char *why)
{
    (void)ctx; (void)path;
    printf("bad %" PRIu64 " %" PRIu64 " %s\n", off, len, why);
}

static lcmlog_t lg;

int main(int argc, char **argv)
{
    if (argc != 2) { fprintf(stderr, "usage: lcmdump LOG\n"); return 2; }
    if (lcmlog_open(&lg, argv[1], on_bad, NULL) != 0) { fprintf(stderr, "%s\n", lg.err); return 1; }
    lcmlog_event_t ev;
    int r;
    while ((r = lcmlog_next(&lg, &ev)) == 1) {
        int k;
        for (k = 0; k < SK_N; k++) if (strcmp(ev.channel, chan[k]) == 0) break;
        smooth_raw_t raw;
        if (k < SK_N && ev.data && smooth_decode(k, ev.data, (int)ev.data_len, &raw) == (int)ev.data_len) {
            printf("ev %" PRIu64 " %s %u utime=%" PRId64, ev.offset, ev.channel, ev.data_len, raw.utime);
            for (int i = 0; i < 6; i++) printf(" v%d=%.17g", i, raw.v[i]);
            printf(" flag=%d\n", raw.flag);
            continue;
        }
        aidnav_nav_t m;
        if (strncmp(ev.channel, "NAV_", 4) == 0 && ev.data &&
            aidnav_nav_t_decode(ev.data, 0, (int)ev.data_len, &m) == (int)ev.data_len) {
            printf("nav %" PRIu64 " %s %u utime=%" PRId64 " kind=%d latitude_deg=%.17g"
                   " longitude_deg=%.17g depth_m=%.17g north_m=%.17g east_m=%.17g"
                   " origin_latitude_deg=%.17g origin_longitude_deg=%.17g roll_rad=%.17g"
                   " pitch_rad=%.17g heading_rad=%.17g sigma_north_m=%.17g sigma_east_m=%.17g"
                   " sigma_heading_rad=%.17g compass_error_rad=%.17g gyro_error_rad_s=%.17g"
                   " fix_error_north_m=%.17g fix_error_east_m=%.17g flags=%d\n",
                   ev.offset, ev.channel, ev.data_len, m.utime, m.kind, m.latitude_deg,
                   m.longitude_deg, m.depth_m, m.north_m, m.east_m, m.origin_latitude_deg,
                   m.origin_longitude_deg, m.roll_rad, m.pitch_rad, m.heading_rad,
                   m.sigma_north_m, m.sigma_east_m, m.sigma_heading_rad, m.compass_error_rad,
                   m.gyro_error_rad_s, m.fix_error_north_m, m.fix_error_east_m, m.flags);
            continue;
        }
        printf("raw %" PRIu64 " %s %u\n", ev.offset, ev.channel, ev.data_len);
    }
    if (r < 0) { fprintf(stderr, "%s\n", lg.err); return 1; }
    printf("end events=%" PRIu64 " bad_spans=%" PRIu64 " bad_bytes=%" PRIu64 "\n", lg.events,
           lg.bad_spans, lg.bad_bytes);
    return 0;
}
