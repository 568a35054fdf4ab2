/*
 * selfcheck.c — programs that must fail, one way each, to prove that the
 * M7 harness reports it (tests/m7/run_m7.sh expects the named outcome):
 *   M7_SELFCHECK=1  a load from unmapped memory (BusFault)
 *   M7_SELFCHECK=2  an undefined instruction (UsageFault)
 *   M7_SELFCHECK=3  unbounded recursion (MemManage in the stack guard)
 *   M7_SELFCHECK=4  an endless loop (the wrapper's timeout)
 *   M7_SELFCHECK=5  a cmocka test whose assertion fails (counted as failed)
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>
#include <stdint.h>
#include <stdio.h>

#if !defined(M7_SELFCHECK) || M7_SELFCHECK < 1 || M7_SELFCHECK > 5
#error "M7_SELFCHECK=1..5"
#endif

static volatile uint32_t sink;
#if M7_SELFCHECK == 3
__attribute__((noinline)) static uint32_t deep(uint32_t n)
{
    volatile uint32_t frame[128];
    frame[0] = n;
    frame[127] = n == 0xffffffffu ? 0 : deep(n + 1) + frame[0];   /* never ends in 64 KB */
    return frame[127];
}
#endif

static void selfcheck(void **st)
{
    (void)st;
    printf("selfcheck %d\n", M7_SELFCHECK);
    fflush(stdout);
#if M7_SELFCHECK == 1
    sink = *(volatile uint32_t *)0x70000000u;
#elif M7_SELFCHECK == 2
    __asm__ volatile("udf #0x42");
#elif M7_SELFCHECK == 3
    sink = deep(0);
#elif M7_SELFCHECK == 4
    for (;;) sink++;
#elif M7_SELFCHECK == 5
    assert_int_equal(sink + 1, 2);
#endif
}
static void passes(void **st) { (void)st; assert_true(sink == 0); }

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(passes),
        cmocka_unit_test(selfcheck),
    };
    return cmocka_run_group_tests_name("selfcheck", tests, NULL, NULL);
}
