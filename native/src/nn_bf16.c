/* nn_bf16.c - bfloat16 matrix products with float32 accumulation (see
 * nn_bf16.h).  The product kernel runs on AVX512-BF16 (vdpbf16ps: 32
 * bf16 products a cycle into 16 float32 sums); conversions have portable
 * scalar paths too.  Compiled for the generic target: the AVX-512 functions
 * carry their own target attribute and are only called after
 * ls_bf16_available(). */
#include "nn_bf16.h"
#include "nn_gemm.h"

#include <string.h>

#if defined(__GNUC__) && defined(__x86_64__) && !defined(LS_NO_AVX512)
#define LS_BF16_X86 1
#include <immintrin.h>
#define TGT __attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16")))
#endif

int ls_bf16_available(void)
{
#ifdef LS_BF16_X86
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
           __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512bf16");
#else
    return 0;
#endif
}

uint16_t ls_bf16_round(float x)
{
    uint32_t u;
    memcpy(&u, &x, sizeof u);
    if ((u & 0x7fffffffu) > 0x7f800000u) return (uint16_t)((u >> 16) | 0x40u); /* quiet NaN */
    u += 0x7fffu + ((u >> 16) & 1u);
    return (uint16_t)(u >> 16);
}

float ls_bf16_to_f32(uint16_t h)
{
    uint32_t u = (uint32_t)h << 16;
    float x;
    memcpy(&x, &u, sizeof x);
    return x;
}

/* ---- conversions ------------------------------------------------------------ */

#ifdef LS_BF16_X86
TGT static size_t convert_avx512(uint16_t *dst, const float *src, size_t n)
{
    size_t i = 0;
    for (; i + 16 <= n; i += 16) {
        __m256bh h = _mm512_cvtneps_pbh(_mm512_loadu_ps(src + i));
        _mm256_storeu_si256((__m256i *)(dst + i), (__m256i)h);
    }
    return i;
}

/* 16 words (a[i], b[i]) from 16 floats of each of two rows */
TGT static inline __m512i pair16(const float *a, const float *b)
{
    const __m512i idx = _mm512_set_epi16(47, 15, 46, 14, 45, 13, 44, 12, 43, 11, 42, 10, 41, 9,
                                         40, 8, 39, 7, 38, 6, 37, 5, 36, 4, 35, 3, 34, 2, 33, 1,
                                         32, 0);
    __m256bh ha = _mm512_cvtneps_pbh(_mm512_loadu_ps(a));
    __m256bh hb = b ? _mm512_cvtneps_pbh(_mm512_loadu_ps(b)) : (__m256bh)_mm256_setzero_si256();
    return _mm512_permutex2var_epi16(_mm512_castsi256_si512((__m256i)ha), idx,
                                     _mm512_castsi256_si512((__m256i)hb));
}

TGT static int pack_rows_avx512(uint32_t *w, const float *r0, const float *r1, int cols)
{
    int c = 0;
    for (; c + 16 <= cols; c += 16) _mm512_storeu_si512((void *)(w + c), pair16(r0 + c, r1 ? r1 + c : NULL));
    return c;
}
#endif

void ls_bf16_convert(uint16_t *dst, const float *src, size_t n)
{
    size_t i = 0;
#ifdef LS_BF16_X86
    if (ls_bf16_available()) i = convert_avx512(dst, src, n);
#endif
    for (; i < n; i++) dst[i] = ls_bf16_round(src[i]);
}

void ls_bf16_pack_row_pairs(uint32_t *dst, size_t ldw, const float *src, int rows, int cols,
                            size_t lds)
{
    int kp = (rows + 1) / 2;
#ifdef LS_BF16_X86
    int simd = ls_bf16_available();
#endif
    for (int k = 0; k < kp; k++) {
        const float *r0 = src + (size_t)(2 * k) * lds;
        const float *r1 = 2 * k + 1 < rows ? r0 + lds : NULL;
        uint32_t *w = dst + (size_t)k * ldw;
        int c = 0;
#ifdef LS_BF16_X86
        if (simd) c = pack_rows_avx512(w, r0, r1, cols);
#endif
        for (; c < cols; c++)
            w[c] = (uint32_t)ls_bf16_round(r0[c]) | ((uint32_t)(r1 ? ls_bf16_round(r1[c]) : 0) << 16);
    }
}

void ls_bf16_pack_col_pairs(uint32_t *dst, size_t ldw, const float *src, int rows, int cols,
                            size_t lds)
{
    int kp = cols / 2;
    enum { KB = 64 };
    uint16_t tmp[2 * KB];
    for (int k0 = 0; k0 < kp; k0 += KB) {
        int kn = kp - k0 < KB ? kp - k0 : KB;
        for (int r = 0; r < rows; r++) {
            ls_bf16_convert(tmp, src + (size_t)r * lds + 2 * (size_t)k0, 2 * (size_t)kn);
            for (int k = 0; k < kn; k++)
                dst[(size_t)(k0 + k) * ldw + r] = (uint32_t)tmp[2 * k] | ((uint32_t)tmp[2 * k + 1] << 16);
        }
        for (int k = 0; k < kn; k++)
            for (size_t r = (size_t)rows; r < ldw; r++) dst[(size_t)(k0 + k) * ldw + r] = 0;
    }
}

void ls_bf16_transpose(uint16_t *dst, size_t ldd, const float *src, int rows, int cols,
                       size_t lds, int pad)
{
    enum { CB = 64 };
    uint16_t tmp[CB];
    for (int c0 = 0; c0 < cols; c0 += CB) {
        int cn = cols - c0 < CB ? cols - c0 : CB;
        for (int r = 0; r < rows; r++) {
            ls_bf16_convert(tmp, src + (size_t)r * lds + c0, (size_t)cn);
            for (int c = 0; c < cn; c++) dst[(size_t)(c0 + c) * ldd + r] = tmp[c];
        }
        for (int c = 0; c < cn; c++)
            for (int r = rows; r < pad; r++) dst[(size_t)(c0 + c) * ldd + r] = 0;
    }
}

/* ---- the product ------------------------------------------------------------------ */

#ifdef LS_BF16_X86
#define MR 12 /* rows per register tile: 12 x 32 accumulators = 24 zmm */
#define KC 192 /* pairs per k block: a 32-column B panel of 24 KB stays in L1 */

/* C tile [mr, 32 or 16] (+)= A [mr, 2 kp] B [kp, 32 or 16]; mr and two are
 * compile-time constants after inlining, so the accumulators live in
 * registers. */
TGT static inline __attribute__((always_inline)) void tile(const int mr, const int two, int kp,
                                                           const uint32_t *A, size_t ldaw,
                                                           const uint32_t *B, size_t ldb,
                                                           float *C, size_t ldc, int acc,
                                                           __mmask16 m0, __mmask16 m1)
{
    __m512 c0[MR], c1[MR];
#pragma GCC unroll 12
    for (int i = 0; i < mr; i++) {
        c0[i] = acc ? _mm512_maskz_loadu_ps(m0, C + i * ldc) : _mm512_setzero_ps();
        if (two) c1[i] = acc ? _mm512_maskz_loadu_ps(m1, C + i * ldc + 16) : _mm512_setzero_ps();
    }
    for (int k = 0; k < kp; k++) {
        const uint32_t *b = B + (size_t)k * ldb;
        __builtin_prefetch(b + 16 * ldb); /* as in nn_gemm.c: wide B rows */
        if (two) __builtin_prefetch(b + 16 * ldb + 16);
        __m512bh b0 = (__m512bh)_mm512_maskz_loadu_epi32(m0, (const void *)b);
        __m512bh b1 = two ? (__m512bh)_mm512_maskz_loadu_epi32(m1, (const void *)(b + 16)) : b0;
#pragma GCC unroll 12
        for (int i = 0; i < mr; i++) {
            __m512bh a = (__m512bh)_mm512_set1_epi32((int)A[i * ldaw + k]);
            c0[i] = _mm512_dpbf16_ps(c0[i], a, b0);
            if (two) c1[i] = _mm512_dpbf16_ps(c1[i], a, b1);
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
        if (two) tile(n, 1, kp, A, ldaw, B, ldb, C, ldc, acc, m0, m1);                          \
        else tile(n, 0, kp, A, ldaw, B, ldb, C, ldc, acc, m0, m1);                              \
        break;

TGT static void bf16_tile_any(int mr, int two, int kp, const void *Av, size_t ldaw,
                              const void *Bv, size_t ldb, float *C, size_t ldc, int acc,
                              unsigned mask0, unsigned mask1)
{
    const uint32_t *A = Av, *B = Bv;
    __mmask16 m0 = (__mmask16)mask0, m1 = (__mmask16)mask1;
    switch (mr) {
        TILE_CASE(1) TILE_CASE(2) TILE_CASE(3) TILE_CASE(4) TILE_CASE(5) TILE_CASE(6)
        TILE_CASE(7) TILE_CASE(8) TILE_CASE(9) TILE_CASE(10) TILE_CASE(11)
    default:
        if (two) tile(MR, 1, kp, A, ldaw, B, ldb, C, ldc, acc, m0, m1);
        else tile(MR, 0, kp, A, ldaw, B, ldb, C, ldc, acc, m0, m1);
    }
}

#endif

void ls_gemm_bf16(int M, int N, int Kp, const uint16_t *A, size_t lda, const uint32_t *B,
                  size_t ldb, float *C, size_t ldc, int accumulate)
{
    if (M <= 0 || N <= 0) return;
#ifdef LS_BF16_X86
    if (Kp > 0 && ls_bf16_available()) {
        /* A's rows as 32-bit words: each holds the pair of columns (2k, 2k + 1) */
        ls_gemm_tiles(M, N, Kp, A, lda / 2, B, ldb, C, ldc, accumulate, KC, MR, bf16_tile_any);
        return;
    }
#endif
    {
    /* portable reference (callers check ls_bf16_available() first; this
     * keeps a misuse correct instead of an illegal instruction) */
    for (int i = 0; i < M; i++)
        for (int n = 0; n < N; n++) {
            float s = accumulate ? C[(size_t)i * ldc + n] : 0.0f;
            for (int k = 0; k < Kp; k++) {
                uint32_t a = (uint32_t)A[(size_t)i * lda + 2 * k] |
                             ((uint32_t)A[(size_t)i * lda + 2 * k + 1] << 16);
                uint32_t b = B[(size_t)k * ldb + n];
                s += ls_bf16_to_f32((uint16_t)a) * ls_bf16_to_f32((uint16_t)b);
                s += ls_bf16_to_f32((uint16_t)(a >> 16)) * ls_bf16_to_f32((uint16_t)(b >> 16));
            }
            C[(size_t)i * ldc + n] = s;
        }
    }
}
