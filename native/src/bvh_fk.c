/* bvh_fk.c - forward kinematics of a BVH skeleton over flat float buffers.
 *
 * Per frame and joint j with parent p:
 *     t_j   = OFFSET_j with each component given by a position channel replaced
 *     R_j   = R_p * E_1 * E_2 * ...   (E_k: rotation channels in the order written)
 *     pos_j = pos_p + R_p * t_j        (roots: R_p = I, pos_p = 0)
 * and End Site e of joint p: pos_e = pos_p + R_p * OFFSET_e.
 * Computed in double precision; angles are degrees. */
#include "ls_bvh.h"

#include <math.h>
#include <stdlib.h>

#define LS_DEG2RAD 0.017453292519943295769236907684886

int32_t ls_bvh_fk_points(const ls_bvh_skeleton *s, int with_end_sites)
{
    if (!s) return 0;
    return s->n_joints + (with_end_sites ? s->n_end_sites : 0);
}

/* M <- M * R_axis(angle), M row-major 3x3. */
static void rotate_right(double *M, int axis, double deg)
{
    double a = deg * LS_DEG2RAD, c = cos(a), s = sin(a);
    /* the two columns that mix: col_i0' = c col_i0 + s col_i1, col_i1' = c col_i1 - s col_i0 */
    int i0, i1;
    switch (axis) {
    case 0: i0 = 1; i1 = 2; break;  /* Rx */
    case 1: i0 = 2; i1 = 0; break;  /* Ry */
    default: i0 = 0; i1 = 1; break; /* Rz */
    }
    for (int r = 0; r < 3; r++) {
        double x = M[3 * r + i0], y = M[3 * r + i1];
        M[3 * r + i0] = x * c + y * s;
        M[3 * r + i1] = y * c - x * s;
    }
}

int ls_bvh_fk(const ls_bvh_skeleton *s, const float *values, int64_t n_frames, int with_end_sites,
              float *positions, ls_error *err)
{
    int rc = ls_bvh_skeleton_check(s, 0, err);
    if (rc) return rc;
    if (n_frames < 0) return ls_error_set(err, LS_ERR_VALUE, "fk: n_frames = %lld, expected >= 0",
                                          (long long)n_frames);
    if (n_frames == 0) return LS_OK;
    if (!positions || (s->n_channels > 0 && !values))
        return ls_error_set(err, LS_ERR_VALUE, "fk: a buffer is NULL");
    const int32_t J = s->n_joints, E = with_end_sites ? s->n_end_sites : 0, C = s->n_channels;
    const int32_t P = J + E;
    double *rot = malloc((size_t)J * 12 * sizeof *rot); /* 9 rotation + 3 position per joint */
    int32_t *start = malloc((size_t)J * sizeof *start);
    if (!rot || !start) {
        free(rot);
        free(start);
        return ls_error_set(err, LS_ERR_NOMEM, "fk: out of memory for %d joints", (int)J);
    }
    for (int32_t j = 0, acc = 0; j < J; j++) {
        start[j] = acc;
        acc += s->channel_count[j];
    }
    for (int64_t fr = 0; fr < n_frames; fr++) {
        const float *v = values + (size_t)fr * (size_t)C;
        float *out = positions + (size_t)fr * (size_t)P * 3;
        for (int32_t j = 0; j < J; j++) {
            const int32_t k0 = start[j], kn = s->channel_count[j];
            const uint8_t *ty = s->channel_types + k0;
            double t[3] = {s->offsets[3 * j], s->offsets[3 * j + 1], s->offsets[3 * j + 2]};
            for (int32_t k = 0; k < kn; k++)
                if (ty[k] < 3) t[ty[k]] = v[k0 + k];
            double *M = rot + 12 * j, *pos = M + 9;
            const int32_t p = s->parents[j];
            if (p < 0) {
                for (int i = 0; i < 9; i++) M[i] = (i % 4 == 0) ? 1.0 : 0.0;
                pos[0] = t[0];
                pos[1] = t[1];
                pos[2] = t[2];
            } else {
                const double *Mp = rot + 12 * p, *pp = Mp + 9;
                for (int i = 0; i < 9; i++) M[i] = Mp[i];
                for (int r = 0; r < 3; r++)
                    pos[r] = pp[r] + Mp[3 * r] * t[0] + Mp[3 * r + 1] * t[1] + Mp[3 * r + 2] * t[2];
            }
            for (int32_t k = 0; k < kn; k++)
                if (ty[k] >= 3) rotate_right(M, ty[k] - 3, v[k0 + k]);
            out[3 * j] = (float)pos[0];
            out[3 * j + 1] = (float)pos[1];
            out[3 * j + 2] = (float)pos[2];
        }
        for (int32_t e = 0; e < E; e++) {
            const int32_t p = s->end_site_parents[e];
            const double *Mp = rot + 12 * p, *pp = Mp + 9;
            const float *o = s->end_site_offsets + 3 * e;
            float *dst = out + 3 * (J + e);
            for (int r = 0; r < 3; r++)
                dst[r] = (float)(pp[r] + Mp[3 * r] * o[0] + Mp[3 * r + 1] * o[1] +
                                 Mp[3 * r + 2] * o[2]);
        }
    }
    free(rot);
    free(start);
    return LS_OK;
}
