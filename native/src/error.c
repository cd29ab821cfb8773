/* error.c - error records for the LocoStyle native core. */
#include "ls_common.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

int ls_error_set(ls_error *err, int code, const char *fmt, ...)
{
    if (err) {
        va_list ap;
        err->code = code;
        va_start(ap, fmt);
        vsnprintf(err->message, sizeof err->message, fmt, ap);
        va_end(ap);
    }
    return code;
}

void ls_error_clear(ls_error *err)
{
    if (err) {
        err->code = LS_OK;
        err->message[0] = '\0';
    }
}

const char *ls_status_name(int code)
{
    switch (code) {
    case LS_OK: return "ok";
    case LS_ERR_IO: return "I/O error";
    case LS_ERR_PARSE: return "parse error";
    case LS_ERR_FORMAT: return "format error";
    case LS_ERR_VALUE: return "value error";
    case LS_ERR_NOMEM: return "out of memory";
    case LS_ERR_LIMIT: return "limit exceeded";
    case LS_ERR_CANCELLED: return "cancelled";
    case LS_ERR_NUMERIC: return "numerical error";
    default: return "unknown error";
    }
}
