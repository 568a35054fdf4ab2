/*
 * m7_board.c — bare-metal runtime for the Cortex-M7 (QEMU mps2-an500):
 * vector table, reset, FPU and MPU set-up, fault handlers that name the
 * fault in one line, exit status through semihosting, and the dual-timer
 * clock.  Linked with newlib + librdimon (semihosting stdio),
 * -nostartfiles; the layout is tests/m7/mps2-an500.ld.
 *
 * Stacks: the program runs on the process stack (PSP, the main stack of the
 * linker script, M7_STACK_SIZE, 64 KB by default), fault handlers on their
 * own handler stack (MSP).  Below the main stack lies a 4 KB MPU region
 * without access: a stack overflow writes into it and takes a MemManage
 * fault whose handler still has a stack, reports "stack overflow" and exits.
 */
#include "m7_board.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

extern uint32_t __m7_guard_start[], __m7_guard_end[], __m7_stack_limit[], __m7_stack_top[],
    __m7_handler_stack_top[];
extern uint32_t __bss_start__[], __bss_end__[], __bss_lo_start[], __bss_lo_end[], __bss_big_start[],
    __bss_big_end[];
extern void __libc_init_array(void);
extern void initialise_monitor_handles(void);
extern int main(void);

#define REG(a) (*(volatile uint32_t *)(a))
#define SCB_CPACR REG(0xE000ED88u)
#define SCB_SHCSR REG(0xE000ED24u)
#define SCB_CFSR REG(0xE000ED28u)
#define SCB_HFSR REG(0xE000ED2Cu)
#define SCB_MMFAR REG(0xE000ED34u)
#define SCB_BFAR REG(0xE000ED38u)
#define MPU_CTRL REG(0xE000ED94u)
#define MPU_RNR REG(0xE000ED98u)
#define MPU_RBAR REG(0xE000ED9Cu)
#define MPU_RASR REG(0xE000EDA0u)
#define DT1_LOAD REG(0x40002000u)
#define DT1_VALUE REG(0x40002004u)
#define DT1_CTRL REG(0x40002008u)

/* ---- semihosting ---- */
static int semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}
static void sh_write0(const char *s) { semihost(0x04, s); }
static void __attribute__((noreturn)) sh_exit(int status)
{
    const uint32_t block[2] = {0x20026u /* ADP_Stopped_ApplicationExit */, (uint32_t)status};
    for (;;) semihost(0x20 /* SYS_EXIT_EXTENDED */, block);
}
void m7_exit(int status)
{
    fflush(NULL);
    sh_exit(status);
}

/* ---- faults: one line, then exit ---- */
static void hex(char *p, uint32_t v) { int i; for (i = 7; i >= 0; i--, v >>= 4) p[i] = "0123456789abcdef"[v & 15u]; }
static void put_hex(char *line, size_t *n, const char *label, uint32_t v)
{
    size_t l = strlen(label);
    memcpy(line + *n, label, l); *n += l;
    hex(line + *n, v); *n += 8;
}
void m7_fault(uint32_t *frame, uint32_t exc_return, uint32_t psp, uint32_t ipsr);
void m7_fault(uint32_t *frame, uint32_t exc_return, uint32_t psp, uint32_t ipsr)
{
    static char line[200];
    const uint32_t cfsr = SCB_CFSR, hfsr = SCB_HFSR, mmfar = SCB_MMFAR, bfar = SCB_BFAR;
    const uint32_t g0 = (uint32_t)(uintptr_t)__m7_guard_start, g1 = (uint32_t)(uintptr_t)__m7_guard_end;
    const int mm_valid = (cfsr & 0x80u) != 0, mstkerr = (cfsr & 0x10u) != 0;
    /* the frame is readable unless stacking itself failed */
    const int have_frame = !mstkerr && !(cfsr & 0x1000u) && (uint32_t)(uintptr_t)frame >= g1;
    const int overflow = (mm_valid && mmfar >= g0 && mmfar < g1) || ((mstkerr || (cfsr & 0x1000u)) && psp < g1 + 64u);
    const char *what;
    size_t n = 0;
    (void)exc_return;
    if (overflow) what = "M7 STACK OVERFLOW: MemManage fault in the stack guard";
    else if ((ipsr & 0x1ffu) == 4) what = "M7 FAULT: MemManage";
    else if ((ipsr & 0x1ffu) == 5) what = "M7 FAULT: BusFault";
    else if ((ipsr & 0x1ffu) == 6) what = "M7 FAULT: UsageFault";
    else what = "M7 FAULT: HardFault";
    n = strlen(what); memcpy(line, what, n);
    if (have_frame) put_hex(line, &n, " pc 0x", frame[6]);
    put_hex(line, &n, " psp 0x", psp);
    put_hex(line, &n, " cfsr 0x", cfsr);
    put_hex(line, &n, " hfsr 0x", hfsr);
    if (mm_valid) put_hex(line, &n, " mmfar 0x", mmfar);
    if (cfsr & 0x8000u) put_hex(line, &n, " bfar 0x", bfar);
    line[n++] = '\n'; line[n] = 0;
    sh_write0("\n");
    sh_write0(line);
    sh_exit(overflow ? M7_EXIT_OVERFLOW : M7_EXIT_FAULT);
}
/* Every fault: pass the stacked frame (PSP or MSP by EXC_RETURN bit 2). */
__attribute__((naked)) static void fault_entry(void)
{
    __asm__ volatile(
        "tst lr, #4\n"
        "ite eq\n"
        "mrseq r0, msp\n"
        "mrsne r0, psp\n"
        "mov r1, lr\n"
        "mrs r2, psp\n"
        "mrs r3, ipsr\n"
        "b m7_fault\n");
}
void m7_unexpected(void);
void m7_unexpected(void) { sh_write0("\nM7 FAULT: unexpected interrupt\n"); sh_exit(M7_EXIT_FAULT); }
/* An application defines the handlers it uses (examples/onboard-m7). */
void SysTick_Handler(void) __attribute__((weak, alias("m7_unexpected")));
void PendSV_Handler(void) __attribute__((weak, alias("m7_unexpected")));
void SVC_Handler(void) __attribute__((weak, alias("m7_unexpected")));

/* ---- reset ---- */
static void __attribute__((noreturn, used)) m7_start(void)
{
    int rc;
    memset(__bss_start__, 0, (size_t)((char *)__bss_end__ - (char *)__bss_start__));
    memset(__bss_lo_start, 0, (size_t)((char *)__bss_lo_end - (char *)__bss_lo_start));
    memset(__bss_big_start, 0, (size_t)((char *)__bss_big_end - (char *)__bss_big_start));
    initialise_monitor_handles();
    __libc_init_array();
    rc = main();
    m7_exit(rc);
}
__attribute__((naked, noreturn)) void Reset_Handler(void);
__attribute__((naked, noreturn)) void Reset_Handler(void)
{
    __asm__ volatile(
        /* FPU: CP10 and CP11 full access */
        "ldr r0, =0xE000ED88\n"
        "ldr r1, [r0]\n"
        "orr r1, r1, #(0xF << 20)\n"
        "str r1, [r0]\n"
        /* MPU region 0: the guard, no access, execute never, 4 KB (SIZE 11) */
        "ldr r0, =0xE000ED98\n"
        "movs r1, #0\n"
        "str r1, [r0]\n"
        "ldr r1, =__m7_guard_start\n"
        "str r1, [r0, #4]\n"
        "ldr r1, =((1 << 28) | (11 << 1) | 1)\n"
        "str r1, [r0, #8]\n"
        /* MPU on, default map for everything else (PRIVDEFENA) */
        "ldr r0, =0xE000ED94\n"
        "movs r1, #5\n"
        "str r1, [r0]\n"
        /* MemManage, BusFault, UsageFault as their own exceptions */
        "ldr r0, =0xE000ED24\n"
        "ldr r1, [r0]\n"
        "orr r1, r1, #(7 << 16)\n"
        "str r1, [r0]\n"
        "dsb\n"
        "isb\n"
        /* handlers on MSP, the program on PSP (the guarded main stack) */
        "ldr r0, =__m7_handler_stack_top\n"
        "msr msp, r0\n"
        "ldr r0, =__m7_stack_top\n"
        "msr psp, r0\n"
        "movs r0, #2\n"
        "msr control, r0\n"
        "isb\n"
        "b m7_start\n");
}

typedef void (*vector_t)(void);
__attribute__((section(".vectors"), used)) static const vector_t vectors[16 + 48] = {
    (vector_t)(uintptr_t)__m7_handler_stack_top,
    Reset_Handler,
    fault_entry, /* NMI */
    fault_entry, /* HardFault */
    fault_entry, /* MemManage */
    fault_entry, /* BusFault */
    fault_entry, /* UsageFault */
    0, 0, 0, 0,
    SVC_Handler,
    m7_unexpected, /* DebugMon */
    0,
    PendSV_Handler,
    SysTick_Handler,
    [16 ... 63] = m7_unexpected,
};

/* ---- newlib shims ---- */
#include <errno.h>
#include <fcntl.h>
#include <sys/types.h>
#include <unistd.h>
extern uint32_t __m7_heap_start[], __m7_heap_end[];
/* The heap between .bss and the end of SSRAM23 (rdimon's own _sbrk
 * compares with the stack pointer, which is elsewhere here). */
void *_sbrk(ptrdiff_t incr);
void *_sbrk(ptrdiff_t incr)
{
    static char *brk;
    char *prev;
    if (!brk) brk = (char *)__m7_heap_start;
    if (incr > (char *)__m7_heap_end - brk || -incr > brk - (char *)__m7_heap_start) {
        errno = ENOMEM;
        return (void *)-1;
    }
    prev = brk;
    brk += incr;
    return prev;
}
/* newlib's mkstemp stat()s the directory, and rdimon's stat never reports
 * one: make the name here and create the file through semihosting. */
int mkstemp(char *templ)
{
    static uint32_t seq = 0x9e3779b9u;
    size_t n = strlen(templ);
    int tries, i;
    if (n < 6 || strcmp(templ + n - 6, "XXXXXX") != 0) { errno = EINVAL; return -1; }
    for (tries = 0; tries < 100; tries++) {
        uint32_t v;
        FILE *f;
        seq = seq * 1664525u + 1013904223u;
        v = seq;
        for (i = 0; i < 6; i++, v /= 36u) templ[n - 6 + i] = "0123456789abcdefghijklmnopqrstuvwxyz"[v % 36u];
        if ((f = fopen(templ, "rb")) != NULL) { fclose(f); continue; }   /* exists */
        return open(templ, O_RDWR | O_CREAT | O_TRUNC, 0600);
    }
    errno = EEXIST;
    return -1;
}
/* Semihosting has no truncate: read the kept part, rewrite the file. */
int truncate(const char *path, off_t length)
{
    FILE *f;
    char *buf;
    size_t got;
    int rc = 0;
    if (length < 0) { errno = EINVAL; return -1; }
    if ((f = fopen(path, "rb")) == NULL) return -1;
    if ((buf = calloc((size_t)length + 1, 1)) == NULL) { fclose(f); errno = ENOMEM; return -1; }
    got = fread(buf, 1, (size_t)length, f);
    (void)got;                                   /* a shorter file grows with zeros */
    fclose(f);
    if ((f = fopen(path, "wb")) == NULL) { free(buf); return -1; }
    if (fwrite(buf, 1, (size_t)length, f) != (size_t)length) rc = -1;
    if (fclose(f) != 0) rc = -1;
    free(buf);
    return rc;
}

/* ---- clock ---- */
static uint32_t clk_last;
static uint64_t clk_acc;
static double clk_ratio;
uint64_t m7_clock(void)
{
    const uint32_t v = DT1_VALUE;                 /* counts down */
    clk_acc += (uint32_t)(clk_last - v);
    clk_last = v;
    return clk_acc;
}
__attribute__((noinline)) static void known_loop(uint32_t n)
{
    /* 2 instructions per iteration */
    __asm__ volatile("1: subs %0, %0, #1\n bne 1b\n" : "+r"(n) : : "cc");
}
void m7_clock_init(void)
{
    uint64_t a, b, c;
    DT1_CTRL = 0;
    DT1_LOAD = 0xffffffffu;
    DT1_CTRL = 0x82u;                             /* enabled, free running, 32 bit, prescale 1 */
    clk_last = DT1_VALUE;
    clk_acc = 0;
    /* two loops of known length: the difference cancels the call overhead */
    a = m7_clock(); known_loop(100000); b = m7_clock(); known_loop(200000); c = m7_clock();
    clk_ratio = (double)((c - b) - (b - a)) / 200000.0;
}
double m7_ticks_per_insn(void) { return clk_ratio; }

/* -nostartfiles: newlib's __libc_init_array calls these (crti.o's). */
void _init(void);
void _fini(void);
void _init(void) {}
void _fini(void) {}
