/* motion_contacts.c - foot contacts from joint heights and speeds with
 * hysteresis, and linear resampling in time (see ls_motion.h). */
#include "ls_motion.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define CONTACT_PI 3.14159265358979323846

void ls_contact_params_default(ls_contact_params *p)
{
    if (!p) return;
    p->enter_height = 0.04;
    p->exit_height = 0.07;
    p->enter_speed = 0.50;
    p->exit_speed = 0.60;
    p->min_contact = 3;
    p->min_gap = 3;
    p->rest_percentile = 5.0;
}

static int cmp_float(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}

/* One joint's contact state over time into out[t * 2 + side] (OR-ed). */
static void joint_contacts(const float *pos, int n, double dt, int joint, int side,
                           const ls_contact_params *p, float *heights, unsigned char *out)
{
    for (int t = 0; t < n; t++) heights[t] = pos[((size_t)t * LS_MOTION_JOINTS + joint) * 3 + 1];
    qsort(heights, (size_t)n, sizeof(float), cmp_float);
    double q = p->rest_percentile / 100.0 * (n - 1);
    int lo = (int)floor(q);
    int hi = lo + 1 < n ? lo + 1 : lo;
    double rest = heights[lo] + (q - lo) * (heights[hi] - heights[lo]);
    int in_contact = 0;
    for (int t = 0; t < n; t++) {
        const float *a = pos + ((size_t)(t > 0 ? t - 1 : t) * LS_MOTION_JOINTS + joint) * 3;
        const float *b = pos + ((size_t)(t + 1 < n ? t + 1 : t) * LS_MOTION_JOINTS + joint) * 3;
        int span = (t > 0 ? 1 : 0) + (t + 1 < n ? 1 : 0);
        double speed = 0.0;
        if (span > 0) {
            double dx = b[0] - a[0], dy = b[1] - a[1], dz = b[2] - a[2];
            speed = sqrt(dx * dx + dy * dy + dz * dz) / (span * dt);
        }
        double h = pos[((size_t)t * LS_MOTION_JOINTS + joint) * 3 + 1] - rest;
        if (in_contact) {
            if (h > p->exit_height || speed > p->exit_speed) in_contact = 0;
        } else if (h < p->enter_height && speed < p->enter_speed) {
            in_contact = 1;
        }
        if (in_contact) out[(size_t)t * 2 + side] = 1;
    }
}

/* Fill gaps shorter than min_gap, then drop runs shorter than min_contact. */
static void clean_runs(unsigned char *c, int n, int side, int min_gap, int min_contact)
{
    int t = 0;
    while (t < n) {
        if (c[(size_t)t * 2 + side]) {
            t++;
            continue;
        }
        int s = t;
        while (t < n && !c[(size_t)t * 2 + side]) t++;
        if (s > 0 && t < n && t - s < min_gap)
            for (int k = s; k < t; k++) c[(size_t)k * 2 + side] = 1;
    }
    t = 0;
    while (t < n) {
        if (!c[(size_t)t * 2 + side]) {
            t++;
            continue;
        }
        int s = t;
        while (t < n && c[(size_t)t * 2 + side]) t++;
        /* runs touching the file's ends may be cut: keep them */
        if (s > 0 && t < n && t - s < min_contact)
            for (int k = s; k < t; k++) c[(size_t)k * 2 + side] = 0;
    }
}

int ls_motion_contacts(const float *positions, int n_frames, double frame_time,
                       const ls_contact_params *params, unsigned char *contacts, ls_error *err)
{
    if (!positions || !contacts)
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_contacts: NULL buffer");
    if (n_frames < 1 || n_frames > 100000000)
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_contacts: n_frames must be >= 1, got %d",
                            n_frames);
    if (!(frame_time > 0.0) || !isfinite(frame_time))
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_contacts: frame_time must be > 0, got %g",
                            frame_time);
    ls_contact_params p;
    if (params)
        p = *params;
    else
        ls_contact_params_default(&p);
    if (!(p.exit_height >= p.enter_height) || !(p.exit_speed >= p.enter_speed) ||
        !(p.enter_speed > 0.0) || p.rest_percentile < 0.0 || p.rest_percentile > 100.0 ||
        p.min_contact < 0 || p.min_gap < 0)
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_motion_contacts: bad thresholds (need exit >= enter for height "
                            "and speed, enter_speed > 0, rest_percentile in 0..100, "
                            "min_contact/min_gap >= 0)");
    float *heights = malloc(sizeof(float) * (size_t)n_frames);
    if (!heights) return ls_error_set(err, LS_ERR_NOMEM, "ls_motion_contacts: out of memory");
    memset(contacts, 0, (size_t)n_frames * 2);
    const int joints[2][2] = {{LS_J_FOOT_L, LS_J_TOES_L}, {LS_J_FOOT_R, LS_J_TOES_R}};
    for (int side = 0; side < 2; side++) {
        for (int k = 0; k < 2; k++)
            joint_contacts(positions, n_frames, frame_time, joints[side][k], side, &p, heights,
                           contacts);
        clean_runs(contacts, n_frames, side, p.min_gap, p.min_contact);
    }
    free(heights);
    return LS_OK;
}

int ls_motion_resample(const float *x, int n_in, int dim, float *y, int n_out,
                       const int *angle_channels, int n_angle, ls_error *err)
{
    if (!x || !y || n_in < 1 || n_out < 1 || dim < 1)
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_motion_resample: need n_in >= 1, n_out >= 1, dim >= 1 "
                            "(got %d, %d, %d)", n_in, n_out, dim);
    if (n_angle < 0 || (n_angle > 0 && !angle_channels))
        return ls_error_set(err, LS_ERR_VALUE, "ls_motion_resample: bad angle channel list");
    for (int a = 0; a < n_angle; a++)
        if (angle_channels[a] < 0 || angle_channels[a] >= dim)
            return ls_error_set(err, LS_ERR_VALUE,
                                "ls_motion_resample: angle channel %d outside 0..%d",
                                angle_channels[a], dim - 1);
    unsigned char *is_angle = calloc((size_t)dim, 1);
    if (!is_angle) return ls_error_set(err, LS_ERR_NOMEM, "ls_motion_resample: out of memory");
    for (int a = 0; a < n_angle; a++) is_angle[angle_channels[a]] = 1;
    for (int k = 0; k < n_out; k++) {
        double tpos = n_out > 1 ? (double)k * (n_in - 1) / (n_out - 1) : 0.0;
        int i0 = (int)floor(tpos);
        if (i0 > n_in - 1) i0 = n_in - 1;
        int i1 = i0 + 1 < n_in ? i0 + 1 : i0;
        double u = tpos - i0;
        const float *a = x + (size_t)i0 * dim, *b = x + (size_t)i1 * dim;
        float *o = y + (size_t)k * dim;
        for (int d = 0; d < dim; d++) {
            double va = a[d], vb = b[d];
            if (is_angle[d]) {
                double diff = vb - va;
                diff -= 2.0 * CONTACT_PI * floor((diff + CONTACT_PI) / (2.0 * CONTACT_PI));
                o[d] = (float)(va + u * diff);
            } else {
                o[d] = (float)(va + u * (vb - va));
            }
        }
    }
    free(is_angle);
    return LS_OK;
}
