/* bvh_internal.h - internals shared by bvh_read.c, bvh_write.c, bvh_fk.c and
 * the unit tests: the decimal number parser. Not part of the public API. */
#ifndef LS_BVH_INTERNAL_H
#define LS_BVH_INTERNAL_H
#include <stddef.h>
#include <stdint.h>

/* Exact powers of ten representable in a double. */
static const double ls_bvh_pow10_exact[23] = {
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11,
    1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* Correctly rounded conversion of a decimal token of n bytes (already known to
 * match the syntax below) through strtod, independent of the C locale. */
double ls_bvh_slow_number(const char *s, size_t n);

/* Parse a decimal number  [+-]? (digits [. digits*] | . digits) ([eE] [+-]? digits)?
 * at p. The text must be terminated by a character that is not part of a
 * number (the reader keeps a NUL after the buffer). Returns the pointer past
 * the number and stores the correctly rounded double in *out (infinity when it
 * overflows), or returns NULL when p does not start a number (nan, inf, hex
 * and other words are not numbers). Clinger's fast path: up to 19 significant
 * digits and a power of ten within 1e+-22 give one correctly rounded IEEE
 * operation; anything else goes through strtod. */
static inline const char *ls_bvh_parse_number(const char *p, double *out)
{
    const char *s = p;
    int neg = 0;
    if (*p == '-') {
        neg = 1;
        p++;
    } else if (*p == '+') {
        p++;
    }
    uint64_t m = 0;
    int nd = 0, dexp = 0, any = 0, trunc = 0;
    unsigned d;
    while ((d = (unsigned)(unsigned char)*p - '0') < 10) {
        if (nd < 19) {
            m = m * 10 + d;
            nd += (m != 0);
        } else {
            dexp++;
            trunc |= (d != 0);
        }
        p++;
        any = 1;
    }
    if (*p == '.') {
        p++;
        while ((d = (unsigned)(unsigned char)*p - '0') < 10) {
            if (nd < 19) {
                m = m * 10 + d;
                nd += (m != 0);
                if (dexp > -100000000) dexp--;
            } else {
                trunc |= (d != 0);
            }
            p++;
            any = 1;
        }
    }
    if (!any) return NULL;
    if (*p == 'e' || *p == 'E') {
        const char *q = p + 1;
        int eneg = 0, e = 0;
        if (*q == '-') {
            eneg = 1;
            q++;
        } else if (*q == '+') {
            q++;
        }
        if ((unsigned)(unsigned char)*q - '0' >= 10) return NULL;
        while ((d = (unsigned)(unsigned char)*q - '0') < 10) {
            if (e < 100000000) e = e * 10 + (int)d;
            q++;
        }
        dexp += eneg ? -e : e;
        p = q;
    }
    if (m == 0) {
        *out = neg ? -0.0 : 0.0;
        return p;
    }
    if (!trunc && m <= (UINT64_C(1) << 53) && dexp >= -22 && dexp <= 22) {
        double v = (double)m;
        v = dexp < 0 ? v / ls_bvh_pow10_exact[-dexp] : v * ls_bvh_pow10_exact[dexp];
        *out = neg ? -v : v;
        return p;
    }
    *out = ls_bvh_slow_number(s, (size_t)(p - s));
    return p;
}

#endif
