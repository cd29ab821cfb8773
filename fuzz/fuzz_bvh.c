/* fuzz_bvh.c - libFuzzer harness for the BVH reader, FK and writer (ls_bvh.h).
 *
 * Each input is parsed from memory.  When the reader accepts it, the harness
 * checks the invariants the header promises and exercises everything that
 * follows a successful read:
 *   - the skeleton passes ls_bvh_skeleton_check (parents[j] < j, channels...);
 *     names are only required to exist: the reader keeps a name as written
 *     (control characters included), the writer is the one that refuses them;
 *   - the two-phase reader gives the same values as ls_bvh_read_memory;
 *   - forward kinematics (with and without End Sites) succeeds;
 *   - the writer either refuses the motion with a status, or writes a file
 *     that reads back with the same joints, channels and frame count.
 * A broken invariant traps (reported by libFuzzer as a crash); sanitizers
 * report any memory or undefined-behaviour error.  Build with fuzz/run.sh. */
#include "ls_bvh.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define REQUIRE(c)                                                            \
    do {                                                                      \
        if (!(c)) {                                                           \
            fprintf(stderr, "fuzz_bvh: invariant failed: %s (line %d)\n", #c, __LINE__); \
            __builtin_trap();                                                 \
        }                                                                     \
    } while (0)

#define FK_FRAMES 4096
#define WRITE_FRAMES 100000

static char out_path[256];

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    /* a file per process in RAM (tmpfs), so the writer's fsync costs nothing */
    const char *dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    snprintf(out_path, sizeof out_path, "%s/ls_fuzz_bvh_%ld.bvh", dir, (long)getpid());
    return 0;
}

static void check_error(int rc, const ls_error *err)
{
    REQUIRE(rc == LS_ERR_PARSE || rc == LS_ERR_LIMIT || rc == LS_ERR_VALUE || rc == LS_ERR_NOMEM ||
            rc == LS_ERR_IO);
    REQUIRE(err->code == rc);
    REQUIRE(err->message[0] != '\0');
    REQUIRE(memchr(err->message, '\0', sizeof err->message) != NULL);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    ls_error err;
    ls_error_clear(&err);
    ls_bvh_motion m;
    int rc = ls_bvh_read_memory((const char *)data, size, "fuzz.bvh", &m, &err);
    if (rc != LS_OK) {
        check_error(rc, &err);
        REQUIRE(m.file == NULL && m.values == NULL); /* "On error *out is zeroed" */
        return 0;
    }
    const ls_bvh_skeleton *s = &m.skeleton;
    REQUIRE(ls_bvh_skeleton_check(s, 0, &err) == LS_OK);
    for (int32_t j = 0; j < s->n_joints; j++) REQUIRE(s->names[j] && strlen(s->names[j]) <= LS_BVH_MAX_NAME);
    REQUIRE(s->n_joints > 0 && s->n_joints <= LS_BVH_MAX_JOINTS);
    REQUIRE(m.n_frames >= 0 && m.n_frames <= LS_BVH_MAX_FRAMES);
    REQUIRE(m.frame_time > 0.0 && isfinite(m.frame_time));
    int64_t nv = m.n_frames * s->n_channels;
    for (int64_t i = 0; i < nv; i++) REQUIRE(isfinite(m.values[i]));

    /* two-phase reader: same header, same values */
    ls_bvh_file *f = NULL;
    REQUIRE(ls_bvh_open_memory((const char *)data, size, "fuzz.bvh", &f, &err) == LS_OK);
    REQUIRE(ls_bvh_file_frames(f) == m.n_frames);
    size_t vb = ls_bvh_file_values_bytes(f);
    REQUIRE(vb == (size_t)nv * sizeof(float));
    float *v2 = malloc(vb ? vb : 1);
    REQUIRE(v2 != NULL);
    REQUIRE(ls_bvh_file_read_values(f, v2, &err) == LS_OK);
    REQUIRE(vb == 0 || memcmp(v2, m.values, vb) == 0);
    free(v2);
    ls_bvh_close(f);

    /* forward kinematics, with and without End Sites.  A file without
     * channels may declare up to LS_BVH_MAX_FRAMES empty frames; FK runs on a
     * prefix of at most FK_FRAMES of them (values of a prefix are a prefix). */
    int64_t fk_frames = m.n_frames < FK_FRAMES ? m.n_frames : FK_FRAMES;
    for (int with_end = 0; with_end < 2; with_end++) {
        int32_t P = ls_bvh_fk_points(s, with_end);
        size_t n = (size_t)(fk_frames ? fk_frames : 1) * (size_t)P * 3;
        float *pos = malloc(n * sizeof *pos);
        REQUIRE(pos != NULL);
        REQUIRE(ls_bvh_fk(s, m.values, fk_frames, with_end, pos, &err) == LS_OK);
        free(pos);
    }

    /* writer: refuse with a status, or round-trip the structure */
    /* (only for files of a reasonable size: empty frames cost a line each) */
    if (m.n_frames > WRITE_FRAMES) {
        ls_bvh_motion_free(&m);
        return 0;
    }
    rc = ls_bvh_write(out_path, s, m.frame_time, m.n_frames, m.values, 6, &err);
    if (rc == LS_OK) {
        ls_bvh_motion back;
        int rb = ls_bvh_read(out_path, &back, &err);
        if (rb != LS_OK) fprintf(stderr, "fuzz_bvh: re-read failed: %s\n", err.message);
        REQUIRE(rb == LS_OK);
        REQUIRE(back.skeleton.n_joints == s->n_joints);
        REQUIRE(back.skeleton.n_end_sites == s->n_end_sites);
        REQUIRE(back.skeleton.n_channels == s->n_channels);
        REQUIRE(back.n_frames == m.n_frames);
        for (int32_t j = 0; j < s->n_joints; j++) {
            REQUIRE(back.skeleton.parents[j] == s->parents[j]);
            REQUIRE(back.skeleton.channel_count[j] == s->channel_count[j]);
            REQUIRE(strcmp(back.skeleton.names[j], s->names[j]) == 0);
        }
        REQUIRE(s->n_channels == 0 ||
                memcmp(back.skeleton.channel_types, s->channel_types, (size_t)s->n_channels) == 0);
        ls_bvh_motion_free(&back);
        unlink(out_path);
    } else {
        check_error(rc, &err);
    }
    ls_bvh_motion_free(&m);
    return 0;
}
