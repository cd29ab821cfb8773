/* test_fk.c - forward kinematics on small skeletons computed by hand:
 * rotation order as written, intrinsic composition, position channels
 * replacing offsets, End Sites, several roots, batches of frames. */
#include "test.h"
#include "ls_bvh.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define NEAR(p, x, y, z)                 \
    do {                                 \
        CHECK_NEAR((p)[0], (x), 1e-5);   \
        CHECK_NEAR((p)[1], (y), 1e-5);   \
        CHECK_NEAR((p)[2], (z), 1e-5);   \
    } while (0)

/* Root with 6 channels (rotation order given), a child at (0,1,0), End Site (1,0,0). */
static void run_two_rotations(uint8_t first, uint8_t second, float *out)
{
    const int32_t parents[] = {-1, 0};
    const float offsets[] = {0, 0, 0, 0, 1, 0};
    const int32_t counts[] = {5, 0};
    const uint8_t types[] = {LS_BVH_XPOS, LS_BVH_YPOS, LS_BVH_ZPOS, first, second};
    const int32_t esp[] = {1};
    const float eso[] = {1, 0, 0};
    ls_bvh_skeleton s = {2, 1, 5, NULL, parents, offsets, counts, types, esp, eso};
    const float v[] = {10, 20, 30, 90, 90};
    CHECK(ls_bvh_fk_points(&s, 1) == 3 && ls_bvh_fk_points(&s, 0) == 2);
    int rc = ls_bvh_fk(&s, v, 1, 1, out, NULL);
    CHECK(rc == LS_OK);
}

static void test_fk_rotation_order_as_written(void)
{
    float p[9];
    /* Zrotation Xrotation: R = Rz(90) Rx(90); R (0,1,0) = (0,0,1); R (1,0,0) = (0,1,0) */
    run_two_rotations(LS_BVH_ZROT, LS_BVH_XROT, p);
    NEAR(p, 10, 20, 30);
    NEAR(p + 3, 10, 20, 31);
    NEAR(p + 6, 10, 21, 31);
    /* Xrotation Zrotation: R = Rx(90) Rz(90); R (0,1,0) = (-1,0,0); R (1,0,0) = (0,0,1) */
    run_two_rotations(LS_BVH_XROT, LS_BVH_ZROT, p);
    NEAR(p + 3, 9, 20, 30);
    NEAR(p + 6, 9, 20, 31);
    /* Yrotation Xrotation: Ry(90) Rx(90) (0,1,0) = Ry (0,0,1) = (1,0,0); (1,0,0) -> (0,0,-1) */
    run_two_rotations(LS_BVH_YROT, LS_BVH_XROT, p);
    NEAR(p + 3, 11, 20, 30);
    NEAR(p + 6, 11, 20, 29);
}

static void test_fk_position_channels_replace_offset(void)
{
    /* child at OFFSET (5,6,7) with a Yposition channel: y comes from the channel */
    const int32_t parents[] = {-1, 0};
    const float offsets[] = {1, 1, 1, 5, 6, 7};
    const int32_t counts[] = {0, 2};
    const uint8_t types[] = {LS_BVH_ZROT, LS_BVH_YPOS}; /* rotation listed before position */
    ls_bvh_skeleton s = {2, 0, 2, NULL, parents, offsets, counts, types, NULL, NULL};
    const float v[] = {0, 100, 90, 100};
    float p[12];
    CHECK(ls_bvh_fk(&s, v, 2, 0, p, NULL) == LS_OK);
    NEAR(p, 1, 1, 1);      /* root: no channels, at its OFFSET */
    NEAR(p + 3, 6, 101, 8); /* frame 0: (5,100,7) from the root */
    /* frame 1: the child's own Zrotation does not move the child itself */
    NEAR(p + 9, 6, 101, 8);
}

static void test_fk_chain_accumulates(void)
{
    /* root Zrot 90 -> child (1,0,0) Zrot 90 -> grandchild (1,0,0), End Site (0,2,0) */
    const int32_t parents[] = {-1, 0, 1};
    const float offsets[] = {0, 0, 0, 1, 0, 0, 1, 0, 0};
    const int32_t counts[] = {1, 1, 0};
    const uint8_t types[] = {LS_BVH_ZROT, LS_BVH_ZROT};
    const int32_t esp[] = {2};
    const float eso[] = {0, 2, 0};
    ls_bvh_skeleton s = {3, 1, 2, NULL, parents, offsets, counts, types, esp, eso};
    const float v[] = {90, 90};
    float p[12];
    CHECK(ls_bvh_fk(&s, v, 1, 1, p, NULL) == LS_OK);
    NEAR(p + 3, 0, 1, 0);
    NEAR(p + 6, -1, 1, 0);
    NEAR(p + 9, -1, -1, 0); /* Rz(180) (0,2,0) = (0,-2,0) */
    /* Xrotation 90 maps (0,0,1) to (0,-1,0); Yrotation 90 maps (1,0,0) to (0,0,-1) */
    const uint8_t tx[] = {LS_BVH_XROT, LS_BVH_YROT};
    const float ox[] = {0, 0, 0, 0, 0, 1, 1, 0, 0};
    s.channel_types = tx;
    s.offsets = ox;
    CHECK(ls_bvh_fk(&s, v, 1, 0, p, NULL) == LS_OK);
    NEAR(p + 3, 0, -1, 0);
    /* grandchild: Rx(90) Ry(90) (1,0,0) = Rx (0,0,-1) = (0,1,0) */
    NEAR(p + 6, 0, 0, 0);
}

/* 3x3 helpers written independently of bvh_fk.c: explicit matrices. */
static void mat_axis(int axis, double deg, double R[9])
{
    double a = deg * 3.14159265358979323846 / 180.0, c = cos(a), s = sin(a);
    double X[9] = {1, 0, 0, 0, c, -s, 0, s, c}, Y[9] = {c, 0, s, 0, 1, 0, -s, 0, c},
           Z[9] = {c, -s, 0, s, c, 0, 0, 0, 1};
    memcpy(R, axis == 0 ? X : axis == 1 ? Y : Z, sizeof X);
}

static void mat_mul(const double A[9], const double B[9], double C[9])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

static void test_fk_matches_matrix_products(void)
{
    /* two roots; a chain of three joints with different orders; batch of frames */
    const int32_t parents[] = {-1, 0, 1, -1};
    const float offsets[] = {1, 2, 3, 0, 4, 0, 2, 0, 1, 7, 7, 7};
    const int32_t counts[] = {6, 3, 3, 1};
    const uint8_t types[] = {LS_BVH_ZPOS, LS_BVH_YROT, LS_BVH_XPOS, LS_BVH_XROT, LS_BVH_YPOS,
                             LS_BVH_ZROT, /* joint 1 */ LS_BVH_XROT, LS_BVH_YROT, LS_BVH_ZROT,
                             /* joint 2 */ LS_BVH_ZROT, LS_BVH_YROT, LS_BVH_XROT,
                             /* root 2 */ LS_BVH_XPOS};
    ls_bvh_skeleton s = {4, 0, 13, NULL, parents, offsets, counts, types, NULL, NULL};
    enum { F = 40 };
    float v[F * 13], p[F * 4 * 3];
    for (int i = 0; i < F * 13; i++) v[i] = (float)(fmod(i * 37.77, 360.0) - 180.0);
    CHECK(ls_bvh_fk(&s, v, F, 0, p, NULL) == LS_OK);
    double worst = 0;
    for (int f = 0; f < F; f++) {
        const float *x = v + 13 * f;
        double R0[9], R1[9], R2[9], T[9], A[9];
        /* root: t = (x[2], x[4], x[0]); R0 = Ry(x1) Rx(x3) Rz(x5) */
        double t0[3] = {x[2], x[4], x[0]};
        mat_axis(1, x[1], A);
        mat_axis(0, x[3], T);
        mat_mul(A, T, R1);
        mat_axis(2, x[5], T);
        mat_mul(R1, T, R0);
        /* joint 1 at R0 (0,4,0): R1 = R0 Rx Ry Rz */
        double p1[3], p2[3];
        for (int r = 0; r < 3; r++) p1[r] = t0[r] + R0[3 * r + 1] * 4;
        mat_axis(0, x[6], T);
        mat_mul(R0, T, A);
        mat_axis(1, x[7], T);
        mat_mul(A, T, R2);
        mat_axis(2, x[8], T);
        mat_mul(R2, T, R1);
        /* joint 2 at p1 + R1 (2,0,1) */
        for (int r = 0; r < 3; r++) p2[r] = p1[r] + R1[3 * r] * 2 + R1[3 * r + 2] * 1;
        const double want[4][3] = {{t0[0], t0[1], t0[2]},
                                   {p1[0], p1[1], p1[2]},
                                   {p2[0], p2[1], p2[2]},
                                   {x[12], 7, 7}};
        for (int j = 0; j < 4; j++)
            for (int k = 0; k < 3; k++) {
                double d = fabs(p[(f * 4 + j) * 3 + k] - want[j][k]);
                if (d > worst) worst = d;
            }
    }
    CHECK(worst < 1e-4);
}

static void test_fk_rejects_bad_skeleton(void)
{
    const int32_t parents[] = {-1, 5};
    const float offsets[6] = {0};
    const int32_t counts[] = {0, 0};
    ls_bvh_skeleton s = {2, 0, 0, NULL, parents, offsets, counts, NULL, NULL, NULL};
    float p[6];
    ls_error err;
    CHECK(ls_bvh_fk(&s, NULL, 1, 0, p, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "parents[1] = 5") != NULL);
    const int32_t ok_parents[] = {-1, 0};
    const int32_t bad_counts[] = {1, 0};
    s.parents = ok_parents;
    s.channel_count = bad_counts;
    CHECK(ls_bvh_fk(&s, NULL, 1, 0, p, &err) == LS_ERR_VALUE);
    const int32_t esp[] = {2};
    const float eso[3] = {0};
    s.channel_count = counts;
    s.n_end_sites = 1;
    s.end_site_parents = esp;
    s.end_site_offsets = eso;
    CHECK(ls_bvh_fk(&s, NULL, 1, 1, p, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "end_site_parents[0] = 2") != NULL);
}

void tests_fk(void)
{
    LS_TEST(test_fk_rotation_order_as_written);
    LS_TEST(test_fk_position_channels_replace_offset);
    LS_TEST(test_fk_chain_accumulates);
    LS_TEST(test_fk_matches_matrix_products);
    LS_TEST(test_fk_rejects_bad_skeleton);
}
