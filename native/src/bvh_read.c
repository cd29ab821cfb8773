/* bvh_read.c - the strict BVH reader.
 *
 * The file is read in one go into a NUL-terminated buffer; the hierarchy is
 * tokenised (it is small), the motion block is parsed by a tight loop with a
 * hand-written number parser straight into the caller's float buffer, with no
 * allocation per line. Every error names FILE:LINE, what was found and what
 * was expected, and leaves nothing allocated. */
#include "ls_bvh.h"
#include "bvh_internal.h"

#include <errno.h>
#include <stdarg.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

struct ls_bvh_file {
    char *path; /* name used in messages */
    char *data; /* size bytes + a NUL */
    size_t size;

    int32_t n_joints, n_end_sites, n_channels;
    int32_t cap_joints, cap_end_sites;
    char **names;
    int32_t *parents;
    float *offsets;
    int32_t *channel_count;
    uint8_t *channel_types; /* capacity 6 * cap_joints */
    int32_t *end_site_parents;
    float *end_site_offsets;
    ls_bvh_skeleton skel;

    int64_t n_frames;
    double frame_time;
    size_t motion_pos;   /* first byte of the first frame */
    int64_t motion_line; /* its line number (1-based) */
    int64_t frames_line; /* line of "Frames:" */
};

/* ---- small helpers ---------------------------------------------------- */

static int is_space(char c)
{
    return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v';
}

/* Quote a token for a message: 'TOKEN' (shortened, non-printables escaped),
 * or a description of where the text ends. */
static const char *describe(const char *tok, size_t len, int at_end, char *buf, size_t cap)
{
    if (at_end) return "end of file";
    if (len == 0) return "end of line";
    size_t o = 0;
    buf[o++] = '\'';
    for (size_t i = 0; i < len && o + 8 < cap; i++) {
        unsigned char c = (unsigned char)tok[i];
        if (i >= 40) {
            memcpy(buf + o, "...", 3);
            o += 3;
            break;
        }
        if (c < 0x20 || c >= 0x7f) o += (size_t)snprintf(buf + o, cap - o, "\\x%02x", c);
        else buf[o++] = (char)c;
    }
    buf[o++] = '\'';
    buf[o] = '\0';
    return buf;
}

static int ieq(const char *tok, size_t len, const char *word)
{
    size_t n = strlen(word);
    if (len != n) return 0;
    for (size_t i = 0; i < n; i++) {
        char a = tok[i], b = word[i];
        if (a >= 'a' && a <= 'z') a = (char)(a - 'a' + 'A');
        if (b >= 'a' && b <= 'z') b = (char)(b - 'a' + 'A');
        if (a != b) return 0;
    }
    return 1;
}

static int grow(void **p, size_t elem, int32_t need, int32_t *cap)
{
    if (need <= *cap) return 0;
    int32_t n = *cap ? *cap : 32;
    while (n < need) n *= 2;
    void *q = realloc(*p, (size_t)n * elem);
    if (!q) return -1;
    *p = q;
    return 0;
}

/* ---- tokeniser over the hierarchy ------------------------------------- */

typedef struct cursor {
    const char *p, *end;
    int64_t line;
    const char *path;
} cursor;

typedef struct token {
    const char *s;
    size_t len;
    int64_t line;
    int eof;
} token;

static token next_token(cursor *c)
{
    token t;
    while (c->p < c->end && is_space(*c->p)) {
        if (*c->p == '\n') c->line++;
        c->p++;
    }
    t.s = c->p;
    t.line = c->line;
    t.eof = c->p >= c->end;
    while (c->p < c->end && !is_space(*c->p)) c->p++;
    t.len = (size_t)(c->p - t.s);
    return t;
}

/* Record "PATH:LINE: found TOKEN, expected WHAT" and return LS_ERR_PARSE. */
static int tok_error(ls_error *err, const cursor *c, const token *t, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
static int tok_error(ls_error *err, const cursor *c, const token *t, const char *fmt, ...)
{
    char fb[64], fw[320];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(fw, sizeof fw, fmt, ap);
    va_end(ap);
    return ls_error_set(err, LS_ERR_PARSE, "%s:%lld: found %s, expected %s", c->path,
                        (long long)t->line, describe(t->s, t->len, t->eof, fb, sizeof fb), fw);
}

#define FAIL_TOK(err, c, t, ...) return tok_error(err, c, t, __VA_ARGS__)
#define FAILX(err, c, t, ...)                 \
    do {                                      \
        rc = tok_error(err, c, t, __VA_ARGS__); \
        goto out;                             \
    } while (0)

/* Parse a token as a whole number (float syntax). 0 ok, -1 not a number,
 * -2 not finite as a float. */
static int token_number(const token *t, double *out)
{
    if (t->eof || t->len == 0) return -1;
    const char *q = ls_bvh_parse_number(t->s, out);
    if (!q || (size_t)(q - t->s) != t->len) return -1;
    if (!isfinite((float)*out)) return -2;
    return 0;
}

static int token_count(const token *t, int64_t *out)
{
    if (t->eof || t->len == 0) return -1;
    int64_t v = 0;
    for (size_t i = 0; i < t->len; i++) {
        unsigned d = (unsigned)(unsigned char)t->s[i] - '0';
        if (d >= 10) return -1;
        if (v < INT64_C(1) << 50) v = v * 10 + d;
        else v = INT64_MAX; /* saturate: absurd sizes are reported by the caller */
    }
    *out = v;
    return 0;
}

/* ---- file object ------------------------------------------------------- */

void ls_bvh_close(ls_bvh_file *f)
{
    if (!f) return;
    free(f->path);
    free(f->data);
    if (f->names)
        for (int32_t j = 0; j < f->n_joints; j++) free(f->names[j]);
    free(f->names);
    free(f->parents);
    free(f->offsets);
    free(f->channel_count);
    free(f->channel_types);
    free(f->end_site_parents);
    free(f->end_site_offsets);
    free(f);
}

static int add_joint(ls_bvh_file *f, const char *name, size_t len, int32_t parent, ls_error *err)
{
    int32_t need = f->n_joints + 1, cap = f->cap_joints, c2;
    c2 = cap;
    if (grow((void **)&f->names, sizeof *f->names, need, &c2)) goto nomem;
    c2 = cap;
    if (grow((void **)&f->parents, sizeof *f->parents, need, &c2)) goto nomem;
    c2 = cap;
    if (grow((void **)&f->channel_count, sizeof *f->channel_count, need, &c2)) goto nomem;
    c2 = cap;
    if (grow((void **)&f->offsets, 3 * sizeof *f->offsets, need, &c2)) goto nomem;
    c2 = cap;
    if (grow((void **)&f->channel_types, 6 * sizeof *f->channel_types, need, &c2)) goto nomem;
    f->cap_joints = c2;
    char *nm = malloc(len + 1);
    if (!nm) goto nomem;
    memcpy(nm, name, len);
    nm[len] = '\0';
    int32_t j = f->n_joints++;
    f->names[j] = nm;
    f->parents[j] = parent;
    f->channel_count[j] = 0;
    f->offsets[3 * j] = f->offsets[3 * j + 1] = f->offsets[3 * j + 2] = 0.0f;
    return 0;
nomem:
    ls_error_set(err, LS_ERR_NOMEM, "%s: out of memory reading the hierarchy", f->path);
    return -2;
}

/* Joint name: the rest of the line, trimmed; a trailing '{' is the block's
 * opening brace (sets *brace). */
static void line_rest(cursor *c, const char **s, size_t *len, int *brace)
{
    while (c->p < c->end && (*c->p == ' ' || *c->p == '\t')) c->p++;
    const char *a = c->p;
    while (c->p < c->end && *c->p != '\n' && *c->p != '\r') c->p++;
    const char *b = c->p;
    while (b > a && is_space(b[-1])) b--;
    *brace = 0;
    if (b > a && b[-1] == '{') {
        *brace = 1;
        b--;
        while (b > a && is_space(b[-1])) b--;
    }
    *s = a;
    *len = (size_t)(b - a);
}

/* Per open joint: line of its keyword, whether OFFSET / CHANNELS / children were seen. */
typedef struct open_joint {
    int32_t joint;
    int64_t line;
    int has_offset, has_channels, has_children;
} open_joint;

static int parse_offset(cursor *c, float *dst, const char *what, const char *name, ls_error *err)
{
    static const char axis[3] = {'X', 'Y', 'Z'};
    for (int k = 0; k < 3; k++) {
        token t = next_token(c);
        double v;
        int r = token_number(&t, &v);
        if (r == -2)
            FAIL_TOK(err, c, &t, "a number within float range (OFFSET %c of %s '%s')", axis[k],
                     what, name);
        if (r < 0) FAIL_TOK(err, c, &t, "a number (OFFSET %c of %s '%s')", axis[k], what, name);
        dst[k] = (float)v;
    }
    return 0;
}

static int parse_hierarchy(ls_bvh_file *f, ls_error *err)
{
    cursor cur = {f->data, f->data + f->size, 1, f->path};
    cursor *c = &cur;
    open_joint *stack = NULL;
    int32_t depth = 0, cap_stack = 0;
    int rc = 0;
    token t;

    if (f->size >= 3 && memcmp(f->data, "\xEF\xBB\xBF", 3) == 0) c->p += 3; /* UTF-8 BOM */
    t = next_token(c);
    if (!ieq(t.s, t.len, "HIERARCHY")) FAILX(err, c, &t, "HIERARCHY");

    for (;;) {
        t = next_token(c);
        if (depth == 0) {
            if (ieq(t.s, t.len, "MOTION") && f->n_joints > 0) break;
            if (!ieq(t.s, t.len, "ROOT")) {
                if (f->n_joints == 0) FAILX(err, c, &t, "ROOT");
                FAILX(err, c, &t, "ROOT or MOTION");
            }
        }
        int is_root = ieq(t.s, t.len, "ROOT"), is_joint = ieq(t.s, t.len, "JOINT");
        if (is_root || is_joint) {
            if (is_root && depth > 0) {
                open_joint *o = &stack[depth - 1];
                char fb[64];
                rc = ls_error_set(err, LS_ERR_PARSE,
                                  "%s:%lld: found %s, expected JOINT, End Site or '}' closing "
                                  "joint '%s' (opened at line %lld)",
                                  f->path, (long long)t.line,
                                  describe(t.s, t.len, t.eof, fb, sizeof fb),
                                  f->names[o->joint], (long long)o->line);
                goto out;
            }
            int64_t kw_line = t.line;
            const char *nm;
            size_t nlen;
            int brace;
            line_rest(c, &nm, &nlen, &brace);
            if (nlen == 0) {
                token e = {nm, 0, kw_line, 0};
                FAILX(err, c, &e, "a joint name after %s", is_root ? "ROOT" : "JOINT");
            }
            if (nlen > LS_BVH_MAX_NAME) {
                token e = {nm, nlen, kw_line, 0};
                FAILX(err, c, &e, "a joint name of at most %d bytes", LS_BVH_MAX_NAME);
            }
            if (f->n_joints >= LS_BVH_MAX_JOINTS) {
                rc = ls_error_set(err, LS_ERR_LIMIT,
                                  "%s:%lld: found joint number %d, expected at most %d joints",
                                  f->path, (long long)kw_line, (int)f->n_joints + 1,
                                  LS_BVH_MAX_JOINTS);
                goto out;
            }
            if (depth > 0) {
                stack[depth - 1].has_children = 1;
            }
            int32_t parent = depth > 0 ? stack[depth - 1].joint : -1;
            if (add_joint(f, nm, nlen, parent, err)) {
                rc = LS_ERR_NOMEM;
                goto out;
            }
            if (!brace) {
                t = next_token(c);
                if (!(t.len == 1 && t.s[0] == '{')) {
                    FAILX(err, c, &t, "'{' opening joint '%s'", f->names[f->n_joints - 1]);
                }
            }
            int32_t c2 = cap_stack;
            if (grow((void **)&stack, sizeof *stack, depth + 1, &c2)) {
                rc = ls_error_set(err, LS_ERR_NOMEM, "%s: out of memory", f->path);
                goto out;
            }
            cap_stack = c2;
            open_joint o = {f->n_joints - 1, kw_line, 0, 0, 0};
            stack[depth++] = o;
            continue;
        }
        /* inside a joint */
        open_joint *o = &stack[depth - 1];
        int32_t j = o->joint;
        const char *jn = f->names[j];
        if (ieq(t.s, t.len, "OFFSET")) {
            if (o->has_offset) {
                FAILX(err, c, &t, "one OFFSET per joint (joint '%s' has a second one)", jn);
            }
            o->has_offset = 1;
            rc = parse_offset(c, f->offsets + 3 * j, "joint", jn, err);
            if (rc) goto out;
        } else if (ieq(t.s, t.len, "CHANNELS")) {
            if (o->has_channels) {
                FAILX(err, c, &t, "one CHANNELS line per joint (joint '%s' has a second one)",
                         jn);
            }
            if (o->has_children) {
                FAILX(err, c, &t, "CHANNELS of joint '%s' before its child joints", jn);
            }
            o->has_channels = 1;
            token tn = next_token(c);
            int64_t k;
            if (token_count(&tn, &k) || k > 6) {
                FAILX(err, c, &tn, "a channel count 0..6 after CHANNELS (joint '%s')", jn);
            }
            unsigned seen = 0;
            for (int64_t i = 0; i < k; i++) {
                token tc = next_token(c);
                int code = tc.eof ? -1 : ls_bvh_channel_code(tc.s, tc.len);
                if (code < 0) {
                    FAILX(err, c, &tc,
                             "a channel name (Xposition Yposition Zposition Xrotation Yrotation "
                             "Zrotation) for channel %d of %d of joint '%s'",
                             (int)i + 1, (int)k, jn);
                }
                if (seen & (1u << code)) {
                    FAILX(err, c, &tc, "each channel once (joint '%s' repeats it)", jn);
                }
                seen |= 1u << code;
                f->channel_types[6 * j + i] = (uint8_t)code;
            }
            f->channel_count[j] = (int32_t)k;
            f->n_channels += (int32_t)k;
        } else if (ieq(t.s, t.len, "End")) {
            int64_t kw_line = t.line;
            token ts = next_token(c);
            if (!ieq(ts.s, ts.len, "Site")) {
                FAILX(err, c, &ts, "'Site' after 'End' (End Site in joint '%s')", jn);
            }
            o->has_children = 1;
            token tb = next_token(c);
            if (!(tb.len == 1 && tb.s[0] == '{')) {
                FAILX(err, c, &tb, "'{' opening the End Site of joint '%s'", jn);
            }
            token to = next_token(c);
            if (!ieq(to.s, to.len, "OFFSET")) {
                FAILX(err, c, &to, "OFFSET in the End Site of joint '%s'", jn);
            }
            if (f->n_end_sites >= LS_BVH_MAX_END_SITES) {
                rc = ls_error_set(err, LS_ERR_LIMIT,
                                  "%s:%lld: found End Site number %d, expected at most %d",
                                  f->path, (long long)kw_line, (int)f->n_end_sites + 1,
                                  LS_BVH_MAX_END_SITES);
                goto out;
            }
            int32_t e = f->n_end_sites, c2 = f->cap_end_sites;
            if (grow((void **)&f->end_site_parents, sizeof(int32_t), e + 1, &c2)) goto nomem;
            c2 = f->cap_end_sites;
            if (grow((void **)&f->end_site_offsets, 3 * sizeof(float), e + 1, &c2)) goto nomem;
            f->cap_end_sites = c2;
            rc = parse_offset(c, f->end_site_offsets + 3 * e, "the End Site of joint", jn, err);
            if (rc) goto out;
            f->end_site_parents[e] = j;
            f->n_end_sites++;
            token tc = next_token(c);
            if (!(tc.len == 1 && tc.s[0] == '}')) {
                FAILX(err, c, &tc, "'}' closing the End Site of joint '%s' (opened at line %lld)",
                         jn, (long long)kw_line);
            }
        } else if (t.len == 1 && t.s[0] == '}') {
            if (!o->has_offset) {
                FAILX(err, c, &t, "OFFSET in joint '%s' before its closing '}'", jn);
            }
            depth--;
        } else {
            char fb[64];
            rc = ls_error_set(err, LS_ERR_PARSE,
                              "%s:%lld: found %s, expected OFFSET, CHANNELS, JOINT, End Site or "
                              "'}' closing joint '%s' (opened at line %lld)",
                              f->path, (long long)t.line,
                              describe(t.s, t.len, t.eof, fb, sizeof fb), jn, (long long)o->line);
            goto out;
        }
    }
    free(stack);
    stack = NULL;

    /* motion header */
    t = next_token(c);
    f->frames_line = t.line;
    int64_t frames = -1;
    if (ieq(t.s, t.len, "Frames:")) {
        int64_t label_line = t.line;
        t = next_token(c);
        if (t.line != label_line) t = (token){t.s, 0, label_line, 0}; /* value missing */
    } else if (t.len > 7 && ieq(t.s, 7, "Frames:")) {
        t.s += 7;
        t.len -= 7;
    } else {
        FAILX(err, c, &t, "'Frames:' after MOTION");
    }
    if (token_count(&t, &frames)) FAILX(err, c, &t, "a frame count (whole number) after 'Frames:'");
    t = next_token(c);
    if (!ieq(t.s, t.len, "Frame")) FAILX(err, c, &t, "'Frame Time:'");
    t = next_token(c);
    if (ieq(t.s, t.len, "Time:")) {
        int64_t label_line = t.line;
        t = next_token(c);
        if (t.line != label_line) t = (token){t.s, 0, label_line, 0}; /* value missing */
    } else if (t.len > 5 && ieq(t.s, 5, "Time:")) {
        t.s += 5;
        t.len -= 5;
    } else {
        FAILX(err, c, &t, "'Time:' after 'Frame'");
    }
    double ft;
    if (token_number(&t, &ft) || !(ft > 0.0))
        FAILX(err, c, &t, "a positive frame time in seconds after 'Frame Time:'");
    /* the rest of the Frame Time line must be empty */
    while (c->p < c->end && (*c->p == ' ' || *c->p == '\t' || *c->p == '\r')) c->p++;
    if (c->p < c->end && *c->p != '\n') {
        token x = next_token(c);
        FAILX(err, c, &x, "end of line after the frame time");
    }
    if (c->p < c->end) c->p++;
    f->frame_time = ft;
    f->motion_pos = (size_t)(c->p - f->data);
    f->motion_line = c->line + 1;

    /* sizes, before anything large is allocated */
    int64_t C = f->n_channels;
    size_t rest = f->size - f->motion_pos;
    if (C > 0 && frames > 0) {
        /* every value takes at least one digit and one separator */
        int64_t fit = (int64_t)((rest + 1) / (size_t)(2 * C));
        if (frames > fit) {
            return ls_error_set(err, LS_ERR_PARSE,
                                "%s:%lld: found Frames: %lld, expected at most %lld: the motion "
                                "block is truncated or the count is wrong (%zu bytes cannot hold "
                                "more frames of %lld values)",
                                f->path, (long long)f->frames_line, (long long)frames,
                                (long long)fit, rest, (long long)C);
        }
    }
    if (frames > LS_BVH_MAX_FRAMES)
        return ls_error_set(err, LS_ERR_LIMIT, "%s:%lld: found Frames: %lld, expected at most %lld",
                            f->path, (long long)f->frames_line, (long long)frames,
                            (long long)LS_BVH_MAX_FRAMES);
    if (C == 0 && frames > 0) {
        /* no channels: every frame is still a (blank) line, so the file bounds the count and
         * a tiny file cannot make positions() allocate gigabytes */
        int64_t fit = (int64_t)rest + 1;
        if (frames > fit) {
            return ls_error_set(err, LS_ERR_PARSE,
                                "%s:%lld: found Frames: %lld, expected at most %lld: a skeleton "
                                "without channels still needs one (blank) line per frame",
                                f->path, (long long)f->frames_line, (long long)frames,
                                (long long)fit);
        }
    }
    if (C > 0 && frames > LS_BVH_MAX_VALUE_BYTES / (4 * C))
        return ls_error_set(err, LS_ERR_LIMIT,
                            "%s:%lld: found Frames: %lld of %lld channels (%lld MiB of values), "
                            "expected at most %lld MiB",
                            f->path, (long long)f->frames_line, (long long)frames, (long long)C,
                            (long long)(frames * C * 4 >> 20),
                            (long long)(LS_BVH_MAX_VALUE_BYTES >> 20));
    f->n_frames = frames;
    return 0;
nomem:
    rc = ls_error_set(err, LS_ERR_NOMEM, "%s: out of memory reading the hierarchy", f->path);
out:
    free(stack);
    return rc;
}

static int finish_open(ls_bvh_file *f, ls_bvh_file **out, ls_error *err)
{
    int rc = parse_hierarchy(f, err);
    if (rc) {
        ls_bvh_close(f);
        return rc;
    }
    /* compact channel types: 6 slots per joint -> file order */
    int32_t total = 0;
    for (int32_t j = 0; j < f->n_joints; j++) {
        for (int32_t k = 0; k < f->channel_count[j]; k++)
            f->channel_types[total + k] = f->channel_types[6 * j + k];
        total += f->channel_count[j];
    }
    ls_bvh_skeleton *s = &f->skel;
    s->n_joints = f->n_joints;
    s->n_end_sites = f->n_end_sites;
    s->n_channels = f->n_channels;
    s->names = (const char *const *)f->names;
    s->parents = f->parents;
    s->offsets = f->offsets;
    s->channel_count = f->channel_count;
    s->channel_types = f->channel_types;
    s->end_site_parents = f->end_site_parents;
    s->end_site_offsets = f->end_site_offsets;
    *out = f;
    return LS_OK;
}

static ls_bvh_file *new_file(const char *name, ls_error *err)
{
    ls_bvh_file *f = calloc(1, sizeof *f);
    if (f) {
        size_t n = strlen(name);
        f->path = malloc(n + 1);
        if (f->path) {
            memcpy(f->path, name, n + 1);
            return f;
        }
        free(f);
    }
    ls_error_set(err, LS_ERR_NOMEM, "%s: out of memory", name);
    return NULL;
}

int ls_bvh_open_memory(const char *data, size_t size, const char *name, ls_bvh_file **out,
                       ls_error *err)
{
    if (!out) return ls_error_set(err, LS_ERR_VALUE, "ls_bvh_open_memory: out is NULL");
    *out = NULL;
    if (!name) name = "<memory>";
    if (!data && size) return ls_error_set(err, LS_ERR_VALUE, "%s: data is NULL", name);
    if ((unsigned long long)size > (unsigned long long)LS_BVH_MAX_FILE_BYTES)
        return ls_error_set(err, LS_ERR_LIMIT, "%s: %zu bytes, expected at most %lld", name, size,
                            (long long)LS_BVH_MAX_FILE_BYTES);
    ls_bvh_file *f = new_file(name, err);
    if (!f) return LS_ERR_NOMEM;
    f->data = malloc(size + 1);
    if (!f->data) {
        ls_bvh_close(f);
        return ls_error_set(err, LS_ERR_NOMEM, "%s: out of memory for %zu bytes", name, size);
    }
    if (size) memcpy(f->data, data, size);
    f->data[size] = '\0';
    f->size = size;
    return finish_open(f, out, err);
}

static int io_error(ls_error *err, const char *path, const char *what, int e)
{
    char buf[128];
    if (strerror_r(e, buf, sizeof buf) != 0) snprintf(buf, sizeof buf, "error %d", e);
    return ls_error_set(err, LS_ERR_IO, "%s: cannot %s: %s", path, what, buf);
}

int ls_bvh_open(const char *path, ls_bvh_file **out, ls_error *err)
{
    if (!out) return ls_error_set(err, LS_ERR_VALUE, "ls_bvh_open: out is NULL");
    *out = NULL;
    if (!path) return ls_error_set(err, LS_ERR_VALUE, "ls_bvh_open: path is NULL");
    FILE *fp = fopen(path, "rb");
    if (!fp) return io_error(err, path, "open", errno);
    struct stat st;
    if (fstat(fileno(fp), &st) != 0) {
        int e = errno;
        fclose(fp);
        return io_error(err, path, "stat", e);
    }
    if (!S_ISREG(st.st_mode)) {
        fclose(fp);
        return ls_error_set(err, LS_ERR_IO, "%s: cannot read: not a regular file", path);
    }
    if ((long long)st.st_size > (long long)LS_BVH_MAX_FILE_BYTES) {
        fclose(fp);
        return ls_error_set(err, LS_ERR_LIMIT, "%s: %lld bytes, expected at most %lld", path,
                            (long long)st.st_size, (long long)LS_BVH_MAX_FILE_BYTES);
    }
    ls_bvh_file *f = new_file(path, err);
    if (!f) {
        fclose(fp);
        return LS_ERR_NOMEM;
    }
    size_t size = (size_t)st.st_size;
    f->data = malloc(size + 1);
    if (!f->data) {
        fclose(fp);
        ls_bvh_close(f);
        return ls_error_set(err, LS_ERR_NOMEM, "%s: out of memory for %zu bytes", path, size);
    }
    size_t got = size ? fread(f->data, 1, size, fp) : 0;
    int e = errno, bad = ferror(fp);
    fclose(fp);
    if (bad || got != size) {
        ls_bvh_close(f);
        if (bad) return io_error(err, path, "read", e);
        return ls_error_set(err, LS_ERR_IO, "%s: cannot read: got %zu of %zu bytes", path, got,
                            size);
    }
    f->data[size] = '\0';
    f->size = size;
    return finish_open(f, out, err);
}

const ls_bvh_skeleton *ls_bvh_file_skeleton(const ls_bvh_file *f) { return f ? &f->skel : NULL; }
int64_t ls_bvh_file_frames(const ls_bvh_file *f) { return f ? f->n_frames : 0; }
double ls_bvh_file_frame_time(const ls_bvh_file *f) { return f ? f->frame_time : 0.0; }
size_t ls_bvh_file_values_bytes(const ls_bvh_file *f)
{
    return f ? (size_t)f->n_frames * (size_t)f->n_channels * sizeof(float) : 0;
}

/* The run of non-space characters at p (for messages). */
static size_t word_len(const char *p, const char *end)
{
    const char *q = p;
    while (q < end && !is_space(*q)) q++;
    return (size_t)(q - p);
}

static int starts_nonfinite(const char *p, size_t n)
{
    if (n && (*p == '+' || *p == '-')) p++, n--;
    char w[4] = {0};
    for (size_t i = 0; i < 3 && i < n; i++) w[i] = (char)(p[i] | 0x20);
    return n >= 3 && (memcmp(w, "nan", 3) == 0 || memcmp(w, "inf", 3) == 0);
}

/* Diagnose the value at p (value c of frame fr) that the fast loop refused. */
static int value_error(const ls_bvh_file *f, const char *p, int64_t fr, int32_t c, ls_error *err)
{
    const char *end = f->data + f->size;
    long long line = (long long)(f->motion_line + fr), F = (long long)f->n_frames;
    int C = (int)f->n_channels;
    char fb[64];
    if (p >= end) {
        if (c == 0)
            return ls_error_set(err, LS_ERR_PARSE,
                                "%s:%lld: found end of file after %lld frames, expected %lld "
                                "frames (Frames: %lld): the motion block is truncated",
                                f->path, line, (long long)fr, F, F);
        return ls_error_set(err, LS_ERR_PARSE,
                            "%s:%lld: found end of file after %d of %d values of frame %lld, "
                            "expected %d values: the motion block is truncated",
                            f->path, line, (int)c, C, (long long)fr + 1, C);
    }
    if (*p == '\n' || *p == '\r') {
        if (c == 0)
            return ls_error_set(err, LS_ERR_PARSE,
                                "%s:%lld: found an empty line, expected %d values of frame %lld",
                                f->path, line, C, (long long)fr + 1);
        return ls_error_set(err, LS_ERR_PARSE,
                            "%s:%lld: found end of line after %d values, expected %d values "
                            "(frame %lld has too few values)",
                            f->path, line, (int)c, C, (long long)fr + 1);
    }
    size_t n = word_len(p, end);
    const char *tok = describe(p, n, 0, fb, sizeof fb);
    double v;
    const char *q = ls_bvh_parse_number(p, &v);
    if (q && (size_t)(q - p) == n)
        return ls_error_set(err, LS_ERR_PARSE,
                            "%s:%lld: found %s, expected a number within float range (value %d "
                            "of frame %lld)",
                            f->path, line, tok, (int)c + 1, (long long)fr + 1);
    if (starts_nonfinite(p, n))
        return ls_error_set(err, LS_ERR_PARSE,
                            "%s:%lld: found %s, expected a finite number (value %d of frame %lld)",
                            f->path, line, tok, (int)c + 1, (long long)fr + 1);
    return ls_error_set(err, LS_ERR_PARSE,
                        "%s:%lld: found %s, expected a number (value %d of frame %lld)", f->path,
                        line, tok, (int)c + 1, (long long)fr + 1);
}

int ls_bvh_file_read_values(const ls_bvh_file *f, float *values, ls_error *err)
{
    if (!f) return ls_error_set(err, LS_ERR_VALUE, "ls_bvh_file_read_values: file is NULL");
    const int64_t F = f->n_frames;
    const int32_t C = f->n_channels;
    if (F > 0 && C > 0 && !values)
        return ls_error_set(err, LS_ERR_VALUE, "%s: values buffer is NULL", f->path);
    const char *p = f->data + f->motion_pos;
    const char *const end = f->data + f->size;
    float *o = values;
    if (C > 0) {
        for (int64_t fr = 0; fr < F; fr++) {
            for (int32_t c = 0; c < C; c++) {
                while (*p == ' ' || *p == '\t') p++;
                double d;
                const char *q = ls_bvh_parse_number(p, &d);
                if (!q) return value_error(f, p, fr, c, err);
                char t = *q;
                if (!(t == ' ' || t == '\t' || t == '\n' || t == '\r' || (t == '\0' && q == end)))
                    return value_error(f, p, fr, c, err);
                float v = (float)d;
                if (!isfinite(v)) return value_error(f, p, fr, c, err);
                *o++ = v;
                p = q;
            }
            while (*p == ' ' || *p == '\t') p++;
            if (*p == '\n') {
                p++;
            } else if (*p == '\r') {
                p++;
                if (*p == '\n') p++;
            } else if (p < end) {
                char fb[64];
                size_t n = word_len(p, end);
                return ls_error_set(err, LS_ERR_PARSE,
                                    "%s:%lld: found %s after %d values, expected end of line "
                                    "(frame %lld has too many values)",
                                    f->path, (long long)(f->motion_line + fr),
                                    describe(p, n, 0, fb, sizeof fb), (int)C, (long long)fr + 1);
            }
        }
    }
    /* only white space may follow the last frame */
    int64_t line = f->motion_line + F - 1 + (F == 0);
    if (F > 0 && p > f->data && (p[-1] == '\n' || p[-1] == '\r')) line++;
    while (p < end && is_space(*p)) {
        if (*p == '\n') line++;
        p++;
    }
    if (p < end) {
        char fb[64];
        size_t n = word_len(p, end);
        return ls_error_set(err, LS_ERR_PARSE,
                            "%s:%lld: found %s after the last of %lld frames, expected end of "
                            "file (Frames: %lld on line %lld disagrees with the data)",
                            f->path, (long long)line, describe(p, n, 0, fb, sizeof fb),
                            (long long)F, (long long)F, (long long)f->frames_line);
    }
    return LS_OK;
}

void ls_bvh_motion_free(ls_bvh_motion *m)
{
    if (!m) return;
    ls_bvh_close(m->file);
    free(m->values);
    memset(m, 0, sizeof *m);
}

static int read_motion(ls_bvh_file *f, ls_bvh_motion *out, ls_error *err)
{
    size_t n = ls_bvh_file_values_bytes(f);
    float *v = malloc(n ? n : 1);
    if (!v) {
        int rc = ls_error_set(err, LS_ERR_NOMEM, "%s: out of memory for %zu bytes of values",
                              f->path, n);
        ls_bvh_close(f);
        return rc;
    }
    int rc = ls_bvh_file_read_values(f, v, err);
    if (rc) {
        free(v);
        ls_bvh_close(f);
        return rc;
    }
    out->file = f;
    out->skeleton = *ls_bvh_file_skeleton(f);
    out->n_frames = f->n_frames;
    out->frame_time = f->frame_time;
    out->values = v;
    return LS_OK;
}

int ls_bvh_read(const char *path, ls_bvh_motion *out, ls_error *err)
{
    if (!out) return ls_error_set(err, LS_ERR_VALUE, "ls_bvh_read: out is NULL");
    memset(out, 0, sizeof *out);
    ls_bvh_file *f;
    int rc = ls_bvh_open(path, &f, err);
    if (rc) return rc;
    return read_motion(f, out, err);
}

int ls_bvh_read_memory(const char *data, size_t size, const char *name, ls_bvh_motion *out,
                       ls_error *err)
{
    if (!out) return ls_error_set(err, LS_ERR_VALUE, "ls_bvh_read_memory: out is NULL");
    memset(out, 0, sizeof *out);
    ls_bvh_file *f;
    int rc = ls_bvh_open_memory(data, size, name, &f, err);
    if (rc) return rc;
    return read_motion(f, out, err);
}
