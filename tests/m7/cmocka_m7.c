/*
 * cmocka_m7.c — the runner behind tests/m7/include/cmocka.h: runs a group,
 * prints cmocka's lines, returns the number of failed tests (main returns
 * it; m7_board.c makes it QEMU's exit status).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "cmocka.h"

static jmp_buf test_env;
static int in_test;

void m7_cmocka_fail(const char *file, int line, const char *fmt, ...)
{
    va_list ap;
    printf("[  ERROR   ] --- ");
    va_start(ap, fmt);
    vprintf(fmt, ap);
    va_end(ap);
    printf("\n[   LINE   ] --- %s:%d: error: Failure!\n", file, line);
    if (in_test) longjmp(test_env, 1);
    printf("[  FAILED  ] assertion outside a test\n");
    fflush(stdout);
    for (;;) {}                                    /* the wrapper's timeout names it */
}

void m7_cmocka_int_equal(intmax_t a, intmax_t b, const char *ea, const char *eb, int want_equal,
                         const char *file, int line)
{
    if ((a == b) != want_equal)
        m7_cmocka_fail(file, line, "%s (%lld) %s %s (%lld)", ea, (long long)a, want_equal ? "!=" : "==", eb, (long long)b);
}

void m7_cmocka_mem_equal(const void *a, const void *b, size_t n, const char *ea, const char *eb,
                         int want_equal, const char *file, int line)
{
    const unsigned char *p = a, *q = b;
    size_t i, first = n, diff = 0;
    for (i = 0; i < n; i++)
        if (p[i] != q[i]) { if (first == n) first = i; diff++; }
    if (want_equal && diff)
        m7_cmocka_fail(file, line, "%s != %s: %lu of %lu bytes differ, first at %lu (0x%02x != 0x%02x)",
                       ea, eb, (unsigned long)diff, (unsigned long)n, (unsigned long)first, p[first], q[first]);
    if (!want_equal && !diff) m7_cmocka_fail(file, line, "%s == %s (%lu bytes)", ea, eb, (unsigned long)n);
}

int m7_cmocka_run(const char *group, const struct CMUnitTest *tests, size_t n,
                  CMFixtureFunction setup, CMFixtureFunction teardown)
{
    static size_t i, failed;
    static const char *failed_names[256];
    void *gstate = NULL;
    failed = 0;
    printf("[==========] %s: Running %lu test(s).\n", group, (unsigned long)n);
    if (setup && setup(&gstate) != 0) {
        printf("[  ERROR   ] %s: group setup failed\n[  FAILED  ] %lu test(s)\n", group, (unsigned long)n);
        return (int)n;
    }
    for (i = 0; i < n; i++) {
        volatile int ok = 1;
        void *state = tests[i].initial_state ? tests[i].initial_state : gstate;
        printf("[ RUN      ] %s\n", tests[i].name);
        fflush(stdout);
        in_test = 1;
        if (setjmp(test_env) == 0) {
            if (tests[i].setup_func && tests[i].setup_func(&state) != 0) ok = 0;
            else {
                tests[i].test_func(&state);
                if (tests[i].teardown_func && tests[i].teardown_func(&state) != 0) ok = 0;
            }
        } else {
            ok = 0;
        }
        in_test = 0;
        if (ok) printf("[       OK ] %s\n", tests[i].name);
        else {
            printf("[  FAILED  ] %s\n", tests[i].name);
            if (failed < 256) failed_names[failed] = tests[i].name;
            failed++;
        }
        fflush(stdout);
    }
    if (teardown) teardown(&gstate);
    printf("[==========] %s: %lu test(s) run.\n", group, (unsigned long)n);
    printf("[  PASSED  ] %lu test(s).\n", (unsigned long)(n - failed));
    if (failed) {
        printf("[  FAILED  ] %lu test(s), listed below:\n", (unsigned long)failed);
        for (i = 0; i < failed && i < 256; i++) printf("[  FAILED  ] %s\n", failed_names[i]);
    }
    fflush(stdout);
    return (int)failed;
}
