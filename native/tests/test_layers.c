/* test_layers.c - the neural core's layers: finite-difference gradient checks
 * for every backward pass, losses, Adam, the random generator.
 *
 * Each check builds a scalar L = <r, layer(x)> with a random weighting r (or
 * the loss itself), gets the analytic gradient from *_backward with dy = r,
 * and compares it with central differences (float layers, sums in double,
 * step 1e-2 on values of order 1, tolerance 2e-3 absolute + 1e-2 relative). */
#include "test.h"
#include "../src/nn_layers.h"

#include <stdlib.h>
#include <string.h>

typedef double (*loss_fn)(void *ctx);

static void fill_uniform(float *x, size_t n, ls_rng *r, float lo, float hi)
{
    for (size_t i = 0; i < n; i++) x[i] = lo + (hi - lo) * ls_rng_uniform(r);
}

static double dotd(const float *a, const float *b, size_t n)
{
    double s = 0.0;
    for (size_t i = 0; i < n; i++) s += (double)a[i] * b[i];
    return s;
}

/* Compare analytic[i] with the central difference of f in p[i] for up to
 * `probes` entries (all when n is small).  Returns the number of mismatches. */
static int fd_check(const char *what, loss_fn f, void *ctx, float *p, const float *analytic,
                    size_t n, float eps, int probes)
{
    int bad = 0;
    ls_rng r;
    ls_rng_seed(&r, 99);
    size_t count = n < (size_t)probes ? n : (size_t)probes;
    for (size_t k = 0; k < count; k++) {
        size_t i = n <= (size_t)probes ? k : ls_rng_below(&r, (uint32_t)n);
        float old = p[i];
        p[i] = old + eps;
        double lp = f(ctx);
        p[i] = old - eps;
        double lm = f(ctx);
        p[i] = old;
        double num = (lp - lm) / (2.0 * (double)eps);
        double a = analytic[i];
        double tol = 2e-3 + 1e-2 * fmax(fabs(a), fabs(num));
        if (!(fabs(a - num) <= tol)) {
            if (bad < 3) {
                char msg[200];
                snprintf(msg, sizeof msg, "%s[%zu]: analytic %.6g numeric %.6g", what, i, a, num);
                ls_test_fail(__FILE__, __LINE__, msg);
            }
            bad++;
        }
    }
    return bad;
}

/* ---- dense ---- */

typedef struct {
    int B, in, out;
    float *x, *w, *b, *y, *r;
} dense_ctx;

static double dense_loss(void *c)
{
    dense_ctx *d = c;
    ls_dense_forward(d->y, d->x, d->w, d->b, d->B, d->in, d->out);
    return dotd(d->y, d->r, (size_t)d->B * d->out);
}

static void test_dense_gradients(void)
{
    ls_rng g;
    ls_rng_seed(&g, 1);
    dense_ctx d = {3, 5, 4, 0, 0, 0, 0, 0};
    d.x = malloc(sizeof(float) * 15);
    d.w = malloc(sizeof(float) * 20);
    d.b = malloc(sizeof(float) * 4);
    d.y = malloc(sizeof(float) * 12);
    d.r = malloc(sizeof(float) * 12);
    fill_uniform(d.x, 15, &g, -1, 1);
    fill_uniform(d.w, 20, &g, -1, 1);
    fill_uniform(d.b, 4, &g, -1, 1);
    fill_uniform(d.r, 12, &g, -1, 1);
    float dx[15] = {0}, dw[20] = {0}, db[4] = {0};
    /* forward value against a naive loop */
    dense_loss(&d);
    double ref = 0.0;
    for (int i = 0; i < 3; i++)
        for (int o = 0; o < 4; o++) {
            double s = d.b[o];
            for (int k = 0; k < 5; k++) s += (double)d.w[o * 5 + k] * d.x[i * 5 + k];
            CHECK_NEAR(d.y[i * 4 + o], s, 1e-5);
            ref += s * d.r[i * 4 + o];
        }
    CHECK_NEAR(dense_loss(&d), ref, 1e-4);
    ls_dense_backward(dx, dw, db, d.r, d.x, d.w, 3, 5, 4);
    CHECK(fd_check("dense dx", dense_loss, &d, d.x, dx, 15, 1e-2f, 100) == 0);
    CHECK(fd_check("dense dw", dense_loss, &d, d.w, dw, 20, 1e-2f, 100) == 0);
    CHECK(fd_check("dense db", dense_loss, &d, d.b, db, 4, 1e-2f, 100) == 0);
    /* accumulation: a second backward doubles the gradient; NULL skips */
    float dw2[20];
    memcpy(dw2, dw, sizeof dw);
    ls_dense_backward(NULL, dw, NULL, d.r, d.x, d.w, 3, 5, 4);
    for (int i = 0; i < 20; i++) CHECK_NEAR(dw[i], 2 * dw2[i], 1e-5);
    free(d.x), free(d.w), free(d.b), free(d.y), free(d.r);
}

/* ---- activations ---- */

typedef struct {
    int relu;
    size_t n;
    float *x, *y, *r;
} act_ctx;

static double act_loss(void *c)
{
    act_ctx *a = c;
    if (a->relu) ls_relu_forward(a->y, a->x, a->n);
    else ls_tanh_forward(a->y, a->x, a->n);
    return dotd(a->y, a->r, a->n);
}

static void test_activation_gradients(void)
{
    ls_rng g;
    ls_rng_seed(&g, 2);
    for (int relu = 0; relu < 2; relu++) {
        float x[40], y[40], r[40], dx[40] = {0};
        fill_uniform(x, 40, &g, -2, 2);
        for (int i = 0; i < 40; i++)
            if (fabsf(x[i]) < 0.05f) x[i] = 0.3f; /* keep away from the ReLU kink */
        fill_uniform(r, 40, &g, -1, 1);
        act_ctx a = {relu, 40, x, y, r};
        act_loss(&a);
        if (relu) ls_relu_backward(dx, r, y, 40);
        else ls_tanh_backward(dx, r, y, 40);
        CHECK(fd_check(relu ? "relu dx" : "tanh dx", act_loss, &a, x, dx, 40, 1e-2f, 100) == 0);
    }
}

/* ---- conv1d ---- */

typedef struct {
    int B, T, Cin, Cout, K;
    float *x, *w, *b, *y, *r, *cols;
} conv_ctx;

static double conv_loss(void *c)
{
    conv_ctx *d = c;
    ls_conv1d_forward(d->y, d->cols, d->x, d->w, d->b, d->B, d->T, d->Cin, d->Cout, d->K);
    return dotd(d->y, d->r, (size_t)d->B * d->T * d->Cout);
}

static void test_conv1d_gradients(void)
{
    ls_rng g;
    ls_rng_seed(&g, 3);
    conv_ctx d = {2, 7, 3, 4, 5, 0, 0, 0, 0, 0, 0};
    size_t nx = 2 * 7 * 3, nw = 4 * 5 * 3, ny = 2 * 7 * 4;
    d.x = malloc(sizeof(float) * nx);
    d.w = malloc(sizeof(float) * nw);
    d.b = malloc(sizeof(float) * 4);
    d.y = malloc(sizeof(float) * ny);
    d.r = malloc(sizeof(float) * ny);
    d.cols = malloc(sizeof(float) * 2 * 7 * 5 * 3);
    float *dcols = malloc(sizeof(float) * 2 * 7 * 5 * 3);
    float *dx = calloc(nx, sizeof(float)), *dw = calloc(nw, sizeof(float)), db[4] = {0};
    fill_uniform(d.x, nx, &g, -1, 1);
    fill_uniform(d.w, nw, &g, -1, 1);
    fill_uniform(d.b, 4, &g, -1, 1);
    fill_uniform(d.r, ny, &g, -1, 1);
    conv_loss(&d);
    /* naive 'same' convolution */
    for (int b = 0; b < 2; b++)
        for (int t = 0; t < 7; t++)
            for (int o = 0; o < 4; o++) {
                double s = d.b[o];
                for (int k = 0; k < 5; k++) {
                    int tt = t + k - 2;
                    if (tt < 0 || tt >= 7) continue;
                    for (int c = 0; c < 3; c++)
                        s += (double)d.w[(o * 5 + k) * 3 + c] * d.x[(b * 7 + tt) * 3 + c];
                }
                CHECK_NEAR(d.y[(b * 7 + t) * 4 + o], s, 1e-5);
            }
    ls_conv1d_backward(dx, dw, db, dcols, d.r, d.cols, d.w, 2, 7, 3, 4, 5);
    CHECK(fd_check("conv dx", conv_loss, &d, d.x, dx, nx, 1e-2f, 200) == 0);
    CHECK(fd_check("conv dw", conv_loss, &d, d.w, dw, nw, 1e-2f, 200) == 0);
    CHECK(fd_check("conv db", conv_loss, &d, d.b, db, 4, 1e-2f, 200) == 0);
    free(d.x), free(d.w), free(d.b), free(d.y), free(d.r), free(d.cols), free(dcols), free(dx),
        free(dw);
}

/* ---- pooling, un-pooling, dropout ---- */

typedef struct {
    int kind; /* 0 maxpool, 1 unpool repeat, 2 unpool slot, 3 dropout */
    int B, T, C;
    float *x, *y, *r, *mask;
    uint8_t *arg;
} pool_ctx;

static double pool_loss(void *c)
{
    pool_ctx *p = c;
    size_t ny;
    if (p->kind == 0) {
        ls_maxpool2_forward(p->y, p->arg, p->x, p->B, p->T, p->C);
        ny = (size_t)p->B * p->T / 2 * p->C;
    } else if (p->kind == 1) {
        ls_unpool_repeat_forward(p->y, p->x, p->B, p->T / 2, p->C, 0.5f);
        ny = (size_t)p->B * p->T * p->C;
    } else if (p->kind == 2) {
        ls_unpool_slot_forward(p->y, p->x, p->arg, p->B, p->T / 2, p->C);
        ny = (size_t)p->B * p->T * p->C;
    } else {
        ny = (size_t)p->B * p->T * p->C;
        for (size_t i = 0; i < ny; i++) p->y[i] = p->x[i] * p->mask[i];
    }
    return dotd(p->y, p->r, ny);
}

static void test_pool_unpool_dropout_gradients(void)
{
    ls_rng g;
    ls_rng_seed(&g, 4);
    enum { B = 2, T = 6, C = 3, N = B * T * C };
    float x[N], y[N], r[N], mask[N], dx[N];
    uint8_t arg[N];
    const char *names[4] = {"maxpool dx", "unpool repeat dx", "unpool slot dx", "dropout dx"};
    for (int kind = 0; kind < 4; kind++) {
        pool_ctx p = {kind, B, T, C, x, y, r, mask, arg};
        size_t nx = kind == 1 || kind == 2 ? N / 2 : N;
        fill_uniform(x, N, &g, -1, 1);
        fill_uniform(r, N, &g, -1, 1);
        memset(dx, 0, sizeof dx);
        if (kind == 0) /* separate pairs so no tie flips under the probe step */
            for (int i = 0; i < N; i += 2 * C)
                for (int c = 0; c < C; c++)
                    if (fabsf(x[i + c] - x[i + C + c]) < 0.1f) x[i + c] += 0.3f;
        if (kind == 2)
            for (int i = 0; i < N / 2; i++) arg[i] = (uint8_t)ls_rng_below(&g, 2);
        if (kind == 3) {
            float tmp[N];
            ls_dropout_forward(tmp, mask, x, N, 0.25f, &g);
            int zeros = 0;
            for (int i = 0; i < N; i++) {
                zeros += mask[i] == 0.0f;
                CHECK(mask[i] == 0.0f || fabsf(mask[i] - 1.0f / 0.75f) < 1e-6f);
                CHECK(tmp[i] == x[i] * mask[i]);
            }
            CHECK(zeros > 0 && zeros < N / 2);
        }
        pool_loss(&p);
        if (kind == 0) ls_maxpool2_backward(dx, r, arg, B, T, C);
        if (kind == 1) ls_unpool_repeat_backward(dx, r, B, T / 2, C, 0.5f);
        if (kind == 2) ls_unpool_slot_backward(dx, r, arg, B, T / 2, C);
        if (kind == 3) ls_dropout_backward(dx, r, mask, N);
        CHECK(fd_check(names[kind], pool_loss, &p, x, dx, nx, 1e-2f, 100) == 0);
    }
    /* maxpool picks the maximum of each pair */
    float xs[8] = {1, 5, 2, -1, 3, 3, -2, 0}, ys[4];
    uint8_t as[4];
    ls_maxpool2_forward(ys, as, xs, 1, 4, 2);
    CHECK(ys[0] == 2 && ys[1] == 5 && ys[2] == 3 && ys[3] == 3);
    CHECK(as[0] == 1 && as[1] == 0 && as[2] == 0 && as[3] == 0);
}

/* ---- losses ---- */

typedef struct {
    int B, dim, time, ch, N;
    float *y, *t, *mu, *lv, *ws;
    float alpha;
    int kind; /* 0 mse, 1 kl, 2 gram, 3 batch-mean gram */
} loss_ctx;

static double loss_value(void *c)
{
    loss_ctx *l = c;
    if (l->kind == 0) return ls_mse_loss(NULL, l->y, l->t, l->B, (size_t)l->dim, 1.0f);
    if (l->kind == 1) return ls_kl_loss(NULL, NULL, l->mu, l->lv, l->B, l->dim, 1.0f);
    if (l->kind == 3) return ls_gram_batch_loss(NULL, l->y, l->t, l->alpha, l->N, l->time, l->ch, l->ws);
    return ls_gram_loss(NULL, l->y, l->t, l->alpha, l->N, l->time, l->ch, l->ws);
}

static void test_loss_gradients(void)
{
    ls_rng g;
    ls_rng_seed(&g, 5);
    /* squared error */
    float y[24], t[24], dy[24] = {0};
    fill_uniform(y, 24, &g, -1, 1);
    fill_uniform(t, 24, &g, -1, 1);
    loss_ctx l = {4, 6, 0, 0, 0, y, t, 0, 0, 0, 0, 0};
    double v = ls_mse_loss(dy, y, t, 4, 6, 1.0f), ref = 0;
    for (int i = 0; i < 24; i++) ref += 0.5 * (y[i] - t[i]) * (y[i] - t[i]) / 4;
    CHECK_NEAR(v, ref, 1e-6);
    CHECK(fd_check("mse dy", loss_value, &l, y, dy, 24, 1e-2f, 100) == 0);
    /* KL */
    float mu[12], lv[12], dmu[12] = {0}, dlv[12] = {0};
    fill_uniform(mu, 12, &g, -1, 1);
    fill_uniform(lv, 12, &g, -1, 1);
    loss_ctx k = {3, 4, 0, 0, 0, 0, 0, mu, lv, 0, 0, 1};
    double kv = ls_kl_loss(dmu, dlv, mu, lv, 3, 4, 1.0f);
    ref = 0;
    for (int i = 0; i < 12; i++) ref += 0.5 * (exp(lv[i]) + mu[i] * mu[i] - 1 - lv[i]) / 3;
    CHECK_NEAR(kv, ref, 1e-5);
    CHECK(fd_check("kl dmu", loss_value, &k, mu, dmu, 12, 1e-2f, 100) == 0);
    CHECK(fd_check("kl dlogvar", loss_value, &k, lv, dlv, 12, 1e-2f, 100) == 0);
    /* zero KL exactly at the prior */
    float z0[4] = {0}, dz0[4] = {0};
    CHECK_NEAR(ls_kl_loss(dz0, dz0, z0, z0, 1, 4, 1.0f), 0.0, 1e-12);
}

static void test_gram_loss_and_gradient(void)
{
    ls_rng g;
    ls_rng_seed(&g, 6);
    enum { N = 3, TM = 5, CH = 4, M = N * TM * CH };
    float y[M], dy[M] = {0}, target[CH * CH], other[M];
    fill_uniform(y, M, &g, -1, 1);
    fill_uniform(other, M, &g, -1, 1);
    ls_gram_mean_compute(target, other, N, TM, CH);
    /* gram mean against a naive sum, and symmetry */
    for (int a = 0; a < CH; a++)
        for (int b = 0; b < CH; b++) {
            double s = 0;
            for (int i = 0; i < N * TM; i++) s += (double)other[i * CH + a] * other[i * CH + b];
            CHECK_NEAR(target[a * CH + b], s / (N * TM), 1e-5);
        }
    float *ws = malloc(sizeof(float) * ls_gram_loss_ws(N, TM, CH));
    float alpha = 2.5f;
    double v = ls_gram_loss(dy, y, target, alpha, N, TM, CH, ws);
    /* direct definition */
    double ref = 0;
    for (int i = 0; i < N; i++)
        for (int a = 0; a < CH; a++)
            for (int b = 0; b < CH; b++) {
                double s = 0;
                for (int t = 0; t < TM; t++)
                    s += (double)y[(i * TM + t) * CH + a] * y[(i * TM + t) * CH + b];
                double d = s / TM - target[a * CH + b];
                ref += alpha * d * d / N;
            }
    CHECK_NEAR(v, ref, 1e-5 * fmax(1.0, ref));
    loss_ctx l = {0, 0, TM, CH, N, y, target, 0, 0, ws, alpha, 2};
    CHECK(fd_check("gram dy", loss_value, &l, y, dy, M, 1e-2f, 200) == 0);
    /* the loss vanishes when every map has the target Gram */
    float one[TM * CH], tg[CH * CH];
    fill_uniform(one, TM * CH, &g, -1, 1);
    ls_gram_mean_compute(tg, one, 1, TM, CH);
    CHECK_NEAR(ls_gram_loss(NULL, one, tg, alpha, 1, TM, CH, ws), 0.0, 1e-5);

    /* the batch form: alpha * ||mean_i G_i - target||^2, against its definition ... */
    float dyb[M] = {0};
    double vb = ls_gram_batch_loss(dyb, y, target, alpha, N, TM, CH, ws);
    double refb = 0;
    for (int a = 0; a < CH; a++)
        for (int b = 0; b < CH; b++) {
            double s = 0;
            for (int i = 0; i < N * TM; i++) s += (double)y[i * CH + a] * y[i * CH + b];
            double d = s / (N * TM) - target[a * CH + b];
            refb += alpha * d * d;
        }
    CHECK_NEAR(vb, refb, 1e-5 * fmax(1.0, refb));
    /* ... by finite differences ... */
    loss_ctx lb = {0, 0, TM, CH, N, y, target, 0, 0, ws, alpha, 3};
    CHECK(fd_check("gram batch dy", loss_value, &lb, y, dyb, M, 1e-2f, 200) == 0);
    /* ... zero when the batch's mean Gram is the target though no single map's is */
    CHECK_NEAR(ls_gram_batch_loss(NULL, other, target, alpha, N, TM, CH, ws), 0.0, 1e-5);
    CHECK(ls_gram_loss(NULL, other, target, alpha, N, TM, CH, ws) > 1e-3);
    free(ws);
}

/* ---- Adam ---- */

static void test_adam_matches_reference(void)
{
    enum { n = 11 };
    float p[n], g[n], m[n] = {0}, v[n] = {0};
    double pr[n], mr[n] = {0}, vr[n] = {0};
    ls_rng r;
    ls_rng_seed(&r, 7);
    fill_uniform(p, n, &r, -1, 1);
    for (int i = 0; i < n; i++) pr[i] = p[i];
    ls_adam opt = {0.01f, 0.9f, 0.999f, 1e-8f, 0};
    for (int t = 1; t <= 5; t++) {
        fill_uniform(g, n, &r, -1, 1);
        ls_adam_step s = ls_adam_coeffs(&opt, t, 0.5f, 0.01f);
        ls_adam_update(p, g, m, v, n, &s);
        for (int i = 0; i < n; i++) {
            double gg = 0.5 * g[i] + (pr[i] > 0 ? 0.01 : pr[i] < 0 ? -0.01 : 0);
            mr[i] = 0.9 * mr[i] + 0.1 * gg;
            vr[i] = 0.999 * vr[i] + 0.001 * gg * gg;
            double mh = mr[i] / (1 - pow(0.9, t)), vh = vr[i] / (1 - pow(0.999, t));
            pr[i] -= 0.01 * mh / (sqrt(vh) + 1e-8);
        }
    }
    for (int i = 0; i < n; i++) CHECK_NEAR(p[i], pr[i], 1e-5);
    /* the SIMD paths (one call over 37 values) and the scalar path (one call
     * per value) give bit-identical results */
    {
        float a[37], b[37], ga[37], ma[37] = {0}, va[37] = {0}, mb[37] = {0}, vb[37] = {0};
        fill_uniform(a, 37, &r, -1, 1);
        memcpy(b, a, sizeof a);
        for (int t = 1; t <= 3; t++) {
            fill_uniform(ga, 37, &r, -1, 1);
            ls_adam_step s = ls_adam_coeffs(&opt, t, 0.7f, 0.003f);
            ls_adam_update(a, ga, ma, va, 37, &s);
            for (int i = 0; i < 37; i++) ls_adam_update(b + i, ga + i, mb + i, vb + i, 1, &s);
        }
        CHECK(memcmp(a, b, sizeof a) == 0 && memcmp(ma, mb, sizeof ma) == 0 &&
              memcmp(va, vb, sizeof va) == 0);
    }
    /* the first step moves every parameter by about lr */
    float q[4] = {0.5f, -0.5f, 0.1f, 2}, gq[4] = {1, -3, 0.2f, -0.01f}, mq[4] = {0}, vq[4] = {0};
    ls_adam_step s = ls_adam_coeffs(&opt, 1, 1.0f, 0.0f);
    ls_adam_update(q, gq, mq, vq, 4, &s);
    CHECK_NEAR(q[0], 0.49, 1e-5);
    CHECK_NEAR(q[1], -0.49, 1e-5);
    CHECK_NEAR(q[3], 2.01, 1e-5);
}

/* ---- random generator ---- */

static void test_rng_repeats_and_shuffles(void)
{
    ls_rng a, b;
    ls_rng_seed(&a, 42);
    ls_rng_seed(&b, 42);
    for (int i = 0; i < 100; i++) CHECK(ls_rng_u64(&a) == ls_rng_u64(&b));
    ls_rng_seed(&b, 43);
    CHECK(ls_rng_u64(&a) != ls_rng_u64(&b));
    /* normal moments */
    double s = 0, s2 = 0;
    int n = 20000;
    for (int i = 0; i < n; i++) {
        double z = ls_rng_normal(&a);
        s += z;
        s2 += z * z;
    }
    CHECK_NEAR(s / n, 0.0, 0.03);
    CHECK_NEAR(s2 / n, 1.0, 0.04);
    /* uniform in [0, 1) */
    for (int i = 0; i < 1000; i++) {
        float u = ls_rng_uniform(&a);
        CHECK(u >= 0.0f && u < 1.0f);
    }
    /* shuffle is a permutation and moves things */
    int idx[50], seen[50] = {0}, moved = 0;
    for (int i = 0; i < 50; i++) idx[i] = i;
    ls_rng_shuffle(&a, idx, 50);
    for (int i = 0; i < 50; i++) {
        CHECK(idx[i] >= 0 && idx[i] < 50);
        if (idx[i] >= 0 && idx[i] < 50) seen[idx[i]]++;
        moved += idx[i] != i;
    }
    for (int i = 0; i < 50; i++) CHECK(seen[i] == 1);
    CHECK(moved > 25);
}

void tests_layers(void)
{
    ls_set_threads(1);
    LS_TEST(test_dense_gradients);
    LS_TEST(test_activation_gradients);
    LS_TEST(test_conv1d_gradients);
    LS_TEST(test_pool_unpool_dropout_gradients);
    LS_TEST(test_loss_gradients);
    LS_TEST(test_gram_loss_and_gradient);
    LS_TEST(test_adam_matches_reference);
    LS_TEST(test_rng_repeats_and_shuffles);
}
