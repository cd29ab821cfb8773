/* test.h - a tiny unit-test framework for the native core.
 * A suite is a function `void tests_NAME(void)` that calls LS_TEST(fn) for
 * each test; list new suites in test_main.c.  The runner prints one line per
 * failure and ends with "N passed, N failed". */
#ifndef LS_TEST_H
#define LS_TEST_H
#include <math.h>
#include <stdio.h>

typedef void (*ls_test_fn)(void);
void ls_test_run(const char *name, ls_test_fn fn);
void ls_test_fail(const char *file, int line, const char *what);
int ls_test_filter_match(const char *name);

/* Run one test function, counting it as passed unless a CHECK fails inside. */
#define LS_TEST(fn) ls_test_run(#fn, fn)

#define CHECK(cond)                                                          \
    do {                                                                     \
        if (!(cond)) ls_test_fail(__FILE__, __LINE__, #cond);                \
    } while (0)

#define CHECK_NEAR(a, b, tol)                                                \
    do {                                                                     \
        double ls_a_ = (double)(a), ls_b_ = (double)(b);                     \
        if (!(fabs(ls_a_ - ls_b_) <= (tol))) {                               \
            char ls_msg_[256];                                               \
            snprintf(ls_msg_, sizeof ls_msg_, "%s = %.9g, %s = %.9g, tol %g", \
                     #a, ls_a_, #b, ls_b_, (double)(tol));                   \
            ls_test_fail(__FILE__, __LINE__, ls_msg_);                       \
        }                                                                    \
    } while (0)

#endif
