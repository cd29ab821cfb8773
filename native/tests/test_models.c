/* test_models.c - the neural core's models (tiny sizes): finite-difference
 * checks of the full VAE and CVAE loss gradients, training lowers the loss,
 * cancel and NaN handling keep the last good weights, determinism, and the
 * ConvAE (encoder/decoder shapes, polyphase decoder against the plain
 * un-pool + convolution, training). */
#include "test.h"
#include "ls_nn.h"
#include "../src/nn_convae.h"
#include "../src/nn_layers.h"
#include "../src/nn_vae.h"

#include <stdlib.h>
#include <string.h>


static void fill_uniform(float *x, size_t n, ls_rng *r, float lo, float hi)
{
    for (size_t i = 0; i < n; i++) x[i] = lo + (hi - lo) * ls_rng_uniform(r);
}

static ls_vae_config tiny_vae_config(void)
{
    ls_vae_config c;
    ls_vae_config_default(&c);
    c.input_dim = 12; /* read as time 3 x channels 4 by the style loss */
    c.n_hidden = 2;
    c.hidden[0] = 7;
    c.hidden[1] = 5;
    c.latent = 3;
    return c;
}

/* Toy data: rows on a 2-d linear manifold plus small noise, values ~ 0.5. */
static float *toy_rows(int n, int D, uint64_t seed)
{
    ls_rng r;
    ls_rng_seed(&r, seed);
    float *a = malloc(sizeof(float) * 2 * D), *x = malloc(sizeof(float) * (size_t)n * D);
    fill_uniform(a, 2 * (size_t)D, &r, -2.0f, 2.0f);
    for (int i = 0; i < n; i++) {
        float u = ls_rng_normal(&r), v = ls_rng_normal(&r);
        for (int j = 0; j < D; j++)
            x[(size_t)i * D + j] = 0.2f + u * a[j] + v * a[D + j] + 0.01f * ls_rng_normal(&r);
    }
    free(a);
    return x;
}

static void check_vae_gradient(const ls_style_target *style, const char *what)
{
    ls_vae_config c = tiny_vae_config();
    ls_vae *m = NULL;
    ls_error err;
    CHECK(ls_vae_create(&m, &c, 11, &err) == LS_OK);
    if (!m) return;
    int B = 4, P = style ? style->prior_samples : 0;
    float *x = toy_rows(B, c.input_dim, 3);
    float eps[(4 + 2) * 3];
    ls_rng r;
    ls_rng_seed(&r, 5);
    ls_rng_normal_fill(&r, eps, (size_t)(B + P) * c.latent);
    size_t np = ls_vae_num_params(m);
    float *p = ls_vae_params(m), *g = malloc(sizeof(float) * np);
    /* double-check the layout size: 2 * (12*7+7 + 7*5+5) + 2*(5*3+3) + (3*5+5) + (5*7+7) */
    CHECK(np == (size_t)(12 * 7 + 7 + 7 * 5 + 5 + 2 * (5 * 3 + 3) + 3 * 5 + 5 + 5 * 7 + 7 + 7 * 12 + 12));
    double l0 = ls_vae_loss_grad(m, x, B, eps, style, g);
    CHECK(isfinite(l0));
    int bad = 0;
    for (size_t i = 0; i < np; i++) {
        float old = p[i], h = 1e-2f;
        p[i] = old + h;
        double lp = ls_vae_loss_grad(m, x, B, eps, style, NULL);
        p[i] = old - h;
        double lm = ls_vae_loss_grad(m, x, B, eps, style, NULL);
        p[i] = old;
        double num = (lp - lm) / (2.0 * h), a = g[i];
        if (!(fabs(num - a) <= 2e-3 + 2e-2 * fmax(fabs(a), fabs(num)))) {
            if (bad < 3) {
                char msg[160];
                snprintf(msg, sizeof msg, "%s param %zu: analytic %.6g numeric %.6g", what, i, a,
                         num);
                ls_test_fail(__FILE__, __LINE__, msg);
            }
            bad++;
        }
    }
    CHECK(bad == 0);
    free(g);
    free(x);
    ls_vae_free(m);
}

static void test_vae_loss_gradient(void) { check_vae_gradient(NULL, "vae"); }

static void test_cvae_loss_gradient(void)
{
    ls_rng r;
    ls_rng_seed(&r, 8);
    float maps[2 * 12], gram[16];
    fill_uniform(maps, 24, &r, -1, 1);
    ls_error err;
    CHECK(ls_gram_mean(maps, 2, 3, 4, gram, &err) == LS_OK);
    ls_style_target st = {gram, 3, 4, 0.7f, 2, 0};
    check_vae_gradient(&st, "cvae");
    st.prior_samples = 0;
    check_vae_gradient(&st, "cvae no prior");
}

typedef struct recorder {
    int calls, end_calls, cancel_at;
    size_t np;
    float *params_live, *copy;
    float last_losses[4];
    int last_n;
} recorder;

static int record_progress(void *user, int epoch, int step, int steps, const float *losses,
                           int n_losses)
{
    recorder *r = user;
    (void)epoch;
    if (step == steps) r->end_calls++;
    else r->calls++;
    r->last_n = n_losses;
    for (int i = 0; i < n_losses && i < 4; i++) r->last_losses[i] = losses[i];
    if (r->copy) memcpy(r->copy, r->params_live, sizeof(float) * r->np);
    return r->cancel_at > 0 && r->calls == r->cancel_at;
}

static void test_vae_training_lowers_loss_and_repeats(void)
{
    ls_vae_config c = tiny_vae_config();
    ls_vae *a = NULL, *b = NULL;
    ls_error err;
    CHECK(ls_vae_create(&a, &c, 1, &err) == LS_OK);
    CHECK(ls_vae_create(&b, &c, 1, &err) == LS_OK);
    if (!a || !b) return;
    int n = 50;
    float *x = toy_rows(n, c.input_dim, 4);
    ls_train_config tc;
    ls_train_config_default(&tc);
    tc.epochs = 40;
    tc.batch_size = 8; /* 7 steps, the last one partial */
    tc.learning_rate = 1e-2f;
    tc.seed = 3;
    float h[4 * 40];
    recorder rec = {0};
    CHECK(ls_vae_train(a, x, n, NULL, &tc, record_progress, &rec, h, &err) == LS_OK);
    CHECK(rec.calls == 40 * 7 && rec.end_calls == 40 && rec.last_n == 3);
    CHECK(h[4 * 39] < 0.5f * h[0]);
    CHECK(h[4 * 39 + 1] < 0.25f * h[1]);
    CHECK_NEAR(h[4 * 39], h[4 * 39 + 1] + h[4 * 39 + 2], 1e-4);
    CHECK(h[3] == 0.0f);
    /* same seed, same data: identical parameters */
    CHECK(ls_vae_train(b, x, n, NULL, &tc, NULL, NULL, NULL, &err) == LS_OK);
    CHECK(memcmp(ls_vae_params(a), ls_vae_params(b), sizeof(float) * ls_vae_num_params(a)) == 0);
    /* training again from the same weights, with the buffers kept from the
     * last call, repeats exactly */
    {
        size_t np = ls_vae_num_params(b);
        float *p0 = malloc(sizeof(float) * np), *p1 = malloc(sizeof(float) * np);
        memcpy(p0, ls_vae_params(b), sizeof(float) * np);
        tc.epochs = 2;
        CHECK(ls_vae_train(b, x, n, NULL, &tc, NULL, NULL, NULL, &err) == LS_OK);
        memcpy(p1, ls_vae_params(b), sizeof(float) * np);
        memcpy(ls_vae_params(b), p0, sizeof(float) * np);
        CHECK(ls_vae_train(b, x, n, NULL, &tc, NULL, NULL, NULL, &err) == LS_OK);
        CHECK(memcmp(p1, ls_vae_params(b), sizeof(float) * np) == 0);
        memcpy(ls_vae_params(b), p0, sizeof(float) * np);
        tc.epochs = 40;
        free(p0), free(p1);
    }
    /* another training seed gives other parameters */
    ls_vae *d = NULL;
    CHECK(ls_vae_create(&d, &c, 1, &err) == LS_OK);
    tc.seed = 4;
    CHECK(ls_vae_train(d, x, n, NULL, &tc, NULL, NULL, NULL, &err) == LS_OK);
    CHECK(memcmp(ls_vae_params(a), ls_vae_params(d), sizeof(float) * ls_vae_num_params(a)) != 0);
    /* the stored-gradient path (clipping with a huge bound) agrees with the fused one */
    CHECK(ls_vae_copy_params(d, b, &err) == LS_OK);
    tc.seed = 3;
    tc.epochs = 3;
    ls_vae *e = NULL;
    CHECK(ls_vae_create(&e, &c, 1, &err) == LS_OK);
    CHECK(ls_vae_copy_params(e, b, &err) == LS_OK);
    CHECK(ls_vae_train(d, x, n, NULL, &tc, NULL, NULL, NULL, &err) == LS_OK);
    tc.grad_clip = 1e30f;
    CHECK(ls_vae_train(e, x, n, NULL, &tc, NULL, NULL, NULL, &err) == LS_OK);
    double maxd = 0;
    for (size_t i = 0; i < ls_vae_num_params(d); i++)
        maxd = fmax(maxd, fabs(ls_vae_params(d)[i] - ls_vae_params(e)[i]));
    CHECK(maxd < 1e-4);
    /* encode/decode/sample shapes and determinism */
    float mu[50 * 3], lv[50 * 3], xr[50 * 12], s1[20 * 12], s2[20 * 12];
    CHECK(ls_vae_encode(a, x, n, mu, lv, 1, &err) == LS_OK);
    CHECK(ls_vae_decode(a, mu, n, xr, 1, &err) == LS_OK);
    double se = 0, se0 = 0;
    for (int i = 0; i < n * 12; i++) {
        se += (xr[i] - x[i]) * (xr[i] - x[i]);
        se0 += x[i] * x[i];
    }
    CHECK(se < 0.2 * se0);
    CHECK(ls_vae_sample(a, 20, 9, s1, 1, &err) == LS_OK);
    CHECK(ls_vae_sample(a, 20, 9, s2, 1, &err) == LS_OK);
    CHECK(memcmp(s1, s2, sizeof s1) == 0);
    CHECK(ls_vae_sample(a, 20, 10, s2, 1, &err) == LS_OK);
    CHECK(memcmp(s1, s2, sizeof s1) != 0);
    /* bad input is reported, not crashed on */
    CHECK(ls_vae_encode(a, x, -1, mu, lv, 1, &err) == LS_ERR_VALUE);
    x[17] = NAN;
    CHECK(ls_vae_train(a, x, n, NULL, &tc, NULL, NULL, NULL, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "x[1, 5]") != NULL);
    free(x);
    ls_vae_free(a);
    ls_vae_free(b);
    ls_vae_free(d);
    ls_vae_free(e);
}

static void test_vae_cancel_and_nan_keep_last_weights(void)
{
    ls_vae_config c = tiny_vae_config();
    ls_vae *m = NULL;
    ls_error err;
    CHECK(ls_vae_create(&m, &c, 2, &err) == LS_OK);
    if (!m) return;
    int n = 30;
    float *x = toy_rows(n, c.input_dim, 5);
    size_t np = ls_vae_num_params(m);
    float *copy = malloc(sizeof(float) * np);
    ls_train_config tc;
    ls_train_config_default(&tc);
    tc.epochs = 5;
    tc.batch_size = 4;
    recorder rec = {0, 0, 5, np, ls_vae_params(m), copy, {0}, 0};
    CHECK(ls_vae_train(m, x, n, NULL, &tc, record_progress, &rec, NULL, &err) == LS_ERR_CANCELLED);
    CHECK(rec.calls == 5);
    CHECK(memcmp(copy, ls_vae_params(m), sizeof(float) * np) == 0);
    /* a huge learning rate overflows: the loss turns infinite, training stops
     * with LS_ERR_NUMERIC and keeps the weights of the last finite step */
    tc.learning_rate = 1e37f;
    rec.cancel_at = 0;
    rec.calls = 0;
    int rc = ls_vae_train(m, x, n, NULL, &tc, record_progress, &rec, NULL, &err);
    CHECK(rc == LS_ERR_NUMERIC);
    CHECK(strstr(err.message, "not finite") != NULL);
    CHECK(rec.calls >= 1);
    CHECK(memcmp(copy, ls_vae_params(m), sizeof(float) * np) == 0);
    /* finite loss but a gradient whose squares overflow (huge data, fresh
     * model): without clipping, stopped before any update; with clipping
     * the step is clipped and the weights stay finite */
    for (int clip = 0; clip < 2; clip++) {
        ls_vae *f = NULL;
        CHECK(ls_vae_create(&f, &c, 2, &err) == LS_OK);
        if (!f) break;
        float *big = toy_rows(n, c.input_dim, 6);
        for (int i = 0; i < n * c.input_dim; i++) big[i] *= 1e17f;
        tc.learning_rate = 1e-3f;
        tc.grad_clip = clip ? 1.0f : 0.0f;
        memcpy(copy, ls_vae_params(f), sizeof(float) * np);
        recorder rf = {0, 0, 0, np, ls_vae_params(f), copy, {0}, 0};
        rc = ls_vae_train(f, big, n, NULL, &tc, record_progress, &rf, NULL, &err);
        if (!clip) {
            CHECK(rc == LS_ERR_NUMERIC);
            CHECK(strstr(err.message, "gradient is not finite") != NULL);
            CHECK(memcmp(copy, ls_vae_params(f), sizeof(float) * np) == 0);
        }
        for (size_t i = 0; i < np; i++)
            if (!isfinite(ls_vae_params(f)[i])) {
                CHECK(isfinite(ls_vae_params(f)[i]));
                break;
            }
        free(big);
        ls_vae_free(f);
    }
    free(copy);
    free(x);
    ls_vae_free(m);
}

static void test_cvae_moves_gram_toward_target(void)
{
    ls_vae_config c = tiny_vae_config();
    ls_vae *neutral = NULL, *styled = NULL;
    ls_error err;
    CHECK(ls_vae_create(&neutral, &c, 1, &err) == LS_OK);
    CHECK(ls_vae_create(&styled, &c, 1, &err) == LS_OK);
    if (!neutral || !styled) return;
    int n = 60;
    float *x = toy_rows(n, 12, 6);
    ls_train_config tc;
    ls_train_config_default(&tc);
    tc.epochs = 40;
    tc.batch_size = 10;
    tc.learning_rate = 1e-2f;
    CHECK(ls_vae_train(neutral, x, n, NULL, &tc, NULL, NULL, NULL, &err) == LS_OK);
    /* target: the Gram of differently scaled maps */
    float target[16], styled_rows[4 * 12];
    ls_rng r;
    ls_rng_seed(&r, 3);
    fill_uniform(styled_rows, 48, &r, -1.0f, 1.0f);
    ls_gram_mean(styled_rows, 4, 3, 4, target, &err);
    ls_style_target st = {target, 3, 4, 5.0f, 4, 0};
    CHECK(ls_vae_copy_params(styled, neutral, &err) == LS_OK);
    tc.epochs = 20;
    float h[4 * 20];
    CHECK(ls_vae_train(styled, x, n, &st, &tc, NULL, NULL, h, &err) == LS_OK);
    CHECK(h[4 * 19 + 3] < h[3]);
    float s0[200 * 12], s1[200 * 12], g0[16], g1[16];
    ls_vae_sample(neutral, 200, 1, s0, 1, &err);
    ls_vae_sample(styled, 200, 1, s1, 1, &err);
    ls_gram_mean(s0, 200, 3, 4, g0, &err);
    ls_gram_mean(s1, 200, 3, 4, g1, &err);
    double d0 = 0, d1 = 0;
    for (int i = 0; i < 16; i++) {
        d0 += (g0[i] - target[i]) * (g0[i] - target[i]);
        d1 += (g1[i] - target[i]) * (g1[i] - target[i]);
    }
    CHECK(d1 < 0.5 * d0);
    /* CVAE: the fused path and the stored-gradient path give the same weights */
    ls_vae *f1 = NULL, *f2 = NULL;
    CHECK(ls_vae_create(&f1, &c, 4, &err) == LS_OK);
    CHECK(ls_vae_create(&f2, &c, 4, &err) == LS_OK);
    if (f1 && f2) {
        tc.epochs = 3;
        CHECK(ls_vae_train(f1, x, n, &st, &tc, NULL, NULL, NULL, &err) == LS_OK);
        tc.grad_clip = 1e30f;
        CHECK(ls_vae_train(f2, x, n, &st, &tc, NULL, NULL, NULL, &err) == LS_OK);
        double md = 0;
        for (size_t i = 0; i < ls_vae_num_params(f1); i++)
            md = fmax(md, fabs(ls_vae_params(f1)[i] - ls_vae_params(f2)[i]));
        CHECK(md < 1e-4);
    }
    ls_vae_free(f1);
    ls_vae_free(f2);
    free(x);
    ls_vae_free(neutral);
    ls_vae_free(styled);
}


/* ---- ConvAE ---- */

static ls_convae_config tiny_convae_config(void)
{
    ls_convae_config c;
    ls_convae_config_default(&c);
    c.channels = 3;
    c.filters = 4;
    c.kernel = 5;
    c.window = 8;
    c.dropout = 0.25f;
    return c;
}

/* Smooth toy windows: sums of two sinusoids per channel, random phases. */
static float *toy_windows(int n, int T, int C, uint64_t seed)
{
    ls_rng r;
    ls_rng_seed(&r, seed);
    float *x = malloc(sizeof(float) * (size_t)n * T * C);
    for (int i = 0; i < n; i++) {
        float ph = 6.2831853f * ls_rng_uniform(&r), amp = 0.5f + ls_rng_uniform(&r);
        for (int t = 0; t < T; t++)
            for (int c = 0; c < C; c++)
                x[((size_t)i * T + t) * C + c] =
                    amp * sinf(0.4f * t + ph + c) + 0.3f * cosf(0.9f * t * (c + 1) + ph);
    }
    return x;
}

static void test_convae_matches_plain_layers(void)
{
    ls_convae_config c = tiny_convae_config();
    ls_convae *m = NULL;
    ls_error err;
    CHECK(ls_convae_create(&m, &c, 3, &err) == LS_OK);
    if (!m) return;
    int B = 2, T = 8, C = 3, F = 4, K = 5, S = 4;
    CHECK(ls_convae_num_params(m) == (size_t)(F * K * C + F + C * K * F + C));
    float *p = ls_convae_params(m);
    ls_rng r;
    ls_rng_seed(&r, 1);
    for (int i = F * K * C; i < F * K * C + F; i++) p[i] = 0.1f * ls_rng_normal(&r);
    for (size_t i = ls_convae_num_params(m) - C; i < ls_convae_num_params(m); i++)
        p[i] = 0.1f * ls_rng_normal(&r);
    float *x = toy_windows(B, T, C, 2);
    float y[2 * 4 * 4], xr[2 * 8 * 3];
    CHECK(ls_convae_encode(m, x, B, y, 1, &err) == LS_OK);
    CHECK(ls_convae_decode(m, y, B, xr, 1, &err) == LS_OK);
    /* reference: conv + ReLU + max pool; repeat + conv with the plain layers */
    float h[2 * 8 * 4], cols[2 * 8 * 5 * 4], yr[2 * 4 * 4], u[2 * 8 * 4], xo[2 * 8 * 3];
    uint8_t arg[2 * 4 * 4];
    ls_conv1d_forward(h, cols, x, p, p + F * K * C, B, T, C, F, K);
    ls_relu_forward(h, h, sizeof h / sizeof h[0]);
    ls_maxpool2_forward(yr, arg, h, B, T, F);
    for (int i = 0; i < B * S * F; i++) CHECK_NEAR(y[i], yr[i], 1e-5);
    ls_unpool_repeat_forward(u, y, B, S, F, 1.0f);
    ls_conv1d_forward(xo, cols, u, p + F * K * C + F, p + F * K * C + F + C * K * F, B, T, F, C, K);
    for (int i = 0; i < B * T * C; i++) CHECK_NEAR(xr[i], xo[i], 1e-5);
    /* Holden's scheme synthesises with the repeat halved */
    ls_convae_set_holden_unpool(m, 1);
    CHECK(ls_convae_decode(m, y, B, xr, 1, &err) == LS_OK);
    ls_unpool_repeat_forward(u, y, B, S, F, 0.5f);
    ls_conv1d_forward(xo, cols, u, p + F * K * C + F, p + F * K * C + F + C * K * F, B, T, F, C, K);
    for (int i = 0; i < B * T * C; i++) CHECK_NEAR(xr[i], xo[i], 1e-5);
    free(x);
    ls_convae_free(m);
}

static void check_convae_gradient(int holden, int kernel)
{
    ls_convae_config c = tiny_convae_config();
    c.kernel = kernel;
    ls_convae *m = NULL;
    ls_error err;
    CHECK(ls_convae_create(&m, &c, 4, &err) == LS_OK);
    if (!m) return;
    ls_convae_set_holden_unpool(m, holden);
    int B = 3;
    float *x = toy_windows(B, c.window, c.channels, 5);
    size_t np = ls_convae_num_params(m);
    float *p = ls_convae_params(m), *g = malloc(sizeof(float) * np);
    /* positive encoder biases keep most ReLUs active, away from the kink */
    for (int f = 0; f < c.filters; f++) p[(size_t)c.filters * c.kernel * c.channels + f] = 0.5f;
    ls_convae_loss_grad(m, x, B, g);
    int bad = 0;
    for (size_t i = 0; i < np; i++) {
        float old = p[i], h = 1e-3f;
        p[i] = old + h;
        double lp = ls_convae_loss_grad(m, x, B, NULL);
        p[i] = old - h;
        double lm = ls_convae_loss_grad(m, x, B, NULL);
        p[i] = old;
        double num = (lp - lm) / (2.0 * h), a = g[i];
        if (!(fabs(num - a) <= 5e-3 + 2e-2 * fmax(fabs(a), fabs(num)))) {
            if (bad < 3) {
                char msg[160];
                snprintf(msg, sizeof msg, "convae holden=%d k=%d param %zu: analytic %.6g numeric %.6g",
                         holden, kernel, i, a, num);
                ls_test_fail(__FILE__, __LINE__, msg);
            }
            bad++;
        }
    }
    CHECK(bad == 0);
    free(g);
    free(x);
    ls_convae_free(m);
}

static void test_convae_loss_gradient(void)
{
    check_convae_gradient(0, 5);
    check_convae_gradient(0, 3);
    check_convae_gradient(0, 7);
    check_convae_gradient(1, 5);
}

static void test_convae_training(void)
{
    ls_convae_config c = tiny_convae_config();
    c.filters = 8;
    ls_convae *a = NULL, *b = NULL;
    ls_error err;
    CHECK(ls_convae_create(&a, &c, 1, &err) == LS_OK);
    CHECK(ls_convae_create(&b, &c, 1, &err) == LS_OK);
    if (!a || !b) return;
    int n = 40;
    float *x = toy_windows(n, c.window, c.channels, 6);
    ls_train_config tc;
    ls_train_config_default(&tc);
    tc.epochs = 30;
    tc.batch_size = 16;
    tc.learning_rate = 1e-2f;
    tc.weight_decay_l1 = 1e-4f;
    float h[30];
    recorder rec = {0};
    CHECK(ls_convae_train(a, x, n, &tc, record_progress, &rec, h, &err) == LS_OK);
    CHECK(rec.calls == 30 * 3 && rec.end_calls == 30 && rec.last_n == 1);
    CHECK(h[29] < 0.3f * h[0]);
    CHECK(ls_convae_train(b, x, n, &tc, NULL, NULL, NULL, &err) == LS_OK);
    size_t np = ls_convae_num_params(a);
    CHECK(memcmp(ls_convae_params(a), ls_convae_params(b), sizeof(float) * np) == 0);
    /* training again from the same weights, with the buffers kept from the
     * last call, repeats exactly */
    {
        float *p0 = malloc(sizeof(float) * np), *p1 = malloc(sizeof(float) * np);
        memcpy(p0, ls_convae_params(b), sizeof(float) * np);
        tc.epochs = 2;
        CHECK(ls_convae_train(b, x, n, &tc, NULL, NULL, NULL, &err) == LS_OK);
        memcpy(p1, ls_convae_params(b), sizeof(float) * np);
        memcpy(ls_convae_params(b), p0, sizeof(float) * np);
        CHECK(ls_convae_train(b, x, n, &tc, NULL, NULL, NULL, &err) == LS_OK);
        CHECK(memcmp(p1, ls_convae_params(b), sizeof(float) * np) == 0);
        tc.epochs = 30;
        free(p0), free(p1);
    }
    /* cancel keeps the weights of the last completed step */
    float *copy = malloc(sizeof(float) * np);
    recorder rc2 = {0, 0, 4, np, ls_convae_params(a), copy, {0}, 0};
    CHECK(ls_convae_train(a, x, n, &tc, record_progress, &rc2, NULL, &err) == LS_ERR_CANCELLED);
    CHECK(rc2.calls == 4);
    CHECK(memcmp(copy, ls_convae_params(a), sizeof(float) * np) == 0);
    /* divergence is detected and the last good weights kept */
    tc.learning_rate = 1e37f;
    rc2.cancel_at = 0;
    CHECK(ls_convae_train(a, x, n, &tc, record_progress, &rc2, NULL, &err) == LS_ERR_NUMERIC);
    CHECK(memcmp(copy, ls_convae_params(a), sizeof(float) * np) == 0);
    /* huge data on a fresh model: a finite loss with a gradient whose squares
     * overflow stops before any update (no clipping); clipped, weights stay finite */
    for (int clip = 0; clip < 2; clip++) {
        ls_convae *f = NULL;
        CHECK(ls_convae_create(&f, &c, 5, &err) == LS_OK);
        if (!f) break;
        float *big = toy_windows(n, c.window, c.channels, 7);
        for (int i = 0; i < n * c.window * c.channels; i++) big[i] *= 1e17f;
        tc.learning_rate = 1e-3f;
        tc.grad_clip = clip ? 1.0f : 0.0f;
        memcpy(copy, ls_convae_params(f), sizeof(float) * np);
        recorder rf = {0, 0, 0, np, ls_convae_params(f), copy, {0}, 0};
        int rc = ls_convae_train(f, big, n, &tc, record_progress, &rf, NULL, &err);
        if (!clip) {
            CHECK(rc == LS_ERR_NUMERIC);
            CHECK(strstr(err.message, "gradient is not finite") != NULL);
            CHECK(memcmp(copy, ls_convae_params(f), sizeof(float) * np) == 0);
        }
        for (size_t i = 0; i < np; i++)
            if (!isfinite(ls_convae_params(f)[i])) {
                CHECK(isfinite(ls_convae_params(f)[i]));
                break;
            }
        free(big);
        ls_convae_free(f);
    }
    /* bad arguments */
    ls_convae_config bad = c;
    ls_convae *z = NULL;
    bad.kernel = 4;
    CHECK(ls_convae_create(&z, &bad, 1, &err) == LS_ERR_VALUE && z == NULL);
    CHECK(strstr(err.message, "kernel") != NULL);
    bad = c;
    bad.window = 7;
    CHECK(ls_convae_create(&z, &bad, 1, &err) == LS_ERR_VALUE);
    CHECK(ls_convae_encode(a, NULL, 0, NULL, 1, &err) == LS_OK);
    CHECK(ls_convae_decode(a, NULL, 0, NULL, 1, &err) == LS_OK);
    CHECK(ls_convae_encode(a, x, 2, NULL, 1, &err) == LS_ERR_VALUE);
    CHECK(ls_convae_decode(a, x, 1, x, 0, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "threads") != NULL);
    x[5] = INFINITY;
    tc.learning_rate = 1e-3f;
    CHECK(ls_convae_train(b, x, n, &tc, NULL, NULL, NULL, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "frame 1, channel 2") != NULL);
    free(copy);
    free(x);
    ls_convae_free(a);
    ls_convae_free(b);
}

/* VAE samples reproduce a toy Gaussian: x = m + A u, u ~ N(0, I_3), with
 * variances (10-40) far above the unit noise of the 0.5 * squared-error
 * likelihood (whose own variance, 1, the decoder's mean cannot carry).
 * Stated tolerance: every mean within 0.5 (about 0.1 standard deviation) and
 * every covariance entry within 8% of the largest variance (measured: within
 * 1.3 of 25, i.e. 5%). */
static void test_vae_samples_match_toy_gaussian(void)
{
    ls_vae_config c;
    ls_vae_config_default(&c);
    c.input_dim = 3;
    c.n_hidden = 2;
    c.hidden[0] = 32;
    c.hidden[1] = 16;
    c.latent = 3;
    ls_vae *m = NULL;
    ls_error err;
    CHECK(ls_vae_create(&m, &c, 1, &err) == LS_OK);
    if (!m) return;
    const float A[9] = {5, 0, 0, 2, 3, 0, -1, 1, 4}, mean[3] = {3, -2, 1};
    int n = 2000;
    float *x = malloc(sizeof(float) * 3 * n);
    ls_rng r;
    ls_rng_seed(&r, 11);
    for (int i = 0; i < n; i++) {
        float u[3] = {ls_rng_normal(&r), ls_rng_normal(&r), ls_rng_normal(&r)};
        for (int a = 0; a < 3; a++)
            x[3 * i + a] = mean[a] + A[3 * a] * u[0] + A[3 * a + 1] * u[1] + A[3 * a + 2] * u[2];
    }
    ls_train_config tc;
    ls_train_config_default(&tc);
    tc.epochs = 60;
    tc.batch_size = 64;
    tc.learning_rate = 3e-3f;
    CHECK(ls_vae_train(m, x, n, NULL, &tc, NULL, NULL, NULL, &err) == LS_OK);
    int ns = 4000;
    float *s = malloc(sizeof(float) * 3 * ns);
    CHECK(ls_vae_sample(m, ns, 5, s, 1, &err) == LS_OK);
    double mu[3] = {0}, cov[9] = {0}, ref[9];
    for (int i = 0; i < ns; i++)
        for (int a = 0; a < 3; a++) mu[a] += s[3 * i + a] / ns;
    for (int i = 0; i < ns; i++)
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++)
                cov[3 * a + b] += (s[3 * i + a] - mu[a]) * (s[3 * i + b] - mu[b]) / (ns - 1);
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            ref[3 * a + b] = 0;
            for (int k = 0; k < 3; k++) ref[3 * a + b] += (double)A[3 * a + k] * A[3 * b + k];
        }
    for (int a = 0; a < 3; a++) CHECK_NEAR(mu[a], mean[a], 0.5);
    double vmax = ref[0] > ref[4] ? ref[0] : ref[4];
    if (ref[8] > vmax) vmax = ref[8];
    for (int i = 0; i < 9; i++) CHECK_NEAR(cov[i], ref[i], 0.08 * vmax);
    free(s);
    free(x);
    ls_vae_free(m);
}

static void test_motion_decode_paths_agree(void)
{
    ls_convae_config ac = tiny_convae_config();
    ls_vae_config vc = tiny_vae_config();
    vc.input_dim = (ac.window / 2) * ac.filters; /* 16 */
    ls_convae *ae = NULL;
    ls_vae *v = NULL;
    ls_error err;
    CHECK(ls_convae_create(&ae, &ac, 1, &err) == LS_OK);
    CHECK(ls_vae_create(&v, &vc, 2, &err) == LS_OK);
    if (!ae || !v) return;
    /* non-zero biases everywhere */
    ls_rng r;
    ls_rng_seed(&r, 3);
    float *vp = ls_vae_params(v), *ap = ls_convae_params(ae);
    for (size_t i = 0; i < ls_vae_num_params(v); i++) vp[i] += 0.05f * ls_rng_normal(&r);
    for (size_t i = 0; i < ls_convae_num_params(ae); i++) ap[i] += 0.05f * ls_rng_normal(&r);
    int n = 300; /* more than one chunk of 256 */
    size_t TC = (size_t)ac.window * ac.channels;
    float *feat = malloc(sizeof(float) * n * vc.input_dim), *ref = malloc(sizeof(float) * n * TC),
          *a = malloc(sizeof(float) * n * TC), *b = malloc(sizeof(float) * n * TC);
    CHECK(ls_vae_sample(v, n, 7, feat, 1, &err) == LS_OK);
    CHECK(ls_convae_decode(ae, feat, n, ref, 1, &err) == LS_OK);
    CHECK(ls_motion_decode_path(v, ae, NULL, n, 7, a, 1, 0, &err) == LS_OK);
    CHECK(ls_motion_decode_path(v, ae, NULL, n, 7, b, 1, 1, &err) == LS_OK);
    CHECK(memcmp(a, ref, sizeof(float) * n * TC) == 0);
    double md = 0;
    for (size_t i = 0; i < n * TC; i++) md = fmax(md, fabs(b[i] - ref[i]));
    CHECK(md < 1e-5);
    CHECK(ls_sample_motion(v, ae, n, 7, a, 1, &err) == LS_OK);
    for (size_t i = 0; i < n * TC; i++) md = fmax(md, fabs(a[i] - ref[i]));
    CHECK(md < 1e-5);
    /* given latents */
    float z[5 * 3];
    ls_rng_normal_fill(&r, z, 15);
    CHECK(ls_vae_decode(v, z, 5, feat, 1, &err) == LS_OK);
    CHECK(ls_convae_decode(ae, feat, 5, ref, 1, &err) == LS_OK);
    CHECK(ls_decode_motion(v, ae, z, 5, a, 1, &err) == LS_OK);
    CHECK(ls_motion_decode_path(v, ae, z, 5, 0, b, 1, 1, &err) == LS_OK);
    for (size_t i = 0; i < 5 * TC; i++) {
        CHECK_NEAR(a[i], ref[i], 1e-5);
        CHECK_NEAR(b[i], ref[i], 1e-5);
    }
    /* mismatched sizes are reported */
    ls_vae *w = NULL;
    vc.input_dim = 12;
    CHECK(ls_vae_create(&w, &vc, 2, &err) == LS_OK);
    CHECK(ls_sample_motion(w, ae, 3, 1, a, 1, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "input_dim 12") != NULL);
    ls_vae_free(w);
    free(feat), free(ref), free(a), free(b);
    ls_vae_free(v);
    ls_convae_free(ae);
}

static void test_vae_rejects_bad_arguments(void)
{
    ls_vae_config c = tiny_vae_config(), bad;
    ls_vae *m = NULL, *z = NULL;
    ls_error err;
    bad = c;
    bad.n_hidden = 0;
    CHECK(ls_vae_create(&z, &bad, 1, &err) == LS_ERR_VALUE && z == NULL);
    CHECK(strstr(err.message, "n_hidden") != NULL);
    bad = c;
    bad.latent = 0;
    CHECK(ls_vae_create(&z, &bad, 1, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "latent") != NULL);
    bad = c;
    bad.hidden[1] = -3;
    CHECK(ls_vae_create(&z, &bad, 1, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "hidden[1]") != NULL);
    CHECK(ls_vae_create(&m, &c, 1, &err) == LS_OK);
    if (!m) return;
    float *x = toy_rows(10, 12, 1), gram[16] = {0};
    ls_train_config tc;
    ls_train_config_default(&tc);
    tc.epochs = 1;
    ls_style_target st = {gram, 4, 4, 1.0f, 0, 0}; /* 4 x 4 != 12 */
    CHECK(ls_vae_train(m, x, 10, &st, &tc, NULL, NULL, NULL, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "input_dim 12") != NULL);
    st.time = 3;
    st.alpha = -1.0f;
    CHECK(ls_vae_train(m, x, 10, &st, &tc, NULL, NULL, NULL, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "alpha") != NULL);
    st.alpha = 1.0f;
    st.gram = NULL;
    CHECK(ls_vae_train(m, x, 10, &st, &tc, NULL, NULL, NULL, &err) == LS_ERR_VALUE);
    st.gram = gram;
    gram[5] = NAN;
    CHECK(ls_vae_train(m, x, 10, &st, &tc, NULL, NULL, NULL, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "gram[1, 1]") != NULL);
    tc.threads = 0;
    CHECK(ls_vae_train(m, x, 10, NULL, &tc, NULL, NULL, NULL, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "threads") != NULL);
    tc.threads = 1;
    tc.batch_size = 0;
    CHECK(ls_vae_train(m, x, 10, NULL, &tc, NULL, NULL, NULL, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "batch_size") != NULL);
    tc.batch_size = 4;
    tc.learning_rate = NAN;
    CHECK(ls_vae_train(m, x, 10, NULL, &tc, NULL, NULL, NULL, &err) == LS_ERR_VALUE);
    CHECK(ls_vae_train(m, x, 0, NULL, &tc, NULL, NULL, NULL, &err) == LS_ERR_VALUE);
    /* copying between different shapes is refused */
    bad = c;
    bad.latent = 4;
    CHECK(ls_vae_create(&z, &bad, 1, &err) == LS_OK);
    CHECK(ls_vae_copy_params(z, m, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "differ") != NULL);
    /* ls_gram_mean */
    float g[16];
    CHECK(ls_gram_mean(x, 0, 3, 4, g, &err) == LS_ERR_VALUE);
    CHECK(ls_gram_mean(NULL, 1, 3, 4, g, &err) == LS_ERR_VALUE);
    x[7] = INFINITY;
    CHECK(ls_gram_mean(x, 2, 3, 4, g, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "map 0, time 1, channel 3") != NULL);
    /* 0 epochs is allowed and changes nothing */
    x[7] = 0.0f;
    size_t np = ls_vae_num_params(m);
    float *p0 = malloc(sizeof(float) * np);
    memcpy(p0, ls_vae_params(m), sizeof(float) * np);
    tc.learning_rate = 1e-3f;
    tc.epochs = 0;
    CHECK(ls_vae_train(m, x, 10, NULL, &tc, NULL, NULL, NULL, &err) == LS_OK);
    CHECK(memcmp(p0, ls_vae_params(m), sizeof(float) * np) == 0);
    free(p0);
    free(x);
    ls_vae_free(z);
    ls_vae_free(m);
}

void tests_models(void)
{
    ls_set_threads(1);
    LS_TEST(test_vae_loss_gradient);
    LS_TEST(test_cvae_loss_gradient);
    LS_TEST(test_vae_training_lowers_loss_and_repeats);
    LS_TEST(test_vae_cancel_and_nan_keep_last_weights);
    LS_TEST(test_cvae_moves_gram_toward_target);
    LS_TEST(test_convae_matches_plain_layers);
    LS_TEST(test_convae_loss_gradient);
    LS_TEST(test_convae_training);
    LS_TEST(test_motion_decode_paths_agree);
    LS_TEST(test_vae_samples_match_toy_gaussian);
    LS_TEST(test_vae_rejects_bad_arguments);
}
