/*
 * cmocka.h — the part of cmocka's API the core's C tests use, for the
 * bare-metal Cortex-M7 build (there is no bare-metal cmocka).  The same
 * test sources compile unchanged against it: -Itests/m7/include comes
 * first.  Output follows cmocka's ("[ RUN      ]", "[       OK ]",
 * "[  FAILED  ]", "[  PASSED  ] N test(s).") so tests/run_suite.sh and the
 * M7 wrapper count it like the host's.  A failed assertion prints where and
 * what, and ends the test (longjmp), as cmocka does.
 */
#ifndef AIDNAV_M7_CMOCKA_H
#define AIDNAV_M7_CMOCKA_H

#include <setjmp.h>
#include <stddef.h>
#include <stdint.h>

typedef void (*CMUnitTestFunction)(void **state);
typedef int (*CMFixtureFunction)(void **state);
struct CMUnitTest {
    const char *name;
    CMUnitTestFunction test_func;
    CMFixtureFunction setup_func;
    CMFixtureFunction teardown_func;
    void *initial_state;
};
#define cmocka_unit_test(f) { #f, f, NULL, NULL, NULL }

int m7_cmocka_run(const char *group, const struct CMUnitTest *tests, size_t n,
                  CMFixtureFunction setup, CMFixtureFunction teardown);
#define cmocka_run_group_tests_name(name, tests, setup, teardown) \
    m7_cmocka_run(name, tests, sizeof(tests) / sizeof((tests)[0]), setup, teardown)
#define cmocka_run_group_tests(tests, setup, teardown) \
    m7_cmocka_run(#tests, tests, sizeof(tests) / sizeof((tests)[0]), setup, teardown)

void m7_cmocka_fail(const char *file, int line, const char *fmt, ...)
    __attribute__((noreturn, format(printf, 3, 4)));
void m7_cmocka_int_equal(intmax_t a, intmax_t b, const char *ea, const char *eb, int want_equal,
                         const char *file, int line);
void m7_cmocka_mem_equal(const void *a, const void *b, size_t n, const char *ea, const char *eb,
                         int want_equal, const char *file, int line);

#define assert_true(c) \
    do { if (!(c)) m7_cmocka_fail(__FILE__, __LINE__, "%s", #c); } while (0)
#define assert_false(c) \
    do { if (c) m7_cmocka_fail(__FILE__, __LINE__, "%s", #c); } while (0)
#define assert_non_null(p) \
    do { if ((p) == NULL) m7_cmocka_fail(__FILE__, __LINE__, "%s is NULL", #p); } while (0)
#define assert_null(p) \
    do { if ((p) != NULL) m7_cmocka_fail(__FILE__, __LINE__, "%s is not NULL", #p); } while (0)
#define assert_int_equal(a, b) \
    m7_cmocka_int_equal((intmax_t)(a), (intmax_t)(b), #a, #b, 1, __FILE__, __LINE__)
#define assert_int_not_equal(a, b) \
    m7_cmocka_int_equal((intmax_t)(a), (intmax_t)(b), #a, #b, 0, __FILE__, __LINE__)
#define assert_memory_equal(a, b, n) \
    m7_cmocka_mem_equal((a), (b), (size_t)(n), #a, #b, 1, __FILE__, __LINE__)
#define assert_memory_not_equal(a, b, n) \
    m7_cmocka_mem_equal((a), (b), (size_t)(n), #a, #b, 0, __FILE__, __LINE__)
#define fail() m7_cmocka_fail(__FILE__, __LINE__, "fail()")
#define fail_msg(...) m7_cmocka_fail(__FILE__, __LINE__, __VA_ARGS__)
#define skip() m7_cmocka_fail(__FILE__, __LINE__, "skip() is not supported on the M7 runner")
/* cmocka's print_message / print_error: to the semihosted stdout / stderr. */
#include <stdio.h>
#define print_message(...) printf(__VA_ARGS__)
#define print_error(...) fprintf(stderr, __VA_ARGS__)

#endif
