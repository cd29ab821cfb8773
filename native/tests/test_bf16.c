/* test_bf16.c - bfloat16 products with float32 sums (nn_bf16.h): rounding,
 * the pair layouts, the product against a reference on the same rounded
 * operands, and the VAE's mixed-precision gradient against float32. */
#include "test.h"
#include "../src/nn_bf16.h"
#include "../src/nn_gemm.h"
#include "../src/nn_layers.h"
#include "../src/nn_vae.h"

#include <stdlib.h>
#include <string.h>

static void fill(float *x, size_t n, ls_rng *r)
{
    for (size_t i = 0; i < n; i++) x[i] = ls_rng_uniform(r) * 2.0f - 1.0f;
}

static void test_bf16_rounding(void)
{
    /* round to nearest, ties to even, on the 16 dropped bits */
    CHECK(ls_bf16_round(1.0f) == 0x3f80);
    CHECK(ls_bf16_to_f32(ls_bf16_round(1.0f + 1.0f / 256.0f)) == 1.0f);        /* tie -> even */
    CHECK(ls_bf16_to_f32(ls_bf16_round(1.0f + 3.0f / 256.0f)) == 1.0f + 1.0f / 64.0f); /* tie -> even (up) */
    CHECK(ls_bf16_to_f32(ls_bf16_round(1.0f + 1.5f / 256.0f)) == 1.0f + 1.0f / 128.0f);
    CHECK(ls_bf16_round(-2.0f) == 0xc000);
    float nan = NAN;
    uint16_t h = ls_bf16_round(nan);
    CHECK((h & 0x7f80) == 0x7f80 && (h & 0x7f) != 0);
    /* the vector conversion equals the scalar one */
    ls_rng r;
    ls_rng_seed(&r, 1);
    float x[100];
    uint16_t a[100];
    fill(x, 100, &r);
    ls_bf16_convert(a, x, 100);
    int bad = 0;
    for (int i = 0; i < 100; i++) bad += a[i] != ls_bf16_round(x[i]);
    CHECK(bad == 0);
}

static void test_bf16_layouts(void)
{
    float src[5 * 19];
    for (int i = 0; i < 5 * 19; i++) src[i] = (float)(i + 1);
    /* row pairs: word (k, c) = (src[2k, c], src[2k+1, c]); the missing 6th row is 0 */
    uint32_t w[3 * 21];
    memset(w, 0xff, sizeof w);
    ls_bf16_pack_row_pairs(w, 21, src, 5, 19, 19);
    int bad = 0;
    for (int k = 0; k < 3; k++) {
        for (int c = 0; c < 19; c++) {
            float lo = src[2 * k * 19 + c], hi = 2 * k + 1 < 5 ? src[(2 * k + 1) * 19 + c] : 0.0f;
            bad += w[k * 21 + c] != ((uint32_t)ls_bf16_round(lo) | (uint32_t)ls_bf16_round(hi) << 16);
        }
        bad += w[k * 21 + 19] != 0xffffffffu; /* untouched beyond cols */
    }
    CHECK(bad == 0);
    /* column pairs of the transpose: word (k, r) = (src[r, 2k], src[r, 2k+1]) */
    uint32_t t[9 * 7];
    ls_bf16_pack_col_pairs(t, 7, src, 5, 18, 19);
    bad = 0;
    for (int k = 0; k < 9; k++)
        for (int r = 0; r < 7; r++) {
            uint32_t want = r < 5 ? ((uint32_t)ls_bf16_round(src[r * 19 + 2 * k]) |
                                     (uint32_t)ls_bf16_round(src[r * 19 + 2 * k + 1]) << 16)
                                  : 0u;
            bad += t[k * 7 + r] != want;
        }
    CHECK(bad == 0);
    uint16_t d[19 * 6];
    ls_bf16_transpose(d, 6, src, 5, 19, 19, 6);
    bad = 0;
    for (int c = 0; c < 19; c++)
        for (int r = 0; r < 6; r++) bad += d[c * 6 + r] != (r < 5 ? ls_bf16_round(src[r * 19 + c]) : 0);
    CHECK(bad == 0);
}

static void test_bf16_gemm_matches_reference(void)
{
    static const int shapes[][3] = {{1, 1, 2},    {12, 32, 8},  {13, 45, 64}, {25, 7, 30},
                                    {40, 512, 32}, {3, 100, 602}, {12, 16, 2}, {5, 33, 0}};
    for (size_t s = 0; s < sizeof shapes / sizeof shapes[0]; s++) {
        int M = shapes[s][0], N = shapes[s][1], K = shapes[s][2], Kp = K / 2;
        ls_rng r;
        ls_rng_seed(&r, 20 + s);
        size_t lda = (size_t)K + 2, ldb = (size_t)N + 3, ldc = (size_t)N + 1;
        float *A = malloc(sizeof(float) * (M * lda + 1)), *B = malloc(sizeof(float) * (K * ldb + 1));
        float *C = malloc(sizeof(float) * M * ldc), *C0 = malloc(sizeof(float) * M * ldc);
        uint16_t *Ah = malloc(sizeof(uint16_t) * (M * lda + 1));
        uint32_t *Bp = malloc(sizeof(uint32_t) * ((size_t)(Kp + 1) * ldb));
        fill(A, M * lda, &r);
        fill(B, K * ldb, &r);
        fill(C, M * ldc, &r);
        memcpy(C0, C, sizeof(float) * M * ldc);
        ls_bf16_convert(Ah, A, M * lda);
        ls_bf16_pack_row_pairs(Bp, ldb, B, K, N, ldb);
        for (int acc = 0; acc < 2; acc++) {
            memcpy(C, C0, sizeof(float) * M * ldc);
            ls_gemm_bf16(M, N, Kp, Ah, lda, Bp, ldb, C, ldc, acc);
            double worst = 0;
            int untouched = 1;
            for (int i = 0; i < M; i++) {
                for (int n = 0; n < N; n++) {
                    double want = acc ? C0[i * ldc + n] : 0.0;
                    for (int k = 0; k < 2 * Kp; k++)
                        want += (double)ls_bf16_to_f32(ls_bf16_round(A[i * lda + k])) *
                                ls_bf16_to_f32(ls_bf16_round(B[k * ldb + n]));
                    double e = fabs(want - C[i * ldc + n]);
                    if (!(e <= worst)) worst = e;
                }
                untouched &= C[i * ldc + N] == C0[i * ldc + N];
            }
            CHECK(untouched);
            if (!(worst <= 1e-6 * (K + 4))) {
                char msg[128];
                snprintf(msg, sizeof msg, "M %d N %d K %d acc %d: max error %g", M, N, K, acc, worst);
                ls_test_fail(__FILE__, __LINE__, msg);
            }
        }
        free(A);
        free(B);
        free(C);
        free(C0);
        free(Ah);
        free(Bp);
    }
}

/* A VAE with one wide layer each side (2048 x 512 = 1 M weights): the loss
 * and gradient of the mixed-precision path stay within bf16 rounding of the
 * float32 path's. */
static void test_vae_bf16_gradient_close_to_fp32(void)
{
    if (!ls_bf16_available() || !ls_gemm_available()) return; /* no bf16 path on this CPU */
    ls_vae_config c;
    ls_vae_config_default(&c);
    c.input_dim = 2048;
    c.n_hidden = 2;
    c.hidden[0] = 512;
    c.hidden[1] = 16;
    c.latent = 4;
    ls_vae *m = NULL;
    ls_error err;
    CHECK(ls_vae_create(&m, &c, 3, &err) == LS_OK);
    if (!m) return;
    int B = 5;
    ls_rng r;
    ls_rng_seed(&r, 9);
    float *x = malloc(sizeof(float) * B * c.input_dim), eps[5 * 4];
    fill(x, (size_t)B * c.input_dim, &r);
    ls_rng_normal_fill(&r, eps, 20);
    size_t np = ls_vae_num_params(m);
    float *g0 = malloc(sizeof(float) * np), *g2 = malloc(sizeof(float) * np);
    double l0 = ls_vae_loss_grad_path(m, x, B, eps, NULL, g0, 1);
    double l2 = ls_vae_loss_grad_path(m, x, B, eps, NULL, g2, 2);
    CHECK_NEAR(l2, l0, 1e-2 * fabs(l0));
    double dd = 0, nn = 0;
    for (size_t i = 0; i < np; i++) {
        dd += ((double)g2[i] - g0[i]) * ((double)g2[i] - g0[i]);
        nn += (double)g0[i] * g0[i];
    }
    CHECK(nn > 0);
    CHECK(sqrt(dd / nn) < 1e-2); /* bf16 keeps 8 bits: ~0.4 % per operand */
    CHECK(sqrt(dd / nn) > 0);    /* and the path really ran in bf16 */
    free(g0);
    free(g2);
    free(x);
    ls_vae_free(m);
}

void tests_bf16(void)
{
    LS_TEST(test_bf16_rounding);
    LS_TEST(test_bf16_layouts);
    LS_TEST(test_bf16_gemm_matches_reference);
    LS_TEST(test_vae_bf16_gradient_close_to_fp32);
}
