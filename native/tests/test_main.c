/* test_main.c - runner for the native unit tests.
 * Usage: ls_tests [substring]   runs the tests whose name contains substring. */
#include "test.h"

#include <stdlib.h>
#include <string.h>

static int n_passed, n_failed, current_failed;
static const char *filter;

void ls_test_fail(const char *file, int line, const char *what)
{
    printf("  FAIL %s:%d: %s\n", file, line, what);
    current_failed = 1;
}

int ls_test_filter_match(const char *name) { return !filter || strstr(name, filter) != NULL; }

void ls_test_run(const char *name, ls_test_fn fn)
{
    if (!ls_test_filter_match(name)) return;
    current_failed = 0;
    fn();
    if (current_failed) {
        n_failed++;
        printf("FAILED %s\n", name);
    } else {
        n_passed++;
        printf("ok     %s\n", name);
    }
    fflush(stdout);
}

/* Suites: each area of the core provides one (weak, so a missing suite is skipped). */
#define SUITES(X) X(tests_common) X(tests_bvh) X(tests_fk) X(tests_layers) \
    X(tests_models) X(tests_gemm) X(tests_bf16) X(tests_store) X(tests_motion) X(tests_pose) X(tests_crowd) X(tests_hardening)
#define DECLARE(s) extern void s(void) __attribute__((weak));
SUITES(DECLARE)
#define CALL(s) if (s) s();

int main(int argc, char **argv)
{
    filter = argc > 1 ? argv[1] : NULL;
    SUITES(CALL)
    printf("%d passed, %d failed\n", n_passed, n_failed);
    return n_failed ? 1 : 0;
}
