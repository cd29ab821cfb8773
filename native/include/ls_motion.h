/* ls_motion.h - motion data: the 66-number frame, foot contacts, resampling.
 *
 * Positions are flat float32 [n_frames, 21, 3] of the canonical joints (order
 * of locostyle.skeleton.CANONICAL_JOINTS), metres, Y up, ground plane X-Z.
 *
 * Frame layout, float32 [n_frames, 66]:
 *   [3j .. 3j+2]  joint j in the body-local frame of that frame (x = the
 *                 character's left, y = height above the floor, z = forward)
 *   [63], [64]    root (hips) ground velocity along local x and z, m/s
 *   [65]          turning velocity about +Y, rad/s (+ = turning left)
 * The local frame sits at the hips' ground point (hips.x, floor, hips.z) with
 * z along the heading h (forward = (sin h, 0, cos h)); local -> world is R_y(h).
 * Heading: forward = across x up with across = (UpperLeg_L - UpperLeg_R) +
 * (UpperArm_L - UpperArm_R) on the ground, Gaussian-smoothed over time.
 * Velocities are forward differences in the local frame turned half-way to
 * the next frame's heading (midpoint rule, so resampled clips integrate to
 * the same path to second order),
 *   v[t] = R_y(-(h[t] + h[t+1]) / 2) (r[t+1] - r[t]) / dt,
 *   w[t] = (h[t+1] - h[t]) / dt,
 * the last frame repeating the one before; ls_motion_positions integrates the
 * same scheme in double precision, so the round trip is exact to rounding. */
#ifndef LS_MOTION_H
#define LS_MOTION_H
#include "ls_common.h"

#ifdef __cplusplus
extern "C" {
#endif

#define LS_MOTION_JOINTS 21
#define LS_MOTION_CHANNELS 66

/* Canonical joint indices used here. */
enum {
    LS_J_HIPS = 0,
    LS_J_UPPERARM_L = 6,
    LS_J_UPPERARM_R = 10,
    LS_J_UPPERLEG_L = 13,
    LS_J_FOOT_L = 15,
    LS_J_TOES_L = 16,
    LS_J_UPPERLEG_R = 17,
    LS_J_FOOT_R = 19,
    LS_J_TOES_R = 20
};

/* Gaussian filter along time (axis 0) of x [n, dim] in place, 'nearest'
 * edges, kernel truncated at 4 sigma (sigma in frames; <= 0: no-op). */
int ls_motion_smooth(double *x, int n, int dim, double sigma, ls_error *err);

/* Unwrapped smoothed heading (radians) per frame; sigma in frames. */
int ls_motion_heading(const float *positions, int n_frames, double sigma, double *heading,
                      ls_error *err);

/* Positions -> frames [n_frames, 66].  floor: floor height (metres);
 * sigma: heading smoothing in frames.  root may be NULL, else receives
 * [n_frames, 3] = hips ground x, z and heading (what ls_motion_positions
 * needs to rebuild the original world placement). */
int ls_motion_features(const float *positions, int n_frames, double frame_time, double floor,
                       double sigma, float *features, double *root, ls_error *err);

/* Frames -> world positions [n_frames, 21, 3] (floor at y = 0), integrating
 * from ground point (x0, z0) and heading h0.  root may be NULL, else receives
 * [n_frames, 3] = x, z, heading per frame. */
int ls_motion_positions(const float *features, int n_frames, double frame_time, double x0,
                        double z0, double h0, float *positions, double *root, ls_error *err);

/* Foot contact detection (per foot: ankle and toe joints). */
typedef struct ls_contact_params {
    double enter_height; /* a joint may touch down below rest level + this (m) */
    double exit_height;  /* ...and leaves contact above rest level + this (m) */
    double enter_speed;  /* touch down when the joint is slower than this (m/s) */
    double exit_speed;   /* leave contact when faster than this (m/s) */
    int min_contact;     /* contacts shorter than this many frames are dropped */
    int min_gap;         /* gaps shorter than this many frames are filled */
    double rest_percentile; /* each joint's rest level: this percentile of its height */
} ls_contact_params;

/* Defaults tuned on ../shared/mocap (walk and run, seven styles). */
void ls_contact_params_default(ls_contact_params *p);

/* contacts [n_frames, 2] (0 = left foot, 1 = right foot): 1 where the foot is
 * planted.  A foot is planted while its ankle or its toe is; a joint enters
 * contact when both below enter_height and slower than enter_speed and leaves
 * it when above exit_height or faster than exit_speed (hysteresis). */
int ls_motion_contacts(const float *positions, int n_frames, double frame_time,
                       const ls_contact_params *params, unsigned char *contacts, ls_error *err);

/* Linear resampling in time of x [n_in, dim] to y [n_out, dim]: output frame
 * k samples input time k (n_in - 1) / (n_out - 1) (both ends kept).
 * Channels listed in angle_channels (may be NULL, n_angle 0) hold angles in
 * radians and are interpolated along the shorter arc. */
int ls_motion_resample(const float *x, int n_in, int dim, float *y, int n_out,
                       const int *angle_channels, int n_angle, ls_error *err);

#ifdef __cplusplus
}
#endif
#endif /* LS_MOTION_H */
