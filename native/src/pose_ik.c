/* pose_ik.c - analytic two-bone leg IK on joint positions (foot pinning).
 * The hip stays, the ankle goes to the (blended) target, the knee is placed
 * in the plane spanned by hip->target and the current knee (the pole) so that
 * both bone lengths hold; the toe follows the ankle rigidly. A target beyond 96 % of
 * the leg's length is reached softly (the leg never snaps straight). */
#include "ls_pose.h"

#include <math.h>
#include <string.h>

#define LS_IK_SOFT 0.96
#define LS_IK_LIMIT 0.995

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

int ls_pose_leg_ik(float *positions, int n_frames, int n_joints, const int chain[4],
                   const float *targets, const float *weights, float upper_len,
                   float lower_len, ls_error *err)
{
    if (!positions || !chain || !targets)
        return ls_error_set(err, LS_ERR_VALUE, "leg_ik: a required array is NULL");
    if (n_frames < 0 || n_joints < 3)
        return ls_error_set(err, LS_ERR_VALUE, "leg_ik: expected n_frames >= 0 and n_joints >= 3, got %d and %d",
                            n_frames, n_joints);
    for (int k = 0; k < 4; k++) {
        if (chain[k] >= n_joints || (k < 3 && chain[k] < 0))
            return ls_error_set(err, LS_ERR_VALUE, "leg_ik: chain joint %d is %d; expected 0..%d%s", k,
                                chain[k], n_joints - 1, k == 3 ? " or -1" : "");
    }
    if (chain[0] == chain[1] || chain[1] == chain[2] || chain[0] == chain[2])
        return ls_error_set(err, LS_ERR_VALUE, "leg_ik: hip, knee and ankle must be different joints");
    for (int f = 0; f < n_frames; f++) {
        double w = weights ? weights[f] : 1.0;
        if (!(w > 0.0)) continue;
        if (w > 1.0) w = 1.0;
        float *p = positions + (size_t)f * n_joints * 3;
        float *hip = p + 3 * chain[0], *knee = p + 3 * chain[1], *ankle = p + 3 * chain[2];
        const float *tg = targets + (size_t)f * 3;
        double h[3], kn[3], an[3], t[3];
        for (int k = 0; k < 3; k++) {
            h[k] = hip[k];
            kn[k] = knee[k];
            an[k] = ankle[k];
            t[k] = w * tg[k] + (1.0 - w) * an[k];
            if (!isfinite(t[k]) || !isfinite(h[k]) || !isfinite(kn[k]))
                return ls_error_set(err, LS_ERR_NUMERIC, "leg_ik: non-finite position or target at frame %d", f);
        }
        double a = upper_len, b = lower_len;
        if (a <= 0) a = sqrt((kn[0] - h[0]) * (kn[0] - h[0]) + (kn[1] - h[1]) * (kn[1] - h[1]) +
                             (kn[2] - h[2]) * (kn[2] - h[2]));
        if (b <= 0) b = sqrt((an[0] - kn[0]) * (an[0] - kn[0]) + (an[1] - kn[1]) * (an[1] - kn[1]) +
                             (an[2] - kn[2]) * (an[2] - kn[2]));
        if (a < 1e-9 || b < 1e-9) continue;
        double d[3] = {t[0] - h[0], t[1] - h[1], t[2] - h[2]};
        double dist = sqrt(dot3(d, d));
        double dmin = fabs(a - b) + 1e-6 * (a + b), dmax = (a + b) * (1.0 - 1e-6);
        double e[3];
        if (dist < 1e-12) { /* target on the hip: point the leg down the old direction */
            double o[3] = {an[0] - h[0], an[1] - h[1], an[2] - h[2]};
            double no = sqrt(dot3(o, o));
            if (no < 1e-12) continue;
            for (int k = 0; k < 3; k++) e[k] = o[k] / no;
        } else {
            for (int k = 0; k < 3; k++) e[k] = d[k] / dist;
        }
        /* soft reach: beyond LS_IK_SOFT of the leg's length the reach saturates smoothly
         * (tanh, slope 1 where it starts) towards LS_IK_LIMIT of it, instead of a hard
         * clamp at full stretch, where the knee's offset sqrt(a^2 - x^2) has an infinite
         * derivative and the knee pops */
        double d0 = LS_IK_SOFT * (a + b), d1 = LS_IK_LIMIT * (a + b);
        double dc = dist;
        if (dc > d0 && d1 > d0) dc = d0 + (d1 - d0) * tanh((dc - d0) / (d1 - d0));
        dc = dc < dmin ? dmin : dc > dmax ? dmax : dc;
        /* pole: the current knee's offset from the hip->target line */
        double q[3] = {kn[0] - h[0], kn[1] - h[1], kn[2] - h[2]};
        double qe = dot3(q, e);
        double n[3] = {q[0] - qe * e[0], q[1] - qe * e[1], q[2] - qe * e[2]};
        double nn = sqrt(dot3(n, n));
        if (nn < 1e-9) { /* straight leg: keep any perpendicular, prefer the old knee-ankle bend */
            double alt[3] = {0, 0, 1};
            double ae = dot3(alt, e);
            for (int k = 0; k < 3; k++) n[k] = alt[k] - ae * e[k];
            nn = sqrt(dot3(n, n));
            if (nn < 1e-9) { n[0] = 1; n[1] = n[2] = 0; nn = 1; }
        }
        for (int k = 0; k < 3; k++) n[k] /= nn;
        double x = (a * a - b * b + dc * dc) / (2.0 * dc); /* along e */
        double y2 = a * a - x * x;
        double y = y2 > 0 ? sqrt(y2) : 0.0;
        double old_an[3] = {an[0], an[1], an[2]};
        for (int k = 0; k < 3; k++) {
            double nk = h[k] + x * e[k] + y * n[k];
            double na = h[k] + dc * e[k];
            knee[k] = (float)nk;
            ankle[k] = (float)na;
        }
        if (chain[3] >= 0) {
            float *toe = p + 3 * chain[3];
            for (int k = 0; k < 3; k++) toe[k] = (float)(toe[k] + (ankle[k] - old_an[k]));
        }
    }
    return LS_OK;
}
