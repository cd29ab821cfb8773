/* test_pose.c - rotation fit, FK over Euler channels and two-bone leg IK. */
#include "ls_pose.h"
#include "test.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

#define NJ 21
/* canonical skeleton: Hips, Spine, Chest, Neck, Head, Shoulder_L, UpperArm_L, LowerArm_L, Hand_L,
 * Shoulder_R, UpperArm_R, LowerArm_R, Hand_R, UpperLeg_L, LowerLeg_L, Foot_L, Toes_L,
 * UpperLeg_R, LowerLeg_R, Foot_R, Toes_R */
static const int parents[NJ] = {-1, 0, 1, 2, 3, 2, 5, 6, 7, 2, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19};
static const float offsets[NJ * 3] = {
    0, 0, 0,        0, 0.15f, 0.01f,   0, 0.09f, 0,       0, 0.16f, 0,     0, 0.07f, 0,
    0.05f, 0.13f, 0, 0.05f, 0, 0,      0.24f, 0, 0,       0.22f, 0, 0,
    -0.05f, 0.13f, 0, -0.05f, 0, 0,    -0.24f, 0, 0,      -0.22f, 0, 0,
    0.09f, -0.06f, 0, 0, -0.39f, 0,    0, -0.41f, 0,      0, -0.05f, 0.11f,
    -0.09f, -0.06f, 0, 0, -0.39f, 0,   0, -0.41f, 0,      0, -0.05f, 0.11f};

static void make_rules(ls_pose_rule *r)
{
    for (int j = 0; j < NJ; j++) {
        r[j].primary = -1;
        r[j].kind = LS_TWIST_PARENT;
        r[j].a = r[j].b = r[j].c = r[j].d = -1;
        r[j].hint[0] = r[j].hint[1] = r[j].hint[2] = 0;
    }
#define VEC(j, p, A, B, C, D) (r[j].primary = p, r[j].kind = LS_TWIST_VECTOR, r[j].a = A, r[j].b = B, r[j].c = C, r[j].d = D)
#define BEND(j, p, A, B, C, hx, hy, hz) (r[j].primary = p, r[j].kind = LS_TWIST_BEND, r[j].a = A, r[j].b = B, r[j].c = C, \
                                         r[j].hint[0] = hx, r[j].hint[1] = hy, r[j].hint[2] = hz)
    VEC(0, 1, 17, 13, -1, -1);
    VEC(1, 2, 17, 13, 9, 5);
    VEC(2, 3, 9, 5, -1, -1);
    VEC(3, 4, 9, 5, -1, -1);
    VEC(5, 6, 2, 3, -1, -1);
    BEND(6, 7, 6, 7, 8, 0, -1, 0);
    BEND(7, 8, 6, 7, 8, 0, -1, 0);
    VEC(9, 10, 2, 3, -1, -1);
    BEND(10, 11, 10, 11, 12, 0, 1, 0);
    BEND(11, 12, 10, 11, 12, 0, 1, 0);
    BEND(13, 14, 13, 14, 15, 1, 0, 0);
    BEND(14, 15, 13, 14, 15, 1, 0, 0);
    BEND(15, 16, 14, 15, 16, -1, 0, 0);
    BEND(17, 18, 17, 18, 19, 1, 0, 0);
    BEND(18, 19, 17, 18, 19, 1, 0, 0);
    BEND(19, 20, 18, 19, 20, -1, 0, 0);
#undef VEC
#undef BEND
}

static uint64_t rng_state = 88172645463325252ull;
static double uniform(void) /* xorshift64, [0, 1) */
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (double)(rng_state >> 11) / 9007199254740992.0;
}

static void test_fit_reproduces_fk_positions(void)
{
    enum { F = 40 };
    static float values[F * (3 + 3 * NJ)], pos[F * NJ * 3], fitted[F * (3 + 3 * NJ)], pos2[F * NJ * 3];
    ls_pose_rule rules[NJ];
    make_rules(rules);
    for (int f = 0; f < F; f++) {
        float *v = values + f * (3 + 3 * NJ);
        v[0] = (float)(uniform() * 4 - 2);
        v[1] = (float)(0.9 + uniform() * 0.1);
        v[2] = (float)(uniform() * 4 - 2);
        for (int j = 0; j < NJ; j++)
            for (int k = 0; k < 3; k++) v[3 + 3 * j + k] = (float)(j == 0 && k == 0 ? uniform() * 340 - 170 : uniform() * 100 - 50);
    }
    ls_error err = {0};
    CHECK(ls_pose_fk(parents, offsets, NJ, values, F, "ZXY", pos, &err) == LS_OK);
    CHECK(ls_pose_fit(parents, offsets, rules, NJ, pos, F, "ZXY", fitted, &err) == LS_OK);
    CHECK(ls_pose_fk(parents, offsets, NJ, fitted, F, "ZXY", pos2, &err) == LS_OK);
    double worst = 0;
    for (int i = 0; i < F * NJ * 3; i++) worst = fmax(worst, fabs(pos[i] - pos2[i]));
    CHECK_NEAR(worst, 0.0, 1e-4);
}

static void test_rest_pose_gives_zero_angles(void)
{
    float pos[NJ * 3], values[3 + 3 * NJ];
    ls_pose_rule rules[NJ];
    make_rules(rules);
    pos[0] = 1;
    pos[1] = 0.95f;
    pos[2] = -2;
    for (int j = 1; j < NJ; j++)
        for (int k = 0; k < 3; k++) pos[3 * j + k] = pos[3 * parents[j] + k] + offsets[3 * j + k];
    ls_error err = {0};
    CHECK(ls_pose_fit(parents, offsets, rules, NJ, pos, 1, "ZXY", values, &err) == LS_OK);
    CHECK_NEAR(values[0], 1, 1e-6);
    CHECK_NEAR(values[2], -2, 1e-6);
    double worst = 0;
    for (int i = 3; i < 3 + 3 * NJ; i++) worst = fmax(worst, fabs(values[i]));
    CHECK_NEAR(worst, 0.0, 1e-3);
}

static void test_euler_orders_round_trip(void)
{
    /* a two-joint chain: root rotation only; fit must recover the positions for every order */
    static const char *orders[6] = {"XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"};
    const int par[4] = {-1, 0, 0, 0};
    const float off[12] = {0, 0, 0, 0, 1, 0, 1, 0, 0, 0, 0, 1};
    ls_pose_rule rules[4];
    memset(rules, 0, sizeof rules);
    rules[0].primary = 1;
    rules[0].kind = LS_TWIST_VECTOR;
    rules[0].a = 0;
    rules[0].b = 2;
    rules[0].c = rules[0].d = -1;
    for (int j = 1; j < 4; j++) { rules[j].primary = -1; rules[j].a = rules[j].b = rules[j].c = rules[j].d = -1; }
    for (int o = 0; o < 6; o++) {
        float v[15] = {0}, p[12], w[15], p2[12];
        v[3] = 30; v[4] = -70; v[5] = 120;
        ls_error err = {0};
        CHECK(ls_pose_fk(par, off, 4, v, 1, orders[o], p, &err) == LS_OK);
        CHECK(ls_pose_fit(par, off, rules, 4, p, 1, orders[o], w, &err) == LS_OK);
        CHECK(ls_pose_fk(par, off, 4, w, 1, orders[o], p2, &err) == LS_OK);
        double worst = 0;
        for (int i = 0; i < 12; i++) worst = fmax(worst, fabs(p[i] - p2[i]));
        CHECK_NEAR(worst, 0.0, 1e-5);
        /* away from gimbal lock the angles themselves come back */
        CHECK_NEAR(w[3], 30, 1e-3);
        CHECK_NEAR(w[4], -70, 1e-3);
        CHECK_NEAR(w[5], 120, 1e-3);
    }
}

static void test_fit_rejects_bad_input(void)
{
    ls_pose_rule rules[NJ];
    make_rules(rules);
    float pos[NJ * 3] = {0}, values[3 + 3 * NJ];
    int bad[NJ];
    memcpy(bad, parents, sizeof bad);
    bad[4] = 7;
    ls_error err = {0};
    CHECK(ls_pose_fit(bad, offsets, rules, NJ, pos, 1, "ZXY", values, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "joint 4") != NULL);
    CHECK(ls_pose_fit(parents, offsets, rules, NJ, pos, 1, "ZZY", values, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "ZZY") != NULL);
    rules[3].primary = 7;
    CHECK(ls_pose_fit(parents, offsets, rules, NJ, pos, 1, "ZXY", values, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "joint 3") != NULL);
}

static double dist3(const float *a, const float *b)
{
    return sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
}

static void test_leg_ik_reaches_target_and_keeps_lengths(void)
{
    /* joints: hip, knee, ankle, toe; a slightly bent leg, target 5 cm forward and 3 cm up */
    float p[2 * 4 * 3] = {0, 1, 0, 0, 0.6f, 0.05f, 0, 0.2f, 0, 0, 0.15f, 0.1f,
                          0, 1, 0, 0, 0.6f, 0.05f, 0, 0.2f, 0, 0, 0.15f, 0.1f};
    float before[24];
    memcpy(before, p, sizeof p);
    float t[6] = {0, 0.23f, 0.05f, 0, 0.23f, 0.05f};
    float w[2] = {1.0f, 0.0f};
    int chain[4] = {0, 1, 2, 3};
    double a = dist3(p, p + 3), b = dist3(p + 3, p + 6);
    ls_error err = {0};
    CHECK(ls_pose_leg_ik(p, 2, 4, chain, t, w, (float)a, (float)b, &err) == LS_OK);
    CHECK_NEAR(dist3(p + 6, t), 0, 1e-5);
    CHECK_NEAR(dist3(p, p + 3), a, 1e-5);
    CHECK_NEAR(dist3(p + 3, p + 6), b, 1e-5);
    CHECK(p[5] > 0.02f); /* the knee stays on the pole side (forward) */
    /* toe moved rigidly with the ankle */
    CHECK_NEAR(p[9] - p[6], before[9] - before[6], 1e-6);
    CHECK_NEAR(p[11] - p[8], before[11] - before[8], 1e-6);
    /* weight 0 leaves frame 1 untouched */
    for (int i = 12; i < 24; i++) CHECK_NEAR(p[i], before[i], 0);
    /* unreachable target: clamped, lengths still hold */
    float far_t[3] = {0, -2, 0};
    CHECK(ls_pose_leg_ik(p, 1, 4, chain, far_t, NULL, (float)a, (float)b, &err) == LS_OK);
    CHECK_NEAR(dist3(p, p + 3), a, 1e-5);
    CHECK_NEAR(dist3(p + 3, p + 6), b, 1e-5);
    /* soft reach: as the target moves away through full stretch, the ankle's distance
     * from the hip grows monotonically and without a kink, and never exceeds the leg */
    {
        double prev = 0, prev_step = -1;
        for (int i = 0; i <= 200; i++) {
            float q[12] = {0, 1, 0, 0, 0.6f, 0.05f, 0, 0.2f, 0, 0, 0.15f, 0.1f};
            double la = dist3(q, q + 3), lb = dist3(q + 3, q + 6);
            float tg[3] = {0, (float)(1.0 - (0.8 + 0.002 * i) * (la + lb)), 0};
            CHECK(ls_pose_leg_ik(q, 1, 4, chain, tg, NULL, (float)la, (float)lb, &err) == LS_OK);
            double d = dist3(q, q + 6);
            CHECK(d <= la + lb + 1e-6);
            if (i > 0) {
                double step = d - prev;
                CHECK(step >= -1e-7);
                if (prev_step >= 0) CHECK(step <= prev_step + 1e-5); /* slope never jumps up */
                prev_step = step;
            }
            prev = d;
        }
    }
    int badchain[4] = {0, 0, 2, 3};
    CHECK(ls_pose_leg_ik(p, 1, 4, badchain, t, NULL, (float)a, (float)b, &err) == LS_ERR_VALUE);
}

void tests_pose(void)
{
    LS_TEST(test_fit_reproduces_fk_positions);
    LS_TEST(test_rest_pose_gives_zero_angles);
    LS_TEST(test_euler_orders_round_trip);
    LS_TEST(test_fit_rejects_bad_input);
    LS_TEST(test_leg_ik_reaches_target_and_keeps_lengths);
}
