/* ls_bvh.h - BVH motion capture: a strict, fast reader, an atomic writer and
 * forward kinematics over flat float buffers.  Pure C11.
 *
 * Reading is two-phase so a caller can own the big buffer (e.g. a Python
 * bytearray that numpy views without a copy):
 *
 *     ls_bvh_file *f;
 *     if (ls_bvh_open(path, &f, &err)) ...;            // whole file read once, hierarchy + header parsed
 *     const ls_bvh_skeleton *s = ls_bvh_file_skeleton(f);
 *     float *v = malloc(ls_bvh_file_values_bytes(f));  // n_frames x n_channels floats
 *     if (ls_bvh_file_read_values(f, v, &err)) ...;    // parse the motion block into v
 *     ls_bvh_close(f);
 *
 * or in one call: ls_bvh_read(path, &motion, &err) ... ls_bvh_motion_free(&motion).
 *
 * Conventions (see docs/CONTRACTS.md):
 * - joints are in file order (depth first); parents[j] < j, -1 for a root;
 * - each joint has 0..6 distinct channels in the order written; values of one
 *   frame hold every joint's channels in file order;
 * - a joint's position channels REPLACE the matching component of its OFFSET;
 * - rotation channels are Euler angles in degrees, composed intrinsically in
 *   the order written (CHANNELS ... Zrotation Xrotation Yrotation gives
 *   R = Rz * Rx * Ry), as standard BVH;
 * - End Sites are numbered in the order they appear in the file.
 *
 * Every malformed input gives LS_ERR_PARSE (or LS_ERR_LIMIT for inputs beyond
 * the caps below) with a message "FILE:LINE: found ..., expected ...", and
 * nothing is left allocated. */
#ifndef LS_BVH_H
#define LS_BVH_H
#include "ls_common.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Caps: inputs above them fail with LS_ERR_LIMIT before any large allocation. */
#define LS_BVH_MAX_JOINTS 10000
#define LS_BVH_MAX_END_SITES 10000
#define LS_BVH_MAX_NAME 255                          /* bytes of a joint name */
#define LS_BVH_MAX_FRAMES 200000000LL                /* frames in one file */
#define LS_BVH_MAX_VALUE_BYTES (8LL << 30)           /* n_frames * n_channels * 4 */
#define LS_BVH_MAX_FILE_BYTES (32LL << 30)           /* size of a file read in one go */
#define LS_BVH_MAX_PRECISION 9                       /* decimals the writer can emit */

/* Channel codes (channel_types[]). */
enum ls_bvh_channel {
    LS_BVH_XPOS = 0,
    LS_BVH_YPOS = 1,
    LS_BVH_ZPOS = 2,
    LS_BVH_XROT = 3,
    LS_BVH_YROT = 4,
    LS_BVH_ZROT = 5
};

/* Standard name of a channel code ("Xposition", ... "Zrotation"), NULL if invalid. */
const char *ls_bvh_channel_name(int code);
/* Code of a channel name (case-insensitive), -1 if unknown. */
int ls_bvh_channel_code(const char *name, size_t len);

/* A skeleton described by flat arrays (borrowed pointers; nothing owned). */
typedef struct ls_bvh_skeleton {
    int32_t n_joints;
    int32_t n_end_sites;
    int32_t n_channels;              /* sum of channel_count */
    const char *const *names;        /* J NUL-terminated UTF-8 names (may be NULL for FK) */
    const int32_t *parents;          /* J: -1 for a root, else < j */
    const float *offsets;            /* J x 3 */
    const int32_t *channel_count;    /* J: 0..6 */
    const uint8_t *channel_types;    /* n_channels codes, joint after joint, in file order */
    const int32_t *end_site_parents; /* E */
    const float *end_site_offsets;   /* E x 3 */
} ls_bvh_skeleton;

/* Check a skeleton's structure (parents, channel layout, end sites; names when
 * require_names).  LS_ERR_VALUE with a message naming the field. */
int ls_bvh_skeleton_check(const ls_bvh_skeleton *s, int require_names, ls_error *err);

/* ---- reading ---------------------------------------------------------- */
typedef struct ls_bvh_file ls_bvh_file;

/* Read a whole file and parse its hierarchy and motion header. */
int ls_bvh_open(const char *path, ls_bvh_file **out, ls_error *err);
/* The same from memory (data is copied); `name` is used in messages. */
int ls_bvh_open_memory(const char *data, size_t size, const char *name, ls_bvh_file **out,
                       ls_error *err);
const ls_bvh_skeleton *ls_bvh_file_skeleton(const ls_bvh_file *f);
int64_t ls_bvh_file_frames(const ls_bvh_file *f);
double ls_bvh_file_frame_time(const ls_bvh_file *f);
/* Bytes needed for the values: n_frames * n_channels * sizeof(float). */
size_t ls_bvh_file_values_bytes(const ls_bvh_file *f);
/* Parse the motion block into values (n_frames x n_channels floats). On error
 * the content of values is unspecified. May be called once or more. */
int ls_bvh_file_read_values(const ls_bvh_file *f, float *values, ls_error *err);
/* Free everything (f may be NULL). */
void ls_bvh_close(ls_bvh_file *f);

/* A motion that owns its memory (ls_bvh_read). */
typedef struct ls_bvh_motion {
    ls_bvh_file *file;     /* owns the skeleton arrays */
    ls_bvh_skeleton skeleton;
    int64_t n_frames;
    double frame_time;
    float *values;         /* n_frames x skeleton.n_channels */
} ls_bvh_motion;

/* Read a whole file (hierarchy and values). On error *out is zeroed. */
int ls_bvh_read(const char *path, ls_bvh_motion *out, ls_error *err);
int ls_bvh_read_memory(const char *data, size_t size, const char *name, ls_bvh_motion *out,
                       ls_error *err);
void ls_bvh_motion_free(ls_bvh_motion *m);

/* ---- writing ---------------------------------------------------------- */
/* Write a BVH file atomically (temporary file in the same folder, then rename):
 * an existing file is replaced only when everything was written.  Joints must
 * be in depth-first order (every parent is an open ancestor), names non-empty
 * without control characters or braces, values finite, frame_time > 0.
 * precision: decimals per value (0..LS_BVH_MAX_PRECISION). End Sites are
 * written at the end of their joint's block. */
int ls_bvh_write(const char *path, const ls_bvh_skeleton *s, double frame_time, int64_t n_frames,
                 const float *values, int precision, ls_error *err);

/* ---- forward kinematics ----------------------------------------------- */
/* Number of points ls_bvh_fk writes per frame: J, or J + E with end sites. */
int32_t ls_bvh_fk_points(const ls_bvh_skeleton *s, int with_end_sites);

/* World positions of every joint (then every End Site when with_end_sites)
 * for n_frames frames of values (n_frames x n_channels) into positions
 * (n_frames x points x 3), in file units.  Computed in double precision. */
int ls_bvh_fk(const ls_bvh_skeleton *s, const float *values, int64_t n_frames, int with_end_sites,
              float *positions, ls_error *err);

#ifdef __cplusplus
}
#endif
#endif /* LS_BVH_H */
