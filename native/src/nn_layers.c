/* nn_layers.c - layers, losses, Adam and the random generator of the neural
 * core (see nn_layers.h for the conventions). */
#include "nn_layers.h"
#include "nn_gemm.h"

#include <cblas.h>
#include <math.h>
#include <string.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#define LS_HAVE_SSE2 1
#endif

/* ---- random numbers ------------------------------------------------------- */

static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

void ls_rng_seed(ls_rng *r, uint64_t seed)
{
    uint64_t x = seed;
    for (int i = 0; i < 4; i++) r->s[i] = splitmix64(&x);
    r->has_spare = 0;
    r->spare = 0.0f;
}

static inline uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

uint64_t ls_rng_u64(ls_rng *r)
{
    uint64_t *s = r->s;
    uint64_t result = rotl(s[1] * 5, 7) * 9;
    uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

float ls_rng_uniform(ls_rng *r) { return (float)(ls_rng_u64(r) >> 40) * (1.0f / 16777216.0f); }

float ls_rng_normal(ls_rng *r)
{
    if (r->has_spare) {
        r->has_spare = 0;
        return r->spare;
    }
    /* u1 in (0, 1] so the log is finite. */
    double u1 = ((double)(ls_rng_u64(r) >> 11) + 1.0) * (1.0 / 9007199254740992.0);
    double u2 = (double)(ls_rng_u64(r) >> 11) * (1.0 / 9007199254740992.0);
    double rad = sqrt(-2.0 * log(u1));
    double th = 6.283185307179586 * u2;
    r->spare = (float)(rad * sin(th));
    r->has_spare = 1;
    return (float)(rad * cos(th));
}

void ls_rng_normal_fill(ls_rng *r, float *x, size_t n)
{
    for (size_t i = 0; i < n; i++) x[i] = ls_rng_normal(r);
}

uint32_t ls_rng_below(ls_rng *r, uint32_t n)
{
    if (n <= 1) return 0;
    uint64_t lim = (UINT64_MAX / n) * n;
    uint64_t x;
    do {
        x = ls_rng_u64(r);
    } while (x >= lim);
    return (uint32_t)(x % n);
}

void ls_rng_shuffle(ls_rng *r, int *idx, int n)
{
    for (int i = n - 1; i > 0; i--) {
        int j = (int)ls_rng_below(r, (uint32_t)i + 1);
        int t = idx[i];
        idx[i] = idx[j];
        idx[j] = t;
    }
}

/* ---- dense ------------------------------------------------------------------ */

void ls_dense_forward(float *y, const float *x, const float *w, const float *b, int B, int in,
                      int out)
{
    float beta = 0.0f;
    if (b) {
        for (int i = 0; i < B; i++) memcpy(y + (size_t)i * out, b, sizeof(float) * out);
        beta = 1.0f;
    }
    cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, B, out, in, 1.0f, x, in, w, in, beta,
                y, out);
}

void ls_dense_backward(float *dx, float *dw, float *db, const float *dy, const float *x,
                       const float *w, int B, int in, int out)
{
    if (dw)
        cblas_sgemm(CblasRowMajor, CblasTrans, CblasNoTrans, out, in, B, 1.0f, dy, out, x, in,
                    1.0f, dw, in);
    if (db)
        for (int i = 0; i < B; i++) {
            const float *r = dy + (size_t)i * out;
            for (int j = 0; j < out; j++) db[j] += r[j];
        }
    if (dx)
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, B, in, out, 1.0f, dy, out, w, in,
                    1.0f, dx, in);
}

/* ---- activations ---------------------------------------------------------------- */

void ls_tanh_forward(float *y, const float *x, size_t n)
{
    for (size_t i = 0; i < n; i++) y[i] = tanhf(x[i]);
}

void ls_tanh_backward(float *dx, const float *dy, const float *y, size_t n)
{
    for (size_t i = 0; i < n; i++) dx[i] += dy[i] * (1.0f - y[i] * y[i]);
}

void ls_relu_forward(float *y, const float *x, size_t n)
{
    for (size_t i = 0; i < n; i++) y[i] = x[i] > 0.0f ? x[i] : 0.0f;
}

void ls_relu_backward(float *dx, const float *dy, const float *y, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (y[i] > 0.0f) dx[i] += dy[i];
}

/* ---- conv1d ---------------------------------------------------------------------- */

void ls_im2col_time(float *cols, const float *x, int B, int T, int C, int K)
{
    int P = (K - 1) / 2;
    size_t row = (size_t)K * C;
    for (int b = 0; b < B; b++)
        for (int t = 0; t < T; t++) {
            float *dst = cols + ((size_t)b * T + t) * row;
            int k0 = P - t > 0 ? P - t : 0;
            int k1 = T + P - t < K ? T + P - t : K;
            if (k0 > 0) memset(dst, 0, sizeof(float) * (size_t)k0 * C);
            memcpy(dst + (size_t)k0 * C, x + ((size_t)b * T + t + k0 - P) * C,
                   sizeof(float) * (size_t)(k1 - k0) * C);
            if (k1 < K) memset(dst + (size_t)k1 * C, 0, sizeof(float) * (size_t)(K - k1) * C);
        }
}

void ls_conv1d_forward(float *y, float *cols, const float *x, const float *w, const float *b,
                       int B, int T, int Cin, int Cout, int K)
{
    ls_im2col_time(cols, x, B, T, Cin, K);
    ls_dense_forward(y, cols, w, b, B * T, K * Cin, Cout);
}

void ls_conv1d_backward(float *dx, float *dw, float *db, float *dcols, const float *dy,
                        const float *cols, const float *w, int B, int T, int Cin, int Cout,
                        int K)
{
    int KC = K * Cin, P = (K - 1) / 2;
    ls_dense_backward(NULL, dw, db, dy, cols, w, B * T, KC, Cout);
    if (!dx) return;
    cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, B * T, KC, Cout, 1.0f, dy, Cout, w, KC,
                0.0f, dcols, KC);
    for (int b = 0; b < B; b++)
        for (int t = 0; t < T; t++) {
            const float *src = dcols + ((size_t)b * T + t) * KC;
            int k0 = P - t > 0 ? P - t : 0;
            int k1 = T + P - t < K ? T + P - t : K;
            float *dst = dx + ((size_t)b * T + t + k0 - P) * Cin;
            const float *s = src + (size_t)k0 * Cin;
            size_t len = (size_t)(k1 - k0) * Cin;
            for (size_t i = 0; i < len; i++) dst[i] += s[i];
        }
}

/* ---- pooling ----------------------------------------------------------------------- */

void ls_maxpool2_forward(float *y, uint8_t *arg, const float *x, int B, int T, int C)
{
    int S = T / 2;
    for (int b = 0; b < B; b++)
        for (int s = 0; s < S; s++) {
            const float *x0 = x + ((size_t)b * T + 2 * s) * C, *x1 = x0 + C;
            float *yo = y + ((size_t)b * S + s) * C;
            uint8_t *ao = arg + ((size_t)b * S + s) * C;
            for (int c = 0; c < C; c++) {
                int one = x1[c] > x0[c];
                ao[c] = (uint8_t)one;
                yo[c] = one ? x1[c] : x0[c];
            }
        }
}

void ls_maxpool2_backward(float *dx, const float *dy, const uint8_t *arg, int B, int T, int C)
{
    int S = T / 2;
    for (int b = 0; b < B; b++)
        for (int s = 0; s < S; s++) {
            float *d0 = dx + ((size_t)b * T + 2 * s) * C;
            const float *g = dy + ((size_t)b * S + s) * C;
            const uint8_t *a = arg + ((size_t)b * S + s) * C;
            for (int c = 0; c < C; c++) d0[(size_t)a[c] * C + c] += g[c];
        }
}

void ls_unpool_repeat_forward(float *y, const float *x, int B, int S, int C, float scale)
{
    for (size_t r = 0; r < (size_t)B * S; r++) {
        const float *xi = x + r * C;
        float *y0 = y + 2 * r * C, *y1 = y0 + C;
        for (int c = 0; c < C; c++) y0[c] = y1[c] = scale * xi[c];
    }
}

void ls_unpool_repeat_backward(float *dx, const float *dy, int B, int S, int C, float scale)
{
    for (size_t r = 0; r < (size_t)B * S; r++) {
        const float *g0 = dy + 2 * r * C, *g1 = g0 + C;
        float *d = dx + r * C;
        for (int c = 0; c < C; c++) d[c] += scale * (g0[c] + g1[c]);
    }
}

void ls_unpool_slot_forward(float *y, const float *x, const uint8_t *slot, int B, int S, int C)
{
    for (size_t r = 0; r < (size_t)B * S; r++) {
        const float *xi = x + r * C;
        const uint8_t *sl = slot + r * C;
        float *y0 = y + 2 * r * C, *y1 = y0 + C;
        for (int c = 0; c < C; c++) {
            y0[c] = sl[c] ? 0.0f : xi[c];
            y1[c] = sl[c] ? xi[c] : 0.0f;
        }
    }
}

void ls_unpool_slot_backward(float *dx, const float *dy, const uint8_t *slot, int B, int S, int C)
{
    for (size_t r = 0; r < (size_t)B * S; r++) {
        const float *g0 = dy + 2 * r * C;
        const uint8_t *sl = slot + r * C;
        float *d = dx + r * C;
        for (int c = 0; c < C; c++) d[c] += g0[(size_t)sl[c] * C + c];
    }
}

/* ---- dropout ---------------------------------------------------------------------------- */

void ls_dropout_forward(float *y, float *mask, const float *x, size_t n, float p, ls_rng *r)
{
    float keep = p > 0.0f ? 1.0f / (1.0f - p) : 1.0f;
    for (size_t i = 0; i < n; i++) {
        mask[i] = (p > 0.0f && ls_rng_uniform(r) < p) ? 0.0f : keep;
        y[i] = x[i] * mask[i];
    }
}

void ls_dropout_backward(float *dx, const float *dy, const float *mask, size_t n)
{
    for (size_t i = 0; i < n; i++) dx[i] += dy[i] * mask[i];
}

/* ---- losses ------------------------------------------------------------------------------- */

double ls_mse_loss(float *dy, const float *y, const float *t, int B, size_t dim, float scale)
{
    double sum = 0.0;
    size_t n = (size_t)B * dim;
    float g = scale / (float)B;
    for (size_t i = 0; i < n; i++) {
        float d = y[i] - t[i];
        sum += (double)d * d;
        if (dy) dy[i] += g * d;
    }
    return 0.5 * sum / B;
}

double ls_kl_loss(float *dmu, float *dlogvar, const float *mu, const float *logvar, int B, int L,
                  float scale)
{
    double sum = 0.0;
    size_t n = (size_t)B * L;
    float g = scale / (float)B;
    for (size_t i = 0; i < n; i++) {
        float e = expf(logvar[i]);
        sum += 1.0 + logvar[i] - (double)mu[i] * mu[i] - e;
        if (dmu) dmu[i] += g * mu[i];
        if (dlogvar) dlogvar[i] += g * 0.5f * (e - 1.0f);
    }
    return -0.5 * sum / B;
}

size_t ls_gram_loss_ws(int N, int time, int ch)
{
    size_t a = (size_t)N * time * ch + (size_t)time * time, b = (size_t)ch * ch;
    return a > b ? a : b;
}

double ls_gram_batch_loss(float *dy, const float *y, const float *target, float alpha, int N,
                          int time, int ch, float *ws)
{
    float *d = ws; /* [ch, ch]: mean Gram - target */
    ls_gram_mean_compute(d, y, N, time, ch);
    size_t cc = (size_t)ch * ch;
    double total = 0.0;
    for (size_t k = 0; k < cc; k++) {
        d[k] -= target[k];
        total += (double)d[k] * d[k];
    }
    if (dy) /* dy_i += 4 alpha / (N time) * y_i D  (D symmetric) */
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, N * time, ch, ch,
                    4.0f * alpha / ((float)N * (float)time), y, ch, d, ch, 1.0f, dy, ch);
    return alpha * total;
}

double ls_gram_loss(float *dy, const float *y, const float *target, float alpha, int N, int time,
                    int ch, float *ws)
{
    float *yt = ws;                             /* [N*time, ch] = y T */
    float *kk = ws + (size_t)N * time * ch;     /* [time, time] = y_i y_i^T (upper) */
    size_t map = (size_t)time * ch;
    if (ls_gemm_available()) /* 2x OpenBLAS's pinned Haswell kernels here (nn_gemm.h) */
        ls_gemm(N * time, ch, ch, y, (size_t)ch, target, (size_t)ch, yt, (size_t)ch, 0);
    else
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, N * time, ch, ch, 1.0f, y, ch, target,
                    ch, 0.0f, yt, ch);
    double tt = ls_sumsq(target, (size_t)ch * ch);
    double total = 0.0;
    float c = 4.0f * alpha / ((float)N * (float)time);
    for (int i = 0; i < N; i++) {
        const float *yi = y + i * map, *yti = yt + i * map;
        cblas_ssyrk(CblasRowMajor, CblasUpper, CblasNoTrans, time, ch, 1.0f, yi, ch, 0.0f, kk,
                    time);
        double k2 = 0.0, gt = 0.0;
        for (int a = 0; a < time; a++) {
            k2 += (double)kk[a * time + a] * kk[a * time + a];
            for (int b = a + 1; b < time; b++) k2 += 2.0 * (double)kk[a * time + b] * kk[a * time + b];
        }
        for (size_t j = 0; j < map; j++) gt += (double)yi[j] * yti[j];
        total += k2 / ((double)time * time) - 2.0 * gt / time + tt;
        if (dy) {
            /* dy_i += c * (y_i G_i - y_i T), y_i G_i = (y_i y_i^T) y_i / time */
            float *dyi = dy + i * map;
            cblas_ssymm(CblasRowMajor, CblasLeft, CblasUpper, time, ch, c / (float)time, kk, time,
                        yi, ch, 1.0f, dyi, ch);
            cblas_saxpy((int)map, -c, yti, 1, dyi, 1);
        }
    }
    return alpha * total / N;
}

void ls_gram_mean_compute(float *gram, const float *y, int N, int time, int ch)
{
    cblas_ssyrk(CblasRowMajor, CblasUpper, CblasTrans, ch, N * time, 1.0f / ((float)N * time), y,
                ch, 0.0f, gram, ch);
    for (int a = 0; a < ch; a++)
        for (int b = 0; b < a; b++) gram[a * ch + b] = gram[b * ch + a];
}

/* ---- Adam ------------------------------------------------------------------------------------ */

ls_adam_step ls_adam_coeffs(const ls_adam *opt, long t, float gscale, float l1)
{
    ls_adam_step s;
    double c1 = 1.0 - pow(opt->beta1, (double)t), c2 = 1.0 - pow(opt->beta2, (double)t);
    s.beta1 = opt->beta1;
    s.beta2 = opt->beta2;
    /* p -= lr * (m / c1) / (sqrt(v / c2) + eps) == a * m / (sqrt(v) + e) */
    s.a = (float)(opt->lr * sqrt(c2) / c1);
    s.e = (float)(opt->eps * sqrt(c2));
    s.gscale = gscale;
    s.l1 = l1;
    return s;
}

/* The element update, written once; the vector paths below perform exactly
 * the same IEEE operations in the same order (no FMA), so every path gives
 * bit-identical results and training repeats across machines' SIMD widths. */
static inline void adam_scalar(float *p, const float *g, float *m, float *v, size_t i0, size_t n,
                               const ls_adam_step *s)
{
    const float b1 = s->beta1, b2 = s->beta2, ob1 = 1.0f - s->beta1, ob2 = 1.0f - s->beta2;
    for (size_t i = i0; i < n; i++) {
        float gg = s->gscale * g[i];
        if (s->l1 != 0.0f) gg += p[i] > 0.0f ? s->l1 : (p[i] < 0.0f ? -s->l1 : 0.0f);
        float mm = b1 * m[i] + ob1 * gg;
        float vv = b2 * v[i] + ob2 * (gg * gg);
        m[i] = mm;
        v[i] = vv;
        p[i] = p[i] - (s->a * mm) / (sqrtf(vv) + s->e);
    }
}

#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#define LS_HAVE_AVX_DISPATCH 1
__attribute__((target("avx"))) static size_t adam_avx(float *p, const float *g, float *m,
                                                      float *v, size_t n, const ls_adam_step *s)
{
    const __m256 vb1 = _mm256_set1_ps(s->beta1), vb2 = _mm256_set1_ps(s->beta2),
                 vob1 = _mm256_set1_ps(1.0f - s->beta1), vob2 = _mm256_set1_ps(1.0f - s->beta2),
                 va = _mm256_set1_ps(s->a), ve = _mm256_set1_ps(s->e),
                 vgs = _mm256_set1_ps(s->gscale), vl1 = _mm256_set1_ps(s->l1),
                 zero = _mm256_setzero_ps();
    int l1 = s->l1 != 0.0f;
    size_t i = 0;
    for (; i + 8 <= n; i += 8) {
        __m256 pp = _mm256_loadu_ps(p + i);
        __m256 gg = _mm256_mul_ps(vgs, _mm256_loadu_ps(g + i));
        if (l1) {
            __m256 sg = _mm256_sub_ps(_mm256_and_ps(_mm256_cmp_ps(pp, zero, _CMP_GT_OQ), vl1),
                                      _mm256_and_ps(_mm256_cmp_ps(pp, zero, _CMP_LT_OQ), vl1));
            gg = _mm256_add_ps(gg, sg);
        }
        __m256 mm = _mm256_add_ps(_mm256_mul_ps(vb1, _mm256_loadu_ps(m + i)), _mm256_mul_ps(vob1, gg));
        __m256 vv = _mm256_add_ps(_mm256_mul_ps(vb2, _mm256_loadu_ps(v + i)),
                                  _mm256_mul_ps(vob2, _mm256_mul_ps(gg, gg)));
        _mm256_storeu_ps(m + i, mm);
        _mm256_storeu_ps(v + i, vv);
        pp = _mm256_sub_ps(pp, _mm256_div_ps(_mm256_mul_ps(va, mm), _mm256_add_ps(_mm256_sqrt_ps(vv), ve)));
        _mm256_storeu_ps(p + i, pp);
    }
    return i;
}
#endif

#ifdef LS_HAVE_AVX_DISPATCH
/* The same operations on 16 lanes (Adam is memory-bound: p, m and v stream
 * through once; measured 1.6x the AVX path on the 8 M parameters of the VAE). */
__attribute__((target("avx512f"))) static size_t adam_avx512(float *p, const float *g, float *m,
                                                            float *v, size_t n,
                                                            const ls_adam_step *s)
{
    const __m512 vb1 = _mm512_set1_ps(s->beta1), vb2 = _mm512_set1_ps(s->beta2),
                 vob1 = _mm512_set1_ps(1.0f - s->beta1), vob2 = _mm512_set1_ps(1.0f - s->beta2),
                 va = _mm512_set1_ps(s->a), ve = _mm512_set1_ps(s->e),
                 vgs = _mm512_set1_ps(s->gscale), vl1 = _mm512_set1_ps(s->l1),
                 zero = _mm512_setzero_ps();
    int l1 = s->l1 != 0.0f;
    size_t i = 0;
    for (; i + 16 <= n; i += 16) {
        __m512 pp = _mm512_loadu_ps(p + i);
        __m512 gg = _mm512_mul_ps(vgs, _mm512_loadu_ps(g + i));
        if (l1) {
            __m512 sg = _mm512_sub_ps(_mm512_maskz_mov_ps(_mm512_cmp_ps_mask(pp, zero, _CMP_GT_OQ), vl1),
                                      _mm512_maskz_mov_ps(_mm512_cmp_ps_mask(pp, zero, _CMP_LT_OQ), vl1));
            gg = _mm512_add_ps(gg, sg);
        }
        __m512 mm = _mm512_add_ps(_mm512_mul_ps(vb1, _mm512_loadu_ps(m + i)), _mm512_mul_ps(vob1, gg));
        __m512 vv = _mm512_add_ps(_mm512_mul_ps(vb2, _mm512_loadu_ps(v + i)),
                                  _mm512_mul_ps(vob2, _mm512_mul_ps(gg, gg)));
        _mm512_storeu_ps(m + i, mm);
        _mm512_storeu_ps(v + i, vv);
        pp = _mm512_sub_ps(pp, _mm512_div_ps(_mm512_mul_ps(va, mm), _mm512_add_ps(_mm512_sqrt_ps(vv), ve)));
        _mm512_storeu_ps(p + i, pp);
    }
    return i;
}
#endif

void ls_adam_update(float *p, const float *g, float *m, float *v, size_t n, const ls_adam_step *s)
{
    size_t i = 0;
#ifdef LS_HAVE_AVX_DISPATCH
    if (__builtin_cpu_supports("avx512f")) i = adam_avx512(p, g, m, v, n, s);
    if (__builtin_cpu_supports("avx")) i += adam_avx(p + i, g + i, m + i, v + i, n - i, s);
#endif
#ifdef LS_HAVE_SSE2
    const __m128 vb1 = _mm_set1_ps(s->beta1), vb2 = _mm_set1_ps(s->beta2),
                 vob1 = _mm_set1_ps(1.0f - s->beta1), vob2 = _mm_set1_ps(1.0f - s->beta2),
                 va = _mm_set1_ps(s->a), ve = _mm_set1_ps(s->e), vgs = _mm_set1_ps(s->gscale),
                 vl1 = _mm_set1_ps(s->l1), zero = _mm_setzero_ps();
    for (; i + 4 <= n; i += 4) {
        __m128 pp = _mm_loadu_ps(p + i);
        __m128 gg = _mm_mul_ps(vgs, _mm_loadu_ps(g + i));
        if (s->l1 != 0.0f) {
            __m128 sg = _mm_sub_ps(_mm_and_ps(_mm_cmpgt_ps(pp, zero), vl1),
                                   _mm_and_ps(_mm_cmplt_ps(pp, zero), vl1));
            gg = _mm_add_ps(gg, sg);
        }
        __m128 mm = _mm_add_ps(_mm_mul_ps(vb1, _mm_loadu_ps(m + i)), _mm_mul_ps(vob1, gg));
        __m128 vv = _mm_add_ps(_mm_mul_ps(vb2, _mm_loadu_ps(v + i)),
                               _mm_mul_ps(vob2, _mm_mul_ps(gg, gg)));
        _mm_storeu_ps(m + i, mm);
        _mm_storeu_ps(v + i, vv);
        pp = _mm_sub_ps(pp, _mm_div_ps(_mm_mul_ps(va, mm), _mm_add_ps(_mm_sqrt_ps(vv), ve)));
        _mm_storeu_ps(p + i, pp);
    }
#endif
    adam_scalar(p, g, m, v, i, n, s);
}

void ls_adam_update_2d(float *p, const float *g, float *m, float *v, int rows, int cols, int ld,
                       int ldg, const ls_adam_step *s)
{
    for (int r = 0; r < rows; r++)
        ls_adam_update(p + (size_t)r * ld, g + (size_t)r * ldg, m + (size_t)r * ld,
                       v + (size_t)r * ld, (size_t)cols, s);
}

/* ---- helpers ------------------------------------------------------------------------------------ */

double ls_sumsq(const float *x, size_t n)
{
    double s = 0.0;
    for (size_t i = 0; i < n; i++) s += (double)x[i] * x[i];
    return s;
}

double ls_sumabs(const float *x, size_t n)
{
    double s = 0.0;
    for (size_t i = 0; i < n; i++) s += fabs((double)x[i]);
    return s;
}

int ls_all_finite(const float *x, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

void ls_xavier_init(float *w, int out, int in, int fan_in, int fan_out, ls_rng *r)
{
    float a = sqrtf(6.0f / (float)(fan_in + fan_out));
    size_t n = (size_t)out * in;
    for (size_t i = 0; i < n; i++) w[i] = a * (2.0f * ls_rng_uniform(r) - 1.0f);
}

void ls_set_threads(int threads) { openblas_set_num_threads(threads > 0 ? threads : 1); }
