/* ls_pose.h - poses from positions: joint rotations fitted to world joint
 * positions (for BVH export), forward kinematics over Euler channels, and
 * two-bone leg IK on positions (foot pinning).
 *
 * All arrays are flat float32, C order:
 *   positions  [n_frames, n_joints, 3]   world joint positions
 *   values     [n_frames, 3 + 3 * n_joints]  BVH channel values per frame:
 *              root position (x, y, z) then three Euler angles in degrees per
 *              joint, in the order given by `order` (e.g. "ZXY": Zrotation,
 *              Xrotation, Yrotation, meaning R = Rz * Rx * Ry).
 * A skeleton is `parents` [n_joints] (-1 for the root, which must be joint 0;
 * every parent index is smaller than its child's) and rest `offsets`
 * [n_joints, 3] of each joint from its parent with every rotation at identity.
 * The root's offset is ignored (its position channels replace it). */
#ifndef LS_POSE_H
#define LS_POSE_H
#include "ls_common.h"

#ifdef __cplusplus
extern "C" {
#endif

/* How a joint's twist about its bone axis is chosen by the rotation fit. */
enum ls_twist_kind {
    LS_TWIST_PARENT = 0, /* no own information: keep the parent's twist (hint = rest secondary) */
    LS_TWIST_VECTOR = 1, /* secondary = (p[b] - p[a]) [+ (p[d] - p[c]) when c, d >= 0];
                            its rest value comes from the rest positions */
    LS_TWIST_BEND = 2    /* secondary = normal of the bend (p[b] - p[a]) x (p[c] - p[b]);
                            hint = its value for a natural bend at rest; falls back smoothly
                            to the parent's twist when the chain is straight */
};

/* One joint's fitting rule.  primary: the child joint the bone points at
 * (-1: a leaf whose rotation stays the parent's, i.e. identity local). */
typedef struct ls_pose_rule {
    int primary;
    int kind;       /* enum ls_twist_kind */
    int a, b, c, d; /* joints used by the twist rule (-1 where unused) */
    float hint[3];  /* rest secondary vector for LS_TWIST_PARENT and LS_TWIST_BEND */
} ls_pose_rule;

/* Parse an Euler order such as "ZXY" into axis indices (0 = X, 1 = Y, 2 = Z). */
int ls_pose_parse_order(const char *order, int axes[3], ls_error *err);

/* Forward kinematics: values [n_frames, 3 + 3 * n_joints] -> positions. */
int ls_pose_fk(const int *parents, const float *offsets, int n_joints, const float *values,
               int n_frames, const char *order, float *positions, ls_error *err);

/* Fit BVH channel values to world positions: every bone points where its
 * primary child is, twist from the rules, root position = positions of joint 0.
 * Angles are unwrapped over frames (continuous, not limited to +-180). */
int ls_pose_fit(const int *parents, const float *offsets, const ls_pose_rule *rules,
                int n_joints, const float *positions, int n_frames, const char *order,
                float *values, ls_error *err);

/* Two-bone IK on positions for one leg, frame by frame, in place.
 * chain = {hip, knee, ankle, toe} (toe may be -1).  For each frame with
 * weight w = weights[f] > 0 (weights may be NULL: all 1) the ankle moves to
 * w * targets[f] + (1 - w) * ankle, the knee is solved so that |hip-knee| =
 * upper_len and |knee-ankle| = lower_len (<= 0: this frame's current lengths)
 * in the plane of the current knee (the pole), and the toe moves rigidly with
 * the ankle.  Unreachable targets are clamped along the hip-target line. */
int ls_pose_leg_ik(float *positions, int n_frames, int n_joints, const int chain[4],
                   const float *targets, const float *weights, float upper_len,
                   float lower_len, ls_error *err);

#ifdef __cplusplus
}
#endif
#endif /* LS_POSE_H */
