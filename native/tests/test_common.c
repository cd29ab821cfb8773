/* test_common.c - error records. */
#include "test.h"
#include "ls_common.h"

#include <string.h>

static void test_error_set_formats_message(void)
{
    ls_error err;
    int rc = ls_error_set(&err, LS_ERR_PARSE, "%s:%d: expected %s", "a.bvh", 12, "a number");
    CHECK(rc == LS_ERR_PARSE);
    CHECK(err.code == LS_ERR_PARSE);
    CHECK(strcmp(err.message, "a.bvh:12: expected a number") == 0);
    ls_error_clear(&err);
    CHECK(err.code == LS_OK && err.message[0] == '\0');
    CHECK(ls_error_set(NULL, LS_ERR_IO, "x") == LS_ERR_IO);
    CHECK(strcmp(ls_status_name(LS_ERR_NOMEM), "out of memory") == 0);
}

void tests_common(void)
{
    LS_TEST(test_error_set_formats_message);
}
