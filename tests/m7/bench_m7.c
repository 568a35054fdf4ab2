/*
 * bench_m7.c — the core on the emulated Cortex-M7: guest instructions per
 * API call (per filter step of sensor calls, per smoothed record) and the
 * stack high-water of every API call, on the missions of the bit-identity
 * check (samples written by the host, read over semihosting into RAM first).
 *
 * Instructions: run under `qemu-system-arm -icount shift=S`: virtual time
 * advances 2^S ns per guest instruction, the CMSDK dual timer counts
 * virtual time, m7_ticks_per_insn() is measured at start on a loop of known
 * length (m7_board.c), so clock differences / ticks_per_insn are guest
 * instructions (QEMU models no cycles: instructions, not cycles).  Each
 * figure includes the call's own overhead and one clock read (measured
 * here as "clock_overhead" and subtracted).
 *
 * Stack: a separate pass.  The main stack is painted once; before each call
 * the region the previous call dirtied is painted again, after it the
 * deepest written word below the caller's sp is found: the bytes the call
 * used, including its return address and everything it called.
 *
 * Output: lines "BENCH <key> <value>" (tests/m7/bench_m7.py makes the JSON).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "aidnav.h"
#include "aidnav_store_mem.h"
#include "ident_samples.h"
#include "m7_board.h"

#define MAXREC 16500
#define MAXEV 110000
static uint8_t BUF[(size_t)AIDNAV_RECORD_SIZE * MAXREC] __attribute__((section(".bss.m7big.buf")));
static uint8_t EV[(size_t)MAXEV * (4 + IDENT_PAYLOAD)] __attribute__((section(".bss.m7big.ev")));
static aidnav_t NAV;
static long NEV;

enum { K_ATT, K_HDG, K_DVL, K_DEP, K_FIX, K_INIT, K_SOL, K_SOLNOW, K_FINISH, K_SMOOTH, K_N };
static const char *KNAME[K_N] = {"attitude", "heading", "dvl", "depth", "fix", "init", "solution",
                                 "solution_now", "finish", "smooth"};
static uint64_t ticks[K_N], calls[K_N];
static size_t stack_max[K_N];
static int stack_mode;

/* ---- stack measurement ---- */
extern uint32_t __m7_stack_limit[];
#define PAINT 0x5ae1c0d3u
#define WINDOW 16384u
static uintptr_t dirty_lo;                     /* lowest word written since the last paint */
static inline uintptr_t get_sp(void) { uintptr_t sp; __asm__ volatile("mov %0, sp" : "=r"(sp)); return sp; }
/* Paints [lo, hi) below the caller's sp: must not touch a stack of its own
 * (naked, registers only). */
__attribute__((naked, noinline)) static void paint(uintptr_t lo, uintptr_t hi)
{
    (void)lo; (void)hi;
    __asm__ volatile(
        "ldr r2, =0x5ae1c0d3\n"
        "1: cmp r0, r1\n"
        "bhs 2f\n"
        "str r2, [r0], #4\n"
        "b 1b\n"
        "2: bx lr\n"
        ".ltorg\n");
}
static size_t scan(uintptr_t sp0)
{
    const uintptr_t limit = (uintptr_t)__m7_stack_limit;
    const uint32_t *p = (const uint32_t *)(sp0 - WINDOW > limit ? sp0 - WINDOW : limit);
    if ((uintptr_t)p > limit && *p != PAINT) p = (const uint32_t *)limit;    /* beyond the window */
    while ((uintptr_t)p < sp0 && *p == PAINT) p++;
    dirty_lo = (uintptr_t)p;
    return (size_t)(sp0 - (uintptr_t)p);
}

/* One API call, timed (pass 1) or its stack measured (pass 2). */
#define CALL(kind, expr)                                                          \
    do {                                                                          \
        if (stack_mode) {                                                         \
            const uintptr_t sp0_ = get_sp();                                      \
            size_t u_;                                                            \
            paint(dirty_lo, sp0_);                                                \
            rc = (expr);                                                          \
            u_ = scan(sp0_);                                                      \
            if (u_ > stack_max[kind]) stack_max[kind] = u_;                       \
        } else {                                                                  \
            const uint64_t t0_ = m7_clock();                                      \
            rc = (expr);                                                          \
            ticks[kind] += m7_clock() - t0_;                                      \
        }                                                                         \
        calls[kind]++;                                                            \
    } while (0)

static long nsmo;
static int count_cb(void *ctx, const aidnav_solution_t *s) { (void)ctx; (void)s; nsmo++; return 0; }
static aidnav_status_t nop(void) { return AIDNAV_OK; }

static int load(const char *name)
{
    char path[256];
    FILE *f;
    size_t n;
    snprintf(path, sizeof path, "%s/samples-%s.bin", IDENT_DIR, name);
    if (!(f = fopen(path, "rb"))) { printf("bench: %s: cannot open\n", path); return 1; }
    if (fread(EV, 1, 8, f) != 8 || memcmp(EV, IDENT_MAGIC, 8) != 0) { printf("bench: %s: not a sample file\n", path); return 1; }
    n = fread(EV, 1, sizeof EV, f);
    fclose(f);
    if (n == sizeof EV) { printf("bench: %s: more than %d events\n", path, MAXEV); return 1; }
    NEV = (long)(n / (4 + IDENT_PAYLOAD));
    return 0;
}

static int mission(const char *name)
{
    aidnav_config_t cfg; aidnav_mem_t m; lkf_storage_t st; aidnav_solution_t sol;
    aidnav_status_t rc;
    long i, refused = 0;
    aidnav_config_default(&cfg);
    aidnav_mem_init(&m, BUF, sizeof BUF); st = aidnav_mem_storage(&m);
    CALL(K_INIT, aidnav_init(&NAV, &cfg, &st));
    if (rc != AIDNAV_OK) return 1;
    for (i = 0; i < NEV; i++) {
        const uint8_t *e = EV + (size_t)i * (4 + IDENT_PAYLOAD);
        union { aidnav_attitude_in_t a; aidnav_heading_in_t h; aidnav_dvl_in_t d; aidnav_depth_in_t p; aidnav_fix_in_t x; } u;
        memcpy(&u, e + 4, sizeof u);
        switch (e[0]) {
        case 0: CALL(K_ATT, aidnav_attitude(&NAV, &u.a)); break;
        case 1:
            CALL(K_HDG, aidnav_heading(&NAV, &u.h));
            if (NAV.initialised) {                  /* what an onboard consumer reads at 10 Hz */
                CALL(K_SOL, aidnav_solution(&NAV, &sol));
                CALL(K_SOLNOW, aidnav_solution_now(&NAV, &sol));
            }
            break;
        case 2: CALL(K_DVL, aidnav_dvl(&NAV, &u.d)); break;
        case 3: CALL(K_DEP, aidnav_depth(&NAV, &u.p)); break;
        case 4: CALL(K_FIX, aidnav_fix(&NAV, &u.x, NULL)); break;
        default: printf("bench: event %ld: kind %u\n", i, e[0]); return 1;
        }
        refused += rc != AIDNAV_OK;
    }
    CALL(K_FINISH, aidnav_finish(&NAV));
    if (rc != AIDNAV_OK) return 1;
    nsmo = 0;
    CALL(K_SMOOTH, aidnav_smooth(&NAV, count_cb, NULL));
    if (rc != AIDNAV_OK || refused) { printf("bench: %s: status %d, %ld refused\n", name, (int)rc, refused); return 1; }
    printf("BENCH %s.steps %lu\n", name, (unsigned long)NAV.count.steps);
    printf("BENCH %s.records %lu\n", name, (unsigned long)aidnav_record_count(&NAV));
    printf("BENCH %s.smoothed %ld\n", name, nsmo);
    return 0;
}

int main(void)
{
    static const char *names[] = {IDENT_MISSIONS};
    uint64_t t0, ovh;
    aidnav_status_t rc;
    double tpi;
    int m, k, i;
    m7_clock_init();
    tpi = m7_ticks_per_insn();
    printf("BENCH ticks_per_insn %.6f\n", tpi);
    if (tpi <= 0.0) { printf("bench: no instruction clock (run under qemu -icount)\n"); return 1; }
    /* the cost of an empty CALL: subtracted from every timed call */
    t0 = m7_clock();
    for (i = 0; i < 1000; i++) { const uint64_t a = m7_clock(); rc = nop(); ticks[0] += m7_clock() - a; }
    (void)t0;
    ovh = ticks[0] / 1000;
    printf("BENCH clock_overhead_insn %.1f\n", (double)ovh / tpi);
    for (m = 0; m < IDENT_NMISSIONS; m++) {
        if (load(names[m])) return 1;
        for (stack_mode = 0; stack_mode < 2; stack_mode++) {
            memset(ticks, 0, sizeof ticks); memset(calls, 0, sizeof calls);
            if (stack_mode) { paint((uintptr_t)__m7_stack_limit, get_sp() - 64); dirty_lo = (uintptr_t)__m7_stack_limit; }
            if (mission(names[m])) return 1;
            for (k = 0; k < K_N; k++) {
                if (!calls[k]) continue;
                if (!stack_mode)
                    printf("BENCH %s.insn.%s %.1f %lu\n", names[m], KNAME[k],
                           ((double)ticks[k] - (double)ovh * (double)calls[k]) / tpi, (unsigned long)calls[k]);
            }
        }
    }
    for (k = 0; k < K_N; k++) printf("BENCH stack.%s %lu\n", KNAME[k], (unsigned long)stack_max[k]);
    (void)rc;
    return 0;
}
