/*
 * ident_gen.c — host: write the sample files of the bit-identity check
 * (ident_samples.h) from the simulated missions of tests/testmission.h.
 * The simulation calls the aidnav_* sample functions; here they are
 * redirected to writers, so no navigator runs and nothing of the core is
 * linked.  Usage: ident_gen DIR  (writes DIR/samples-<mission>.bin)
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "aidnav.h"
#include "ident_samples.h"

static FILE *out;
static void put(unsigned kind, const void *s, size_t n)
{
    unsigned char b[4 + IDENT_PAYLOAD] = {0};
    b[0] = (unsigned char)kind;
    memcpy(b + 4, s, n);
    if (fwrite(b, 1, sizeof b, out) != sizeof b) { perror("ident_gen: write"); exit(1); }
}
static aidnav_status_t w_att(aidnav_t *n, const aidnav_attitude_in_t *s) { (void)n; put(0, s, sizeof *s); return AIDNAV_OK; }
static aidnav_status_t w_hdg(aidnav_t *n, const aidnav_heading_in_t *s) { (void)n; put(1, s, sizeof *s); return AIDNAV_OK; }
static aidnav_status_t w_dvl(aidnav_t *n, const aidnav_dvl_in_t *s)
{
    aidnav_dvl_in_t c;
    (void)n;
    memset(&c, 0, sizeof c);                 /* no padding garbage in the file */
    c.utime = s->utime; memcpy(c.velocity, s->velocity, sizeof c.velocity); c.bottom_lock = s->bottom_lock;
    put(2, &c, sizeof c);
    return AIDNAV_OK;
}
static aidnav_status_t w_dep(aidnav_t *n, const aidnav_depth_in_t *s) { (void)n; put(3, s, sizeof *s); return AIDNAV_OK; }
static aidnav_status_t w_fix(aidnav_t *n, const aidnav_fix_in_t *s, aidnav_fix_result_t *r)
{
    (void)n;
    if (r) memset(r, 0, sizeof *r);
    put(4, s, sizeof *s);
    return AIDNAV_OK;
}
#define aidnav_attitude w_att
#define aidnav_heading w_hdg
#define aidnav_dvl w_dvl
#define aidnav_depth w_dep
#define aidnav_fix w_fix
#include "testmission.h"

int main(int argc, char **argv)
{
    static const char *names[] = {IDENT_MISSIONS};
    static aidnav_t nav;                      /* never touched: the writers ignore it */
    char path[4096];
    int m;
    if (argc != 2) { fprintf(stderr, "usage: ident_gen DIR\n"); return 2; }
    for (m = 0; m < IDENT_NMISSIONS; m++) {
        tm_config_t tc;
        tm_config_default(&tc);
        if (m == 1) {
            tc.duration = 1200; tc.outlier_time = 300; tc.outlier_size = 40;
            tc.jump_time = 600; tc.jump_north = 60; tc.gap_start = 800; tc.gap_len = 120;
            tc.nolock_start = 450; tc.nolock_len = 60;
        }
        snprintf(path, sizeof path, "%s/samples-%s.bin", argv[1], names[m]);
        if (!(out = fopen(path, "wb"))) { perror(path); return 1; }
        fwrite(IDENT_MAGIC, 1, 8, out);
        tm_run(&tc, &nav, NULL, NULL);
        if (fclose(out) != 0) { perror(path); return 1; }
    }
    return 0;
}
