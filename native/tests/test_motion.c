/* test_motion.c - features round trip, heading, contacts and resampling. */
#include "test.h"
#include "ls_motion.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define NJ LS_MOTION_JOINTS

/* A synthetic walker: rigid body of 21 joints facing heading h(t), hips moving
 * along a curve, feet alternately planted. */
static void synth(float *pos, int n, double dt)
{
    double x = 0.3, z = -1.0, h = 0.4;
    for (int t = 0; t < n; t++) {
        double time = t * dt;
        double c = cos(h), s = sin(h);
        for (int j = 0; j < NJ; j++) {
            /* local: x left, y up, z forward */
            double lx = 0.0, ly = 1.0 + 0.02 * j, lz = 0.0;
            if (j == LS_J_UPPERLEG_L || j == LS_J_UPPERARM_L || j == LS_J_FOOT_L || j == LS_J_TOES_L)
                lx = 0.1 + 0.01 * j;
            if (j == LS_J_UPPERLEG_R || j == LS_J_UPPERARM_R || j == LS_J_FOOT_R || j == LS_J_TOES_R)
                lx = -0.1 - 0.01 * j;
            if (j == LS_J_FOOT_L || j == LS_J_FOOT_R) ly = 0.08;
            if (j == LS_J_TOES_L || j == LS_J_TOES_R) { ly = 0.03; lz = 0.12; }
            float *p = pos + ((size_t)t * NJ + j) * 3;
            p[0] = (float)(lx * c + lz * s + x);
            p[1] = (float)(ly + 0.05);
            p[2] = (float)(-lx * s + lz * c + z);
        }
        x += 1.2 * sin(h) * dt;
        z += 1.2 * cos(h) * dt;
        h += 0.5 * sin(time) * dt;
    }
}

static void test_motion_features_round_trip(void)
{
    enum { N = 90 };
    const double dt = 1.0 / 30.0;
    float *pos = malloc(sizeof(float) * N * NJ * 3), *back = malloc(sizeof(float) * N * NJ * 3);
    float *feat = malloc(sizeof(float) * N * LS_MOTION_CHANNELS);
    double root[N * 3];
    synth(pos, N, dt);
    ls_error err = {0};
    CHECK(ls_motion_features(pos, N, dt, 0.05, 0.0, feat, root, &err) == LS_OK);
    /* a rigid body facing its heading: the left hip sits on local +x, in front nothing */
    CHECK(feat[3 * LS_J_UPPERLEG_L] > 0.0f);
    CHECK_NEAR(feat[3 * LS_J_UPPERLEG_L + 2], 0.0, 1e-5);
    CHECK_NEAR(feat[3 * LS_J_FOOT_L + 1], 0.08, 1e-6); /* floor removed */
    CHECK_NEAR(feat[64], 1.2, 1e-3);                    /* forward speed */
    CHECK_NEAR(root[2], 0.4, 1e-6);                     /* heading of frame 0 */
    CHECK(ls_motion_positions(feat, N, dt, root[0], root[1], root[2], back, NULL, &err) == LS_OK);
    double worst = 0.0;
    for (int i = 0; i < N * NJ * 3; i++) {
        double ref = pos[i] - ((i % 3) == 1 ? 0.05 : 0.0);
        double d = fabs(back[i] - ref);
        if (d > worst) worst = d;
    }
    CHECK(worst < 1e-5);
    free(pos);
    free(back);
    free(feat);
}

static void test_motion_rejects_bad_input(void)
{
    float pos[NJ * 3] = {0}, feat[LS_MOTION_CHANNELS];
    ls_error err = {0};
    CHECK(ls_motion_features(pos, 0, 0.03, 0.0, 1.0, feat, NULL, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "n_frames") != NULL);
    CHECK(ls_motion_features(pos, 1, -1.0, 0.0, 1.0, feat, NULL, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "frame_time") != NULL);
    CHECK(ls_motion_features(pos, 1, 0.03, 0.0, 1.0, feat, NULL, &err) == LS_OK);
    CHECK(feat[63] == 0.0f && feat[64] == 0.0f && feat[65] == 0.0f);
    ls_contact_params p;
    ls_contact_params_default(&p);
    p.exit_speed = p.enter_speed / 2;
    unsigned char c[2];
    CHECK(ls_motion_contacts(pos, 1, 0.03, &p, c, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "thresholds") != NULL);
    int bad = 7;
    float y[3];
    CHECK(ls_motion_resample(pos, 1, 3, y, 1, &bad, 1, &err) == LS_ERR_VALUE);
}

static void test_motion_smooth_keeps_constants(void)
{
    double x[20];
    for (int i = 0; i < 20; i++) x[i] = 2.5;
    ls_error err = {0};
    CHECK(ls_motion_smooth(x, 20, 1, 3.0, &err) == LS_OK);
    for (int i = 0; i < 20; i++) CHECK_NEAR(x[i], 2.5, 1e-12);
    double step[20];
    for (int i = 0; i < 20; i++) step[i] = i < 10 ? 0.0 : 1.0;
    CHECK(ls_motion_smooth(step, 20, 1, 2.0, &err) == LS_OK);
    CHECK(step[9] > 0.2 && step[9] < 0.5 && step[10] > 0.5 && step[10] < 0.8);
}

static void test_motion_contacts_hysteresis(void)
{
    /* left foot: planted for 20 frames, swings (up and fast) for 10, planted again */
    enum { N = 50 };
    const double dt = 1.0 / 30.0;
    float *pos = calloc((size_t)N * NJ * 3, sizeof(float));
    for (int t = 0; t < N; t++) {
        double swing = (t >= 20 && t < 30) ? sin((t - 19) * 3.14159265 / 11.0) : 0.0;
        double fwd = t < 20 ? 0.0 : (t < 30 ? (t - 19) * 0.06 : 0.66);
        for (int k = 0; k < 2; k++) {
            int j = k ? LS_J_TOES_L : LS_J_FOOT_L;
            float *p = pos + ((size_t)t * NJ + j) * 3;
            p[1] = (float)((k ? 0.03 : 0.08) + 0.15 * swing);
            p[2] = (float)fwd;
        }
    }
    unsigned char c[N * 2];
    ls_error err = {0};
    CHECK(ls_motion_contacts(pos, N, dt, NULL, c, &err) == LS_OK);
    CHECK(c[0] == 1 && c[2 * 10] == 1);
    CHECK(c[2 * 25] == 0);
    CHECK(c[2 * 45] == 1);
    CHECK(c[1] == 1); /* the right foot never moves: planted throughout */
    int changes = 0;
    for (int t = 1; t < N; t++) changes += c[2 * t] != c[2 * (t - 1)];
    CHECK(changes == 2);
    free(pos);
}

static void test_motion_resample_linear_and_angles(void)
{
    float x[3 * 2] = {0.0f, 3.0f, 1.0f, -3.0f, 2.0f, 3.0f};
    float y[5 * 2];
    int ang = 1;
    ls_error err = {0};
    CHECK(ls_motion_resample(x, 3, 2, y, 5, &ang, 1, &err) == LS_OK);
    CHECK_NEAR(y[0], 0.0, 1e-6);
    CHECK_NEAR(y[2], 0.5, 1e-6);
    CHECK_NEAR(y[8], 2.0, 1e-6);
    /* 3 -> -3 rad goes the short way round (through pi), not through 0 */
    CHECK(fabs(y[3]) > 3.0);
    CHECK_NEAR(y[9], 3.0, 1e-6);
}

void tests_motion(void)
{
    LS_TEST(test_motion_features_round_trip);
    LS_TEST(test_motion_rejects_bad_input);
    LS_TEST(test_motion_smooth_keeps_constants);
    LS_TEST(test_motion_contacts_hysteresis);
    LS_TEST(test_motion_resample_linear_and_angles);
}
