/* nn_layers.h - internal building blocks of the neural core (not public API).
 *
 * Layers are *_forward / *_backward pairs over flat float32 buffers in the
 * style of karpathy/llm.c.  Backward functions ACCUMULATE (+=) into every
 * gradient buffer they are given; the caller zeroes them.  A NULL gradient
 * pointer means "not needed" and skips that work (e.g. the input gradient of
 * a network's first layer).  Shapes are passed explicitly; nothing allocates
 * except where a function says so, and nothing touches global mutable state.
 *
 * Layouts (C order):
 *   dense        x [B, in], w [out, in], b [out], y [B, out]
 *   conv1d       channels-last x [B, T, Cin], w [Cout, K, Cin], b [Cout],
 *                y [B, T, Cout]; zero 'same' padding, odd K
 *   pooling      x [B, T, C] -> y [B, T/2, C] (T even)
 */
#ifndef LS_NN_LAYERS_H
#define LS_NN_LAYERS_H

#include <stddef.h>
#include <stdint.h>

/* ---- random numbers: xoshiro256** seeded by splitmix64 ------------------ */

typedef struct ls_rng {
    uint64_t s[4];
    int has_spare;  /* Box-Muller produces pairs; the second is kept here */
    float spare;
} ls_rng;

void ls_rng_seed(ls_rng *r, uint64_t seed);
uint64_t ls_rng_u64(ls_rng *r);
float ls_rng_uniform(ls_rng *r);              /* [0, 1) with 24 random bits */
float ls_rng_normal(ls_rng *r);               /* N(0, 1), Box-Muller */
void ls_rng_normal_fill(ls_rng *r, float *x, size_t n);
uint32_t ls_rng_below(ls_rng *r, uint32_t n); /* uniform integer in [0, n), unbiased */
void ls_rng_shuffle(ls_rng *r, int *idx, int n); /* Fisher-Yates */

/* ---- dense --------------------------------------------------------------- */

void ls_dense_forward(float *y, const float *x, const float *w, const float *b,
                      int B, int in, int out);
/* dx [B, in] += dy w;  dw [out, in] += dy^T x;  db [out] += sum_rows dy. */
void ls_dense_backward(float *dx, float *dw, float *db, const float *dy, const float *x,
                       const float *w, int B, int in, int out);

/* ---- activations (backward uses the forward OUTPUT y) -------------------- */

void ls_tanh_forward(float *y, const float *x, size_t n);
void ls_tanh_backward(float *dx, const float *dy, const float *y, size_t n);
void ls_relu_forward(float *y, const float *x, size_t n);
void ls_relu_backward(float *dx, const float *dy, const float *y, size_t n);

/* ---- 1D convolution over time (im2col + one GEMM over the whole batch) --- */

/* cols [B*T, K*Cin]: the im2col matrix (zero 'same' padding). */
void ls_im2col_time(float *cols, const float *x, int B, int T, int C, int K);
/* y [B,T,Cout] = conv(x); cols [B*T, K*Cin] is a workspace that the
 * backward pass reuses. */
void ls_conv1d_forward(float *y, float *cols, const float *x, const float *w, const float *b,
                       int B, int T, int Cin, int Cout, int K);
/* dw += dy^T cols; db += sums of dy; dx += col2im(dy w) using the workspace
 * dcols [B*T, K*Cin] (only when dx != NULL). */
void ls_conv1d_backward(float *dx, float *dw, float *db, float *dcols, const float *dy,
                        const float *cols, const float *w, int B, int T, int Cin, int Cout,
                        int K);

/* ---- pooling over time by 2 ---------------------------------------------- */

/* y [B, T/2, C] = max of each pair of frames; arg [B, T/2, C] = 0 or 1. */
void ls_maxpool2_forward(float *y, uint8_t *arg, const float *x, int B, int T, int C);
void ls_maxpool2_backward(float *dx, const float *dy, const uint8_t *arg, int B, int T, int C);
/* Nearest-neighbour un-pooling: y [B, 2S, C], y[2s] = y[2s+1] = scale * x[s]. */
void ls_unpool_repeat_forward(float *y, const float *x, int B, int S, int C, float scale);
void ls_unpool_repeat_backward(float *dx, const float *dy, int B, int S, int C, float scale);
/* Holden's training un-pooling: x[s] goes to slot 2s + slot[s], the other is 0. */
void ls_unpool_slot_forward(float *y, const float *x, const uint8_t *slot, int B, int S, int C);
void ls_unpool_slot_backward(float *dx, const float *dy, const uint8_t *slot, int B, int S, int C);

/* ---- dropout (inverted: kept values scaled by 1/(1-p)) -------------------- */

/* mask [n] receives 0 or 1/(1-p); y = x * mask. */
void ls_dropout_forward(float *y, float *mask, const float *x, size_t n, float p, ls_rng *r);
void ls_dropout_backward(float *dx, const float *dy, const float *mask, size_t n);

/* ---- losses (return the loss; gradients accumulate, scaled by `scale`) ---- */

/* 0.5 * sum (y - t)^2 / B;  dy += scale * (y - t) / B  (dy may be NULL). */
double ls_mse_loss(float *dy, const float *y, const float *t, int B, size_t dim, float scale);
/* KL(N(mu, exp(logvar)) || N(0, I)) summed over latent dims, averaged over B:
 * -0.5 * sum(1 + lv - mu^2 - exp(lv)) / B.  dmu, dlogvar may be NULL. */
double ls_kl_loss(float *dmu, float *dlogvar, const float *mu, const float *logvar, int B,
                  int L, float scale);
/* Style loss on N feature maps y [N, time, ch]:
 *   alpha / N * sum_i || y_i^T y_i / time - target ||_F^2
 * dy [N, time, ch] += its gradient (may be NULL).
 * Uses ||G||^2 = ||y y^T||^2 / time^2 and <G, T> = <y, y T> / time, so one
 * batched GEMM y T [N*time, ch] x [ch, ch] does most of the work.
 * Workspace: ws of ls_gram_loss_ws(N, time, ch) floats. */
size_t ls_gram_loss_ws(int N, int time, int ch);
double ls_gram_loss(float *dy, const float *y, const float *target, float alpha, int N, int time,
                    int ch, float *ws);
/* The batch form: alpha * ||mean_i G(y_i) - target||^2 (one loss for the batch) and its
 * gradient added into dy; the same workspace. */
double ls_gram_batch_loss(float *dy, const float *y, const float *target, float alpha, int N,
                          int time, int ch, float *ws);
/* gram [ch, ch] = mean_i y_i^T y_i / time (full symmetric matrix). */
void ls_gram_mean_compute(float *gram, const float *y, int N, int time, int ch);

/* ---- Adam (fused single pass, bias correction) ----------------------------- */

typedef struct ls_adam {
    float lr, beta1, beta2, eps;
    long t; /* number of completed steps */
} ls_adam;

/* Coefficients of step t (1-based) so that p -= a * m / (sqrt(v) + e). */
typedef struct ls_adam_step {
    float beta1, beta2, a, e;
    float gscale; /* gradient multiplier (clipping) */
    float l1;     /* L1 penalty added as l1 * sign(p) */
} ls_adam_step;

ls_adam_step ls_adam_coeffs(const ls_adam *opt, long t, float gscale, float l1);
/* One fused pass: g' = gscale * g + l1 * sign(p); m, v updated; p updated. */
void ls_adam_update(float *p, const float *g, float *m, float *v, size_t n,
                    const ls_adam_step *s);
/* The same over a strided block: rows x cols with row stride ld for p, m, v
 * and ldg for g. */
void ls_adam_update_2d(float *p, const float *g, float *m, float *v, int rows, int cols,
                       int ld, int ldg, const ls_adam_step *s);

/* ---- small helpers ------------------------------------------------------------ */

double ls_sumsq(const float *x, size_t n);
double ls_sumabs(const float *x, size_t n);
int ls_all_finite(const float *x, size_t n);
void ls_xavier_init(float *w, int out, int in, int fan_in, int fan_out, ls_rng *r);
void ls_set_threads(int threads);

#endif /* LS_NN_LAYERS_H */
