/* nn_convae.c - the convolutional autoencoder of the feature space (Holden,
 * Saito and Komura 2016, as used by Du et al. 2019).
 *
 *   encoder  x [B, T, C] -> dropout(p) (training only) -> conv K, C -> F
 *            -> ReLU -> max pool by 2 over time -> y [B, T/2, F]
 *   decoder  y -> un-pool (nearest-neighbour repeat) -> conv K, F -> C -> x'
 *   loss     0.5 * sum (x' - x)^2 / B   (+ L1 on the conv weights via Adam)
 *
 * UN-POOLING CHOICE (measured, see bench/bench_nn_c.c `unpool`):
 * Holden spreads each pooled value to one random slot of its pair during
 * training and repeats it halved at synthesis, so the decoder sees sparse
 * input in training and dense input at synthesis (a train/test mismatch).
 * We repeat each value into both slots in training AND synthesis.  Then the
 * decoder's input has only T/2 distinct rows and the convolution splits into
 * two phases (even and odd output frames), each a convolution over y with
 * NJ = 2*ceil(P/2)+1 taps (13 for K = 25) whose weights are sums of pairs of
 * the K taps.  Both phases share one im2col of y, and one GEMM
 *     out [B*T/2, 2C] = ycols [B*T/2, NJ*F] x V^T [NJ*F, 2C]
 * writes [B, T, C] directly (row b*T/2+s holds frames 2s and 2s+1).  This is
 * exactly "repeat + conv K" (the parameters are still the K-tap kernel) at
 * 52% of the FLOPs, in the forward pass and in both backward GEMMs.
 * Measured (bench/bench_nn_c.c `unpool`, 07:00 UTC, 1 thread, machine loaded
 * by other work, CPU time): 992 real walk windows (143 bandai-namco-2 walk
 * files, 60 x 66 features normalised per channel), 794 for training, 198
 * held out; paper sizes (256 filters, kernel 25), dropout 0.25, Adam 1e-3,
 * batch 64, 30 epochs, same seed:
 *     repeat + polyphase : 434 clips/s, held-out RMS error 0.164 (17.6% of the data's RMS)
 *     Holden random slot : 249 clips/s, held-out RMS error 0.177 (19.0%)
 * The repeat scheme reconstructs unseen windows 8% better and trains 1.74x
 * faster, so it is the default.
 *
 * Other savings: the encoder's input gradient is never computed (the input
 * is data), and the max-pool backward writes only the selected rows.
 * The Holden scheme is kept as an internal training mode
 * (ls_convae_set_holden_unpool) so the comparison can be re-run. */
#include "ls_nn.h"
#include "nn_convae.h"
#include "nn_gemm.h"
#include "nn_layers.h"
#include "nn_train.h"

#include <cblas.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef ENC_CHUNK
#define ENC_CHUNK 64 /* clips per call of the layer loops in encode/decode */
#endif
/* Clips per im2col chunk: the im2col matrices are built CC clips at a time
 * into a few-MB buffer that stays in cache and is rebuilt where the backward
 * pass needs it again, instead of one 25 MB matrix per batch (whose first
 * touch alone, page faults on this VM, cost more than the copy). */
#ifndef CC
#define CC 8
#endif

struct ls_convae {
    ls_convae_config cfg;
    size_t n_params, we, be, wd, bd; /* offsets: We [F,K,C], be [F], Wd [C,K,F], bd [C] */
    ls_param_state ps; /* params, grads, Adam moments: one allocation each */
    int holden; /* internal: Holden's random-slot un-pooling in training */
    /* training buffers, kept from one *_train call to the next (allocated
     * when a call needs a bigger batch or another un-pooling mode) */
    struct convae_work *work;
    int work_batch, work_holden;
};

static int floordiv2(int a) { return a >= 0 ? a / 2 : -((-a + 1) / 2); }

/* Taps of the polyphase decoder over y: NJ = 2J + 1, offsets -J..J. */
static int poly_half(int K)
{
    int P = (K - 1) / 2;
    return -floordiv2(-P) > floordiv2(P + 1) ? -floordiv2(-P) : floordiv2(P + 1);
}

void ls_convae_config_default(ls_convae_config *cfg)
{
    if (!cfg) return;
    memset(cfg, 0, sizeof *cfg);
    cfg->channels = 66;
    cfg->filters = 256;
    cfg->kernel = 25;
    cfg->window = 60;
    cfg->dropout = 0.25f;
}

static int check_config(const ls_convae_config *c, ls_error *err)
{
    if (!c) return ls_error_set(err, LS_ERR_VALUE, "ls_convae_create: config is NULL");
    if (c->channels < 1 || c->channels > 4096)
        return ls_error_set(err, LS_ERR_VALUE, "ls_convae_create: channels must be in 1..4096, got %d",
                            c->channels);
    if (c->filters < 1 || c->filters > 8192)
        return ls_error_set(err, LS_ERR_VALUE, "ls_convae_create: filters must be in 1..8192, got %d",
                            c->filters);
    if (c->kernel < 1 || c->kernel % 2 == 0 || c->kernel > 255)
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_convae_create: kernel must be odd and in 1..255, got %d", c->kernel);
    if (c->window < 2 || c->window % 2 || c->window > 65536)
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_convae_create: window must be even and in 2..65536, got %d",
                            c->window);
    if (!(c->dropout >= 0.0f && c->dropout < 1.0f))
        return ls_error_set(err, LS_ERR_VALUE, "ls_convae_create: dropout must be in [0, 1), got %g",
                            (double)c->dropout);
    return LS_OK;
}

int ls_convae_create(ls_convae **out, const ls_convae_config *cfg, uint64_t seed, ls_error *err)
{
    if (!out) return ls_error_set(err, LS_ERR_VALUE, "ls_convae_create: out is NULL");
    *out = NULL;
    int rc = check_config(cfg, err);
    if (rc) return rc;
    ls_convae *m = calloc(1, sizeof *m);
    if (!m) return ls_error_set(err, LS_ERR_NOMEM, "ls_convae_create: out of memory");
    m->cfg = *cfg;
    size_t C = (size_t)cfg->channels, F = (size_t)cfg->filters, K = (size_t)cfg->kernel;
    m->we = 0;
    m->be = F * K * C;
    m->wd = m->be + F;
    m->bd = m->wd + C * K * F;
    m->n_params = m->bd + C;
    if (ls_param_state_alloc(&m->ps, m->n_params) != LS_OK) {
        ls_convae_free(m);
        return ls_error_set(err, LS_ERR_NOMEM, "ls_convae_create: cannot allocate parameters");
    }
    ls_rng r;
    ls_rng_seed(&r, seed);
    ls_xavier_init(m->ps.params + m->we, (int)F, (int)(K * C), (int)(K * C), (int)(K * F), &r);
    ls_xavier_init(m->ps.params + m->wd, (int)C, (int)(K * F), (int)(K * F), (int)(K * C), &r);
    *out = m;
    return LS_OK;
}

static void work_free(struct convae_work *w);

void ls_convae_free(ls_convae *m)
{
    if (!m) return;
    if (m->work) {
        work_free(m->work);
        free(m->work);
    }
    ls_param_state_free(&m->ps);
    free(m);
}

const ls_convae_config *ls_convae_get_config(const ls_convae *m) { return m ? &m->cfg : NULL; }
size_t ls_convae_num_params(const ls_convae *m) { return m ? m->n_params : 0; }
float *ls_convae_params(ls_convae *m) { return m ? m->ps.params : NULL; }
const float *ls_convae_output_bias(const ls_convae *m) { return m->ps.params + m->bd; }

double ls_convae_decode_flops(const ls_convae *m)
{
    const ls_convae_config *c = &m->cfg;
    return 2.0 * (c->window / 2) * (2 * poly_half(c->kernel) + 1) * c->filters * 2.0 * c->channels;
}

void ls_convae_set_holden_unpool(ls_convae *m, int on)
{
    if (m) m->holden = on != 0;
}

/* ---- polyphase decoder weights ------------------------------------------------ */

/* V [2C, NJ*F]: V[p*C + c, (j+J)*F + f] = sum of Wd[c, k, f] over the taps k
 * whose input frame 2s+p+k-P lies in pooled row s+j. */
static void poly_weights(float *V, const float *Wd, int C, int F, int K, float scale)
{
    int P = (K - 1) / 2, J = poly_half(K), NJ = 2 * J + 1;
    memset(V, 0, sizeof(float) * (size_t)2 * C * NJ * F);
    for (int p = 0; p < 2; p++)
        for (int c = 0; c < C; c++)
            for (int k = 0; k < K; k++) {
                int j = floordiv2(p + k - P) + J;
                float *dst = V + ((size_t)(p * C + c) * NJ + j) * F;
                const float *src = Wd + ((size_t)c * K + k) * F;
                for (int f = 0; f < F; f++) dst[f] += scale * src[f];
            }
}

/* dWd += the polyphase gradient dV folded back onto the K taps. */
static void poly_weights_backward(float *dWd, const float *dV, int C, int F, int K)
{
    int P = (K - 1) / 2, J = poly_half(K), NJ = 2 * J + 1;
    for (int p = 0; p < 2; p++)
        for (int c = 0; c < C; c++)
            for (int k = 0; k < K; k++) {
                int j = floordiv2(p + k - P) + J;
                const float *src = dV + ((size_t)(p * C + c) * NJ + j) * F;
                float *dst = dWd + ((size_t)c * K + k) * F;
                for (int f = 0; f < F; f++) dst[f] += src[f];
            }
}

/* Vr [NJ*2C, F]: Vr[m*2C + q, f] = V[q, (NJ-1-m)*F + f] (for the input gradient). */
static void poly_weights_flip(float *Vr, const float *V, int C, int F, int NJ)
{
    for (int mm = 0; mm < NJ; mm++)
        for (int q = 0; q < 2 * C; q++)
            for (int f = 0; f < F; f++)
                Vr[((size_t)mm * 2 * C + q) * F + f] = V[((size_t)q * NJ + (NJ - 1 - mm)) * F + f];
}

/* out [B, T, C] = decoder(y [B, T/2, F]) with polyphase weights V; ycols
 * [CC*S, NJ*F] workspace. */
static void poly_decode(float *out, float *ycols, const float *y, const float *V, const float *bd,
                        int B, int S, int C, int F, int NJ, const float *VT)
{
    for (size_t r = 0; r < (size_t)B * S; r++) {
        memcpy(out + r * 2 * C, bd, sizeof(float) * C);
        memcpy(out + r * 2 * C + C, bd, sizeof(float) * C);
    }
    for (int c0 = 0; c0 < B; c0 += CC) {
        int cb = B - c0 < CC ? B - c0 : CC;
        ls_im2col_time(ycols, y + (size_t)c0 * S * F, cb, S, F, NJ);
        if (VT) /* training on one thread: ls_gemm with V^T [NJ*F, 2C] */
            ls_gemm(cb * S, 2 * C, NJ * F, ycols, (size_t)NJ * F, VT, (size_t)2 * C,
                    out + (size_t)c0 * S * 2 * C, (size_t)2 * C, 1);
        else
            cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, cb * S, 2 * C, NJ * F, 1.0f, ycols,
                        NJ * F, V, NJ * F, 1.0f, out + (size_t)c0 * S * 2 * C, 2 * C);
    }
}

/* Encoder without dropout: xcols [CC*T, K*C], h [B*T, F] workspaces. */
static void encode_batch(const ls_convae *m, const float *x, int B, float *xcols, float *h,
                         float *y, uint8_t *arg, const float *WeT)
{
    const ls_convae_config *c = &m->cfg;
    int T = c->window, C = c->channels, F = c->filters, K = c->kernel;
    for (int c0 = 0; c0 < B; c0 += CC) {
        int cb = B - c0 < CC ? B - c0 : CC;
        if (WeT) { /* training on one thread: ls_gemm with We^T [K*C, F] */
            float *hc = h + (size_t)c0 * T * F;
            ls_im2col_time(xcols, x + (size_t)c0 * T * C, cb, T, C, K);
            for (size_t r = 0; r < (size_t)cb * T; r++)
                memcpy(hc + r * F, m->ps.params + m->be, sizeof(float) * F);
            ls_gemm(cb * T, F, K * C, xcols, (size_t)K * C, WeT, (size_t)F, hc, (size_t)F, 1);
            continue;
        }
        ls_conv1d_forward(h + (size_t)c0 * T * F, xcols, x + (size_t)c0 * T * C,
                          m->ps.params + m->we, m->ps.params + m->be, cb, T, C, F, K);
    }
    ls_relu_forward(h, h, (size_t)B * T * F);
    ls_maxpool2_forward(y, arg, h, B, T, F);
}

/* ---- inference ------------------------------------------------------------------- */

static int check_io(const ls_convae *m, const void *a, const void *b, int n, int threads,
                    const char *who, ls_error *err)
{
    if (!m) return ls_error_set(err, LS_ERR_VALUE, "%s: model is NULL", who);
    if (n < 0) return ls_error_set(err, LS_ERR_VALUE, "%s: n must be >= 0, got %d", who, n);
    if (n > 0 && (!a || !b)) return ls_error_set(err, LS_ERR_VALUE, "%s: NULL array", who);
    if (threads < 1 || threads > 256)
        return ls_error_set(err, LS_ERR_VALUE, "%s: threads must be in 1..256, got %d", who,
                            threads);
    return LS_OK;
}

int ls_convae_encode(const ls_convae *m, const float *x, int n, float *y, int threads,
                     ls_error *err)
{
    int rc = check_io(m, x, y, n, threads, "ls_convae_encode", err);
    if (rc || n == 0) return rc;
    const ls_convae_config *c = &m->cfg;
    size_t T = c->window, C = c->channels, F = c->filters, K = c->kernel, S = T / 2;
    int B = n < ENC_CHUNK ? n : ENC_CHUNK;
    float *xcols = malloc(sizeof(float) * (B < CC ? B : CC) * T * K * C);
    float *h = malloc(sizeof(float) * B * T * F);
    uint8_t *arg = malloc((size_t)B * S * F);
    if (!xcols || !h || !arg) {
        free(xcols), free(h), free(arg);
        return ls_error_set(err, LS_ERR_NOMEM, "ls_convae_encode: out of memory");
    }
    ls_set_threads(threads);
    for (int i0 = 0; i0 < n; i0 += ENC_CHUNK) {
        int b = n - i0 < ENC_CHUNK ? n - i0 : ENC_CHUNK;
        encode_batch(m, x + (size_t)i0 * T * C, b, xcols, h, y + (size_t)i0 * S * F, arg, NULL);
    }
    free(xcols), free(h), free(arg);
    return LS_OK;
}

int ls_convae_decode(const ls_convae *m, const float *y, int n, float *x, int threads,
                     ls_error *err)
{
    int rc = check_io(m, y, x, n, threads, "ls_convae_decode", err);
    if (rc || n == 0) return rc;
    const ls_convae_config *c = &m->cfg;
    int T = c->window, C = c->channels, F = c->filters, K = c->kernel, S = T / 2;
    int NJ = 2 * poly_half(K) + 1;
    int B = n < ENC_CHUNK ? n : ENC_CHUNK;
    float *V = malloc(sizeof(float) * (size_t)2 * C * NJ * F);
    float *ycols = malloc(sizeof(float) * (size_t)(B < CC ? B : CC) * S * NJ * F);
    if (!V || !ycols) {
        free(V), free(ycols);
        return ls_error_set(err, LS_ERR_NOMEM, "ls_convae_decode: out of memory");
    }
    ls_set_threads(threads);
    /* Holden's scheme synthesises with the repeat halved */
    poly_weights(V, m->ps.params + m->wd, C, F, K, m->holden ? 0.5f : 1.0f);
    for (int i0 = 0; i0 < n; i0 += ENC_CHUNK) {
        int b = n - i0 < ENC_CHUNK ? n - i0 : ENC_CHUNK;
        poly_decode(x + (size_t)i0 * T * C, ycols, y + (size_t)i0 * S * F, V,
                    m->ps.params + m->bd, b, S, C, F, NJ, NULL);
    }
    free(V), free(ycols);
    return LS_OK;
}

/* ---- training ------------------------------------------------------------------------ */

struct convae_work {
    float *xb, *xd, *mask, *xcols, *h, *y, *dh, *dy, *out, *dout;
    float *V, *Vr, *ycols, *dcols, *dV;
    float *u, *ucols; /* Holden mode: un-pooled map and its im2col (dcols reused for du cols) */
    uint8_t *arg, *slot;
    int fast;          /* 1: products through ls_gemm (AVX-512, one thread) */
    float *WeT, *VT, *tA; /* its transposes: We^T, V^T, one chunk's dout^T or dh^T */
    void *blocks[20];
    int n_blocks;
};
typedef struct convae_work convae_work;

static void *work_take(convae_work *w, size_t bytes)
{
    void *p = malloc(bytes ? bytes : 1);
    if (p) w->blocks[w->n_blocks++] = p;
    return p;
}

static void work_free(convae_work *w)
{
    for (int i = 0; i < w->n_blocks; i++) free(w->blocks[i]);
    w->n_blocks = 0;
}

static int work_alloc(convae_work *w, const ls_convae *m, int B)
{
    const ls_convae_config *c = &m->cfg;
    size_t T = c->window, C = c->channels, F = c->filters, K = c->kernel, S = T / 2;
    size_t NJ = 2 * (size_t)poly_half((int)K) + 1, fs = sizeof(float), Bz = (size_t)B;
    memset(w, 0, sizeof *w);
    int ok = (w->xb = work_take(w, fs * Bz * T * C)) && (w->xd = work_take(w, fs * Bz * T * C)) &&
             (w->mask = work_take(w, fs * Bz * T * C)) &&
             (w->xcols = work_take(w, fs * (Bz < CC ? Bz : CC) * T * K * C)) &&
             (w->h = work_take(w, fs * Bz * T * F)) && (w->dh = work_take(w, fs * Bz * T * F)) &&
             (w->y = work_take(w, fs * Bz * S * F)) && (w->dy = work_take(w, fs * Bz * S * F)) &&
             (w->out = work_take(w, fs * Bz * T * C)) &&
             (w->dout = work_take(w, fs * Bz * T * C)) && (w->arg = work_take(w, Bz * S * F));
    if (ok && !m->holden)
        ok = (w->V = work_take(w, fs * 2 * C * NJ * F)) &&
             (w->Vr = work_take(w, fs * 2 * C * NJ * F)) &&
             (w->dV = work_take(w, fs * 2 * C * NJ * F)) &&
             (w->ycols = work_take(w, fs * (Bz < CC ? Bz : CC) * S * NJ * F)) &&
             (w->dcols = work_take(w, fs * (Bz < CC ? Bz : CC) * S * NJ * 2 * C));
    size_t cc = Bz < CC ? Bz : CC, ta = 2 * C * cc * S > F * cc * T ? 2 * C * cc * S : F * cc * T;
    if (ok)
        ok = (w->WeT = work_take(w, fs * K * C * F)) && (w->VT = work_take(w, fs * 2 * C * NJ * F)) &&
             (w->tA = work_take(w, fs * ta));
    if (ok && m->holden)
        ok = (w->u = work_take(w, fs * Bz * T * F)) &&
             (w->ucols = work_take(w, fs * Bz * T * K * F)) &&
             (w->dcols = work_take(w, fs * Bz * T * K * F)) && (w->slot = work_take(w, Bz * S * F));
    if (!ok) {
        work_free(w);
        return LS_ERR_NOMEM;
    }
    return LS_OK;
}

/* The model's training buffers for batches of up to B windows. */
static convae_work *get_work(ls_convae *m, int B)
{
    if (m->work && m->work_batch >= B && m->work_holden == m->holden) return m->work;
    if (m->work) {
        work_free(m->work);
        free(m->work);
        m->work = NULL;
    }
    convae_work *w = malloc(sizeof *w);
    if (!w) return NULL;
    if (work_alloc(w, m, B)) {
        free(w);
        return NULL;
    }
    m->work = w;
    m->work_batch = B;
    m->work_holden = m->holden;
    return w;
}

/* One training step's forward, loss and backward (gradients into m->ps.grads).
 * Returns the reconstruction loss. */
static double train_step(ls_convae *m, convae_work *w, int B, ls_rng *r)
{
    const ls_convae_config *c = &m->cfg;
    int T = c->window, C = c->channels, F = c->filters, K = c->kernel, S = T / 2;
    int NJ = 2 * poly_half(K) + 1;
    size_t nx = (size_t)B * T * C;
    float *g = m->ps.grads;
    /* encoder */
    ls_dropout_forward(w->xd, w->mask, w->xb, nx, c->dropout, r);
    if (w->fast) ls_transpose(w->WeT, (size_t)F, m->ps.params + m->we, F, K * C, (size_t)K * C);
    encode_batch(m, w->xd, B, w->xcols, w->h, w->y, w->arg, w->fast ? w->WeT : NULL);
    /* decoder */
    if (!m->holden) {
        poly_weights(w->V, m->ps.params + m->wd, C, F, K, 1.0f);
        if (w->fast) ls_transpose(w->VT, (size_t)2 * C, w->V, 2 * C, NJ * F, (size_t)NJ * F);
        poly_decode(w->out, w->ycols, w->y, w->V, m->ps.params + m->bd, B, S, C, F, NJ,
                    w->fast ? w->VT : NULL);
    } else {
        for (size_t i = 0; i < (size_t)B * S * F; i++) w->slot[i] = (uint8_t)(ls_rng_u64(r) >> 63);
        ls_unpool_slot_forward(w->u, w->y, w->slot, B, S, F);
        ls_conv1d_forward(w->out, w->ucols, w->u, m->ps.params + m->wd, m->ps.params + m->bd, B, T, F, C,
                          K);
    }
    memset(w->dout, 0, sizeof(float) * nx);
    double loss = ls_mse_loss(w->dout, w->out, w->xb, B, (size_t)T * C, 1.0f);
    if (!isfinite(loss)) return loss;
    /* decoder backward */
    memset(g + m->wd, 0, sizeof(float) * (m->n_params - m->wd));
    memset(w->dy, 0, sizeof(float) * (size_t)B * S * F);
    if (!m->holden) {
        float *db = g + m->bd;
        for (size_t rr = 0; rr < (size_t)B * T; rr++) {
            const float *d = w->dout + rr * C;
            for (int k = 0; k < C; k++) db[k] += d[k];
        }
        poly_weights_flip(w->Vr, w->V, C, F, NJ);
        for (int c0 = 0; c0 < B; c0 += CC) {
            int cb = B - c0 < CC ? B - c0 : CC;
            const float *dout = w->dout + (size_t)c0 * T * C;
            ls_im2col_time(w->ycols, w->y + (size_t)c0 * S * F, cb, S, F, NJ);
            ls_im2col_time(w->dcols, dout, cb, S, 2 * C, NJ);
            if (w->fast) {
                ls_transpose(w->tA, (size_t)cb * S, dout, cb * S, 2 * C, (size_t)2 * C);
                ls_gemm(2 * C, NJ * F, cb * S, w->tA, (size_t)cb * S, w->ycols, (size_t)NJ * F, w->dV,
                        (size_t)NJ * F, c0 > 0);
                ls_gemm(cb * S, F, NJ * 2 * C, w->dcols, (size_t)NJ * 2 * C, w->Vr, (size_t)F,
                        w->dy + (size_t)c0 * S * F, (size_t)F, 0);
                continue;
            }
            cblas_sgemm(CblasRowMajor, CblasTrans, CblasNoTrans, 2 * C, NJ * F, cb * S, 1.0f, dout,
                        2 * C, w->ycols, NJ * F, c0 ? 1.0f : 0.0f, w->dV, NJ * F);
            cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, cb * S, F, NJ * 2 * C, 1.0f,
                        w->dcols, NJ * 2 * C, w->Vr, F, 0.0f, w->dy + (size_t)c0 * S * F, F);
        }
        poly_weights_backward(g + m->wd, w->dV, C, F, K);
    } else {
        memset(w->dh, 0, sizeof(float) * (size_t)B * T * F); /* du */
        ls_conv1d_backward(w->dh, g + m->wd, g + m->bd, w->dcols, w->dout, w->ucols,
                           m->ps.params + m->wd, B, T, F, C, K);
        ls_unpool_slot_backward(w->dy, w->dh, w->slot, B, S, F);
    }
    /* encoder backward: through the selected rows of the max pool and ReLU */
    memset(w->dh, 0, sizeof(float) * (size_t)B * T * F);
    for (size_t i = 0; i < (size_t)B * S; i++) {
        const float *d = w->dy + i * F;
        const uint8_t *a = w->arg + i * F;
        float *dh0 = w->dh + 2 * i * F;
        const float *h0 = w->h + 2 * i * F;
        for (int f = 0; f < F; f++) {
            size_t o = (size_t)a[f] * F + f;
            if (h0[o] > 0.0f) dh0[o] = d[f];
        }
    }
    for (int c0 = 0; c0 < B; c0 += CC) {
        int cb = B - c0 < CC ? B - c0 : CC;
        ls_im2col_time(w->xcols, w->xd + (size_t)c0 * T * C, cb, T, C, K);
        if (w->fast) {
            ls_transpose(w->tA, (size_t)cb * T, w->dh + (size_t)c0 * T * F, cb * T, F, (size_t)F);
            ls_gemm(F, K * C, cb * T, w->tA, (size_t)cb * T, w->xcols, (size_t)K * C, g + m->we,
                    (size_t)K * C, c0 > 0);
            continue;
        }
        cblas_sgemm(CblasRowMajor, CblasTrans, CblasNoTrans, F, K * C, cb * T, 1.0f,
                    w->dh + (size_t)c0 * T * F, F, w->xcols, K * C, c0 ? 1.0f : 0.0f, g + m->we,
                    K * C);
    }
    float *dbe = g + m->be;
    memset(dbe, 0, sizeof(float) * F);
    for (size_t rr = 0; rr < (size_t)B * T; rr++) {
        const float *d = w->dh + rr * F;
        for (int f = 0; f < F; f++) dbe[f] += d[f];
    }
    return loss;
}

int ls_convae_train(ls_convae *m, const float *x, int n, const ls_train_config *tc,
                    ls_progress_fn progress, void *user, float *history, ls_error *err)
{
    if (!m) return ls_error_set(err, LS_ERR_VALUE, "ls_convae_train: model is NULL");
    int rc = ls_train_config_check(tc, "ls_convae_train", err);
    if (rc) return rc;
    if (n < 1 || !x)
        return ls_error_set(err, LS_ERR_VALUE, "ls_convae_train: need n >= 1 windows, got %d", n);
    const ls_convae_config *c = &m->cfg;
    size_t TC = (size_t)c->window * c->channels;
    long bad = ls_first_nonfinite(x, (size_t)n * TC);
    if (bad >= 0)
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_convae_train: x[window %zu, frame %zu, channel %zu] is not finite",
                            (size_t)bad / TC, (size_t)bad % TC / c->channels,
                            (size_t)bad % c->channels);
    int B = tc->batch_size < n ? tc->batch_size : n;
    convae_work *wp = get_work(m, B);
    int *order = malloc(sizeof(int) * (size_t)n);
    if (!wp || !order) {
        free(order);
        return ls_error_set(err, LS_ERR_NOMEM, "ls_convae_train: cannot allocate working buffers");
    }
    convae_work w = *wp;
    if (history)
        for (int i = 0; i < tc->epochs; i++) history[i] = NAN;
    ls_set_threads(tc->threads);
    w.fast = tc->threads == 1 && ls_gemm_available(); /* as the VAE: see nn_gemm.h */
    ls_param_state_reset_adam(&m->ps, m->n_params);
    ls_adam opt = {tc->learning_rate, tc->beta1, tc->beta2, tc->eps, 0};
    ls_rng r;
    ls_rng_seed(&r, tc->seed);
    for (int i = 0; i < n; i++) order[i] = i;
    int steps = (n + B - 1) / B;
    long t = 0;
    for (int e = 0; e < tc->epochs && rc == LS_OK; e++) {
        ls_rng_shuffle(&r, order, n);
        double sum = 0.0;
        for (int s = 0; s < steps; s++) {
            int r0 = s * B, bsz = n - r0 < B ? n - r0 : B;
            ls_gather_rows(w.xb, x, order + r0, bsz, TC);
            double loss = train_step(m, &w, bsz, &r);
            if (!isfinite((float)loss)) {
                rc = ls_error_set(err, LS_ERR_NUMERIC,
                                  "ls_convae_train: epoch %d step %d: reconstruction loss is not "
                                  "finite; the weights of the last good step are kept",
                                  e, s);
                break;
            }
            /* the gradient must be finite, and without clipping small enough
             * that Adam's squares stay finite */
            double ss = ls_sumsq(m->ps.grads, m->n_params);
            if (!isfinite(ss) || (!(tc->grad_clip > 0.0f) && ss > 1e36)) {
                rc = ls_error_set(err, LS_ERR_NUMERIC,
                                  "ls_convae_train: epoch %d step %d: the gradient is not finite "
                                  "(loss %g); the weights of the last good step are kept",
                                  e, s, loss);
                break;
            }
            t++;
            float gs = ls_clip_scale(ss, tc->grad_clip);
            ls_adam_step sw = ls_adam_coeffs(&opt, t, gs, tc->weight_decay_l1);
            ls_adam_step sb = ls_adam_coeffs(&opt, t, gs, 0.0f);
            ls_adam_update(m->ps.params + m->we, m->ps.grads + m->we, m->ps.adam_m + m->we,
                           m->ps.adam_v + m->we, m->be - m->we, &sw);
            ls_adam_update(m->ps.params + m->be, m->ps.grads + m->be, m->ps.adam_m + m->be,
                           m->ps.adam_v + m->be, m->wd - m->be, &sb);
            ls_adam_update(m->ps.params + m->wd, m->ps.grads + m->wd, m->ps.adam_m + m->wd,
                           m->ps.adam_v + m->wd, m->bd - m->wd, &sw);
            ls_adam_update(m->ps.params + m->bd, m->ps.grads + m->bd, m->ps.adam_m + m->bd,
                           m->ps.adam_v + m->bd, m->n_params - m->bd, &sb);
            sum += loss * bsz;
            float lv = (float)loss;
            if (progress && progress(user, e, s, steps, &lv, 1)) {
                rc = ls_error_set(err, LS_ERR_CANCELLED,
                                  "ls_convae_train: cancelled at epoch %d step %d", e, s);
                break;
            }
        }
        if (rc != LS_OK) break;
        float mean = (float)(sum / n);
        if (history) history[e] = mean;
        if (progress && progress(user, e, steps, steps, &mean, 1))
            rc = ls_error_set(err, LS_ERR_CANCELLED, "ls_convae_train: cancelled after epoch %d",
                              e);
    }
    free(order);
    return rc;
}

/* ---- internal entry for tests: loss and gradient without dropout ---------------- */

double ls_convae_loss_grad(ls_convae *m, const float *x, int B, float *grads)
{
    return ls_convae_loss_grad_path(m, x, B, grads, 1);
}

double ls_convae_loss_grad_path(ls_convae *m, const float *x, int B, float *grads, int fast)
{
    convae_work *wp = get_work(m, B);
    if (!wp) return NAN;
    convae_work w = *wp;
    w.fast = fast && ls_gemm_available();
    float p = m->cfg.dropout;
    m->cfg.dropout = 0.0f;
    ls_rng r;
    ls_rng_seed(&r, 1);
    memcpy(w.xb, x, sizeof(float) * (size_t)B * m->cfg.window * m->cfg.channels);
    double loss = train_step(m, &w, B, &r);
    m->cfg.dropout = p;
    if (grads) memcpy(grads, m->ps.grads, sizeof(float) * m->n_params);
    return loss;
}
