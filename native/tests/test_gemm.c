/* test_gemm.c - the training path's own matrix product (nn_gemm.h): every
 * shape class against a double-precision reference, accumulation, row
 * strides, and the VAE's loss gradient through it against OpenBLAS. */
#include "test.h"
#include "../src/nn_convae.h"
#include "../src/nn_gemm.h"
#include "../src/nn_layers.h"
#include "../src/nn_vae.h"

#include <stdlib.h>
#include <string.h>

static void fill(float *x, size_t n, ls_rng *r)
{
    for (size_t i = 0; i < n; i++) x[i] = ls_rng_uniform(r) * 2.0f - 1.0f;
}

/* max |C - A B (+ C0)| over all entries, for C [M, N] with strides */
static double gemm_error(int M, int N, int K, size_t lda, size_t ldb, size_t ldc, int acc,
                         uint64_t seed)
{
    ls_rng r;
    ls_rng_seed(&r, seed);
    float *A = malloc(sizeof(float) * ((size_t)M * lda + 1));
    float *B = malloc(sizeof(float) * ((size_t)(K > 0 ? K : 1) * ldb + 1));
    float *C = malloc(sizeof(float) * ((size_t)M * ldc + 1));
    float *C0 = malloc(sizeof(float) * ((size_t)M * ldc + 1));
    fill(A, (size_t)M * lda, &r);
    fill(B, (size_t)(K > 0 ? K : 1) * ldb, &r);
    fill(C, (size_t)M * ldc, &r);
    memcpy(C0, C, sizeof(float) * (size_t)M * ldc);
    ls_gemm(M, N, K, A, lda, B, ldb, C, ldc, acc);
    double worst = 0;
    for (int i = 0; i < M; i++) {
        for (int n = 0; n < N; n++) {
            double s = acc ? C0[(size_t)i * ldc + n] : 0.0;
            for (int k = 0; k < K; k++) s += (double)A[(size_t)i * lda + k] * B[(size_t)k * ldb + n];
            double e = fabs(s - C[(size_t)i * ldc + n]);
            if (!(e <= worst)) worst = e; /* NaN propagates */
        }
        /* columns beyond N untouched */
        for (size_t n = (size_t)N; n < ldc; n++)
            if (C[(size_t)i * ldc + n] != C0[(size_t)i * ldc + n]) worst = INFINITY;
    }
    free(A);
    free(B);
    free(C);
    free(C0);
    return worst;
}

static void test_gemm_matches_reference(void)
{
    /* register-tile remainders (M % 12, N % 32 and % 16), k blocks (K > 256),
     * the VAE's thin shapes, strides wider than the matrices */
    static const int shapes[][3] = {{1, 1, 1},    {12, 32, 5},  {13, 33, 7},   {11, 16, 300},
                                    {25, 47, 513}, {7, 1, 2},   {32, 512, 40}, {48, 96, 257},
                                    {3, 17, 0},   {36, 64, 1}, {24, 31, 700}};
    for (size_t s = 0; s < sizeof shapes / sizeof shapes[0]; s++) {
        int M = shapes[s][0], N = shapes[s][1], K = shapes[s][2];
        for (int acc = 0; acc < 2; acc++) {
            double e = gemm_error(M, N, K, (size_t)K + 3, (size_t)N + 5, (size_t)N + 2, acc, 7 + s);
            /* float32 sums of |terms| <= 1: error grows like sqrt(K) ulp */
            double tol = 1e-6 * (K + 4);
            if (!(e <= tol)) {
                char msg[128];
                snprintf(msg, sizeof msg, "M %d N %d K %d acc %d: max error %g > %g", M, N, K, acc,
                         e, tol);
                ls_test_fail(__FILE__, __LINE__, msg);
            }
        }
    }
}

static void test_gemm_repeats_exactly(void)
{
    ls_rng r;
    ls_rng_seed(&r, 3);
    int M = 30, N = 70, K = 600;
    float *A = malloc(sizeof(float) * M * K), *B = malloc(sizeof(float) * K * N);
    float *C1 = malloc(sizeof(float) * M * N), *C2 = malloc(sizeof(float) * M * N);
    fill(A, (size_t)M * K, &r);
    fill(B, (size_t)K * N, &r);
    ls_gemm(M, N, K, A, K, B, N, C1, N, 0);
    /* the same rows computed in two calls give the same bits */
    ls_gemm(17, N, K, A, K, B, N, C2, N, 0);
    ls_gemm(M - 17, N, K, A + 17 * K, K, B, N, C2 + 17 * N, N, 0);
    CHECK(memcmp(C1, C2, sizeof(float) * M * N) == 0);
    free(A);
    free(B);
    free(C1);
    free(C2);
}

static void test_transpose(void)
{
    float src[5 * 7], dst[7 * 9];
    for (int i = 0; i < 35; i++) src[i] = (float)i;
    for (int i = 0; i < 63; i++) dst[i] = -1.0f;
    ls_transpose(dst, 9, src, 5, 7, 7);
    int bad = 0;
    for (int c = 0; c < 7; c++)
        for (int r = 0; r < 9; r++) bad += dst[c * 9 + r] != (r < 5 ? src[r * 7 + c] : -1.0f);
    CHECK(bad == 0);
}

/* got within rel * max|want| of want everywhere (and want not all zero). */
static void check_close(const float *got, const float *want, size_t n, double rel)
{
    double worst = 0, scale = 0;
    for (size_t i = 0; i < n; i++) {
        double d = fabs((double)got[i] - want[i]);
        if (!(d <= worst)) worst = d; /* NaN propagates */
        if (fabs(want[i]) > scale) scale = fabs(want[i]);
    }
    CHECK(scale > 0);
    CHECK(worst <= rel * scale);
}

/* The VAE's loss gradient through ls_gemm equals the OpenBLAS path's within
 * float32 rounding, for a model with the VAE's real layer kinds at a size
 * where every tile remainder occurs (widths 70 -> 40 -> 13 -> latent 5). */
static void test_vae_gradient_paths_agree(void)
{
    if (!ls_gemm_available()) return; /* only the OpenBLAS path exists here */
    ls_vae_config c;
    ls_vae_config_default(&c);
    c.input_dim = 70;
    c.n_hidden = 2;
    c.hidden[0] = 40;
    c.hidden[1] = 13;
    c.latent = 5;
    ls_vae *m = NULL;
    ls_error err;
    CHECK(ls_vae_create(&m, &c, 2, &err) == LS_OK);
    if (!m) return;
    int B = 9, P = 3;
    ls_rng r;
    ls_rng_seed(&r, 4);
    float *x = malloc(sizeof(float) * B * c.input_dim), eps[(9 + 3) * 5];
    fill(x, (size_t)B * c.input_dim, &r);
    ls_rng_normal_fill(&r, eps, sizeof eps / sizeof eps[0]);
    float maps[2 * 70], gram[10 * 10];
    fill(maps, 140, &r);
    ls_gram_mean_compute(gram, maps, 2, 7, 10);
    ls_style_target st = {gram, 7, 10, 3.0f, P, 0};
    size_t np = ls_vae_num_params(m);
    float *g0 = malloc(sizeof(float) * np), *g1 = malloc(sizeof(float) * np);
    double l0 = ls_vae_loss_grad_path(m, x, B, eps, &st, g0, 0);
    double l1 = ls_vae_loss_grad_path(m, x, B, eps, &st, g1, 1);
    CHECK_NEAR(l1, l0, 1e-5 * fabs(l0));
    check_close(g1, g0, np, 1e-5);
    free(g0);
    free(g1);
    free(x);
    ls_vae_free(m);
}

/* The same for the ConvAE (encoder convolution, polyphase decoder), at a
 * size with several chunks of clips and every tile remainder. */
static void test_convae_gradient_paths_agree(void)
{
    if (!ls_gemm_available()) return;
    ls_convae_config c = {7, 13, 5, 10, 0.0f};
    ls_convae *m = NULL;
    ls_error err;
    CHECK(ls_convae_create(&m, &c, 4, &err) == LS_OK);
    if (!m) return;
    int B = 11; /* two chunks of clips (8 + 3) */
    ls_rng r;
    ls_rng_seed(&r, 6);
    float *x = malloc(sizeof(float) * B * 10 * 7);
    fill(x, (size_t)B * 70, &r);
    size_t np = ls_convae_num_params(m);
    float *g0 = malloc(sizeof(float) * np), *g1 = malloc(sizeof(float) * np);
    double l0 = ls_convae_loss_grad_path(m, x, B, g0, 0);
    double l1 = ls_convae_loss_grad_path(m, x, B, g1, 1);
    CHECK_NEAR(l1, l0, 1e-5 * fabs(l0));
    check_close(g1, g0, np, 1e-5);
    free(g0);
    free(g1);
    free(x);
    ls_convae_free(m);
}

void tests_gemm(void)
{
    LS_TEST(test_convae_gradient_paths_agree);
    LS_TEST(test_gemm_matches_reference);
    LS_TEST(test_gemm_repeats_exactly);
    LS_TEST(test_transpose);
    LS_TEST(test_vae_gradient_paths_agree);
}
