/* pose_fit.c - joint rotations from world positions (for BVH export) and
 * forward kinematics over Euler channels.
 *
 * Rotation fit: for each joint the global rotation G maps its rest frame onto
 * its posed frame, both built from a primary vector (the bone, towards the
 * primary child) and a secondary vector (from the twist rule):
 *     G = F(u, v) * F(u0, v0)^T,   F(a, b) = [e1 e2 e3] (Gram-Schmidt of a, b).
 * The local rotation is G_parent^T * G, written as Euler angles.  Math in
 * double precision; no global state. */
#include "ls_pose.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define RAD2DEG 57.29577951308232
#define DEG2RAD 0.017453292519943295

typedef struct { double m[9]; } mat3; /* row major */

static void mat_identity(mat3 *r)
{
    memset(r, 0, sizeof *r);
    r->m[0] = r->m[4] = r->m[8] = 1.0;
}

static void mat_mul(const mat3 *a, const mat3 *b, mat3 *r)
{
    mat3 t;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            t.m[3 * i + j] = a->m[3 * i] * b->m[j] + a->m[3 * i + 1] * b->m[3 + j] +
                             a->m[3 * i + 2] * b->m[6 + j];
    *r = t;
}

/* r = a^T * b */
static void mat_tmul(const mat3 *a, const mat3 *b, mat3 *r)
{
    mat3 t;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            t.m[3 * i + j] = a->m[i] * b->m[j] + a->m[3 + i] * b->m[3 + j] + a->m[6 + i] * b->m[6 + j];
    *r = t;
}

/* r = a * b^T */
static void mat_mult(const mat3 *a, const mat3 *b, mat3 *r)
{
    mat3 t;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            t.m[3 * i + j] = a->m[3 * i] * b->m[3 * j] + a->m[3 * i + 1] * b->m[3 * j + 1] +
                             a->m[3 * i + 2] * b->m[3 * j + 2];
    *r = t;
}

static void mat_vec(const mat3 *a, const double v[3], double r[3])
{
    double t[3];
    for (int i = 0; i < 3; i++) t[i] = a->m[3 * i] * v[0] + a->m[3 * i + 1] * v[1] + a->m[3 * i + 2] * v[2];
    memcpy(r, t, sizeof t);
}

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void cross3(const double a[3], const double b[3], double r[3])
{
    double t[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    memcpy(r, t, sizeof t);
}

static double norm3(const double a[3]) { return sqrt(dot3(a, a)); }

/* Rotation about one axis (0 X, 1 Y, 2 Z) by angle in radians. */
static void mat_axis(int axis, double ang, mat3 *r)
{
    double c = cos(ang), s = sin(ang);
    mat_identity(r);
    int i = (axis + 1) % 3, j = (axis + 2) % 3;
    r->m[3 * i + i] = c;
    r->m[3 * i + j] = -s;
    r->m[3 * j + i] = s;
    r->m[3 * j + j] = c;
}

int ls_pose_parse_order(const char *order, int axes[3], ls_error *err)
{
    if (!order || strlen(order) != 3)
        return ls_error_set(err, LS_ERR_VALUE, "Euler order: expected three letters such as \"ZXY\", got \"%s\"",
                            order ? order : "(null)");
    int seen = 0;
    for (int k = 0; k < 3; k++) {
        char ch = order[k];
        int a = (ch == 'X' || ch == 'x') ? 0 : (ch == 'Y' || ch == 'y') ? 1 : (ch == 'Z' || ch == 'z') ? 2 : -1;
        if (a < 0 || (seen & (1 << a)))
            return ls_error_set(err, LS_ERR_VALUE,
                                "Euler order \"%s\": expected each of X, Y, Z exactly once", order);
        seen |= 1 << a;
        axes[k] = a;
    }
    return LS_OK;
}

/* R = R_axes[0](a0) * R_axes[1](a1) * R_axes[2](a2), angles in degrees. */
static void euler_to_mat(const int axes[3], const float ang[3], mat3 *r)
{
    mat3 a, b;
    mat_axis(axes[0], ang[0] * DEG2RAD, r);
    mat_axis(axes[1], ang[1] * DEG2RAD, &a);
    mat_mul(r, &a, &b);
    mat_axis(axes[2], ang[2] * DEG2RAD, &a);
    mat_mul(&b, &a, r);
}

/* Inverse of euler_to_mat (Tait-Bryan), angles in degrees. */
static void mat_to_euler(const int axes[3], const mat3 *r, double ang[3])
{
    int i = axes[0], j = axes[1], k = axes[2];
    double p = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0; /* cyclic order (XYZ, YZX, ZXY) */
    const double *m = r->m;
    double s = p * m[3 * i + k];
    if (s > 1.0) s = 1.0;
    if (s < -1.0) s = -1.0;
    double b = asin(s), a, c;
    if (fabs(s) < 0.9999999) {
        a = atan2(-p * m[3 * j + k], m[3 * k + k]);
        c = atan2(-p * m[3 * i + j], m[3 * i + i]);
    } else { /* gimbal lock: put everything into the first angle */
        c = 0.0;
        a = atan2(p * m[3 * k + j], m[3 * j + j]);
    }
    ang[0] = a * RAD2DEG;
    ang[1] = b * RAD2DEG;
    ang[2] = c * RAD2DEG;
}

static int check_skeleton(const int *parents, const float *offsets, int n_joints, int n_frames,
                          const void *in, const void *out, ls_error *err)
{
    if (!parents || !offsets || !in || !out)
        return ls_error_set(err, LS_ERR_VALUE, "pose: a required array is NULL");
    if (n_joints < 1 || n_frames < 0)
        return ls_error_set(err, LS_ERR_VALUE, "pose: expected n_joints >= 1 and n_frames >= 0, got %d and %d",
                            n_joints, n_frames);
    if (parents[0] != -1)
        return ls_error_set(err, LS_ERR_VALUE, "pose: joint 0 must be the root (parent -1), its parent is %d",
                            parents[0]);
    for (int j = 1; j < n_joints; j++)
        if (parents[j] < 0 || parents[j] >= j)
            return ls_error_set(err, LS_ERR_VALUE,
                                "pose: parent of joint %d is %d; expected an earlier joint (0..%d)", j,
                                parents[j], j - 1);
    return LS_OK;
}

int ls_pose_fk(const int *parents, const float *offsets, int n_joints, const float *values,
               int n_frames, const char *order, float *positions, ls_error *err)
{
    int axes[3];
    int st = check_skeleton(parents, offsets, n_joints, n_frames, values, positions, err);
    if (st) return st;
    if ((st = ls_pose_parse_order(order, axes, err))) return st;
    mat3 *g = malloc(sizeof(mat3) * (size_t)n_joints);
    if (!g) return ls_error_set(err, LS_ERR_NOMEM, "pose_fk: out of memory for %d joints", n_joints);
    int nc = 3 + 3 * n_joints;
    for (int f = 0; f < n_frames; f++) {
        const float *v = values + (size_t)f * nc;
        float *p = positions + (size_t)f * n_joints * 3;
        for (int j = 0; j < n_joints; j++) {
            mat3 local;
            euler_to_mat(axes, v + 3 + 3 * j, &local);
            if (j == 0) {
                g[0] = local;
                p[0] = v[0];
                p[1] = v[1];
                p[2] = v[2];
                continue;
            }
            int par = parents[j];
            double off[3] = {offsets[3 * j], offsets[3 * j + 1], offsets[3 * j + 2]}, w[3];
            mat_vec(&g[par], off, w);
            for (int k = 0; k < 3; k++) p[3 * j + k] = (float)(p[3 * par + k] + w[k]);
            mat_mul(&g[par], &local, &g[j]);
        }
    }
    free(g);
    return LS_OK;
}

/* Orthonormal frame with columns e1 = a/|a|, e2 = b orthogonalised, e3 = e1 x e2.
 * Returns 0 when a or the orthogonal part of b is (nearly) zero. */
static int frame_from(const double a[3], const double b[3], mat3 *f)
{
    double e1[3], e2[3], e3[3];
    double na = norm3(a);
    if (na < 1e-12) return 0;
    for (int k = 0; k < 3; k++) e1[k] = a[k] / na;
    double d = dot3(b, e1);
    for (int k = 0; k < 3; k++) e2[k] = b[k] - d * e1[k];
    double n2 = norm3(e2);
    if (n2 < 1e-9 * (norm3(b) + 1e-30) || n2 < 1e-12) return 0;
    for (int k = 0; k < 3; k++) e2[k] /= n2;
    cross3(e1, e2, e3);
    for (int k = 0; k < 3; k++) {
        f->m[3 * k] = e1[k];
        f->m[3 * k + 1] = e2[k];
        f->m[3 * k + 2] = e3[k];
    }
    return 1;
}

/* Any unit vector orthogonal to a. */
static void any_perp(const double a[3], double r[3])
{
    double t[3] = {1, 0, 0};
    if (fabs(a[0]) > 0.8 * norm3(a)) { t[0] = 0; t[1] = 1; }
    cross3(a, t, r);
    double n = norm3(r);
    for (int k = 0; k < 3; k++) r[k] /= n > 0 ? n : 1;
}

static void sub_pos(const float *p, int a, int b, double r[3])
{
    for (int k = 0; k < 3; k++) r[k] = (double)p[3 * b + k] - (double)p[3 * a + k];
}

/* The secondary vector of joint j's rule in pose p (positions of one frame).
 * gpar: the parent's global rotation (identity for the root). */
static void secondary(const ls_pose_rule *r, const float *p, const mat3 *gpar, const double u[3],
                      const double hint[3], double v[3])
{
    double fallback[3];
    mat_vec(gpar, hint, fallback);
    if (r->kind == LS_TWIST_VECTOR) {
        sub_pos(p, r->a, r->b, v);
        if (r->c >= 0 && r->d >= 0) {
            double w[3];
            sub_pos(p, r->c, r->d, w);
            for (int k = 0; k < 3; k++) v[k] += w[k];
        }
        return;
    }
    if (r->kind == LS_TWIST_BEND) {
        double s1[3], s2[3];
        sub_pos(p, r->a, r->b, s1);
        sub_pos(p, r->b, r->c, s2);
        double n1 = norm3(s1), n2 = norm3(s2);
        if (n1 > 1e-12 && n2 > 1e-12) {
            for (int k = 0; k < 3; k++) { s1[k] /= n1; s2[k] /= n2; }
            cross3(s1, s2, v);
            /* blend toward the parent's twist as the chain straightens */
            double nu = norm3(u), fu[3], d = dot3(fallback, u) / (nu * nu + 1e-30);
            for (int k = 0; k < 3; k++) fu[k] = fallback[k] - d * u[k];
            double nf = norm3(fu);
            if (nf > 1e-12)
                for (int k = 0; k < 3; k++) v[k] += 0.01 * fu[k] / nf;
            return;
        }
    }
    memcpy(v, fallback, sizeof fallback);
}

int ls_pose_fit(const int *parents, const float *offsets, const ls_pose_rule *rules,
                int n_joints, const float *positions, int n_frames, const char *order,
                float *values, ls_error *err)
{
    int axes[3];
    int st = check_skeleton(parents, offsets, n_joints, n_frames, positions, values, err);
    if (st) return st;
    if (!rules) return ls_error_set(err, LS_ERR_VALUE, "pose_fit: rules array is NULL");
    if ((st = ls_pose_parse_order(order, axes, err))) return st;
    for (int j = 0; j < n_joints; j++) {
        const ls_pose_rule *r = &rules[j];
        int idx[4] = {r->a, r->b, r->c, r->d};
        if (r->primary >= n_joints || r->primary == j || (r->primary >= 0 && parents[r->primary] != j))
            return ls_error_set(err, LS_ERR_VALUE,
                                "pose_fit: rule of joint %d: primary %d is not one of its children", j,
                                r->primary);
        if (r->kind < LS_TWIST_PARENT || r->kind > LS_TWIST_BEND)
            return ls_error_set(err, LS_ERR_VALUE, "pose_fit: rule of joint %d: unknown twist kind %d", j,
                                r->kind);
        int need = r->kind == LS_TWIST_VECTOR ? 2 : r->kind == LS_TWIST_BEND ? 3 : 0;
        for (int k = 0; k < 4; k++) {
            if (idx[k] >= n_joints || (k < need && idx[k] < 0))
                return ls_error_set(err, LS_ERR_VALUE,
                                    "pose_fit: rule of joint %d: joint index %d of the twist rule is %d; "
                                    "expected 0..%d", j, k, idx[k], n_joints - 1);
        }
        if (r->kind == LS_TWIST_VECTOR && ((r->c < 0) != (r->d < 0)))
            return ls_error_set(err, LS_ERR_VALUE,
                                "pose_fit: rule of joint %d: the second twist vector needs both c and d", j);
    }

    size_t J = (size_t)n_joints;
    mat3 *g = malloc(sizeof(mat3) * J);
    mat3 *rest_frame = malloc(sizeof(mat3) * J);
    float *rest = malloc(sizeof(float) * 3 * J);
    double *hints = malloc(sizeof(double) * 3 * J);
    int *has_rest = malloc(sizeof(int) * J);
    if (!g || !rest_frame || !rest || !hints || !has_rest) {
        free(g); free(rest_frame); free(rest); free(hints); free(has_rest);
        return ls_error_set(err, LS_ERR_NOMEM, "pose_fit: out of memory for %d joints", n_joints);
    }
    /* rest positions (all rotations identity, root at the origin) */
    rest[0] = rest[1] = rest[2] = 0.0f;
    for (size_t j = 1; j < J; j++)
        for (int k = 0; k < 3; k++) rest[3 * j + k] = rest[3 * parents[j] + k] + offsets[3 * j + k];
    mat3 ident;
    mat_identity(&ident);
    /* rest frames: primary = child offset, secondary = rule at rest */
    for (size_t j = 0; j < J; j++) {
        const ls_pose_rule *r = &rules[j];
        has_rest[j] = 0;
        if (r->primary < 0) continue;
        double u0[3] = {offsets[3 * r->primary], offsets[3 * r->primary + 1], offsets[3 * r->primary + 2]};
        double h[3] = {r->hint[0], r->hint[1], r->hint[2]}, v0[3];
        if (norm3(h) < 1e-12) any_perp(u0, h);
        memcpy(hints + 3 * j, h, sizeof h);
        if (r->kind == LS_TWIST_VECTOR) {
            ls_pose_rule rr = *r;
            secondary(&rr, rest, &ident, u0, h, v0);
        } else {
            memcpy(v0, h, sizeof h);
        }
        if (!frame_from(u0, v0, &rest_frame[j])) {
            any_perp(u0, h);
            memcpy(hints + 3 * j, h, sizeof h);
            if (r->kind == LS_TWIST_VECTOR) {
                free(g); free(rest_frame); free(rest); free(hints); free(has_rest);
                return ls_error_set(err, LS_ERR_VALUE,
                                    "pose_fit: rule of joint %zu: the twist vector is parallel to the bone at rest",
                                    j);
            }
            frame_from(u0, h, &rest_frame[j]);
        }
        has_rest[j] = 1;
    }

    size_t nc = 3 + 3 * J;
    for (int f = 0; f < n_frames; f++) {
        const float *p = positions + (size_t)f * J * 3;
        float *out = values + (size_t)f * nc;
        const float *prev = f > 0 ? values + (size_t)(f - 1) * nc : NULL;
        for (size_t j = 0; j < J; j++) {
            const ls_pose_rule *r = &rules[j];
            const mat3 *gpar = j == 0 ? &ident : &g[parents[j]];
            mat3 local;
            if (r->primary < 0 || !has_rest[j]) {
                g[j] = *gpar;
                mat_identity(&local);
            } else {
                double u[3], v[3];
                sub_pos(p, (int)j, r->primary, u);
                secondary(r, p, gpar, u, hints + 3 * j, v);
                mat3 fp;
                if (!frame_from(u, v, &fp)) {
                    double fb[3];
                    mat_vec(gpar, hints + 3 * j, fb);
                    if (!frame_from(u, fb, &fp)) {
                        any_perp(u, fb);
                        if (!frame_from(u, fb, &fp)) fp = rest_frame[j]; /* zero-length bone */
                    }
                }
                mat_mult(&fp, &rest_frame[j], &g[j]);
                mat_tmul(gpar, &g[j], &local);
            }
            double ang[3];
            mat_to_euler(axes, &local, ang);
            for (int k = 0; k < 3; k++) {
                double a = ang[k];
                if (prev) { /* unwrap: nearest equivalent to the previous frame */
                    double pv = prev[3 + 3 * j + k];
                    a += 360.0 * floor((pv - a) / 360.0 + 0.5);
                }
                if (!isfinite(a)) {
                    free(g); free(rest_frame); free(rest); free(hints); free(has_rest);
                    return ls_error_set(err, LS_ERR_NUMERIC,
                                        "pose_fit: non-finite rotation at frame %d, joint %zu "
                                        "(are the positions finite?)", f, j);
                }
                out[3 + 3 * j + k] = (float)a;
            }
        }
        out[0] = p[0];
        out[1] = p[1];
        out[2] = p[2];
    }
    free(g); free(rest_frame); free(rest); free(hints); free(has_rest);
    return LS_OK;
}
