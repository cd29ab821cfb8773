/* ls_common.h - status codes and error reporting shared by every part of the
 * LocoStyle native core.  Pure C11: no Python, no Blender.
 *
 * Convention: every fallible function returns an int status (LS_OK == 0) and
 * takes an `ls_error *err` (may be NULL) that receives a human-readable
 * message naming the file, line or field and what was expected.  Nothing in
 * the core calls exit() or abort(), and there is no global mutable state. */
#ifndef LS_COMMON_H
#define LS_COMMON_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

enum ls_status {
    LS_OK = 0,
    LS_ERR_IO = 1,        /* cannot open / read / write / rename a file */
    LS_ERR_PARSE = 2,     /* malformed text input (BVH) */
    LS_ERR_FORMAT = 3,    /* malformed or corrupt binary file (model, library) */
    LS_ERR_VALUE = 4,     /* bad argument value or shape */
    LS_ERR_NOMEM = 5,     /* allocation failed */
    LS_ERR_LIMIT = 6,     /* input exceeds a resource limit (joints, frames, memory) */
    LS_ERR_CANCELLED = 7, /* the progress callback asked to stop */
    LS_ERR_NUMERIC = 8    /* NaN or infinity appeared during computation */
};

#define LS_ERROR_MESSAGE_SIZE 512

typedef struct ls_error {
    int code;
    char message[LS_ERROR_MESSAGE_SIZE];
} ls_error;

/* Record an error (printf-style message) and return `code`.  err may be NULL. */
int ls_error_set(ls_error *err, int code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* Clear an error record. */
void ls_error_clear(ls_error *err);

/* Name of a status code, e.g. "parse error". */
const char *ls_status_name(int code);

#ifdef __cplusplus
}
#endif
#endif /* LS_COMMON_H */
