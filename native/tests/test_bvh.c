/* test_bvh.c - the BVH reader (valid variants, every malformed case with its
 * message), the number parser against strtod, and the writer (round trip,
 * atomic replacement). */
#include "test.h"
#include "ls_bvh.h"
#include "../src/bvh_internal.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* Line numbers:            1         2          3    4                 5 */
static const char *BASE = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n"
                          "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
                          /* 6 */ "  JOINT Chest\n"
                          /* 7 */ "  {\n"
                          /* 8 */ "    OFFSET 0 10 0\n"
                          /* 9 */ "    CHANNELS 3 Zrotation Xrotation Yrotation\n"
                          /* 10 */ "    End Site\n"
                          /* 11 */ "    {\n"
                          /* 12 */ "      OFFSET 0 5 0\n"
                          /* 13 */ "    }\n"
                          /* 14 */ "  }\n"
                          /* 15 */ "}\n"
                          /* 16 */ "MOTION\n"
                          /* 17 */ "Frames: 2\n"
                          /* 18 */ "Frame Time: 0.5\n"
                          /* 19 */ "1 2 3 4 5 6 7 8 9\n"
                          /* 20 */ "1.5 -2.25 3e1 4E-1 +5 .5 7. 8 9\n";

/* Replace the first occurrence of `from` in BASE by `to` (malloc'd result). */
static char *edit(const char *src, const char *from, const char *to)
{
    const char *at = strstr(src, from);
    if (!at) return NULL;
    size_t a = (size_t)(at - src), nf = strlen(from), nt = strlen(to), ns = strlen(src);
    char *out = malloc(ns - nf + nt + 1);
    memcpy(out, src, a);
    memcpy(out + a, to, nt);
    memcpy(out + a + nt, at + nf, ns - a - nf + 1);
    return out;
}

static int read_text(const char *text, ls_bvh_motion *m, ls_error *err)
{
    return ls_bvh_read_memory(text, strlen(text), "t.bvh", m, err);
}

static void test_bvh_reads_base(void)
{
    ls_bvh_motion m;
    ls_error err;
    int rc = read_text(BASE, &m, &err);
    CHECK(rc == LS_OK);
    if (rc) {
        printf("  %s\n", err.message);
        return;
    }
    const ls_bvh_skeleton *s = &m.skeleton;
    CHECK(s->n_joints == 2 && s->n_end_sites == 1 && s->n_channels == 9);
    CHECK(strcmp(s->names[0], "Hips") == 0 && strcmp(s->names[1], "Chest") == 0);
    CHECK(s->parents[0] == -1 && s->parents[1] == 0);
    CHECK(s->offsets[4] == 10.0f);
    CHECK(s->channel_count[0] == 6 && s->channel_count[1] == 3);
    CHECK(s->channel_types[0] == LS_BVH_XPOS && s->channel_types[3] == LS_BVH_ZROT &&
          s->channel_types[4] == LS_BVH_XROT && s->channel_types[5] == LS_BVH_YROT);
    CHECK(s->end_site_parents[0] == 1 && s->end_site_offsets[1] == 5.0f);
    CHECK(m.n_frames == 2 && m.frame_time == 0.5);
    const float want[18] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 1.5f, -2.25f, 30, 0.4f, 5, 0.5f, 7, 8, 9};
    for (int i = 0; i < 18; i++) CHECK(m.values[i] == want[i]);
    ls_bvh_motion_free(&m);
    CHECK(m.values == NULL && m.file == NULL);
}

/* The same values come out of a variant of BASE. */
static void expect_same_as_base(const char *text, const char *what)
{
    ls_bvh_motion a, b;
    ls_error err;
    int ra = read_text(BASE, &a, &err);
    int rb = read_text(text, &b, &err);
    CHECK(ra == LS_OK);
    CHECK(rb == LS_OK);
    if (rb) {
        printf("  %s: %s\n", what, err.message);
        if (!ra) ls_bvh_motion_free(&a);
        return;
    }
    CHECK(b.n_frames == a.n_frames && b.skeleton.n_channels == a.skeleton.n_channels);
    CHECK(b.skeleton.n_joints == a.skeleton.n_joints);
    if (b.n_frames == a.n_frames && b.skeleton.n_channels == a.skeleton.n_channels)
        CHECK(memcmp(a.values, b.values, (size_t)a.n_frames * 9 * sizeof(float)) == 0);
    ls_bvh_motion_free(&a);
    ls_bvh_motion_free(&b);
}

static char *replace_all(const char *src, const char *from, const char *to)
{
    char *cur = malloc(strlen(src) + 1);
    strcpy(cur, src);
    size_t nf = strlen(from), nt = strlen(to);
    char *out = malloc(strlen(src) * (nt + 1) + 1);
    size_t o = 0;
    for (const char *p = cur; *p;) {
        if (strncmp(p, from, nf) == 0) {
            memcpy(out + o, to, nt);
            o += nt;
            p += nf;
        } else {
            out[o++] = *p++;
        }
    }
    out[o] = '\0';
    free(cur);
    return out;
}

static void test_bvh_accepts_variants(void)
{
    char *crlf = replace_all(BASE, "\n", "\r\n");
    expect_same_as_base(crlf, "CRLF");
    free(crlf);
    char *tabs = replace_all(BASE, " ", " \t  ");
    expect_same_as_base(tabs, "tabs and extra spaces");
    free(tabs);
    char *bom = malloc(strlen(BASE) + 4);
    strcpy(bom, "\xEF\xBB\xBF");
    strcat(bom, BASE);
    expect_same_as_base(bom, "BOM");
    free(bom);
    /* trailing blank lines, or no final newline */
    char *trail = malloc(strlen(BASE) + 8);
    strcpy(trail, BASE);
    strcat(trail, "\n\n  \n");
    expect_same_as_base(trail, "trailing blank lines");
    trail[strlen(BASE) - 1] = '\0';
    expect_same_as_base(trail, "no final newline");
    free(trail);
    char *lower = edit(BASE, "Frames: 2", "frames:2");
    expect_same_as_base(lower, "glued Frames:");
    free(lower);
    char *brace = edit(BASE, "ROOT Hips\n{", "ROOT Hips {");
    expect_same_as_base(brace, "brace on the name line");
    free(brace);
    char *chn = edit(BASE, "Zrotation Xrotation Yrotation\n    End", "zROTATION xrotation YROTATION\n    End");
    expect_same_as_base(chn, "channel names in any case");
    free(chn);
    char *exps = edit(BASE, "1 2 3 4 5 6 7 8 9\n", "1e0 0.2e1 30e-1 +4 5.000 6 7 8 9\n");
    expect_same_as_base(exps, "exponents");
    free(exps);
}

static void test_bvh_any_hierarchy(void)
{
    /* two roots, a joint without CHANNELS, position channels on a child in
     * another order, a name with spaces, zero frames */
    const char *t = "HIERARCHY\nROOT A\n{\nOFFSET 1 2 3\nCHANNELS 1 Yrotation\nJOINT Left Arm\n{\n"
                    "OFFSET 0 1 0\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\n}\n"
                    "ROOT B\n{\nOFFSET 0 0 0\nJOINT C\n{\nOFFSET 1 0 0\n"
                    "CHANNELS 4 Xrotation Zposition Xposition Zrotation\n}\n}\n"
                    "MOTION\nFrames: 0\nFrame Time: 0.01\n";
    ls_bvh_motion m;
    ls_error err;
    int rc = read_text(t, &m, &err);
    CHECK(rc == LS_OK);
    if (rc) {
        printf("  %s\n", err.message);
        return;
    }
    CHECK(m.skeleton.n_joints == 4 && m.skeleton.n_channels == 5 && m.n_frames == 0);
    CHECK(strcmp(m.skeleton.names[1], "Left Arm") == 0);
    CHECK(m.skeleton.parents[2] == -1 && m.skeleton.parents[3] == 2);
    CHECK(m.skeleton.channel_count[2] == 0);
    CHECK(m.skeleton.channel_types[1] == LS_BVH_XROT && m.skeleton.channel_types[2] == LS_BVH_ZPOS);
    ls_bvh_motion_free(&m);
}

typedef struct bad_case {
    const char *what, *from, *to; /* edit of BASE (from == NULL: `to` is the whole text) */
    int code;
    const char *msg; /* substring of the message */
} bad_case;

static const bad_case BAD[] = {
    {"empty file", NULL, "", LS_ERR_PARSE, "t.bvh:1: found end of file, expected HIERARCHY"},
    {"no HIERARCHY", "HIERARCHY", "HIERARCH", LS_ERR_PARSE,
     "t.bvh:1: found 'HIERARCH', expected HIERARCHY"},
    {"truncated motion block", "1.5 -2.25 3e1 4E-1 +5 .5 7. 8 9\n", "1.5 -2.25 3e1 4E-1 +5",
     LS_ERR_PARSE, "t.bvh:20: found end of file after 5 of 9 values of frame 2, expected 9 values"},
    {"truncated after a frame", NULL,
     "HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n}\nMOTION\nFrames: 3\n"
     "Frame Time: 1\n1.000000\n2.000000\n", LS_ERR_PARSE,
     "t.bvh:12: found end of file after 2 frames, expected 3 frames (Frames: 3): the motion block is truncated"},
    {"missing last frame", "Frames: 2", "Frames: 3", LS_ERR_PARSE, "t.bvh:17: found Frames: 3"},
    {"too many values", "1 2 3 4 5 6 7 8 9\n", "1 2 3 4 5 6 7 8 9 10\n", LS_ERR_PARSE,
     "t.bvh:19: found '10' after 9 values, expected end of line (frame 1 has too many values)"},
    {"too few values", "1 2 3 4 5 6 7 8 9\n", "1 2 3 4 5 6 7 8\n", LS_ERR_PARSE,
     "t.bvh:19: found end of line after 8 values, expected 9 values (frame 1 has too few"},
    {"empty line in motion", "1 2 3 4 5 6 7 8 9\n", "\n1 2 3 4 5 6 7 8 9\n", LS_ERR_PARSE,
     "t.bvh:19: found an empty line, expected 9 values of frame 1"},
    {"non-number", "1 2 3 4 5 6 7 8 9\n", "1 2 3 abc 5 6 7 8 9\n", LS_ERR_PARSE,
     "t.bvh:19: found 'abc', expected a number (value 4 of frame 1)"},
    {"number with junk", "1 2 3 4 5 6 7 8 9\n", "1 2 3 4.5.6 5 6 7 8 9\n", LS_ERR_PARSE,
     "t.bvh:19: found '4.5.6', expected a number (value 4 of frame 1)"},
    {"comma decimal", "1 2 3 4 5 6 7 8 9\n", "1 2 3 4,5 5 6 7 8 9\n", LS_ERR_PARSE,
     "found '4,5', expected a number"},
    {"hex", "1 2 3 4 5 6 7 8 9\n", "1 2 0x10 4 5 6 7 8 9\n", LS_ERR_PARSE,
     "found '0x10', expected a number"},
    {"dangling exponent", "1 2 3 4 5 6 7 8 9\n", "1 2 3e 4 5 6 7 8 9\n", LS_ERR_PARSE,
     "found '3e', expected a number"},
    {"NaN", "1.5 -2.25", "nan -2.25", LS_ERR_PARSE,
     "t.bvh:20: found 'nan', expected a finite number (value 1 of frame 2)"},
    {"infinity", "1 2 3 4 5 6 7 8 9\n", "1 2 3 4 5 6 7 8 -inf\n", LS_ERR_PARSE,
     "t.bvh:19: found '-inf', expected a finite number (value 9 of frame 1)"},
    {"overflow", "1 2 3 4 5 6 7 8 9\n", "1 2 3 4 5 6 7 8 1e39\n", LS_ERR_PARSE,
     "t.bvh:19: found '1e39', expected a number within float range"},
    {"unknown channel", "Zrotation Xrotation Yrotation\n    End", "Zrotation Wrotation Yrotation\n    End",
     LS_ERR_PARSE, "t.bvh:9: found 'Wrotation', expected a channel name"},
    {"too many channels", "CHANNELS 3", "CHANNELS 7", LS_ERR_PARSE,
     "t.bvh:9: found '7', expected a channel count 0..6"},
    {"channel count larger than list", "CHANNELS 3", "CHANNELS 4", LS_ERR_PARSE,
     "t.bvh:10: found 'End', expected a channel name"},
    {"repeated channel", "Zrotation Xrotation Yrotation\n    End", "Zrotation Xrotation Zrotation\n    End",
     LS_ERR_PARSE, "t.bvh:9: found 'Zrotation', expected each channel once"},
    {"missing closing brace", "  }\n}\nMOTION", "  }\nMOTION", LS_ERR_PARSE,
     "t.bvh:15: found 'MOTION', expected OFFSET, CHANNELS, JOINT, End Site or '}' closing joint "
     "'Hips' (opened at line 2)"},
    {"extra closing brace", "}\nMOTION", "}\n}\nMOTION", LS_ERR_PARSE,
     "t.bvh:16: found '}', expected ROOT or MOTION"},
    {"missing opening brace", "JOINT Chest\n  {\n", "JOINT Chest\n", LS_ERR_PARSE,
     "t.bvh:7: found 'OFFSET', expected '{' opening joint 'Chest'"},
    {"short OFFSET", "OFFSET 0 10 0", "OFFSET 0 10", LS_ERR_PARSE,
     "t.bvh:9: found 'CHANNELS', expected a number (OFFSET Z of joint 'Chest')"},
    {"missing OFFSET", "    OFFSET 0 10 0\n", "", LS_ERR_PARSE,
     "found '}', expected OFFSET in joint 'Chest' before its closing '}'"},
    {"End without Site", "End Site", "End Sight", LS_ERR_PARSE,
     "t.bvh:10: found 'Sight', expected 'Site' after 'End'"},
    {"unknown keyword", "  JOINT Chest", "  JOINTS Chest", LS_ERR_PARSE,
     "t.bvh:6: found 'JOINTS', expected OFFSET, CHANNELS, JOINT, End Site or '}'"},
    {"no MOTION", "MOTION\n", "MOTON\n", LS_ERR_PARSE, "t.bvh:16: found 'MOTON', expected ROOT or MOTION"},
    {"hierarchy ends early", NULL,
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n", LS_ERR_PARSE,
     "t.bvh:5: found end of file, expected OFFSET, CHANNELS, JOINT, End Site or '}'"},
    {"negative frames", "Frames: 2", "Frames: -2", LS_ERR_PARSE,
     "t.bvh:17: found '-2', expected a frame count"},
    {"absurd frames", "Frames: 2", "Frames: 1000000000000", LS_ERR_PARSE,
     "t.bvh:17: found Frames: 1000000000000, expected at most 2"},
    {"more data than frames", "Frames: 2", "Frames: 1", LS_ERR_PARSE,
     "t.bvh:20: found '1.5' after the last of 1 frames, expected end of file (Frames: 1 on line 17"},
    {"zero frame time", "Frame Time: 0.5", "Frame Time: 0", LS_ERR_PARSE,
     "t.bvh:18: found '0', expected a positive frame time"},
    {"missing frame time", "Frame Time: 0.5", "Frame Time:", LS_ERR_PARSE,
     "t.bvh:18: found end of line, expected a positive frame time"},
    {"junk after frame time", "Frame Time: 0.5", "Frame Time: 0.5 fps", LS_ERR_PARSE,
     "t.bvh:18: found 'fps', expected end of line after the frame time"},
    {"missing joint name", "JOINT Chest", "JOINT", LS_ERR_PARSE,
     "t.bvh:6: found end of line, expected a joint name after JOINT"},
    {"ROOT inside a joint", "  JOINT Chest", "  ROOT Chest", LS_ERR_PARSE,
     "t.bvh:6: found 'ROOT', expected JOINT, End Site or '}' closing joint 'Hips'"},
};

static void test_bvh_rejects_malformed(void)
{
    for (size_t i = 0; i < sizeof BAD / sizeof BAD[0]; i++) {
        const bad_case *b = &BAD[i];
        if (!b->msg) continue;
        char *text = b->from ? edit(BASE, b->from, b->to) : strcpy(malloc(strlen(b->to) + 1), b->to);
        if (!text) {
            printf("  case '%s': edit not applicable\n", b->what);
            CHECK(text != NULL);
            continue;
        }
        ls_bvh_motion m;
        ls_error err;
        ls_error_clear(&err);
        int rc = read_text(text, &m, &err);
        if (rc != b->code || !strstr(err.message, b->msg)) {
            printf("  case '%s': rc %d, message \"%s\"\n    expected rc %d and \"%s\"\n", b->what,
                   rc, err.message, b->code, b->msg);
        }
        CHECK(rc == b->code);
        CHECK(strstr(err.message, b->msg) != NULL);
        CHECK(m.file == NULL && m.values == NULL); /* no partial object */
        free(text);
    }
}

static void test_bvh_rejects_nul_byte(void)
{
    size_t n = strlen(BASE);
    char *t = malloc(n);
    memcpy(t, BASE, n);
    char *at = strstr(t, "1 2 3 4");
    at[2] = '\0';
    ls_bvh_motion m;
    ls_error err;
    int rc = ls_bvh_read_memory(t, n, "t.bvh", &m, &err);
    CHECK(rc == LS_ERR_PARSE);
    CHECK(strstr(err.message, "t.bvh:19: found '\\x00") != NULL);
    free(t);
}

static void test_bvh_limits(void)
{
    /* more joints than LS_BVH_MAX_JOINTS: a flat fan of joints under one root */
    size_t cap = (size_t)(LS_BVH_MAX_JOINTS + 2) * 40 + 200, o = 0;
    char *t = malloc(cap);
    o += (size_t)snprintf(t + o, cap - o, "HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\n");
    for (int j = 0; j < LS_BVH_MAX_JOINTS; j++)
        o += (size_t)snprintf(t + o, cap - o, "JOINT j%d\n{\nOFFSET 0 0 0\n}\n", j);
    o += (size_t)snprintf(t + o, cap - o, "}\nMOTION\nFrames: 0\nFrame Time: 1\n");
    ls_bvh_motion m;
    ls_error err;
    int rc = ls_bvh_read_memory(t, o, "big.bvh", &m, &err);
    CHECK(rc == LS_ERR_LIMIT);
    CHECK(strstr(err.message, "big.bvh:") && strstr(err.message, "expected at most 10000 joints"));
    free(t);
    /* a frame count the memory cap refuses although the text could hold it is
     * not testable without gigabytes; the per-byte estimate is: */
    ls_bvh_file *f = NULL;
    const char *hdr = "HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n}\nMOTION\n"
                      "Frames: 300000000\nFrame Time: 1\n0\n";
    rc = ls_bvh_open_memory(hdr, strlen(hdr), "h.bvh", &f, &err);
    CHECK(rc == LS_ERR_PARSE && f == NULL);
    CHECK(strstr(err.message, "h.bvh:8: found Frames: 300000000, expected at most 1") != NULL);
}

static void test_bvh_no_file(void)
{
    ls_bvh_motion m;
    ls_error err;
    int rc = ls_bvh_read("/nonexistent/dir/x.bvh", &m, &err);
    CHECK(rc == LS_ERR_IO);
    CHECK(strstr(err.message, "/nonexistent/dir/x.bvh: cannot open") != NULL);
    rc = ls_bvh_read("/tmp", &m, &err);
    CHECK(rc == LS_ERR_IO);
}

/* xorshift for reproducible random numbers without global state */
static uint64_t rnd(uint64_t *s)
{
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    return *s;
}

static void test_bvh_number_parser_matches_strtod(void)
{
    uint64_t seed = 0x9E3779B97F4A7C15ull;
    char buf[96];
    int bad = 0, n_tested = 0;
    for (int i = 0; i < 300000; i++) {
        uint64_t r = rnd(&seed);
        int kind = (int)(r % 6);
        double x;
        /* random double over many magnitudes */
        union { uint64_t u; double d; } u;
        u.u = rnd(&seed);
        x = u.d;
        if (!isfinite(x)) continue;
        double mag = ldexp(1.0, (int)(rnd(&seed) % 80) - 40);
        x = fmod(x, 1.0) * mag;
        switch (kind) {
        case 0: snprintf(buf, sizeof buf, "%.6f", x); break;
        case 1: snprintf(buf, sizeof buf, "%.9g", x); break;
        case 2: snprintf(buf, sizeof buf, "%.17g", x); break;
        case 3: snprintf(buf, sizeof buf, "%.3e", x); break;
        case 4: snprintf(buf, sizeof buf, "%.8f", (float)x); break;
        default: {
            /* raw digit strings: up to 25 digits, a point anywhere, exponent -45..45 */
            int nd = 1 + (int)(rnd(&seed) % 25), pt = (int)(rnd(&seed) % (unsigned)(nd + 1)), o = 0;
            if (rnd(&seed) & 1) buf[o++] = '-';
            for (int k = 0; k < nd; k++) {
                if (k == pt) buf[o++] = '.';
                buf[o++] = (char)('0' + rnd(&seed) % 10);
            }
            if (rnd(&seed) & 1) o += snprintf(buf + o, sizeof buf - (size_t)o, "e%d",
                                              (int)(rnd(&seed) % 91) - 45);
            buf[o] = '\0';
        }
        }
        double mine;
        const char *end = ls_bvh_parse_number(buf, &mine);
        char *ref_end;
        double ref = strtod(buf, &ref_end);
        n_tested++;
        if (!end || end != ref_end || memcmp(&mine, &ref, sizeof mine) != 0 ||
            (float)mine != (float)ref) {
            if (bad++ < 5) printf("  '%s': mine %.17g, strtod %.17g\n", buf, mine, ref);
        }
    }
    CHECK(bad == 0);
    CHECK(n_tested > 250000);
    /* edge cases */
    const char *edges[] = {"0", "-0", "0.0", "00012", "1.", ".5", "+7", "1e308", "1e-320",
                           "9007199254740993", "123456789012345678901234567890",
                           "0.000000000000000000000000000001", "3.4028234663852886e38",
                           "1.17549435e-38", "4.9e-324", "2.2250738585072014e-308"};
    for (size_t i = 0; i < sizeof edges / sizeof edges[0]; i++) {
        double mine, ref = strtod(edges[i], NULL);
        const char *end = ls_bvh_parse_number(edges[i], &mine);
        CHECK(end && *end == '\0');
        CHECK(memcmp(&mine, &ref, sizeof mine) == 0);
    }
    const char *nots[] = {"", "-", "+", ".", "e5", "-.e1", "nan", "inf", "x1"};
    for (size_t i = 0; i < sizeof nots / sizeof nots[0]; i++) {
        double v;
        CHECK(ls_bvh_parse_number(nots[i], &v) == NULL);
    }
}

static char *tmp_dir(void)
{
    const char *base = getenv("TMPDIR");
    char *d = malloc(512);
    snprintf(d, 512, "%s/ls_test_bvh_XXXXXX", base && base[0] ? base : "/tmp");
    if (!mkdtemp(d)) {
        free(d);
        return NULL;
    }
    return d;
}

static void test_bvh_write_round_trip(void)
{
    char *dir = tmp_dir();
    CHECK(dir != NULL);
    if (!dir) return;
    char path[600];
    snprintf(path, sizeof path, "%s/rt.bvh", dir);
    /* a skeleton with mixed channel layouts and two end sites under one joint */
    const char *names[] = {"Root", "Spine", "Left Arm", "Leg"};
    const int32_t parents[] = {-1, 0, 1, 0};
    const float offsets[] = {0, 0, 0, 0, 10.5f, 0, 3, 0, -1e-3f, 2, -9, 0};
    const int32_t counts[] = {6, 3, 0, 4};
    const uint8_t types[] = {LS_BVH_XPOS, LS_BVH_YPOS, LS_BVH_ZPOS, LS_BVH_YROT, LS_BVH_XROT,
                             LS_BVH_ZROT, LS_BVH_XROT, LS_BVH_ZROT, LS_BVH_YROT,
                             LS_BVH_ZROT, LS_BVH_XPOS, LS_BVH_XROT, LS_BVH_YPOS};
    const int32_t esp[] = {2, 2, 3};
    const float eso[] = {0, 1, 0, 0, 0, 1, 0, -2, 0};
    ls_bvh_skeleton s = {4, 3, 13, names, parents, offsets, counts, types, esp, eso};
    enum { F = 50, C = 13 };
    float *v = malloc(sizeof(float) * F * C);
    uint64_t seed = 12345;
    for (int i = 0; i < F * C; i++)
        v[i] = (float)((double)(rnd(&seed) % 2000000) / 1000.0 - 1000.0) * (i % 7 == 0 ? 1e-3f : 1.0f);
    v[5] = -0.0f;
    v[6] = 123456.789f;
    int rc = ls_bvh_write(path, &s, 1.0 / 30.0, F, v, 6, NULL);
    CHECK(rc == LS_OK);
    ls_bvh_motion m;
    ls_error err;
    rc = ls_bvh_read(path, &m, &err);
    CHECK(rc == LS_OK);
    if (rc) {
        printf("  %s\n", err.message);
    } else {
        CHECK(m.skeleton.n_joints == 4 && m.skeleton.n_channels == 13 && m.skeleton.n_end_sites == 3);
        CHECK(m.n_frames == F);
        CHECK(m.frame_time == 1.0 / 30.0);
        for (int j = 0; j < 4; j++) {
            CHECK(strcmp(m.skeleton.names[j], names[j]) == 0);
            CHECK(m.skeleton.parents[j] == parents[j]);
            CHECK(m.skeleton.channel_count[j] == counts[j]);
        }
        CHECK(memcmp(m.skeleton.channel_types, types, 13) == 0);
        CHECK(memcmp(m.skeleton.end_site_parents, esp, sizeof esp) == 0);
        for (int k = 0; k < 12; k++) CHECK_NEAR(m.skeleton.offsets[k], offsets[k], 5e-7);
        for (int k = 0; k < 9; k++) CHECK(m.skeleton.end_site_offsets[k] == eso[k]);
        int off = 0; /* 6 decimals, plus half a float spacing */
        for (int i = 0; i < F * C; i++)
            off += fabs((double)m.values[i] - (double)v[i]) > 5.01e-7 + fabs(v[i]) * 6e-8;
        CHECK(off == 0);
        ls_bvh_motion_free(&m);
    }
    /* precision 2 rounds to 2 decimals */
    rc = ls_bvh_write(path, &s, 0.5, F, v, 2, NULL);
    CHECK(rc == LS_OK);
    rc = ls_bvh_read(path, &m, &err);
    CHECK(rc == LS_OK);
    if (!rc) {
        for (int i = 0; i < F * C; i++) CHECK_NEAR(m.values[i], v[i], 0.005 + 1e-5);
        ls_bvh_motion_free(&m);
    }
    unlink(path);
    rmdir(dir);
    free(v);
    free(dir);
}

static long file_size(const char *p)
{
    struct stat st;
    return stat(p, &st) == 0 ? (long)st.st_size : -1;
}

static void test_bvh_write_is_atomic_and_strict(void)
{
    char *dir = tmp_dir();
    CHECK(dir != NULL);
    if (!dir) return;
    char path[600];
    snprintf(path, sizeof path, "%s/keep.bvh", dir);
    FILE *fp = fopen(path, "wb");
    fputs("old content", fp);
    fclose(fp);
    const char *names[] = {"A", "B", "C"};
    int32_t parents[] = {-1, 0, 0};
    const float offsets[9] = {0};
    const int32_t counts[] = {3, 0, 0};
    const uint8_t types[] = {0, 1, 2};
    ls_bvh_skeleton s = {3, 0, 3, names, parents, offsets, counts, types, NULL, NULL};
    float v[6] = {1, 2, 3, 4, NAN, 6};
    ls_error err;
    int rc = ls_bvh_write(path, &s, 0.1, 2, v, 6, &err);
    CHECK(rc == LS_ERR_VALUE);
    CHECK(strstr(err.message, "frame 1, channel 1 is not finite") != NULL);
    CHECK(file_size(path) == 11); /* untouched */
    v[4] = 5;
    rc = ls_bvh_write(path, &s, 0.1, 2, v, 10, &err);
    CHECK(rc == LS_ERR_VALUE && strstr(err.message, "precision 10"));
    rc = ls_bvh_write(path, &s, 0.0, 2, v, 6, &err);
    CHECK(rc == LS_ERR_VALUE && strstr(err.message, "frame time"));
    const char *bad_names[] = {"A", "B\nX", "C"};
    s.names = bad_names;
    rc = ls_bvh_write(path, &s, 0.1, 2, v, 6, &err);
    CHECK(rc == LS_ERR_VALUE && strstr(err.message, "name of joint 1"));
    s.names = names;
    /* not depth-first: C's parent B is not an ancestor of B's predecessor chain... */
    const char *n4[] = {"A", "B", "C", "D"};
    int32_t p4[] = {-1, 0, 0, 1}; /* D under B after C closed B: not depth-first */
    const float o4[12] = {0};
    const int32_t c4[] = {3, 0, 0, 0};
    ls_bvh_skeleton s4 = {4, 0, 3, n4, p4, o4, c4, types, NULL, NULL};
    rc = ls_bvh_write(path, &s4, 0.1, 2, v, 6, &err);
    CHECK(rc == LS_ERR_VALUE && strstr(err.message, "depth-first"));
    CHECK(file_size(path) == 11);
    /* a folder that does not exist */
    char nodir[700];
    snprintf(nodir, sizeof nodir, "%s/no/such/x.bvh", dir);
    rc = ls_bvh_write(nodir, &s, 0.1, 2, v, 6, &err);
    CHECK(rc == LS_ERR_IO && strstr(err.message, nodir));
    /* a good write replaces the file, leaves no temporary behind */
    rc = ls_bvh_write(path, &s, 0.1, 2, v, 6, &err);
    CHECK(rc == LS_OK);
    CHECK(file_size(path) > 11);
    unlink(path);
    CHECK(rmdir(dir) == 0); /* empty: no temporary file left */
    free(dir);
}

void tests_bvh(void)
{
    LS_TEST(test_bvh_reads_base);
    LS_TEST(test_bvh_accepts_variants);
    LS_TEST(test_bvh_any_hierarchy);
    LS_TEST(test_bvh_rejects_malformed);
    LS_TEST(test_bvh_rejects_nul_byte);
    LS_TEST(test_bvh_limits);
    LS_TEST(test_bvh_no_file);
    LS_TEST(test_bvh_number_parser_matches_strtod);
    LS_TEST(test_bvh_write_round_trip);
    LS_TEST(test_bvh_write_is_atomic_and_strict);
}
