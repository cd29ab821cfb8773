/* ls_nn.h - the neural core: convolutional autoencoder (feature space), VAE and
 * style-conditioned VAE (CVAE), with training, sampling and parameter access.
 *
 * Models are opaque handles.  All arrays are flat float32, C order:
 *   motion windows  x [n, window, channels]          (e.g. n x 60 x 66)
 *   feature maps    y [n, window/2, filters]         (e.g. n x 30 x 256)
 *   VAE inputs      v [n, input_dim]                 (e.g. n x 7680 = 30*256 flattened)
 * Parameters, gradients and Adam state each live in one allocation per model;
 * working buffers are allocated at most once per call to *_train, never per
 * step, and are kept with the model for its next *_train call (freed by
 * *_free).
 * Results repeat exactly for a given seed and thread count.
 * Functions never touch global mutable state; different models may be used
 * from different threads at the same time. */
#ifndef LS_NN_H
#define LS_NN_H
#include "ls_common.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- training options and progress ------------------------------------ */

/* Called after every optimiser step (and once more at the end of each epoch
 * with step == steps_per_epoch).  losses[0..n_losses) are this step's losses
 * (ConvAE: {reconstruction}; VAE: {total, reconstruction, kl};
 *  CVAE: {total, reconstruction, kl, style}).  Return non-zero to cancel:
 * training then stops and returns LS_ERR_CANCELLED, keeping the weights of
 * the last completed step.  epoch counts from 0; step is the 0-based index of
 * the step just completed (steps_per_epoch = ceil(n / batch_size)); the
 * end-of-epoch call passes the epoch's means of the losses. */
typedef int (*ls_progress_fn)(void *user, int epoch, int step, int steps_per_epoch,
                              const float *losses, int n_losses);

typedef struct ls_train_config {
    int epochs;          /* passes over the data */
    int batch_size;      /* mini-batch size; the last partial batch is used too */
    float learning_rate; /* Adam step size */
    float beta1, beta2, eps; /* Adam (0.9, 0.999, 1e-8) */
    float weight_decay_l1;   /* L1 penalty on weights (ConvAE; 0 disables) */
    float grad_clip;     /* clip the global gradient norm to this (0 disables) */
    uint64_t seed;       /* shuffling, dropout, reparameterisation noise */
    int threads;         /* OpenBLAS threads for this call (default 1) */
    int precision;       /* VAE / CVAE products: LS_PRECISION_* (default AUTO) */
} ls_train_config;

/* Arithmetic of the (C)VAE's training products (ConvAE: always float32).
 * Weights, gradients, Adam state and all sums stay float32 in every mode. */
enum {
    /* BF16 where it is available (AVX512-BF16, threads == 1), else FP32 */
    LS_PRECISION_AUTO = 0,
    LS_PRECISION_FP32 = 1,
    /* the layers with >= 1 M weights (the two 7680 x 512 layers) multiply
     * bfloat16-rounded operands with float32 sums; an error where the CPU
     * lacks AVX512-BF16 or threads > 1 */
    LS_PRECISION_BF16 = 2
};

/* 1 when LS_PRECISION_BF16 (and AUTO -> bf16) can run on this CPU. */
int ls_vae_bf16_available(void);

/* Fill with defaults: epochs 10, batch 32, lr 1e-3, Adam (0.9, 0.999, 1e-8),
 * no L1, no clipping, seed 0, 1 thread. */
void ls_train_config_default(ls_train_config *tc);

/* ---- convolutional autoencoder ---------------------------------------- */

typedef struct ls_convae_config {
    int channels;  /* input channels per frame (66) */
    int filters;   /* convolution filters (256) */
    int kernel;    /* temporal kernel width, odd (25) */
    int window;    /* frames per window, even (60) */
    float dropout; /* dropout on the encoder input during training (0.25) */
} ls_convae_config;

void ls_convae_config_default(ls_convae_config *cfg); /* the paper's sizes */

typedef struct ls_convae ls_convae;

int ls_convae_create(ls_convae **out, const ls_convae_config *cfg, uint64_t seed, ls_error *err);
void ls_convae_free(ls_convae *m);
const ls_convae_config *ls_convae_get_config(const ls_convae *m);

/* Train on n windows x[n, window, channels].  history (may be NULL) receives
 * the mean reconstruction loss of each epoch: epochs floats (NaN for epochs
 * not completed).  Each call starts a fresh Adam optimiser from the current
 * weights.  Errors: LS_ERR_VALUE (bad shape/config, non-finite data),
 * LS_ERR_NOMEM, LS_ERR_CANCELLED, LS_ERR_NUMERIC (non-finite loss: training
 * stops, the weights of the last good step are kept). */
int ls_convae_train(ls_convae *m, const float *x, int n, const ls_train_config *tc,
                    ls_progress_fn progress, void *user, float *history, ls_error *err);
/* y[n, window/2, filters] = encoder(x) (no dropout). */
int ls_convae_encode(const ls_convae *m, const float *x, int n, float *y, int threads, ls_error *err);
/* x[n, window, channels] = decoder(y). */
int ls_convae_decode(const ls_convae *m, const float *y, int n, float *x, int threads, ls_error *err);

/* All parameters in one flat buffer (for saving and loading). */
size_t ls_convae_num_params(const ls_convae *m);
float *ls_convae_params(ls_convae *m);

/* ---- VAE and CVAE ------------------------------------------------------ */

#define LS_VAE_MAX_HIDDEN 8

typedef struct ls_vae_config {
    int input_dim;                  /* 7680 */
    int n_hidden;                   /* 3 */
    int hidden[LS_VAE_MAX_HIDDEN];  /* encoder widths {512, 256, 128}; the decoder mirrors them */
    int latent;                     /* 32 */
} ls_vae_config;

void ls_vae_config_default(ls_vae_config *cfg); /* the paper's sizes */

/* The style constraint that turns a VAE into a CVAE: the decoder output,
 * read as a feature map [time, channels] (time * channels == input_dim), is
 * pulled toward a target Gram matrix
 *     G(y) = (1/time) * sum_t y_t y_t^T          (channels x channels)
 * with loss alpha * ||G(decoder(z)) - target||^2 (squared Frobenius norm),
 * evaluated on the posterior z of each batch plus prior_samples extra z ~ N(0, I).
 * Measured (bench/bench_nn_c.c warmstart: real walk feature maps, neutral ->
 * elderly, alpha 200, 40 epochs from a trained neutral VAE): the relative
 * distance of the samples' mean Gram to the target fell from 0.998 (neutral)
 * to 0.866 with the posterior z only, but to 0.078 with 32 prior samples per
 * batch of 32: prior samples are what sampling uses, so set prior_samples to
 * about the batch size. */
typedef struct ls_style_target {
    const float *gram; /* [channels, channels], normalised as above */
    int time;
    int channels;
    float alpha;
    int prior_samples; /* extra prior samples per batch for the style term (0 = none) */
    /* 0: every sample's Gram is pulled to the target (the paper's per-sample loss);
     * 1: the mean Gram of the batch's samples is (ls_gram_batch_loss): the style is
     *    matched by the distribution, each sample keeps its own variety. Measured on
     *    real walks (docs/quality.md): per-sample collapsed the diversity of elderly
     *    samples to 0.2-0.3 of real, even at alpha 10 */
    int batch_mean;
} ls_style_target;

typedef struct ls_vae ls_vae;

int ls_vae_create(ls_vae **out, const ls_vae_config *cfg, uint64_t seed, ls_error *err);
void ls_vae_free(ls_vae *m);
const ls_vae_config *ls_vae_get_config(const ls_vae *m);
/* Copy all parameters of src into dst (same config): the CVAE warm start. */
int ls_vae_copy_params(ls_vae *dst, const ls_vae *src, ls_error *err);

/* Train on x[n, input_dim].  style == NULL trains the plain VAE; otherwise the
 * CVAE.  history (may be NULL) receives per-epoch means of the losses:
 * epochs x 4 floats {total, reconstruction, kl, style} (style 0 for the plain
 * VAE; NaN for epochs not completed).  The style term is averaged over the
 * batch's posterior samples and the prior samples together.  Each call starts
 * a fresh Adam optimiser from the current weights; return codes as for
 * ls_convae_train. */
int ls_vae_train(ls_vae *m, const float *x, int n, const ls_style_target *style,
                 const ls_train_config *tc, ls_progress_fn progress, void *user,
                 float *history, ls_error *err);

/* mu, logvar [n, latent]; logvar may be NULL. */
int ls_vae_encode(const ls_vae *m, const float *x, int n, float *mu, float *logvar,
                  int threads, ls_error *err);
int ls_vae_decode(const ls_vae *m, const float *z, int n, float *x, int threads, ls_error *err);
/* n samples from the prior: z ~ N(0, I) with the given seed, decoded into x. */
int ls_vae_sample(const ls_vae *m, int n, uint64_t seed, float *x, int threads, ls_error *err);

size_t ls_vae_num_params(const ls_vae *m);
float *ls_vae_params(ls_vae *m);

/* ---- motion straight from latents (VAE decoder + ConvAE decoder) ---------- */

/* x[n, window, channels] = ls_convae_decode(ae, ls_vae_decode(vae, z)) for
 * z[n, latent], equal up to float rounding.  The VAE's input_dim must be the
 * ConvAE's (window/2) * filters.  For large n (from about 450 clips at the
 * paper's sizes) the two linear stages, the VAE's output layer and the conv
 * decoder, are first composed into one matrix, which halves the work. */
int ls_decode_motion(const ls_vae *vae, const ls_convae *ae, const float *z, int n, float *x,
                     int threads, ls_error *err);
/* The same for n samples z ~ N(0, I) drawn exactly as ls_vae_sample(seed) does. */
int ls_sample_motion(const ls_vae *vae, const ls_convae *ae, int n, uint64_t seed, float *x,
                     int threads, ls_error *err);

/* Normalised Gram of feature maps y[n, time, channels] averaged over the n maps:
 * gram[channels, channels] = mean_i (1/time) sum_t y_it y_it^T. */
int ls_gram_mean(const float *y, int n, int time, int channels, float *gram, ls_error *err);

#ifdef __cplusplus
}
#endif
#endif /* LS_NN_H */
