/* nn_vae.c - the VAE over flattened feature maps and its style-conditioned
 * form (CVAE = the same training with an ls_style_target).
 *
 * Network (sizes from ls_vae_config):
 *   encoder  x[D] -> tanh(hidden[0]) -> ... -> tanh(hidden[n-1]) -> mu[L], logvar[L]
 *   z = mu + exp(logvar / 2) * eps,  eps ~ N(0, I)
 *   decoder  z[L] -> tanh(hidden[n-1]) -> ... -> tanh(hidden[0]) -> linear x[D]
 * Loss per batch of B:  0.5 * sum (x' - x)^2 / B  +  KL / B
 *   (+ CVAE: alpha * mean over the B posterior and P prior samples of
 *    || Gram(x' as [time, channels]) - target ||_F^2).
 *
 * Speed (this is the hot path of the project):
 *  - the first encoder layer's input gradient is never computed;
 *  - the backward pass runs in two stages.  Stage 1 computes every layer's
 *    activation gradient with this step's weights and checks that all
 *    weight gradients are certainly finite (a cheap bound, param_grads_safe).
 *    Stage 2 fuses Adam into the weight gradients: each layer's gradient is
 *    computed one cache-sized block (1 MB) at a time into a small workspace
 *    and that block of weights, m and v is updated at once, so the
 *    2 x 7680 x 512 weight gradients never travel to memory (measured +20-25%
 *    over storing the gradient and running Adam after).  With grad_clip > 0
 *    (the global norm is needed first) or when the bound fails, the whole
 *    gradient is stored, checked and then applied, so a bad step never
 *    touches the weights;
 *  - the style loss works from y T (one GEMM over the whole batch) and the
 *    small time x time matrices y y^T (ssyrk), see ls_gram_loss: 4.6 instead
 *    of 11.8 MFLOP per sample for the direct Gram and its gradient;
 *  - working buffers are kept with the model between calls;
 *  - with one thread on an AVX-512 CPU the products run through ls_gemm
 *    (nn_gemm.h: 2x OpenBLAS's pinned Haswell kernels on these 32-row
 *    shapes), and with precision AUTO/BF16 on an AVX512-BF16 CPU the two
 *    7680 x 512 layers multiply bf16-rounded operands with float32 sums
 *    (nn_bf16.h; weights, gradients and Adam state stay float32; the fused
 *    Adam writes the bf16 weight copies while each block is in L1).
 * Where the time goes (CVAE, batch 32, 1 thread, bf16, loaded machine):
 * Adam about 35 % (p, m and v of 8.2 M parameters read and written, ~200 MB
 * a step: memory-bound), the bf16 products about 30 %, float32 products
 * (small layers, style loss) 8 %, bf16 copies 8 %, tanh 5 %. */
#include "ls_nn.h"
#include "nn_convae.h"
#include "nn_bf16.h"
#include "nn_gemm.h"
#include "nn_layers.h"
#include "nn_train.h"
#include "nn_vae.h"

#include <cblas.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#ifdef __SSE2__
#include <emmintrin.h>
#endif

#define MAX_LAYERS (2 * LS_VAE_MAX_HIDDEN + 3)
#define CHUNK 256 /* rows per forward chunk in encode/decode/sample */
#ifndef BLOCK_FLOATS
#define BLOCK_FLOATS 262144 /* weight-gradient block of the fused update (1 MB; 64K-1M measured alike, 16K slower) */
#endif

typedef struct vae_layer {
    int in, out;
    size_t w, b; /* offsets into the parameter buffer */
} vae_layer;

struct ls_vae {
    ls_vae_config cfg;
    int n_layers;
    /* layer indices: encoder 0..n-1, mu n, logvar n+1, decoder n+2..2n+1, output 2n+2 */
    vae_layer layer[MAX_LAYERS];
    size_t n_params;
    ls_param_state ps; /* params, grads, Adam moments: one allocation each */
    /* training buffers, kept from one ls_vae_train call to the next
     * (allocated again when a call needs another batch shape) */
    struct vae_work *work;
    int work_B, work_P;
    size_t work_gws;
    /* mixed precision's bf16 copies and operands, kept between calls too
     * (fresh memory costs ~14 us a page in faults on these VMs: 24 MB of it
     * made a short training call slower than float32) */
    void *half_mem;
    size_t half_bytes;
};

/* ---- creation ------------------------------------------------------------ */

void ls_vae_config_default(ls_vae_config *cfg)
{
    if (!cfg) return;
    memset(cfg, 0, sizeof *cfg);
    cfg->input_dim = 7680;
    cfg->n_hidden = 3;
    cfg->hidden[0] = 512;
    cfg->hidden[1] = 256;
    cfg->hidden[2] = 128;
    cfg->latent = 32;
}

static int check_config(const ls_vae_config *c, ls_error *err)
{
    if (!c) return ls_error_set(err, LS_ERR_VALUE, "ls_vae_create: config is NULL");
    if (c->input_dim < 1 || c->input_dim > (1 << 24))
        return ls_error_set(err, LS_ERR_VALUE, "ls_vae_create: input_dim must be in 1..%d, got %d",
                            1 << 24, c->input_dim);
    if (c->n_hidden < 1 || c->n_hidden > LS_VAE_MAX_HIDDEN)
        return ls_error_set(err, LS_ERR_VALUE, "ls_vae_create: n_hidden must be in 1..%d, got %d",
                            LS_VAE_MAX_HIDDEN, c->n_hidden);
    for (int i = 0; i < c->n_hidden; i++)
        if (c->hidden[i] < 1 || c->hidden[i] > (1 << 16))
            return ls_error_set(err, LS_ERR_VALUE,
                                "ls_vae_create: hidden[%d] must be in 1..%d, got %d", i, 1 << 16,
                                c->hidden[i]);
    if (c->latent < 1 || c->latent > (1 << 16))
        return ls_error_set(err, LS_ERR_VALUE, "ls_vae_create: latent must be in 1..%d, got %d",
                            1 << 16, c->latent);
    return LS_OK;
}

static void build_layers(ls_vae *m)
{
    const ls_vae_config *c = &m->cfg;
    int n = c->n_hidden, k = 0;
    size_t off = 0;
    int prev = c->input_dim;
    for (int i = 0; i < n; i++) {
        m->layer[k++] = (vae_layer){prev, c->hidden[i], 0, 0};
        prev = c->hidden[i];
    }
    m->layer[k++] = (vae_layer){prev, c->latent, 0, 0};
    m->layer[k++] = (vae_layer){prev, c->latent, 0, 0};
    prev = c->latent;
    for (int i = n - 1; i >= 0; i--) {
        m->layer[k++] = (vae_layer){prev, c->hidden[i], 0, 0};
        prev = c->hidden[i];
    }
    m->layer[k++] = (vae_layer){prev, c->input_dim, 0, 0};
    m->n_layers = k;
    for (int i = 0; i < k; i++) {
        m->layer[i].w = off;
        off += (size_t)m->layer[i].in * m->layer[i].out;
        m->layer[i].b = off;
        off += (size_t)m->layer[i].out;
    }
    m->n_params = off;
}

int ls_vae_create(ls_vae **out, const ls_vae_config *cfg, uint64_t seed, ls_error *err)
{
    if (!out) return ls_error_set(err, LS_ERR_VALUE, "ls_vae_create: out is NULL");
    *out = NULL;
    int rc = check_config(cfg, err);
    if (rc) return rc;
    ls_vae *m = calloc(1, sizeof *m);
    if (!m) return ls_error_set(err, LS_ERR_NOMEM, "ls_vae_create: out of memory");
    m->cfg = *cfg;
    for (int i = cfg->n_hidden; i < LS_VAE_MAX_HIDDEN; i++) m->cfg.hidden[i] = 0;
    build_layers(m);
    if (ls_param_state_alloc(&m->ps, m->n_params) != LS_OK) {
        size_t np = m->n_params;
        ls_vae_free(m);
        return ls_error_set(err, LS_ERR_NOMEM, "ls_vae_create: cannot allocate %zu parameters",
                            np);
    }
    ls_rng r;
    ls_rng_seed(&r, seed);
    for (int i = 0; i < m->n_layers; i++) {
        vae_layer *l = &m->layer[i];
        ls_xavier_init(m->ps.params + l->w, l->out, l->in, l->in, l->out, &r);
    }
    *out = m;
    return LS_OK;
}

static void work_free(struct vae_work *w);

void ls_vae_free(ls_vae *m)
{
    if (!m) return;
    work_free(m->work);
    free(m->half_mem);
    ls_param_state_free(&m->ps);
    free(m);
}

const ls_vae_config *ls_vae_get_config(const ls_vae *m) { return m ? &m->cfg : NULL; }
size_t ls_vae_num_params(const ls_vae *m) { return m ? m->n_params : 0; }
float *ls_vae_params(ls_vae *m) { return m ? m->ps.params : NULL; }

static int same_config(const ls_vae_config *a, const ls_vae_config *b)
{
    if (a->input_dim != b->input_dim || a->n_hidden != b->n_hidden || a->latent != b->latent)
        return 0;
    for (int i = 0; i < a->n_hidden; i++)
        if (a->hidden[i] != b->hidden[i]) return 0;
    return 1;
}

int ls_vae_copy_params(ls_vae *dst, const ls_vae *src, ls_error *err)
{
    if (!dst || !src) return ls_error_set(err, LS_ERR_VALUE, "ls_vae_copy_params: NULL model");
    if (!same_config(&dst->cfg, &src->cfg))
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_vae_copy_params: the models' configurations differ");
    if (dst != src) memcpy(dst->ps.params, src->ps.params, sizeof(float) * dst->n_params);
    return LS_OK;
}

/* ---- forward helpers ------------------------------------------------------- */

static void tanh_inplace(float *x, size_t n)
{
    for (size_t i = 0; i < n; i++) x[i] = tanhf(x[i]);
}

/* Scratch of the training path's own matrix products, or NULL for OpenBLAS:
 * two buffers of max(width) x rows floats for ls_gemm's transposes, and for
 * mixed precision (nn_bf16.h) the bf16 copies of the wide layers' weights
 * (NULL for the other layers, which stay float32) and the packed operands. */
typedef struct fast_ws {
    float *ta, *tb;
    uint16_t *wh[MAX_LAYERS]; /* bf16 W [out, in] (weights as the A operand) */
    uint32_t *wp[MAX_LAYERS]; /* W in row pairs [out/2, in] (for dx = dy W) */
    uint32_t *bx;             /* packed B operand: max(width) x (R + 2) words */
    uint16_t *ah;             /* bf16 A operand: max(width) x (R + 2) values */
} fast_ws;

/* A layer trained with bf16 products: 1 M weights or more (the two 7680 x 512
 * layers at the paper's sizes; small layers gain nothing), even sizes (pair
 * layouts) and rows that fit the fused update's block. */
static int layer_is_wide(int in, int out)
{
    return (size_t)in * (size_t)out >= ((size_t)1 << 20) && in % 2 == 0 && out % 2 == 0 &&
           in <= BLOCK_FLOATS / 2;
}

/* y [rows, out] = x W^T + b.  Fast path: y^T = W x^T with ls_gemm (W's rows
 * are contiguous, x^T is small), then transposed back with the bias. */
static void layer_forward(const ls_vae *m, int li, float *y, const float *x, int rows,
                          const fast_ws *f)
{
    const vae_layer *l = &m->layer[li];
    const float *W = m->ps.params + l->w, *b = m->ps.params + l->b;
    if (!f) {
        ls_dense_forward(y, x, W, b, rows, l->in, l->out);
        return;
    }
    if (f->wh[li]) {
        /* bf16: y^T = W_bf16 x^T with x^T in pairs of its columns */
        ls_bf16_pack_col_pairs(f->bx, (size_t)rows, x, rows, l->in, (size_t)l->in);
        ls_gemm_bf16(l->out, rows, l->in / 2, f->wh[li], (size_t)l->in, f->bx, (size_t)rows, f->tb,
                     (size_t)rows, 0);
    } else {
        ls_transpose(f->ta, (size_t)rows, x, rows, l->in, (size_t)l->in);
        ls_gemm(l->out, rows, l->in, W, (size_t)l->in, f->ta, (size_t)rows, f->tb, (size_t)rows, 0);
    }
    for (int r = 0; r < rows; r++) {
        float *yr = y + (size_t)r * l->out;
        for (int j = 0; j < l->out; j++) yr[j] = f->tb[(size_t)j * rows + r] + b[j];
    }
}

/* Decoder forward on rows latents z; act[j] receive the hidden activations
 * and out the output. */
static void decoder_forward(const ls_vae *m, const float *z, int rows, float **act, float *out,
                            const fast_ws *f)
{
    int n = m->cfg.n_hidden;
    const float *x = z;
    for (int j = 0; j < n; j++) {
        int li = n + 2 + j;
        layer_forward(m, li, act[j], x, rows, f);
        tanh_inplace(act[j], (size_t)rows * m->layer[li].out);
        x = act[j];
    }
    layer_forward(m, 2 * n + 2, out, x, rows, f);
}

static void encoder_forward(const ls_vae *m, const float *x, int rows, float **act, float *mu,
                            float *logvar, const fast_ws *f)
{
    int n = m->cfg.n_hidden;
    for (int i = 0; i < n; i++) {
        layer_forward(m, i, act[i], x, rows, f);
        tanh_inplace(act[i], (size_t)rows * m->layer[i].out);
        x = act[i];
    }
    layer_forward(m, n, mu, x, rows, f);
    if (logvar) layer_forward(m, n + 1, logvar, x, rows, f);
}

/* Decoder hidden layers only: act[n-1] receives the last hidden layer. */
static void decoder_hidden(const ls_vae *m, const float *z, int rows, float **act)
{
    int n = m->cfg.n_hidden;
    const float *x = z;
    for (int j = 0; j < n; j++) {
        int li = n + 2 + j;
        layer_forward(m, li, act[j], x, rows, NULL);
        tanh_inplace(act[j], (size_t)rows * m->layer[li].out);
        x = act[j];
    }
}

/* ---- inference --------------------------------------------------------------- */

static int max_width(const ls_vae *m)
{
    int w = m->cfg.latent;
    for (int i = 0; i < m->cfg.n_hidden; i++)
        if (m->cfg.hidden[i] > w) w = m->cfg.hidden[i];
    return w;
}

static int check_io(const void *m, const void *a, const void *b, int n, int threads,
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

int ls_vae_encode(const ls_vae *m, const float *x, int n, float *mu, float *logvar, int threads,
                  ls_error *err)
{
    int rc = check_io(m, x, mu, n, threads, "ls_vae_encode", err);
    if (rc) return rc;
    ls_set_threads(threads);
    int n_h = m->cfg.n_hidden, L = m->cfg.latent, D = m->cfg.input_dim;
    float *buf = malloc(sizeof(float) * (size_t)CHUNK * m->cfg.n_hidden * max_width(m));
    if (!buf) return ls_error_set(err, LS_ERR_NOMEM, "ls_vae_encode: out of memory");
    float *act[LS_VAE_MAX_HIDDEN];
    for (int i = 0; i < n_h; i++) act[i] = buf + (size_t)i * CHUNK * max_width(m);
    for (int r0 = 0; r0 < n; r0 += CHUNK) {
        int rows = n - r0 < CHUNK ? n - r0 : CHUNK;
        encoder_forward(m, x + (size_t)r0 * D, rows, act, mu + (size_t)r0 * L,
                        logvar ? logvar + (size_t)r0 * L : NULL, NULL);
    }
    free(buf);
    return LS_OK;
}

/* Decode n latents; when seed_rng is given, the latents are drawn from it
 * chunk by chunk instead of read from z. */
static int decode_rows(const ls_vae *m, const float *z, ls_rng *seed_rng, int n, float *x,
                       const char *who, ls_error *err)
{
    int n_h = m->cfg.n_hidden, L = m->cfg.latent, D = m->cfg.input_dim, W = max_width(m);
    float *buf = malloc(sizeof(float) * ((size_t)CHUNK * n_h * W + (size_t)CHUNK * L));
    if (!buf) return ls_error_set(err, LS_ERR_NOMEM, "%s: out of memory", who);
    float *act[LS_VAE_MAX_HIDDEN];
    for (int i = 0; i < n_h; i++) act[i] = buf + (size_t)i * CHUNK * W;
    float *zb = buf + (size_t)CHUNK * n_h * W;
    for (int r0 = 0; r0 < n; r0 += CHUNK) {
        int rows = n - r0 < CHUNK ? n - r0 : CHUNK;
        const float *zr = z ? z + (size_t)r0 * L : zb;
        if (seed_rng) ls_rng_normal_fill(seed_rng, zb, (size_t)rows * L);
        decoder_forward(m, zr, rows, act, x + (size_t)r0 * D, NULL);
    }
    free(buf);
    return LS_OK;
}

int ls_vae_decode(const ls_vae *m, const float *z, int n, float *x, int threads, ls_error *err)
{
    int rc = check_io(m, z, x, n, threads, "ls_vae_decode", err);
    if (rc) return rc;
    ls_set_threads(threads);
    return decode_rows(m, z, NULL, n, x, "ls_vae_decode", err);
}

int ls_vae_sample(const ls_vae *m, int n, uint64_t seed, float *x, int threads, ls_error *err)
{
    int rc = check_io(m, x, x, n, threads, "ls_vae_sample", err);
    if (rc) return rc;
    ls_set_threads(threads);
    ls_rng r;
    ls_rng_seed(&r, seed);
    return decode_rows(m, NULL, &r, n, x, "ls_vae_sample", err);
}

/* ---- training ---------------------------------------------------------------- */

struct vae_work {
    int B, R; /* batch rows, rows through the decoder (B + prior samples) */
    float *xb;
    float *enc[LS_VAE_MAX_HIDDEN], *mu, *lv, *eps, *z;
    float *dec[LS_VAE_MAX_HIDDEN], *out;
    float *g_out, *g_dec[LS_VAE_MAX_HIDDEN], *g_z, *g_mu, *g_lv, *g_enc[LS_VAE_MAX_HIDDEN];
    float *gram_ws, *block;
    int fast;    /* 1: products through ls_gemm (AVX-512, one thread) */
    fast_ws fws; /* its transposes: 2 x max(width) x R floats */
    float *dyt;  /* a layer's output gradient transposed: max(width) x R */
    float *mem;
};
typedef struct vae_work vae_work;
#define FWS(w) ((w)->fast ? &(w)->fws : NULL)

static int work_alloc(vae_work *w, const ls_vae *m, int B, int P, size_t gws)
{
    const ls_vae_config *c = &m->cfg;
    int n_h = c->n_hidden, L = c->latent, D = c->input_dim, R = B + P;
    size_t bias_room = (size_t)(D > max_width(m) ? D : max_width(m));
    size_t total = (size_t)B * D + 4 * (size_t)R * L + 2 * (size_t)R * D + BLOCK_FLOATS +
                   bias_room + 3 * (size_t)B * L;
    for (int i = 0; i < n_h; i++) total += 2 * (size_t)B * c->hidden[i] + 2 * (size_t)R * c->hidden[i];
    total += gws;
    size_t wide = (size_t)(D > max_width(m) ? D : max_width(m)) * (size_t)R;
    total += 3 * wide;
    memset(w, 0, sizeof *w);
    w->B = B;
    w->R = R;
    w->mem = malloc(sizeof(float) * total);
    if (!w->mem) return LS_ERR_NOMEM;
    float *p = w->mem;
#define TAKE(ptr, count) (ptr = p, p += (count))
    TAKE(w->xb, (size_t)B * D);
    TAKE(w->mu, (size_t)B * L);
    TAKE(w->lv, (size_t)B * L);
    TAKE(w->eps, (size_t)R * L);
    TAKE(w->z, (size_t)R * L);
    TAKE(w->g_z, (size_t)R * L);
    TAKE(w->g_mu, (size_t)R * L);
    TAKE(w->g_lv, (size_t)B * L);
    TAKE(w->out, (size_t)R * D);
    TAKE(w->g_out, (size_t)R * D);
    for (int i = 0; i < n_h; i++) {
        TAKE(w->enc[i], (size_t)B * c->hidden[i]);
        TAKE(w->g_enc[i], (size_t)B * c->hidden[i]);
        /* decoder layer j has width hidden[n_h - 1 - j] */
        TAKE(w->dec[i], (size_t)R * c->hidden[n_h - 1 - i]);
        TAKE(w->g_dec[i], (size_t)R * c->hidden[n_h - 1 - i]);
    }
    TAKE(w->block, BLOCK_FLOATS + bias_room);
    if (gws) TAKE(w->gram_ws, gws);
    TAKE(w->fws.ta, wide);
    TAKE(w->fws.tb, wide);
    TAKE(w->dyt, wide);
#undef TAKE
    return LS_OK;
}

static void work_free(vae_work *w)
{
    if (w) free(w->mem);
    free(w);
}

/* The model's training buffers for batches of B rows plus P prior rows and
 * a Gram workspace of gws floats (0 without style). */
static vae_work *get_work(ls_vae *m, int B, int P, size_t gws)
{
    if (m->work && m->work_B == B && m->work_P == P && m->work_gws >= gws) return m->work;
    work_free(m->work);
    m->work = NULL;
    vae_work *w = malloc(sizeof *w);
    if (!w) return NULL;
    if (work_alloc(w, m, B, P, gws)) {
        free(w);
        return NULL;
    }
    m->work = w;
    m->work_B = B;
    m->work_P = P;
    m->work_gws = gws;
    return w;
}

/* How a layer's parameter gradient is consumed. */
typedef struct grad_sink {
    int fused;            /* 1: Adam per block now; 0: store in m->ps.grads */
    ls_adam_step step;    /* for fused */
} grad_sink;

/* The operands of a layer's weight-gradient product dW = dy^T x, prepared
 * once per layer and step for the path in use. */
typedef struct dw_ops {
    int kind; /* 0 OpenBLAS, 1 ls_gemm (float32), 2 ls_gemm_bf16 */
    const float *dy, *x, *dyt;
    const uint16_t *ah; /* bf16 dy^T [out, rows rounded up to even] */
    const uint32_t *bx; /* x in row pairs [rows / 2, in] */
    int rows, out, in;
} dw_ops;

/* C [nr, nc] (row stride ldc) = rows r0.. and columns c0.. of dW. */
static void dw_block(const dw_ops *o, int r0, int nr, int c0, int nc, float *C, size_t ldc)
{
    int rows = o->rows, r2 = (rows + 1) & ~1;
    if (o->kind == 2)
        ls_gemm_bf16(nr, nc, r2 / 2, o->ah + (size_t)r0 * r2, (size_t)r2, o->bx + c0, (size_t)o->in, C,
                     ldc, 0);
    else if (o->kind == 1)
        ls_gemm(nr, nc, rows, o->dyt + (size_t)r0 * rows, (size_t)rows, o->x + c0, (size_t)o->in, C,
                ldc, 0);
    else
        cblas_sgemm(CblasRowMajor, CblasTrans, CblasNoTrans, nr, nc, rows, 1.0f, o->dy + r0, o->out,
                    o->x + c0, o->in, 0.0f, C, (int)ldc);
}

/* After an update of W's rows r0.. (nr) and columns c0.. (nc): the bf16
 * copies of that part (nr even, r0 even, for the pair layout). */
static void refresh_half(const ls_vae *m, const fast_ws *f, int li, int r0, int nr, int c0, int nc)
{
    if (!f || !f->wh[li]) return;
    const vae_layer *l = &m->layer[li];
    const float *W = m->ps.params + l->w;
    size_t in = (size_t)l->in;
    for (int r = r0; r < r0 + nr; r++) ls_bf16_convert(f->wh[li] + r * in + c0, W + r * in + c0, (size_t)nc);
    if (f->wp[li])
        ls_bf16_pack_row_pairs(f->wp[li] + (size_t)(r0 / 2) * in + c0, in, W + r0 * in + c0, nr, nc, in);
}

/* Adam on the block of layer li's W at rows r0.. (nr), columns c0.. (nc),
 * gradient g [nr, nc] (row stride ldg), with the bf16 copies of the block
 * written row pair by row pair while the new weights are still in L1
 * (converting afterwards read them back from memory: 8% of a step). */
static void adam_block(ls_vae *m, const fast_ws *f, int li, int r0, int nr, int c0, int nc,
                       const float *g, size_t ldg, const ls_adam_step *st)
{
    const vae_layer *l = &m->layer[li];
    size_t in = (size_t)l->in, off = l->w + (size_t)r0 * in + c0;
    float *p = m->ps.params + off, *am = m->ps.adam_m + off, *av = m->ps.adam_v + off;
    if (!f || !f->wh[li]) {
        ls_adam_update_2d(p, g, am, av, nr, nc, (int)in, (int)ldg, st);
        return;
    }
    for (int r = 0; r < nr; r += 2) {
        int k = nr - r < 2 ? nr - r : 2;
        ls_adam_update_2d(p + r * in, g + r * ldg, am + r * in, av + r * in, k, nc, (int)in,
                          (int)ldg, st);
        refresh_half(m, f, li, r0 + r, k, c0, nc);
    }
}

/* Parameter gradients of dense layer li from dy [rows, out] (pre-activation
 * gradient) and its input x [rows, in], into the sink.  Fused: W is visited
 * one cache-sized block at a time (rows, or columns for a wide layer): the
 * block's gradient goes to the small workspace and its Adam update follows
 * at once, so the weight gradient never travels to memory.  f selects the
 * products (NULL: OpenBLAS; its bf16 copies of this layer: mixed precision,
 * refreshed here after each block's update). */
static void layer_param_grads(ls_vae *m, int li, const float *dy, const float *x, int rows,
                              float *block, const grad_sink *sink, const fast_ws *f, float *dyt)
{
    const vae_layer *l = &m->layer[li];
    int in = l->in, out = l->out;
    dw_ops o = {f ? (f->wh[li] ? 2 : 1) : 0, dy, x, dyt, NULL, NULL, rows, out, in};
    if (o.kind == 2) {
        int r2 = (rows + 1) & ~1;
        ls_bf16_transpose(f->ah, (size_t)r2, dy, rows, out, (size_t)out, r2);
        ls_bf16_pack_row_pairs(f->bx, (size_t)in, x, rows, in, (size_t)in);
        o.ah = f->ah;
        o.bx = f->bx;
    } else if (o.kind == 1) {
        ls_transpose(dyt, (size_t)rows, dy, rows, out, (size_t)out);
    }
    float *gb = sink->fused ? block + BLOCK_FLOATS : m->ps.grads + l->b;
    memset(gb, 0, sizeof(float) * out);
    for (int r = 0; r < rows; r++) {
        const float *d = dy + (size_t)r * out;
        for (int j = 0; j < out; j++) gb[j] += d[j];
    }
    if (!sink->fused) {
        dw_block(&o, 0, out, 0, in, m->ps.grads + l->w, (size_t)in);
        return;
    }
    ls_adam_step bs = sink->step;
    bs.l1 = 0.0f; /* no penalty on biases */
    ls_adam_update(m->ps.params + l->b, gb, m->ps.adam_m + l->b, m->ps.adam_v + l->b, (size_t)out, &bs);
    /* row blocks keep p, m and v of a block contiguous, so Adam streams them;
     * column blocks (a wide W with few rows, OpenBLAS only: its products
     * prefer them) read 2 KB pieces of 512 rows and ran 10-15 % slower here */
    if (in <= BLOCK_FLOATS && (f || out >= in || out * 8 > BLOCK_FLOATS)) {
        int rb = BLOCK_FLOATS / in;
        if (rb > 1) rb &= ~1; /* even: whole row pairs for the bf16 pair layout */
        for (int r0 = 0; r0 < out; r0 += rb) {
            int nr = out - r0 < rb ? out - r0 : rb;
            dw_block(&o, r0, nr, 0, in, block, (size_t)in);
            adam_block(m, f, li, r0, nr, 0, in, block, (size_t)in, &sink->step);
        }
    } else if (out * 8 <= BLOCK_FLOATS) {
        /* column blocks of a wide W (the first encoder layer) */
        int cb = BLOCK_FLOATS / out;
        for (int c0 = 0; c0 < in; c0 += cb) {
            int nc = in - c0 < cb ? in - c0 : cb;
            dw_block(&o, 0, out, c0, nc, block, (size_t)nc);
            adam_block(m, f, li, 0, out, c0, nc, block, (size_t)nc, &sink->step);
        }
    } else {
        /* rows longer than the workspace: one row, column chunks at a time
         * (never a bf16 layer: layer_is_wide) */
        for (int r0 = 0; r0 < out; r0++)
            for (int c0 = 0; c0 < in; c0 += BLOCK_FLOATS) {
                int nc = in - c0 < BLOCK_FLOATS ? in - c0 : BLOCK_FLOATS;
                dw_block(&o, r0, 1, c0, nc, block, (size_t)nc);
                size_t off = l->w + (size_t)r0 * in + c0;
                ls_adam_update(m->ps.params + off, block, m->ps.adam_m + off, m->ps.adam_v + off,
                               (size_t)nc, &sink->step);
            }
    }
}

/* dx [rows, in] = (or += when acc) dy [rows, out] W of layer li. */
static void layer_input_grad(const ls_vae *m, int li, const float *dy, int rows, float *dx,
                             int acc, const fast_ws *f)
{
    const vae_layer *l = &m->layer[li];
    if (f && f->wp[li]) {
        ls_bf16_convert(f->ah, dy, (size_t)rows * l->out);
        ls_gemm_bf16(rows, l->in, l->out / 2, f->ah, (size_t)l->out, f->wp[li], (size_t)l->in, dx,
                     (size_t)l->in, acc);
        return;
    }
    if (f) {
        ls_gemm(rows, l->in, l->out, dy, (size_t)l->out, m->ps.params + l->w, (size_t)l->in, dx,
                (size_t)l->in, acc);
        return;
    }
    cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, rows, l->in, l->out, 1.0f, dy, l->out,
                m->ps.params + l->w, l->in, acc ? 1.0f : 0.0f, dx, l->in);
}

static void tanh_grad_inplace(float *g, const float *y, size_t n)
{
    for (size_t i = 0; i < n; i++) g[i] *= 1.0f - y[i] * y[i];
}

typedef struct step_losses {
    double total, rec, kl, style;
} step_losses;

/* Forward and loss of one batch (w->xb filled, B rows; eps drawn from r, or
 * given).  Fills the gradient of the loss w.r.t. the output in w->g_out and
 * the KL part of the gradients w.r.t. mu and logvar. */
static step_losses batch_forward(ls_vae *m, vae_work *w, int B, int P,
                                 const ls_style_target *style, ls_rng *r, const float *eps)
{
    const ls_vae_config *c = &m->cfg;
    int L = c->latent, D = c->input_dim, R = B + P;
    step_losses s = {0, 0, 0, 0};
    encoder_forward(m, w->xb, B, w->enc, w->mu, w->lv, FWS(w));
    if (eps) memcpy(w->eps, eps, sizeof(float) * (size_t)R * L);
    else ls_rng_normal_fill(r, w->eps, (size_t)R * L);
    for (size_t i = 0; i < (size_t)B * L; i++)
        w->z[i] = w->mu[i] + expf(0.5f * w->lv[i]) * w->eps[i];
    memcpy(w->z + (size_t)B * L, w->eps + (size_t)B * L, sizeof(float) * (size_t)P * L);
    decoder_forward(m, w->z, R, w->dec, w->out, FWS(w));
    memset(w->g_out, 0, sizeof(float) * (size_t)R * D);
    s.rec = ls_mse_loss(w->g_out, w->out, w->xb, B, (size_t)D, 1.0f);
    memset(w->g_mu, 0, sizeof(float) * (size_t)B * L);
    memset(w->g_lv, 0, sizeof(float) * (size_t)B * L);
    s.kl = ls_kl_loss(w->g_mu, w->g_lv, w->mu, w->lv, B, L, 1.0f);
    if (style)
        s.style = (style->batch_mean ? ls_gram_batch_loss : ls_gram_loss)(
            w->g_out, w->out, style->gram, style->alpha, R, style->time, style->channels,
            w->gram_ws);
    s.total = s.rec + s.kl + s.style;
    return s;
}

/* The pre-activation gradient, input and row count of layer li (valid after
 * backward_activations). */
static void layer_io(const ls_vae *m, const vae_work *w, int li, const float **dy,
                     const float **x, int *rows)
{
    int n = m->cfg.n_hidden;
    if (li < n) {
        *dy = w->g_enc[li];
        *x = li == 0 ? w->xb : w->enc[li - 1];
        *rows = w->B;
    } else if (li <= n + 1) {
        *dy = li == n ? w->g_mu : w->g_lv;
        *x = w->enc[n - 1];
        *rows = w->B;
    } else {
        int j = li - n - 2;
        *dy = j == n ? w->g_out : w->g_dec[j];
        *x = j == 0 ? w->z : w->dec[j - 1];
        *rows = w->R;
    }
}

/* Stage 1 of the backward pass: every layer's pre-activation gradient, with
 * the weights of this step (none is updated yet).  The first encoder
 * layer's input gradient is never computed. */
static void backward_activations(ls_vae *m, vae_work *w, int B)
{
    const ls_vae_config *c = &m->cfg;
    int n = c->n_hidden, L = c->latent, R = w->R;
    const float *dy = w->g_out;
    for (int j = n; j >= 0; j--) {
        int li = n + 2 + j;
        float *dx = j == 0 ? w->g_z : w->g_dec[j - 1];
        layer_input_grad(m, li, dy, j == 0 ? B : R, dx, 0, FWS(w));
        if (j > 0) tanh_grad_inplace(dx, w->dec[j - 1], (size_t)R * m->layer[li].in);
        dy = dx;
    }
    /* reparameterisation: z = mu + exp(lv/2) eps */
    for (size_t i = 0; i < (size_t)B * L; i++) {
        float gz = w->g_z[i];
        w->g_mu[i] += gz;
        w->g_lv[i] += gz * w->eps[i] * 0.5f * expf(0.5f * w->lv[i]);
    }
    float *gh = w->g_enc[n - 1];
    layer_input_grad(m, n, w->g_mu, B, gh, 0, FWS(w));
    layer_input_grad(m, n + 1, w->g_lv, B, gh, 1, FWS(w));
    tanh_grad_inplace(gh, w->enc[n - 1], (size_t)B * c->hidden[n - 1]);
    for (int i = n - 1; i >= 1; i--) {
        layer_input_grad(m, i, w->g_enc[i], B, w->g_enc[i - 1], 0, FWS(w));
        tanh_grad_inplace(w->g_enc[i - 1], w->enc[i - 1], (size_t)B * c->hidden[i - 1]);
    }
}

/* max |x| over n values; NaN when any value is NaN. */
static float max_abs(const float *x, size_t n)
{
    size_t i = 0;
    float mx = 0.0f;
    int nan = 0;
#ifdef __SSE2__
    const __m128 sign = _mm_set1_ps(-0.0f);
    __m128 acc = _mm_setzero_ps(), bad = _mm_setzero_ps();
    for (; i + 4 <= n; i += 4) {
        __m128 v = _mm_loadu_ps(x + i);
        acc = _mm_max_ps(acc, _mm_andnot_ps(sign, v));
        bad = _mm_or_ps(bad, _mm_cmpunord_ps(v, v));
    }
    float a4[4];
    _mm_storeu_ps(a4, acc);
    for (int k = 0; k < 4; k++) mx = a4[k] > mx ? a4[k] : mx;
    nan = _mm_movemask_ps(bad) != 0;
#endif
    for (; i < n; i++) {
        float a = fabsf(x[i]);
        if (a != a) nan = 1;
        else if (a > mx) mx = a;
    }
    return nan ? NAN : mx;
}

/* True when every parameter gradient is certainly finite with a finite
 * square: |dW_ij| <= rows * max|dy| * max|x| <= 1e18 for every layer.
 * x_max is max |x| of the training data (the first layer's input). */
static int param_grads_safe(const ls_vae *m, const vae_work *w, float x_max)
{
    for (int li = 0; li < m->n_layers; li++) {
        const float *dy, *x;
        int rows;
        layer_io(m, w, li, &dy, &x, &rows);
        double gy = max_abs(dy, (size_t)rows * m->layer[li].out);
        /* inputs of every layer but the first and the decoder's first are
         * tanh outputs, bounded by 1 */
        int n = m->cfg.n_hidden;
        double gx = li == 0 ? x_max
                    : li == n + 2 ? max_abs(x, (size_t)rows * m->layer[li].in)
                                  : 1.0;
        if (!(rows * gy * (gx > 1.0 ? gx : 1.0) <= 1e18)) return 0;
    }
    return 1;
}

/* Backward pass and Adam step t.  Returns LS_OK, or LS_ERR_NUMERIC (nothing
 * updated) when the gradient is not finite (or, without clipping, so large
 * that its square overflows). */
static int batch_backward_update(ls_vae *m, vae_work *w, int B, const ls_adam *opt, long t,
                                 float clip, float x_max)
{
    backward_activations(m, w, B);
    grad_sink sink;
    sink.fused = !(clip > 0.0f) && param_grads_safe(m, w, x_max);
    sink.step = ls_adam_coeffs(opt, t, 1.0f, 0.0f);
    for (int li = m->n_layers - 1; li >= 0; li--) {
        const float *dy, *x;
        int rows;
        layer_io(m, w, li, &dy, &x, &rows);
        layer_param_grads(m, li, dy, x, rows, w->block, &sink, FWS(w), w->dyt);
    }
    if (sink.fused) return LS_OK;
    double ss = ls_sumsq(m->ps.grads, m->n_params);
    if (!isfinite(ss) || (!(clip > 0.0f) && ss > 1e36)) return LS_ERR_NUMERIC;
    ls_adam_step st = ls_adam_coeffs(opt, t, ls_clip_scale(ss, clip), 0.0f);
    ls_adam_update(m->ps.params, m->ps.grads, m->ps.adam_m, m->ps.adam_v, m->n_params, &st);
    for (int li = 0; li < m->n_layers; li++)
        refresh_half(m, FWS(w), li, 0, m->layer[li].out, 0, m->layer[li].in);
    return LS_OK;
}

/* Mixed precision for this training call: the bf16 weight copies of the
 * wide layers (made from the current weights) and the packed operands, in
 * one allocation kept with the model (m->half_mem).  LS_ERR_NOMEM on failure. */
static int half_alloc(ls_vae *m, vae_work *w)
{
    size_t maxw = (size_t)(m->cfg.input_dim > max_width(m) ? m->cfg.input_dim : max_width(m));
    size_t r2 = (size_t)w->R + 2, words = maxw * r2, halves = maxw * r2;
    for (int li = 0; li < m->n_layers; li++) {
        const vae_layer *l = &m->layer[li];
        if (!layer_is_wide(l->in, l->out)) continue;
        halves += (size_t)l->in * l->out;
        if (li > 0) words += (size_t)l->in * l->out / 2;
    }
    size_t bytes = sizeof(uint32_t) * words + sizeof(uint16_t) * halves;
    if (m->half_bytes < bytes) {
        free(m->half_mem);
        m->half_bytes = 0;
        m->half_mem = malloc(bytes);
        if (!m->half_mem) return LS_ERR_NOMEM;
        m->half_bytes = bytes;
    }
    uint32_t *p = m->half_mem;
    w->fws.bx = p;
    p += maxw * r2;
    for (int li = 0; li < m->n_layers; li++) {
        const vae_layer *l = &m->layer[li];
        if (!layer_is_wide(l->in, l->out) || li == 0) continue;
        w->fws.wp[li] = p;
        p += (size_t)l->in * l->out / 2;
    }
    uint16_t *h = (uint16_t *)(void *)p;
    w->fws.ah = h;
    h += maxw * r2;
    for (int li = 0; li < m->n_layers; li++) {
        const vae_layer *l = &m->layer[li];
        if (!layer_is_wide(l->in, l->out)) continue;
        w->fws.wh[li] = h;
        h += (size_t)l->in * l->out;
        refresh_half(m, &w->fws, li, 0, l->out, 0, l->in);
    }
    return LS_OK;
}

int ls_vae_bf16_available(void) { return ls_gemm_available() && ls_bf16_available(); }

/* Whether this call trains the wide layers with bf16 products. */
static int use_half(const ls_train_config *tc)
{
    if (tc->precision == LS_PRECISION_FP32 || tc->threads != 1 || !ls_gemm_available()) return 0;
    return ls_bf16_available();
}

static int check_style(const ls_vae *m, const ls_style_target *s, ls_error *err)
{
    if (!s) return LS_OK;
    if (!s->gram) return ls_error_set(err, LS_ERR_VALUE, "ls_vae_train: style->gram is NULL");
    if (s->time < 1 || s->channels < 1 || (long)s->time * s->channels != m->cfg.input_dim)
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_vae_train: style time x channels = %d x %d must equal input_dim %d",
                            s->time, s->channels, m->cfg.input_dim);
    if (!(s->alpha >= 0.0f) || !isfinite(s->alpha))
        return ls_error_set(err, LS_ERR_VALUE, "ls_vae_train: style->alpha must be >= 0, got %g",
                            (double)s->alpha);
    if (s->prior_samples < 0 || s->prior_samples > (1 << 16))
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_vae_train: style->prior_samples must be in 0..65536, got %d",
                            s->prior_samples);
    long bad = ls_first_nonfinite(s->gram, (size_t)s->channels * s->channels);
    if (bad >= 0)
        return ls_error_set(err, LS_ERR_VALUE, "ls_vae_train: style->gram[%ld, %ld] is not finite",
                            bad / s->channels, bad % s->channels);
    return LS_OK;
}

int ls_vae_train(ls_vae *m, const float *x, int n, const ls_style_target *style,
                 const ls_train_config *tc, ls_progress_fn progress, void *user, float *history,
                 ls_error *err)
{
    if (!m) return ls_error_set(err, LS_ERR_VALUE, "ls_vae_train: model is NULL");
    int rc = ls_train_config_check(tc, "ls_vae_train", err);
    if (rc) return rc;
    if (n < 1 || !x)
        return ls_error_set(err, LS_ERR_VALUE, "ls_vae_train: need n >= 1 rows of data, got %d", n);
    if ((rc = check_style(m, style, err))) return rc;
    int D = m->cfg.input_dim;
    long bad = ls_first_nonfinite(x, (size_t)n * D);
    if (bad >= 0)
        return ls_error_set(err, LS_ERR_VALUE, "ls_vae_train: x[%ld, %ld] is not finite", bad / D,
                            bad % D);
    float x_max = max_abs(x, (size_t)n * D);
    int B = tc->batch_size < n ? tc->batch_size : n;
    int P = style ? style->prior_samples : 0;
    if (history)
        for (int i = 0; i < 4 * tc->epochs; i++) history[i] = NAN;
    size_t gws = style ? ls_gram_loss_ws(B + P, style->time, style->channels) : 0;
    vae_work *wp = get_work(m, B, P, gws);
    int *order = malloc(sizeof(int) * (size_t)n);
    if (!wp || !order) {
        free(order);
        return ls_error_set(err, LS_ERR_NOMEM, "ls_vae_train: cannot allocate working buffers");
    }
    vae_work w = *wp;
    ls_set_threads(tc->threads);
    /* our own product for one thread on AVX-512 CPUs (2x OpenBLAS's pinned
     * Haswell kernels on these thin shapes); OpenBLAS's threads otherwise */
    w.fast = tc->threads == 1 && ls_gemm_available();
    for (int li = 0; li < MAX_LAYERS; li++) w.fws.wh[li] = NULL, w.fws.wp[li] = NULL;
    if (tc->precision == LS_PRECISION_BF16 && !use_half(tc)) {
        free(order);
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_vae_train: precision bf16 needs a CPU with AVX512-BF16 and "
                            "threads = 1 (this call: %s, threads %d); use fp32 or auto",
                            ls_bf16_available() ? "AVX512-BF16 present" : "no AVX512-BF16",
                            tc->threads);
    }
    if (use_half(tc) && half_alloc(m, &w)) {
        free(order);
        return ls_error_set(err, LS_ERR_NOMEM,
                            "ls_vae_train: cannot allocate the bf16 weight copies");
    }
    /* a fresh optimiser per call */
    ls_param_state_reset_adam(&m->ps, m->n_params);
    ls_adam opt = {tc->learning_rate, tc->beta1, tc->beta2, tc->eps, 0};
    ls_rng r;
    ls_rng_seed(&r, tc->seed);
    for (int i = 0; i < n; i++) order[i] = i;
    int steps = (n + B - 1) / B, n_losses = style ? 4 : 3;
    long t = 0;
    rc = LS_OK;
    for (int e = 0; e < tc->epochs && rc == LS_OK; e++) {
        ls_rng_shuffle(&r, order, n);
        double sum[4] = {0, 0, 0, 0};
        for (int s = 0; s < steps; s++) {
            int r0 = s * B, bsz = n - r0 < B ? n - r0 : B;
            ls_gather_rows(w.xb, x, order + r0, bsz, (size_t)D);
            step_losses sl = batch_forward(m, &w, bsz, P, style, &r, NULL);
            if (!isfinite((float)sl.total)) {
                rc = ls_error_set(err, LS_ERR_NUMERIC,
                                  "ls_vae_train: epoch %d step %d: loss is not finite "
                                  "(reconstruction %g, kl %g, style %g); the weights of the last "
                                  "good step are kept",
                                  e, s, sl.rec, sl.kl, sl.style);
                break;
            }
            w.B = bsz;
            w.R = bsz + P;
            if (batch_backward_update(m, &w, bsz, &opt, t + 1, tc->grad_clip, x_max)) {
                rc = ls_error_set(err, LS_ERR_NUMERIC,
                                  "ls_vae_train: epoch %d step %d: the gradient is not finite "
                                  "(loss %g); the weights of the last good step are kept",
                                  e, s, sl.total);
                break;
            }
            t++;
            float lv[4] = {(float)sl.total, (float)sl.rec, (float)sl.kl, (float)sl.style};
            sum[0] += sl.total * bsz;
            sum[1] += sl.rec * bsz;
            sum[2] += sl.kl * bsz;
            sum[3] += sl.style * bsz;
            if (progress && progress(user, e, s, steps, lv, n_losses)) {
                rc = ls_error_set(err, LS_ERR_CANCELLED,
                                  "ls_vae_train: cancelled at epoch %d step %d", e, s);
                break;
            }
        }
        if (rc != LS_OK) break;
        float mean[4];
        for (int k = 0; k < 4; k++) mean[k] = (float)(sum[k] / n);
        if (history) memcpy(history + 4 * e, mean, sizeof mean);
        if (progress && progress(user, e, steps, steps, mean, n_losses))
            rc = ls_error_set(err, LS_ERR_CANCELLED, "ls_vae_train: cancelled after epoch %d", e);
    }
    free(order);
    return rc;
}

/* ---- internal entry for tests: loss and full gradient of one batch ---------- */

double ls_vae_loss_grad(ls_vae *m, const float *x, int B, const float *eps,
                        const ls_style_target *style, float *grads)
{
    return ls_vae_loss_grad_path(m, x, B, eps, style, grads, ls_gemm_available());
}

/* The bf16 state of a test call (see ls_vae_loss_grad_path); 0 on failure. */
static int test_half(ls_vae *m, vae_work *w, int fast)
{
    for (int li = 0; li < MAX_LAYERS; li++) w->fws.wh[li] = NULL, w->fws.wp[li] = NULL;
    if (fast == 2 && w->fast && ls_bf16_available()) return half_alloc(m, w) == LS_OK;
    return 1;
}

double ls_vae_loss_grad_path(ls_vae *m, const float *x, int B, const float *eps,
                             const ls_style_target *style, float *grads, int fast)
{
    int P = style ? style->prior_samples : 0, D = m->cfg.input_dim;
    size_t gws = style ? ls_gram_loss_ws(B + P, style->time, style->channels) : 0;
    vae_work *wp = get_work(m, B, P, gws);
    if (!wp) return NAN;
    vae_work w = *wp;
    w.fast = fast && ls_gemm_available();
    if (!test_half(m, &w, fast)) return NAN;
    memcpy(w.xb, x, sizeof(float) * (size_t)B * D);
    step_losses sl = batch_forward(m, &w, B, P, style, NULL, eps);
    double loss = sl.total;
    if (grads) {
        grad_sink sink;
        memset(&sink, 0, sizeof sink);
        backward_activations(m, &w, B);
        for (int li = 0; li < m->n_layers; li++) {
            const float *dy, *xi;
            int rows;
            layer_io(m, &w, li, &dy, &xi, &rows);
            layer_param_grads(m, li, dy, xi, rows, w.block, &sink, FWS(&w), w.dyt);
        }
        memcpy(grads, m->ps.grads, sizeof(float) * m->n_params);
    }
    return loss;
}

/* ---- motion straight from latents: VAE decoder + conv decoder ---------------- */

/* Both the VAE's output layer (x' = W h + b) and the conv decoder (linear in
 * its input, plus a bias per frame) are linear, so their composition is one
 * matrix Mt [H, window*channels] (the conv decoding of the H columns of W,
 * less the conv bias) plus one offset row (the decoding of b).  Building it
 * costs H + 1 map decodings; each clip then costs 2 H window*channels FLOPs
 * instead of 2 D H plus a map decoding: for the paper's sizes 4.1 instead of
 * 34.3 MFLOP, so it pays from about 450 clips on. */
int ls_motion_decode_path(const ls_vae *vae, const ls_convae *ae, const float *z, int n,
                          uint64_t seed, float *x, int threads, int path, ls_error *err)
{
    const char *who = z ? "ls_decode_motion" : "ls_sample_motion";
    if (!vae || !ae) return ls_error_set(err, LS_ERR_VALUE, "%s: NULL model", who);
    int rc = check_io(vae, z ? (const void *)z : (const void *)x, x, n, threads, who, err);
    if (rc) return rc;
    const ls_convae_config *ac = ls_convae_get_config(ae);
    int D = vae->cfg.input_dim, L = vae->cfg.latent, n_h = vae->cfg.n_hidden;
    int H = vae->cfg.hidden[0], S = ac->window / 2;
    size_t TC = (size_t)ac->window * ac->channels;
    if ((long)S * ac->filters != D)
        return ls_error_set(err, LS_ERR_VALUE,
                            "%s: the VAE's input_dim %d must equal the ConvAE's feature map size "
                            "(window/2) x filters = %d x %d",
                            who, D, S, ac->filters);
    if (n == 0) return LS_OK;
    double dec = ls_convae_decode_flops(ae);
    double direct = n * (2.0 * D * H + dec), composed = (H + 1) * dec + n * 2.0 * H * (double)TC;
    int compose = path < 0 ? composed < direct : path;
    int W = max_width(vae);
    size_t act_size = (size_t)CHUNK * n_h * W;
    float *buf = malloc(sizeof(float) * (act_size + (size_t)CHUNK * L +
                                         (compose ? 0 : (size_t)CHUNK * D)));
    float *mt = compose ? malloc(sizeof(float) * ((size_t)H + 1) * ((size_t)D > TC ? (size_t)D : TC)) : NULL;
    float *maps = compose ? malloc(sizeof(float) * ((size_t)H + 1) * D) : NULL;
    if (!buf || (compose && (!mt || !maps))) {
        free(buf), free(mt), free(maps);
        return ls_error_set(err, LS_ERR_NOMEM, "%s: out of memory", who);
    }
    ls_set_threads(threads);
    float *act[LS_VAE_MAX_HIDDEN];
    for (int i = 0; i < n_h; i++) act[i] = buf + (size_t)i * CHUNK * W;
    float *zb = buf + act_size, *feat = zb + (size_t)CHUNK * L;
    const vae_layer *lo = &vae->layer[2 * n_h + 2];
    if (compose) {
        const float *Wo = vae->ps.params + lo->w, *bo = vae->ps.params + lo->b;
        for (int h = 0; h < H; h++)
            for (int d = 0; d < D; d++) maps[(size_t)h * D + d] = Wo[(size_t)d * H + h];
        memcpy(maps + (size_t)H * D, bo, sizeof(float) * D);
        rc = ls_convae_decode(ae, maps, H + 1, mt, threads, err);
        if (rc) goto done;
        const float *bd = ls_convae_output_bias(ae);
        for (int h = 0; h < H; h++)
            for (size_t i = 0; i < TC; i++) mt[(size_t)h * TC + i] -= bd[i % ac->channels];
    }
    ls_rng r;
    ls_rng_seed(&r, seed);
    for (int r0 = 0; r0 < n; r0 += CHUNK) {
        int rows = n - r0 < CHUNK ? n - r0 : CHUNK;
        const float *zr = z ? z + (size_t)r0 * L : zb;
        if (!z) ls_rng_normal_fill(&r, zb, (size_t)rows * L);
        float *xr = x + (size_t)r0 * TC;
        if (compose) {
            decoder_hidden(vae, zr, rows, act);
            const float *off = mt + (size_t)H * TC;
            for (int i = 0; i < rows; i++) memcpy(xr + (size_t)i * TC, off, sizeof(float) * TC);
            cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, rows, (int)TC, H, 1.0f,
                        act[n_h - 1], H, mt, (int)TC, 1.0f, xr, (int)TC);
        } else {
            decoder_forward(vae, zr, rows, act, feat, NULL);
            rc = ls_convae_decode(ae, feat, rows, xr, threads, err);
            if (rc) goto done;
        }
    }
done:
    free(buf), free(mt), free(maps);
    return rc;
}

int ls_decode_motion(const ls_vae *vae, const ls_convae *ae, const float *z, int n, float *x,
                     int threads, ls_error *err)
{
    if (n > 0 && !z) return ls_error_set(err, LS_ERR_VALUE, "ls_decode_motion: z is NULL");
    return ls_motion_decode_path(vae, ae, z, n, 0, x, threads, -1, err);
}

int ls_sample_motion(const ls_vae *vae, const ls_convae *ae, int n, uint64_t seed, float *x,
                     int threads, ls_error *err)
{
    return ls_motion_decode_path(vae, ae, NULL, n, seed, x, threads, -1, err);
}
