/* store_half.c - float32 <-> bfloat16 / float16 conversion of store tensors
 * (ls_store.h: ls_store_widen, ls_store_narrow).  Portable scalar code, plus
 * AVX-512 paths (vcvtph2ps / vcvtps2ph; bf16 by integer shifts and rounding)
 * that carry their own target attribute and run only after a CPU check, so
 * the file builds for the generic x86-64 target.  Both directions round to
 * nearest even and agree bit for bit with the scalar code (tested). */
#include "ls_store.h"

#include <string.h>

#if defined(__GNUC__) && defined(__x86_64__) && !defined(LS_NO_AVX512)
#define LS_HALF_X86 1
#include <immintrin.h>
#define TGT __attribute__((target("avx512f,avx512bw")))
static int avx512_ok(void)
{
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw");
}
#endif

static float bits_f32(uint32_t u)
{
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

static uint32_t f32_bits(float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    return u;
}

static float half_to_f32(uint16_t h)
{
    uint32_t sign = (uint32_t)(h & 0x8000u) << 16, exp = (h >> 10) & 0x1fu, man = h & 0x3ffu;
    if (exp == 0x1f) return bits_f32(sign | 0x7f800000u | (man << 13)); /* inf, NaN */
    if (exp == 0) { /* zero or subnormal: man * 2^-24, exact in float32 */
        float v = (float)man * (1.0f / 16777216.0f);
        return sign ? -v : v;
    }
    return bits_f32(sign | ((exp + 112u) << 23) | (man << 13));
}

static uint16_t f32_to_half(float f)
{
    uint32_t u = f32_bits(f), sign = (u >> 16) & 0x8000u, a = u & 0x7fffffffu;
    if (a > 0x7f800000u) return (uint16_t)(sign | 0x7e00u | ((a >> 13) & 0x3ffu)); /* NaN stays NaN */
    if (a >= 0x477ff000u) return (uint16_t)(sign | 0x7c00u); /* rounds to >= 65520: inf */
    if (a < 0x38800000u) { /* below 2^-14: subnormal half (or zero), round to nearest even */
        if (a < 0x33000000u) return (uint16_t)sign; /* below half the smallest subnormal */
        uint32_t e = a >> 23, m = (a & 0x7fffffu) | 0x800000u;
        int shift = (int)(126 - e); /* value = m * 2^(e-150); half subnormal unit 2^-24 */
        uint32_t q = m >> (shift), rem = m & ((1u << shift) - 1u), halfway = 1u << (shift - 1);
        if (rem > halfway || (rem == halfway && (q & 1u))) q++;
        return (uint16_t)(sign | q);
    }
    uint32_t r = a + 0xfffu + ((a >> 13) & 1u); /* round the 13 dropped bits to nearest even */
    return (uint16_t)(sign | ((r - 0x38000000u) >> 13));
}

static uint16_t f32_to_bf16(float f)
{
    uint32_t u = f32_bits(f);
    if ((u & 0x7fffffffu) > 0x7f800000u) return (uint16_t)((u >> 16) | 0x40u); /* quiet NaN */
    u += 0x7fffu + ((u >> 16) & 1u);
    return (uint16_t)(u >> 16);
}

#ifdef LS_HALF_X86
TGT static size_t widen_half_avx512(float *dst, const uint16_t *src, size_t n)
{
    size_t i = 0;
    for (; i + 16 <= n; i += 16)
        _mm512_storeu_ps(dst + i, _mm512_cvtph_ps(_mm256_loadu_si256((const __m256i *)(src + i))));
    return i;
}

TGT static size_t widen_bf16_avx512(float *dst, const uint16_t *src, size_t n)
{
    size_t i = 0;
    for (; i + 16 <= n; i += 16) {
        __m512i w = _mm512_cvtepu16_epi32(_mm256_loadu_si256((const __m256i *)(src + i)));
        _mm512_storeu_si512((void *)(dst + i), _mm512_slli_epi32(w, 16));
    }
    return i;
}

TGT static size_t narrow_half_avx512(uint16_t *dst, const float *src, size_t n)
{
    size_t i = 0;
    for (; i + 16 <= n; i += 16)
        _mm256_storeu_si256((__m256i *)(dst + i),
                            _mm512_cvtps_ph(_mm512_loadu_ps(src + i), _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC));
    return i;
}
#endif

int ls_store_widen(float *dst, const void *src, int dtype, size_t n, ls_error *err)
{
    if (n && (!dst || !src)) return ls_error_set(err, LS_ERR_VALUE, "ls_store_widen: NULL buffer");
    const uint16_t *s = (const uint16_t *)src;
    size_t i = 0;
    if (dtype == LS_DTYPE_FLOAT16) {
#ifdef LS_HALF_X86
        if (avx512_ok()) i = widen_half_avx512(dst, s, n);
#endif
        for (; i < n; i++) dst[i] = half_to_f32(s[i]);
    } else if (dtype == LS_DTYPE_BFLOAT16) {
#ifdef LS_HALF_X86
        if (avx512_ok()) i = widen_bf16_avx512(dst, s, n);
#endif
        for (; i < n; i++) dst[i] = bits_f32((uint32_t)s[i] << 16);
    } else {
        return ls_error_set(err, LS_ERR_VALUE, "ls_store_widen: dtype %s is not a 16-bit float",
                            ls_dtype_name(dtype));
    }
    return LS_OK;
}

int ls_store_narrow(void *dst, int dtype, const float *src, size_t n, ls_error *err)
{
    if (n && (!dst || !src)) return ls_error_set(err, LS_ERR_VALUE, "ls_store_narrow: NULL buffer");
    uint16_t *d = (uint16_t *)dst;
    size_t i = 0;
    if (dtype == LS_DTYPE_FLOAT16) {
#ifdef LS_HALF_X86
        if (avx512_ok()) i = narrow_half_avx512(d, src, n);
#endif
        for (; i < n; i++) d[i] = f32_to_half(src[i]);
    } else if (dtype == LS_DTYPE_BFLOAT16) {
        for (; i < n; i++) d[i] = f32_to_bf16(src[i]);
    } else {
        return ls_error_set(err, LS_ERR_VALUE, "ls_store_narrow: dtype %s is not a 16-bit float",
                            ls_dtype_name(dtype));
    }
    return LS_OK;
}
