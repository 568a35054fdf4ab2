/*
 * ident.c — the bit-identity program: runs the sample files of
 * ident_samples.h through the core (forward, then the RTS pass) and writes
 * what it computed, on the host and on the Cortex-M7 alike (portable C,
 * stdio; on the M7 through semihosting).  tests/m7/ident_compare.py then
 * compares the two byte for byte and names the first differing record and
 * field.  Outputs, per mission, in DIR:
 *   <tag>-fwd-<mission>.bin   the forward records, as the filter stored
 *                             them (AIDNAV_RECORD_SIZE bytes each)
 *   <tag>-smo-<mission>.bin   the smoothed solutions, 124 bytes each
 *                             (the fields of aidnav_solution_t, in order,
 *                             no padding)
 *   <tag>-sum-<mission>.txt   counters and status
 * Usage: host  ident DIR TAG;  M7: DIR and TAG compiled in (IDENT_DIR,
 * IDENT_TAG), the QEMU working directory being the checkout.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "aidnav.h"
#include "aidnav_store_mem.h"
#include "ident_samples.h"

#define MAXREC 16500
#ifdef __arm__
#define BIG __attribute__((section(".bss.m7big.ident")))
#else
#define BIG
#endif
static uint8_t BUF[(size_t)AIDNAV_RECORD_SIZE * MAXREC] BIG;
static aidnav_t NAV;
static FILE *smo;
static long nsmo;

static void put_d(unsigned char **p, double v) { memcpy(*p, &v, 8); *p += 8; }
static int collect(void *ctx, const aidnav_solution_t *s)
{
    unsigned char b[124], *p = b;
    (void)ctx;
    memcpy(p, &s->utime, 8); p += 8;
    put_d(&p, s->north); put_d(&p, s->east); put_d(&p, s->latitude); put_d(&p, s->longitude);
    put_d(&p, s->heading); put_d(&p, s->sigma_north); put_d(&p, s->sigma_east);
    put_d(&p, s->cov_north_east); put_d(&p, s->sigma_heading); put_d(&p, s->compass_error);
    put_d(&p, s->gyro_error); put_d(&p, s->fix_error_north); put_d(&p, s->fix_error_east);
    put_d(&p, s->sigma_compass_error);
    memcpy(p, &s->flags, 4);
    nsmo++;
    return fwrite(b, 1, sizeof b, smo) == sizeof b ? 0 : 1;
}

static int run(const char *dir, const char *tag, const char *name)
{
    char path[512];
    unsigned char ev[4 + IDENT_PAYLOAD];
    aidnav_config_t cfg; aidnav_mem_t m; lkf_storage_t st;
    long nev = 0, refused = 0;
    aidnav_status_t rc;
    FILE *in, *f;
    const aidnav_counters_t *c;
    snprintf(path, sizeof path, "%s/samples-%s.bin", dir, name);
    if (!(in = fopen(path, "rb"))) { printf("ident: %s: cannot open\n", path); return 1; }
    if (fread(ev, 1, 8, in) != 8 || memcmp(ev, IDENT_MAGIC, 8) != 0) {
        printf("ident: %s: not a sample file\n", path); fclose(in); return 1;
    }
    aidnav_config_default(&cfg);
    aidnav_mem_init(&m, BUF, sizeof BUF); st = aidnav_mem_storage(&m);
    if ((rc = aidnav_init(&NAV, &cfg, &st)) != AIDNAV_OK) { printf("ident: init: %s\n", aidnav_status_str(rc)); return 1; }
    while (fread(ev, 1, sizeof ev, in) == sizeof ev) {
        union { aidnav_attitude_in_t a; aidnav_heading_in_t h; aidnav_dvl_in_t d; aidnav_depth_in_t p; aidnav_fix_in_t x; } u;
        memcpy(&u, ev + 4, sizeof u);
        switch (ev[0]) {
        case 0: rc = aidnav_attitude(&NAV, &u.a); break;
        case 1: rc = aidnav_heading(&NAV, &u.h); break;
        case 2: rc = aidnav_dvl(&NAV, &u.d); break;
        case 3: rc = aidnav_depth(&NAV, &u.p); break;
        case 4: rc = aidnav_fix(&NAV, &u.x, NULL); break;
        default: printf("ident: %s: event %ld: unknown kind %u\n", path, nev, ev[0]); fclose(in); return 1;
        }
        refused += rc != AIDNAV_OK;
        nev++;
    }
    fclose(in);
    if ((rc = aidnav_finish(&NAV)) != AIDNAV_OK) { printf("ident: %s: finish: %s\n", name, aidnav_status_str(rc)); return 1; }
    snprintf(path, sizeof path, "%s/%s-fwd-%s.bin", dir, tag, name);
    if (!(f = fopen(path, "wb")) || fwrite(BUF, AIDNAV_RECORD_SIZE, (size_t)m.count, f) != (size_t)m.count || fclose(f) != 0) {
        printf("ident: %s: cannot write\n", path); return 1;
    }
    snprintf(path, sizeof path, "%s/%s-smo-%s.bin", dir, tag, name);
    if (!(smo = fopen(path, "wb"))) { printf("ident: %s: cannot write\n", path); return 1; }
    nsmo = 0;
    rc = aidnav_smooth(&NAV, collect, NULL);
    if (fclose(smo) != 0 || rc != AIDNAV_OK) { printf("ident: %s: smooth: %s\n", name, aidnav_status_str(rc)); return 1; }
    c = aidnav_counters(&NAV);
    snprintf(path, sizeof path, "%s/%s-sum-%s.txt", dir, tag, name);
    if (!(f = fopen(path, "w"))) { printf("ident: %s: cannot write\n", path); return 1; }
    fprintf(f, "events %ld refused %ld records %lu smoothed %ld fixes_used %lu fixes_rejected %lu recoveries %lu inflations %lu gaps %lu\n",
            nev, refused, (unsigned long)m.count, nsmo, (unsigned long)c->fixes_used, (unsigned long)c->fixes_rejected,
            (unsigned long)c->gate_recoveries, (unsigned long)c->inflations, (unsigned long)c->gaps);
    fclose(f);
    printf("ident %s %s: %ld events, %lu records, %ld smoothed\n", tag, name, nev, (unsigned long)m.count, nsmo);
    return 0;
}

int main(int argc, char **argv)
{
    static const char *names[] = {IDENT_MISSIONS};
    const char *dir, *tag;
    int k, bad = 0;
#if defined(IDENT_DIR) && defined(IDENT_TAG)
    (void)argc; (void)argv;
    dir = IDENT_DIR; tag = IDENT_TAG;
#else
    if (argc != 3) { fprintf(stderr, "usage: ident DIR TAG\n"); return 2; }
    dir = argv[1]; tag = argv[2];
#endif
    for (k = 0; k < IDENT_NMISSIONS; k++) bad += run(dir, tag, names[k]);
    return bad;
}
