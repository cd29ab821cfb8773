/* motion_features.c - the 66-number frame and its inverse (see ls_motion.h). */
#include "ls_motion.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define MOTION_MAX_FRAMES 100000000
#define MOTION_PI 3.14159265358979323846

static int check_frames(int n_frames, const char *fn, ls_error *err)
{
    if (n_frames < 1 || n_frames > MOTION_MAX_FRAMES)
        return ls_error_set(err, LS_ERR_VALUE, "%s: n_frames must be 1..%d, got %d", fn,
                            MOTION_MAX_FRAMES, n_frames);
    return LS_OK;
}

int ls_motion_smooth(double *x, int n, int dim, double sigma, ls_error *err)
{
    if (!x || n < 1 || dim < 1)
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_smooth: need data (n %d, dim %d)", n,
                            dim);
    if (!(sigma > 0.0) || n < 2) return LS_OK;
    if (!(sigma < 1e6))
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_smooth: sigma %g too large", sigma);
    int radius = (int)(4.0 * sigma + 0.5);
    double *w = malloc(sizeof(double) * (size_t)(2 * radius + 1));
    double *tmp = malloc(sizeof(double) * (size_t)n * (size_t)dim);
    if (!w || !tmp) {
        free(w);
        free(tmp);
        return ls_error_set(err, LS_ERR_NOMEM, "ls_motion_smooth: out of memory (%d frames)", n);
    }
    double sum = 0.0;
    for (int k = -radius; k <= radius; k++) {
        double v = exp(-0.5 * (k / sigma) * (k / sigma));
        w[k + radius] = v;
        sum += v;
    }
    for (int k = 0; k <= 2 * radius; k++) w[k] /= sum;
    for (int t = 0; t < n; t++) {
        for (int d = 0; d < dim; d++) {
            double acc = 0.0;
            for (int k = -radius; k <= radius; k++) {
                int s = t + k;
                s = s < 0 ? 0 : (s >= n ? n - 1 : s);
                acc += w[k + radius] * x[(size_t)s * dim + d];
            }
            tmp[(size_t)t * dim + d] = acc;
        }
    }
    memcpy(x, tmp, sizeof(double) * (size_t)n * (size_t)dim);
    free(w);
    free(tmp);
    return LS_OK;
}

int ls_motion_heading(const float *positions, int n_frames, double sigma, double *heading,
                      ls_error *err)
{
    int rc = check_frames(n_frames, "ls_motion_heading", err);
    if (rc) return rc;
    if (!positions || !heading)
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_heading: NULL buffer");
    double *fwd = malloc(sizeof(double) * 2 * (size_t)n_frames);
    if (!fwd) return ls_error_set(err, LS_ERR_NOMEM, "ls_motion_heading: out of memory");
    for (int t = 0; t < n_frames; t++) {
        const float *p = positions + (size_t)t * LS_MOTION_JOINTS * 3;
        double ax = (p[3 * LS_J_UPPERLEG_L] - p[3 * LS_J_UPPERLEG_R]) +
                    (p[3 * LS_J_UPPERARM_L] - p[3 * LS_J_UPPERARM_R]);
        double az = (p[3 * LS_J_UPPERLEG_L + 2] - p[3 * LS_J_UPPERLEG_R + 2]) +
                    (p[3 * LS_J_UPPERARM_L + 2] - p[3 * LS_J_UPPERARM_R + 2]);
        double fx = -az, fz = ax; /* across x up */
        double len = sqrt(fx * fx + fz * fz);
        if (len < 1e-12) len = 1e-12;
        fwd[2 * t] = fx / len;
        fwd[2 * t + 1] = fz / len;
    }
    rc = ls_motion_smooth(fwd, n_frames, 2, sigma, err);
    if (rc) {
        free(fwd);
        return rc;
    }
    double prev = 0.0;
    for (int t = 0; t < n_frames; t++) {
        double h = atan2(fwd[2 * t], fwd[2 * t + 1]);
        if (t > 0) { /* unwrap */
            double d = h - prev;
            d -= 2.0 * MOTION_PI * floor((d + MOTION_PI) / (2.0 * MOTION_PI));
            h = prev + d;
        }
        heading[t] = h;
        prev = h;
    }
    free(fwd);
    return LS_OK;
}

int ls_motion_features(const float *positions, int n_frames, double frame_time, double floor_y,
                       double sigma, float *features, double *root, ls_error *err)
{
    int rc = check_frames(n_frames, "ls_motion_features", err);
    if (rc) return rc;
    if (!positions || !features)
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_features: NULL buffer");
    if (!(frame_time > 0.0) || !isfinite(frame_time))
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_features: frame_time must be > 0, got %g",
                            frame_time);
    if (!isfinite(floor_y))
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_features: floor is not finite");
    double *h = malloc(sizeof(double) * (size_t)n_frames);
    if (!h) return ls_error_set(err, LS_ERR_NOMEM, "ls_motion_features: out of memory");
    rc = ls_motion_heading(positions, n_frames, sigma, h, err);
    if (rc) {
        free(h);
        return rc;
    }
    for (int t = 0; t < n_frames; t++) {
        const float *p = positions + (size_t)t * LS_MOTION_JOINTS * 3;
        float *f = features + (size_t)t * LS_MOTION_CHANNELS;
        double rx = p[0], rz = p[2];
        double c = cos(h[t]), s = sin(h[t]);
        for (int j = 0; j < LS_MOTION_JOINTS; j++) {
            double x = p[3 * j] - rx, y = p[3 * j + 1] - floor_y, z = p[3 * j + 2] - rz;
            /* R_y(-h): x' = x cos h - z sin h, z' = x sin h + z cos h */
            f[3 * j] = (float)(x * c - z * s);
            f[3 * j + 1] = (float)y;
            f[3 * j + 2] = (float)(x * s + z * c);
        }
        if (t + 1 < n_frames) {
            const float *q = p + LS_MOTION_JOINTS * 3;
            double dx = (double)q[0] - rx, dz = (double)q[2] - rz;
            double hm = 0.5 * (h[t] + h[t + 1]); /* midpoint heading (second order) */
            double cm = cos(hm), sm = sin(hm);
            f[63] = (float)((dx * cm - dz * sm) / frame_time);
            f[64] = (float)((dx * sm + dz * cm) / frame_time);
            f[65] = (float)((h[t + 1] - h[t]) / frame_time);
        } else if (n_frames > 1) {
            const float *prev = f - LS_MOTION_CHANNELS;
            f[63] = prev[63];
            f[64] = prev[64];
            f[65] = prev[65];
        } else {
            f[63] = f[64] = f[65] = 0.0f;
        }
        if (root) {
            root[3 * t] = rx;
            root[3 * t + 1] = rz;
            root[3 * t + 2] = h[t];
        }
    }
    free(h);
    return LS_OK;
}

int ls_motion_positions(const float *features, int n_frames, double frame_time, double x0,
                        double z0, double h0, float *positions, double *root, ls_error *err)
{
    int rc = check_frames(n_frames, "ls_motion_positions", err);
    if (rc) return rc;
    if (!features || !positions)
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_positions: NULL buffer");
    if (!(frame_time > 0.0) || !isfinite(frame_time))
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_motion_positions: frame_time must be > 0, got %g", frame_time);
    if (!isfinite(x0) || !isfinite(z0) || !isfinite(h0))
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_positions: start pose is not finite");
    double x = x0, z = z0, h = h0;
    for (int t = 0; t < n_frames; t++) {
        const float *f = features + (size_t)t * LS_MOTION_CHANNELS;
        float *p = positions + (size_t)t * LS_MOTION_JOINTS * 3;
        double c = cos(h), s = sin(h);
        for (int j = 0; j < LS_MOTION_JOINTS; j++) {
            double lx = f[3 * j], ly = f[3 * j + 1], lz = f[3 * j + 2];
            /* R_y(h): x' = x cos h + z sin h, z' = -x sin h + z cos h */
            p[3 * j] = (float)(lx * c + lz * s + x);
            p[3 * j + 1] = (float)ly;
            p[3 * j + 2] = (float)(-lx * s + lz * c + z);
        }
        if (root) {
            root[3 * t] = x;
            root[3 * t + 1] = z;
            root[3 * t + 2] = h;
        }
        double vx = f[63], vz = f[64], w = f[65];
        double hm = h + 0.5 * w * frame_time; /* midpoint heading, as in ls_motion_features */
        double cm = cos(hm), sm = sin(hm);
        x += (vx * cm + vz * sm) * frame_time;
        z += (-vx * sm + vz * cm) * frame_time;
        h += w * frame_time;
        if (!isfinite(x) || !isfinite(z) || !isfinite(h))
            return ls_error_set(err, LS_ERR_NUMERIC,
                                "ls_motion_positions: trajectory not finite at frame %d", t);
    }
    return LS_OK;
}
