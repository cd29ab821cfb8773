/* bvh_write.c - the BVH writer: any skeleton in depth-first order, fixed
 * precision, written to a temporary file in the target folder and renamed over
 * the target only when everything was written (an existing file is never left
 * half overwritten). */
#include "ls_bvh.h"
#include "bvh_internal.h"
#include "file_temp.h"

#include <errno.h>
#include <locale.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

typedef struct out_buf {
    FILE *fp;
    char *buf;
    size_t len, cap;
    int failed;
    int errnum;
} out_buf;

static void ob_flush(out_buf *o)
{
    if (o->failed || o->len == 0) return;
    if (fwrite(o->buf, 1, o->len, o->fp) != o->len) {
        o->failed = 1;
        o->errnum = errno;
    }
    o->len = 0;
}

/* Make room for n more bytes. */
static char *ob_room(out_buf *o, size_t n)
{
    if (o->len + n > o->cap) ob_flush(o);
    return o->buf + o->len;
}

static void ob_puts(out_buf *o, const char *s)
{
    size_t n = strlen(s);
    while (n) {
        size_t k = n < o->cap / 2 ? n : o->cap / 2;
        memcpy(ob_room(o, k), s, k);
        o->len += k;
        s += k;
        n -= k;
    }
}

static void ob_indent(out_buf *o, int depth)
{
    for (int i = 0; i < depth; i++) ob_puts(o, "\t");
}

static const uint64_t pow10_u64[10] = {1u,      10u,      100u,      1000u,      10000u,
                                       100000u, 1000000u, 10000000u, 100000000u, 1000000000u};

/* snprintf a single number, then turn the locale's decimal point into '.'. */
static int fmt_c(char *d, size_t cap, const char *fmt, int prec, double v)
{
    int n = snprintf(d, cap, fmt, prec, v);
    const char *dp = localeconv()->decimal_point;
    if (n > 0 && (size_t)n < cap && dp && dp[0] && dp[0] != '.')
        for (int i = 0; i < n; i++)
            if (d[i] == dp[0]) d[i] = '.';
    return n;
}

/* Append v with `prec` decimals (like "%.*f"); at most 64 bytes. */
static void ob_number(out_buf *o, double v, int prec)
{
    char *d = ob_room(o, 64);
    double a = fabs(v) * (double)pow10_u64[prec];
    if (!(a < 9.0e15)) {
        int n = fmt_c(d, 64, "%.*f", prec, v);
        if (n < 0 || n >= 64) n = fmt_c(d, 64, "%.*e", prec, v); /* beyond float range only */
        o->len += (size_t)n;
        return;
    }
    uint64_t n = (uint64_t)(a + 0.5);
    char tmp[32];
    int k = 0;
    uint64_t ip = n / pow10_u64[prec], fp = n % pow10_u64[prec];
    for (int i = 0; i < prec; i++) {
        tmp[k++] = (char)('0' + fp % 10);
        fp /= 10;
    }
    if (prec) tmp[k++] = '.';
    do {
        tmp[k++] = (char)('0' + ip % 10);
        ip /= 10;
    } while (ip);
    size_t w = 0;
    if (v < 0 && n != 0) d[w++] = '-';
    while (k) d[w++] = tmp[--k];
    o->len += w;
}

static void ob_offset(out_buf *o, const float *off, int prec)
{
    ob_puts(o, "OFFSET");
    for (int k = 0; k < 3; k++) {
        ob_puts(o, " ");
        ob_number(o, off[k], prec);
    }
    ob_puts(o, "\n");
}

static int check_motion(const ls_bvh_skeleton *s, double frame_time, int64_t n_frames,
                        const float *values, int precision, ls_error *err, const char *path)
{
    int rc = ls_bvh_skeleton_check(s, 1, err);
    if (rc) return rc;
    if (precision < 0 || precision > LS_BVH_MAX_PRECISION)
        return ls_error_set(err, LS_ERR_VALUE, "%s: precision %d, expected 0..%d", path,
                            precision, LS_BVH_MAX_PRECISION);
    if (!(frame_time > 0.0) || !isfinite(frame_time))
        return ls_error_set(err, LS_ERR_VALUE, "%s: frame time %g, expected a positive number",
                            path, frame_time);
    if (n_frames < 0 || n_frames > LS_BVH_MAX_FRAMES)
        return ls_error_set(err, LS_ERR_VALUE, "%s: %lld frames, expected 0..%lld", path,
                            (long long)n_frames, (long long)LS_BVH_MAX_FRAMES);
    if (n_frames > 0 && s->n_channels > 0 && !values)
        return ls_error_set(err, LS_ERR_VALUE, "%s: values are NULL", path);
    /* depth-first order: each joint's parent is the previous joint or one of its ancestors */
    for (int32_t j = 1; j < s->n_joints; j++) {
        int32_t p = s->parents[j], a = j - 1;
        if (p < 0) continue;
        while (a >= 0 && a != p) a = s->parents[a];
        if (a != p)
            return ls_error_set(err, LS_ERR_VALUE,
                                "%s: joint %d '%s' (parent %d) is not in depth-first order, "
                                "expected its parent among the ancestors of joint %d",
                                path, (int)j, s->names[j], (int)p, (int)j - 1);
    }
    for (int32_t j = 0; j < s->n_joints; j++) {
        for (int k = 0; k < 3; k++)
            if (!isfinite(s->offsets[3 * j + k]))
                return ls_error_set(err, LS_ERR_VALUE, "%s: OFFSET of joint '%s' is not finite",
                                    path, s->names[j]);
    }
    for (int32_t e = 0; e < s->n_end_sites; e++)
        for (int k = 0; k < 3; k++)
            if (!isfinite(s->end_site_offsets[3 * e + k]))
                return ls_error_set(err, LS_ERR_VALUE, "%s: OFFSET of End Site %d is not finite",
                                    path, (int)e);
    size_t n = (size_t)n_frames * (size_t)s->n_channels;
    for (size_t i = 0; i < n; i++)
        if (!isfinite(values[i]))
            return ls_error_set(err, LS_ERR_VALUE,
                                "%s: value of frame %zu, channel %zu is not finite, expected "
                                "finite values",
                                path, i / (size_t)s->n_channels, i % (size_t)s->n_channels);
    return LS_OK;
}

/* End Sites of joint j, at depth d. */
static void write_end_sites(out_buf *o, const ls_bvh_skeleton *s, int32_t j, int d, int prec)
{
    for (int32_t e = 0; e < s->n_end_sites; e++) {
        if (s->end_site_parents[e] != j) continue;
        ob_indent(o, d);
        ob_puts(o, "End Site\n");
        ob_indent(o, d);
        ob_puts(o, "{\n");
        ob_indent(o, d + 1);
        ob_offset(o, s->end_site_offsets + 3 * e, prec);
        ob_indent(o, d);
        ob_puts(o, "}\n");
    }
}

static void write_all(out_buf *o, const ls_bvh_skeleton *s, double frame_time, int64_t n_frames,
                      const float *values, int prec)
{
    const int32_t J = s->n_joints;
    int32_t *depth = malloc((size_t)J * sizeof *depth);
    if (!depth) {
        o->failed = 1;
        o->errnum = ENOMEM;
        return;
    }
    ob_puts(o, "HIERARCHY\n");
    int32_t ch = 0;
    for (int32_t j = 0; j < J; j++) {
        int32_t p = s->parents[j];
        depth[j] = p < 0 ? 0 : depth[p] + 1;
        /* close the blocks of joint j-1 and its ancestors down to j's parent */
        if (j > 0) {
            int32_t a = j - 1;
            while (a != p) {
                write_end_sites(o, s, a, depth[a] + 1, prec);
                ob_indent(o, depth[a]);
                ob_puts(o, "}\n");
                a = s->parents[a];
            }
        }
        ob_indent(o, depth[j]);
        ob_puts(o, p < 0 ? "ROOT " : "JOINT ");
        ob_puts(o, s->names[j]);
        ob_puts(o, "\n");
        ob_indent(o, depth[j]);
        ob_puts(o, "{\n");
        ob_indent(o, depth[j] + 1);
        ob_offset(o, s->offsets + 3 * j, prec);
        if (s->channel_count[j] > 0 || p < 0) {
            char head[32];
            snprintf(head, sizeof head, "CHANNELS %d", (int)s->channel_count[j]);
            ob_indent(o, depth[j] + 1);
            ob_puts(o, head);
            for (int32_t k = 0; k < s->channel_count[j]; k++) {
                ob_puts(o, " ");
                ob_puts(o, ls_bvh_channel_name(s->channel_types[ch + k]));
            }
            ob_puts(o, "\n");
        }
        ch += s->channel_count[j];
    }
    for (int32_t a = J - 1; a >= 0; a = s->parents[a]) {
        write_end_sites(o, s, a, depth[a] + 1, prec);
        ob_indent(o, depth[a]);
        ob_puts(o, "}\n");
    }
    free(depth);

    /* the frame time: the shortest of %.9g .. %.17g that reads back exactly */
    char ft[40], head[96];
    for (int p = 9; p <= 17; p++) {
        double back = 0.0;
        fmt_c(ft, sizeof ft, "%.*g", p, frame_time);
        const char *q = ls_bvh_parse_number(ft, &back);
        if (q && *q == '\0' && back == frame_time) break;
    }
    snprintf(head, sizeof head, "MOTION\nFrames: %lld\nFrame Time: %s\n", (long long)n_frames, ft);
    ob_puts(o, head);
    const int32_t C = s->n_channels;
    for (int64_t fr = 0; fr < n_frames; fr++) {
        const float *v = values + (size_t)fr * (size_t)C;
        for (int32_t c = 0; c < C; c++) {
            if (c) {
                *ob_room(o, 1) = ' ';
                o->len++;
            }
            ob_number(o, v[c], prec);
        }
        *ob_room(o, 1) = '\n';
        o->len++;
        if (o->failed) return;
    }
    ob_flush(o);
}

static int io_error(ls_error *err, const char *path, const char *what, int e)
{
    char buf[128];
    if (strerror_r(e, buf, sizeof buf) != 0) snprintf(buf, sizeof buf, "error %d", e);
    return ls_error_set(err, LS_ERR_IO, "%s: cannot %s: %s", path, what, buf);
}

int ls_bvh_write(const char *path, const ls_bvh_skeleton *s, double frame_time, int64_t n_frames,
                 const float *values, int precision, ls_error *err)
{
    if (!path || !path[0]) return ls_error_set(err, LS_ERR_VALUE, "ls_bvh_write: empty path");
    int rc = check_motion(s, frame_time, n_frames, values, precision, err, path);
    if (rc) return rc;

    char *buf = malloc(1 << 18);
    if (!buf) return ls_error_set(err, LS_ERR_NOMEM, "%s: out of memory", path);
    char *tmp = NULL;
    int fd = ls_temp_beside(path, &tmp); /* also removes leftovers of killed saves */
    if (fd < 0) {
        rc = io_error(err, path, "create a temporary file beside it", errno);
        free(buf);
        return rc;
    }
    (void)fchmod(fd, 0644); /* mkstemp makes 0600; a BVH is an ordinary document */
    FILE *fp = fdopen(fd, "wb");
    if (!fp) {
        rc = io_error(err, path, "open its temporary file", errno);
        close(fd);
        unlink(tmp);
        free(tmp);
        free(buf);
        return rc;
    }
    out_buf o = {fp, buf, 0, (size_t)1 << 18, 0, 0};
    write_all(&o, s, frame_time, n_frames, values, precision);
    if (!o.failed && fflush(fp) != 0) o.failed = 1, o.errnum = errno;
    if (!o.failed && fsync(fileno(fp)) != 0) o.failed = 1, o.errnum = errno;
    if (fclose(fp) != 0 && !o.failed) o.failed = 1, o.errnum = errno;
    free(buf);
    if (o.failed) {
        rc = io_error(err, path, "write", o.errnum);
        unlink(tmp);
        free(tmp);
        return rc;
    }
    if (rename(tmp, path) != 0) {
        rc = io_error(err, path, "rename the temporary file onto it", errno);
        unlink(tmp);
        free(tmp);
        return rc;
    }
    free(tmp);
    return LS_OK;
}
