/*
 * fuzz_config.c — aidnav-smooth's INI configuration (src/common/smooth_config.c,
 * inih) on arbitrary text.
 *
 * Invariants:
 *  - smooth_config_load returns 0 or -1; on -1 the error is one non-empty
 *    line that starts with the file's path;
 *  - on 0 the configuration is one the navigator takes (aidnav_config_check,
 *    aidnav_init with a discarding storage), every parameter is finite, and
 *    it survives its own printed form: print, load the print over the
 *    defaults, print again gives the same text and the same hash.
 */
#include <math.h>

#include "fuzz_common.h"
#include "smooth.h"

static char txt1[32768], txt2[32768];
static aidnav_t NAV;

static int w_discard(void *ctx, uint64_t k, const uint8_t *r, size_t n)
{
    (void)ctx; (void)k; (void)r; (void)n;
    return 0;
}

static int r_none(void *ctx, uint64_t k, uint8_t *r, size_t n)
{
    (void)ctx; (void)k; (void)r; (void)n;
    return -1;
}

static size_t print_to(const smooth_config_t *c, char *buf, size_t cap)
{
    FILE *m = fmemopen(buf, cap, "w");
    if (!m) abort();
    smooth_config_print(c, m);
    long n = ftell(m);
    fclose(m);
    FUZZ_CHECK(n > 0 && (size_t)n < cap - 1, "printed config of %ld bytes", n);
    buf[n] = 0;
    return (size_t)n;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char path[64], err[1200];
    fuzz_memfd(0, data, size, path);
    smooth_config_t c;
    smooth_config_default(&c);
    err[0] = 0;
    int r = smooth_config_load(&c, path, err, sizeof err);
    FUZZ_CHECK(r == 0 || r == -1, "returned %d", r);
    if (r != 0) {
        FUZZ_CHECK(err[0] && !strchr(err, '\n'), "error must be one line: \"%s\"", err);
        FUZZ_CHECK(strncmp(err, path, strlen(path)) == 0 && err[strlen(path)] == ':',
                   "error does not start with the path: \"%s\"", err);
        return 0;
    }
    FUZZ_CHECK(aidnav_config_check(&c.nav) == AIDNAV_OK, "accepted a config the core refuses");
    lkf_storage_t st = {NULL, w_discard, r_none, NULL};
    FUZZ_CHECK(aidnav_init(&NAV, &c.nav, &st) == AIDNAV_OK, "aidnav_init refuses it");
    const double *p = (const double *)&c.nav.model;
    for (size_t i = 0; i < sizeof c.nav.model / sizeof(double); i++)
        FUZZ_CHECK(isfinite(p[i]), "model parameter %zu not finite", i);
    FUZZ_CHECK(isfinite(c.reorder_window) && isfinite(c.rate_hz) && isfinite(c.depth_sigma),
               "[smooth] value not finite");
    size_t n1 = print_to(&c, txt1, sizeof txt1);
    char p2[64];
    fuzz_memfd(1, txt1, n1, p2);
    smooth_config_t c2;
    smooth_config_default(&c2);
    FUZZ_CHECK(smooth_config_load(&c2, p2, err, sizeof err) == 0,
               "its own printed form is refused: %s", err);
    print_to(&c2, txt2, sizeof txt2);
    FUZZ_CHECK(strcmp(txt1, txt2) == 0, "print -> load -> print changes the text");
    FUZZ_CHECK(smooth_config_hash(&c) == smooth_config_hash(&c2), "hash changes on reload");
    return 0;
}
