/* bvh_common.c - channel names, the slow path of the number parser and the
 * structural check of a skeleton, shared by the BVH reader, writer and FK. */
#include "ls_bvh.h"
#include "bvh_internal.h"

#include <locale.h>
#include <stdlib.h>
#include <string.h>

static const char *const channel_names[6] = {"Xposition", "Yposition", "Zposition",
                                             "Xrotation", "Yrotation", "Zrotation"};

const char *ls_bvh_channel_name(int code)
{
    return code >= 0 && code < 6 ? channel_names[code] : NULL;
}

int ls_bvh_channel_code(const char *name, size_t len)
{
    if (len != 9) return -1;
    for (int c = 0; c < 6; c++) {
        const char *ref = channel_names[c];
        size_t i = 0;
        for (; i < 9; i++) {
            char a = name[i], b = ref[i];
            if (a >= 'A' && a <= 'Z') a = (char)(a - 'A' + 'a');
            if (b >= 'A' && b <= 'Z') b = (char)(b - 'A' + 'a');
            if (a != b) break;
        }
        if (i == 9) return c;
    }
    return -1;
}

double ls_bvh_slow_number(const char *s, size_t n)
{
    /* strtod follows LC_NUMERIC: hand it the locale's decimal point. */
    char buf[512];
    const char *dp = localeconv()->decimal_point;
    char point = dp && dp[0] ? dp[0] : '.';
    if (n >= sizeof buf) { /* absurdly long digit strings: a heap copy */
        char *big = malloc(n + 1);
        if (!big) return 0.0;
        memcpy(big, s, n);
        big[n] = '\0';
        if (point != '.') {
            char *q = memchr(big, '.', n);
            if (q) *q = point;
        }
        double v = strtod(big, NULL);
        free(big);
        return v;
    }
    memcpy(buf, s, n);
    buf[n] = '\0';
    if (point != '.') {
        char *q = memchr(buf, '.', n);
        if (q) *q = point;
    }
    return strtod(buf, NULL);
}

static int name_ok(const char *name)
{
    size_t n = 0;
    for (const unsigned char *p = (const unsigned char *)name; *p; p++, n++) {
        if (*p < 0x20 || *p == 0x7f || *p == '{' || *p == '}') return 0;
    }
    if (n == 0 || n > LS_BVH_MAX_NAME) return 0;
    if (name[0] == ' ' || name[n - 1] == ' ') return 0;
    return 1;
}

int ls_bvh_skeleton_check(const ls_bvh_skeleton *s, int require_names, ls_error *err)
{
    if (!s) return ls_error_set(err, LS_ERR_VALUE, "skeleton: missing");
    if (s->n_joints < 1 || s->n_joints > LS_BVH_MAX_JOINTS)
        return ls_error_set(err, LS_ERR_VALUE, "skeleton: %d joints, expected 1..%d",
                            (int)s->n_joints, LS_BVH_MAX_JOINTS);
    if (s->n_end_sites < 0 || s->n_end_sites > LS_BVH_MAX_END_SITES)
        return ls_error_set(err, LS_ERR_VALUE, "skeleton: %d end sites, expected 0..%d",
                            (int)s->n_end_sites, LS_BVH_MAX_END_SITES);
    if (!s->parents || !s->offsets || !s->channel_count ||
        (s->n_channels > 0 && !s->channel_types) ||
        (s->n_end_sites > 0 && (!s->end_site_parents || !s->end_site_offsets)))
        return ls_error_set(err, LS_ERR_VALUE, "skeleton: an array is missing");
    int32_t total = 0;
    for (int32_t j = 0; j < s->n_joints; j++) {
        int32_t p = s->parents[j];
        if (p < -1 || p >= j)
            return ls_error_set(err, LS_ERR_VALUE,
                                "skeleton: parents[%d] = %d, expected -1 or a joint before %d",
                                (int)j, (int)p, (int)j);
        int32_t k = s->channel_count[j];
        if (k < 0 || k > 6)
            return ls_error_set(err, LS_ERR_VALUE,
                                "skeleton: joint %d has %d channels, expected 0..6", (int)j, (int)k);
        if (total > s->n_channels - k)
            return ls_error_set(err, LS_ERR_VALUE,
                                "skeleton: channel counts exceed n_channels = %d",
                                (int)s->n_channels);
        unsigned seen = 0;
        for (int32_t c = 0; c < k; c++) {
            unsigned t = s->channel_types[total + c];
            if (t > 5)
                return ls_error_set(err, LS_ERR_VALUE,
                                    "skeleton: channel %d of joint %d has code %u, expected 0..5",
                                    (int)c, (int)j, t);
            if (seen & (1u << t))
                return ls_error_set(err, LS_ERR_VALUE,
                                    "skeleton: joint %d lists channel %s twice", (int)j,
                                    channel_names[t]);
            seen |= 1u << t;
        }
        total += k;
        if (require_names) {
            if (!s->names || !s->names[j] || !name_ok(s->names[j]))
                return ls_error_set(err, LS_ERR_VALUE,
                                    "skeleton: name of joint %d is empty, too long, has spaces at "
                                    "an end or contains control characters or braces",
                                    (int)j);
        }
    }
    if (total != s->n_channels)
        return ls_error_set(err, LS_ERR_VALUE,
                            "skeleton: channel counts sum to %d, expected n_channels = %d",
                            (int)total, (int)s->n_channels);
    for (int32_t e = 0; e < s->n_end_sites; e++) {
        int32_t p = s->end_site_parents[e];
        if (p < 0 || p >= s->n_joints)
            return ls_error_set(err, LS_ERR_VALUE,
                                "skeleton: end_site_parents[%d] = %d, expected a joint 0..%d",
                                (int)e, (int)p, (int)s->n_joints - 1);
    }
    return LS_OK;
}
