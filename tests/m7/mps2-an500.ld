/*
 * mps2-an500.ld — Cortex-M7 (QEMU's MPS2 AN500 board) memory layout for the
 * core's tests, its benchmark and examples/onboard-m7.
 *
 *   SSRAM1   4 MB at 0x00000000  vectors, code, read-only data, data,
 *                                 bss matched as "lo" below
 *   SSRAM23  4 MB at 0x20000000  MPU guard (4 KB, no access) + main stack,
 *                                 handler stack, bss, heap
 *   PSRAM   16 MB at 0x60000000  large arrays, placed by section name
 *
 * QEMU loads the ELF's segments where they are linked (no copy of .data).
 * Large arrays are put in PSRAM by their section name (compile with
 * -fdata-sections; own programs name theirs .bss.m7big.*), because
 * binutils 2.40's --enable-non-contiguous-regions segfaults.  Whatever
 * does not fit is a link error (region overflow), never a silent overlap.
 */
MEMORY
{
    SSRAM1  (rwx) : ORIGIN = 0x00000000, LENGTH = 4M
    SSRAM23 (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
    PSRAM   (rw)  : ORIGIN = 0x60000000, LENGTH = 16M
}

M7_GUARD_SIZE = 4096;                      /* MPU region, must stay a power of two */
M7_STACK_SIZE = DEFINED(M7_STACK_SIZE) ? M7_STACK_SIZE : 64K;
M7_HANDLER_STACK_SIZE = 4K;

ENTRY(Reset_Handler)

SECTIONS
{
    .text :
    {
        KEEP(*(.vectors))
        *(.text .text.*)
        KEEP(*(.init)) KEEP(*(.fini))
        *(.rodata .rodata.*)
        . = ALIGN(4);
        __preinit_array_start = .; KEEP(*(.preinit_array)) __preinit_array_end = .;
        __init_array_start = .; KEEP(*(SORT(.init_array.*))) KEEP(*(.init_array)) __init_array_end = .;
        __fini_array_start = .; KEEP(*(SORT(.fini_array.*))) KEEP(*(.fini_array)) __fini_array_end = .;
        *(.eh_frame)
    } > SSRAM1
    .ARM.exidx : { __exidx_start = .; *(.ARM.exidx* .gnu.linkonce.armexidx.*) __exidx_end = .; } > SSRAM1
    .data : ALIGN(8) { *(.data .data.*) } > SSRAM1
    /* bss kept in SSRAM1: test_nav's truth and rate tables, own "lo" arrays */
    .bss.lo (NOLOAD) : ALIGN(8)
    {
        __bss_lo_start = .;
        *(.bss.m7lo.*)
        *test_nav*.o(.bss.TT_ut .bss.TT_n .bss.TT_e .bss.MS .bss.ref.*)
        . = ALIGN(8);
        __bss_lo_end = .;
    } > SSRAM1

    /* before .bss: the first matching statement takes a section */
    .bss.big (NOLOAD) : ALIGN(8)
    {
        __bss_big_start = .;
        *(.bss.m7big.*)
        *test_nav*.o(.bss.BUF .bss.BUF2 .bss.FILT .bss.SMOO .bss.SMOO_REF)
        *test_lkf*.o(.bss .bss.* COMMON)
        . = ALIGN(8);
        __bss_big_end = .;
    } > PSRAM
    .guard (NOLOAD) : ALIGN(4096)
    {
        __m7_guard_start = .;
        . += M7_GUARD_SIZE;
        __m7_guard_end = .;
    } > SSRAM23
    .stack (NOLOAD) : ALIGN(8)
    {
        __m7_stack_limit = .;
        . += M7_STACK_SIZE;
        __m7_stack_top = .;
        . += M7_HANDLER_STACK_SIZE;
        __m7_handler_stack_top = .;
    } > SSRAM23
    .bss (NOLOAD) : ALIGN(8)
    {
        __bss_start__ = .;
        *(.bss .bss.* COMMON)
        . = ALIGN(8);
        __bss_end__ = .;
    } > SSRAM23
    .heap (NOLOAD) : ALIGN(8)
    {
        __m7_heap_start = .;
        . = ORIGIN(SSRAM23) + LENGTH(SSRAM23);
        __m7_heap_end = .;
    } > SSRAM23

    end = __m7_heap_start;

    /DISCARD/ : { *(.ARM.attributes.discard) }
}
