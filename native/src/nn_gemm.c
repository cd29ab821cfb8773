/* nn_gemm.c - a float32 matrix product for the thin shapes of training (see
 * nn_gemm.h).  The AVX-512 code carries its own target attribute, so the
 * file builds for the generic x86-64 target and the kernel only runs after
 * ls_gemm_available(); elsewhere a plain loop keeps every build linking. */
#include "nn_gemm.h"

#if defined(__GNUC__) && defined(__x86_64__) && !defined(LS_NO_AVX512)
#define LS_GEMM_X86 1
#include <immintrin.h>
#define TGT __attribute__((target("avx512f")))
#endif

int ls_gemm_available(void)
{
#ifdef LS_GEMM_X86
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx512f");
#else
    return 0;
#endif
}

#define MR 12  /* rows per register tile: 12 x 32 accumulators = 24 zmm */
#define KC 256 /* k per block: a 32-column B panel of 32 KB */

#ifdef LS_GEMM_X86
/* C tile [mr, up to 32 columns] (+)= A [mr, kc] B [kc, cols]; m0 and m1 mask
 * the two 16-column halves.  mr and two are constants after inlining, so the
 * accumulators stay in registers. */
TGT static inline __attribute__((always_inline)) void tile(const int mr, const int two, int kc,
                                                           const float *A, size_t lda,
                                                           const float *B, size_t ldb, float *C,
                                                           size_t ldc, int acc, __mmask16 m0,
                                                           __mmask16 m1)
{
    __m512 c0[MR], c1[MR];
#pragma GCC unroll 12
    for (int i = 0; i < mr; i++) {
        c0[i] = acc ? _mm512_maskz_loadu_ps(m0, C + i * ldc) : _mm512_setzero_ps();
        if (two) c1[i] = acc ? _mm512_maskz_loadu_ps(m1, C + i * ldc + 16) : _mm512_setzero_ps();
    }
    for (int k = 0; k < kc; k++) {
        const float *b = B + (size_t)k * ldb;
        /* B rows 16 ahead: with a wide B (the weights) each row of the panel is
         * a separate 128-byte piece, which the hardware prefetcher misses
         * (measured 4.1 -> 1.9 ms for 32 x 7680 by 7680 x 512, cold caches) */
        __builtin_prefetch(b + 16 * ldb);
        if (two) __builtin_prefetch(b + 16 * ldb + 16);
        __m512 b0 = _mm512_maskz_loadu_ps(m0, b);
        __m512 b1 = two ? _mm512_maskz_loadu_ps(m1, b + 16) : b0;
#pragma GCC unroll 12
        for (int i = 0; i < mr; i++) {
            __m512 a = _mm512_set1_ps(A[i * lda + k]);
            c0[i] = _mm512_fmadd_ps(a, b0, c0[i]);
            if (two) c1[i] = _mm512_fmadd_ps(a, b1, c1[i]);
        }
    }
#pragma GCC unroll 12
    for (int i = 0; i < mr; i++) {
        _mm512_mask_storeu_ps(C + i * ldc, m0, c0[i]);
        if (two) _mm512_mask_storeu_ps(C + i * ldc + 16, m1, c1[i]);
    }
}

#define TILE_CASE(n)                                                                            \
    case n:                                                                                     \
        if (two) tile(n, 1, kc, A, lda, B, ldb, C, ldc, acc, m0, m1);                           \
        else tile(n, 0, kc, A, lda, B, ldb, C, ldc, acc, m0, m1);                               \
        break;

TGT static void f32_tile_any(int mr, int two, int kc, const void *Av, size_t lda, const void *Bv,
                             size_t ldb, float *C, size_t ldc, int acc, unsigned mask0,
                             unsigned mask1)
{
    const float *A = Av, *B = Bv;
    __mmask16 m0 = (__mmask16)mask0, m1 = (__mmask16)mask1;
    switch (mr) {
        TILE_CASE(1) TILE_CASE(2) TILE_CASE(3) TILE_CASE(4) TILE_CASE(5) TILE_CASE(6)
        TILE_CASE(7) TILE_CASE(8) TILE_CASE(9) TILE_CASE(10) TILE_CASE(11)
    default:
        if (two) tile(MR, 1, kc, A, lda, B, ldb, C, ldc, acc, m0, m1);
        else tile(MR, 0, kc, A, lda, B, ldb, C, ldc, acc, m0, m1);
    }
}

#endif

void ls_gemm(int M, int N, int K, const float *A, size_t lda, const float *B, size_t ldb,
             float *C, size_t ldc, int accumulate)
{
    if (M <= 0 || N <= 0) return;
#ifdef LS_GEMM_X86
    if (K > 0 && ls_gemm_available()) {
        ls_gemm_tiles(M, N, K, A, lda, B, ldb, C, ldc, accumulate, KC, MR, f32_tile_any);
        return;
    }
#endif
    /* plain loop for CPUs without AVX-512 (callers use OpenBLAS there; this
     * keeps a misuse correct instead of an illegal instruction) */
    for (int i = 0; i < M; i++)
        for (int n = 0; n < N; n++) {
            float s = accumulate ? C[(size_t)i * ldc + n] : 0.0f;
            for (int k = 0; k < K; k++) s += A[(size_t)i * lda + k] * B[(size_t)k * ldb + n];
            C[(size_t)i * ldc + n] = s;
        }
}

void ls_gemm_tiles(int M, int N, int K, const void *A, size_t lda, const void *B, size_t ldb,
                   float *C, size_t ldc, int accumulate, int kc_max, int mr_max, ls_tile_fn tile)
{
    const char *a = A, *b = B;
    for (int k0 = 0; k0 < K; k0 += kc_max) {
        int kc = K - k0 < kc_max ? K - k0 : kc_max;
        int acc = accumulate || k0 > 0;
        for (int n0 = 0; n0 < N; n0 += 32) {
            int nc = N - n0 < 32 ? N - n0 : 32, two = nc > 16;
            unsigned m0 = nc >= 16 ? 0xffffu : (1u << nc) - 1u;
            unsigned m1 = nc >= 32 ? 0xffffu : two ? (1u << (nc - 16)) - 1u : 0u;
            for (int i = 0; i < M; i += mr_max) {
                int mr = M - i < mr_max ? M - i : mr_max;
                tile(mr, two, kc, a + 4 * ((size_t)i * lda + k0), lda, b + 4 * ((size_t)k0 * ldb + n0),
                     ldb, C + (size_t)i * ldc + n0, ldc, acc, m0, m1);
            }
        }
    }
}

void ls_transpose(float *dst, size_t ldd, const float *src, int rows, int cols, size_t lds)
{
    enum { TB = 32 };
    for (int r0 = 0; r0 < rows; r0 += TB)
        for (int c0 = 0; c0 < cols; c0 += TB) {
            int r1 = rows - r0 < TB ? rows : r0 + TB, c1 = cols - c0 < TB ? cols : c0 + TB;
            for (int c = c0; c < c1; c++)
                for (int r = r0; r < r1; r++) dst[(size_t)c * ldd + r] = src[(size_t)r * lds + c];
        }
}
