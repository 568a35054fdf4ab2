/*
 * m7_board.h — the bare-metal runtime of the Cortex-M7 builds (QEMU
 * mps2-an500, newlib + rdimon semihosting): startup, fault reporting, the
 * MPU stack guard, the exit status and an instruction clock.
 * See docs/ONBOARD.md.
 */
#ifndef AIDNAV_M7_BOARD_H
#define AIDNAV_M7_BOARD_H

#include <stddef.h>
#include <stdint.h>

/* Exit codes the runtime itself uses (the wrapper names them). */
#define M7_EXIT_FAULT 101      /* HardFault / BusFault / UsageFault */
#define M7_EXIT_OVERFLOW 102   /* MemManage fault in the stack guard */

/* Leave QEMU with `status` as its exit status (semihosting
 * SYS_EXIT_EXTENDED), after flushing stdio. */
void m7_exit(int status) __attribute__((noreturn));

/* A 64-bit clock from the CMSDK dual timer (25 MHz SYSCLK, free running).
 * Under `qemu -icount shift=S` virtual time advances 2^S ns per guest
 * instruction, so m7_clock() differences are instruction counts times
 * m7_ticks_per_insn(); the latter is measured at start-up on a loop of
 * known length (m7_clock_init). */
void m7_clock_init(void);
uint64_t m7_clock(void);
double m7_ticks_per_insn(void);

#endif
