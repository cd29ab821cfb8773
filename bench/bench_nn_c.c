/* bench_nn_c.c - pure C timing harness of the neural core (no Python).
 *
 * Build and run from the repository root:
 *   cc -O2 -std=c11 -D_POSIX_C_SOURCE=200809L -Inative/include -Inative/src \
 *      $(pkg-config --cflags openblas) bench/bench_nn_c.c native/src/[a-z]*.c \
 *      $(pkg-config --libs openblas) -lm -lpthread -o /tmp/bench_nn_c
 *   /tmp/bench_nn_c all            CVAE b32/b128, VAE b32, ConvAE b64, sampling 1000
 *   /tmp/bench_nn_c cvae 32        one measurement
 *   /tmp/bench_nn_c unpool FILE N  Holden un-pooling vs nearest-neighbour repeat:
 *                                  FILE holds N windows of 60 x 66 float32 (raw);
 *                                  trains both, prints held-out error and speed
 *   /tmp/bench_nn_c warmstart NEUTRAL N STYLE M [EPOCHS]
 *                                  CVAE from a trained neutral VAE vs from scratch:
 *                                  ConvAE on both sets, neutral VAE, then the style
 *                                  loss per epoch of both CVAEs and the Gram distance
 *                                  of their samples to the target
 * Paper sizes, synthetic data, 1 thread (THREADS=n to change). */
#include "ls_nn.h"
#include "nn_convae.h"
#include "nn_layers.h"

#include <cblas.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* CPU time of the process by default (the machine is shared; with 1 thread
 * this is the time our work actually ran); WALL=1 for wall-clock time. */
static double now(void)
{
    struct timespec t;
    clock_gettime(getenv("WALL") ? CLOCK_MONOTONIC : CLOCK_PROCESS_CPUTIME_ID, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int threads(void)
{
    const char *s = getenv("THREADS");
    return s ? atoi(s) : 1;
}

static float *random_data(size_t n, uint64_t seed, float scale)
{
    ls_rng r;
    ls_rng_seed(&r, seed);
    float *x = malloc(sizeof(float) * n);
    for (size_t i = 0; i < n; i++) x[i] = scale * ls_rng_normal(&r);
    return x;
}

static void die(int rc, const ls_error *err)
{
    if (rc) {
        fprintf(stderr, "error %d: %s\n", rc, err->message);
        exit(1);
    }
}

/* Steady-state timing: the progress callback stamps the clock; the first
 * `skip` steps (page faults, warm-up) are left out. */
typedef struct stamp {
    int calls, skip;
    double t_first, t_last;
    int counted;
} stamp;

static int stamp_progress(void *user, int epoch, int step, int steps, const float *l, int nl)
{
    stamp *s = user;
    (void)epoch, (void)l, (void)nl;
    if (step == steps) return 0;
    s->calls++;
    if (s->calls == s->skip) s->t_first = now();
    if (s->calls > s->skip) {
        s->t_last = now();
        s->counted++;
    }
    return 0;
}

/* samples per second of (C)VAE training at batch b; style != 0 adds the Gram loss */
static double bench_vae(int b, int style, int n, int epochs)
{
    ls_vae_config c;
    ls_vae_config_default(&c);
    ls_vae *m;
    ls_error err;
    die(ls_vae_create(&m, &c, 1, &err), &err);
    float *x = random_data((size_t)n * c.input_dim, 2, 0.3f);
    float gram[256 * 256];
    ls_gram_mean(x, 4, 30, 256, gram, &err);
    ls_style_target st = {gram, 30, 256, 200.0f, 0, 0};
    ls_train_config tc;
    ls_train_config_default(&tc);
    tc.batch_size = b;
    tc.learning_rate = 1e-4f;
    tc.threads = threads();
    if (getenv("CLIP")) tc.grad_clip = 1e30f; /* stored-gradient path, for comparison */
    if (getenv("PRECISION")) tc.precision = atoi(getenv("PRECISION")); /* 0 auto, 1 fp32, 2 bf16 */
    tc.epochs = 1; /* warm-up */
    die(ls_vae_train(m, x, b * 2, style ? &st : NULL, &tc, NULL, NULL, NULL, &err), &err);
    tc.epochs = epochs;
    stamp sp = {0, 3, 0, 0, 0};
    die(ls_vae_train(m, x, n, style ? &st : NULL, &tc, stamp_progress, &sp, NULL, &err), &err);
    free(x);
    ls_vae_free(m);
    return (double)b * sp.counted / (sp.t_last - sp.t_first);
}

static double bench_convae(int b, int n, int epochs)
{
    ls_convae_config c;
    ls_convae_config_default(&c);
    ls_convae *m;
    ls_error err;
    die(ls_convae_create(&m, &c, 1, &err), &err);
    float *x = random_data((size_t)n * 60 * 66, 3, 1.0f);
    ls_train_config tc;
    ls_train_config_default(&tc);
    tc.batch_size = b;
    tc.threads = threads();
    tc.epochs = 1;
    die(ls_convae_train(m, x, b, &tc, NULL, NULL, NULL, &err), &err);
    tc.epochs = epochs;
    stamp sp = {0, 2, 0, 0, 0};
    die(ls_convae_train(m, x, n, &tc, stamp_progress, &sp, NULL, &err), &err);
    free(x);
    ls_convae_free(m);
    return (double)b * sp.counted / (sp.t_last - sp.t_first);
}

static double bench_sample(int n, int reps, int fused)
{
    ls_vae_config vc;
    ls_vae_config_default(&vc);
    ls_convae_config cc;
    ls_convae_config_default(&cc);
    ls_vae *v;
    ls_convae *a;
    ls_error err;
    die(ls_vae_create(&v, &vc, 1, &err), &err);
    die(ls_convae_create(&a, &cc, 1, &err), &err);
    float *y = malloc(sizeof(float) * (size_t)n * 7680), *x = malloc(sizeof(float) * (size_t)n * 60 * 66);
    double best = 1e9;
    for (int r = 0; r < reps; r++) {
        double t0 = now();
        if (fused) {
            die(ls_sample_motion(v, a, n, (uint64_t)r, x, threads(), &err), &err);
        } else {
            die(ls_vae_sample(v, n, (uint64_t)r, y, threads(), &err), &err);
            die(ls_convae_decode(a, y, n, x, threads(), &err), &err);
        }
        double dt = now() - t0;
        if (dt < best) best = dt;
    }
    free(x);
    free(y);
    ls_vae_free(v);
    ls_convae_free(a);
    return best;
}

static double bench_sgemm(void)
{
    int M = 64, N = 7680, K = 512;
    float *A = random_data((size_t)M * K, 1, 1), *B = random_data((size_t)K * N, 2, 1),
          *C = calloc((size_t)M * N, sizeof(float));
    ls_set_threads(threads());
    int reps = 0;
    double t0 = now(), dt;
    do {
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, M, N, K, 1, A, K, B, K, 0, C, N);
        reps++;
        dt = now() - t0;
    } while (dt < 0.5);
    free(A), free(B), free(C);
    return 2.0 * M * N * K * reps / dt / 1e9;
}

/* Held-out reconstruction error (RMS per value, in data units) and training
 * speed of the two un-pooling schemes on real windows. */
static void bench_unpool(const char *path, int n, int epochs)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        perror(path);
        exit(1);
    }
    size_t per = 60 * 66;
    float *x = malloc(sizeof(float) * per * n);
    if (fread(x, sizeof(float) * per, (size_t)n, f) != (size_t)n) {
        fprintf(stderr, "%s: fewer than %d windows\n", path, n);
        exit(1);
    }
    fclose(f);
    /* shuffle windows so the held-out fifth is not one recording */
    ls_rng r;
    ls_rng_seed(&r, 5);
    int *idx = malloc(sizeof(int) * n);
    for (int i = 0; i < n; i++) idx[i] = i;
    ls_rng_shuffle(&r, idx, n);
    float *xs = malloc(sizeof(float) * per * n);
    for (int i = 0; i < n; i++) memcpy(xs + per * i, x + per * idx[i], sizeof(float) * per);
    int n_test = n / 5, n_train = n - n_test;
    float *test = xs + per * n_train;
    for (int holden = 0; holden < 2; holden++) {
        ls_convae_config c;
        ls_convae_config_default(&c);
        ls_convae *m;
        ls_error err;
        die(ls_convae_create(&m, &c, 1, &err), &err);
        ls_convae_set_holden_unpool(m, holden);
        ls_train_config tc;
        ls_train_config_default(&tc);
        tc.batch_size = 64;
        tc.learning_rate = 1e-3f;
        tc.epochs = epochs;
        tc.threads = threads();
        float *hist = malloc(sizeof(float) * epochs);
        double t0 = now();
        die(ls_convae_train(m, xs, n_train, &tc, NULL, NULL, hist, &err), &err);
        double dt = now() - t0;
        float *y = malloc(sizeof(float) * (size_t)n_test * 30 * 256), *xr = malloc(sizeof(float) * per * n_test);
        ls_convae_encode(m, test, n_test, y, 1, &err);
        ls_convae_decode(m, y, n_test, xr, 1, &err);
        double se = 0, var = 0;
        for (size_t i = 0; i < per * n_test; i++) {
            se += (xr[i] - test[i]) * (double)(xr[i] - test[i]);
            var += (double)test[i] * test[i];
        }
        printf("unpool %-8s train %d x %d epochs: %.1f clips/s, final train loss %.3f, "
               "held-out RMS %.4f (relative %.4f)\n",
               holden ? "holden" : "repeat", n_train, epochs, n_train * (double)epochs / dt,
               hist[epochs - 1], sqrt(se / (per * n_test)), sqrt(se / var));
        free(y), free(xr), free(hist);
        ls_convae_free(m);
    }
    free(x), free(xs), free(idx);
}

static float *read_windows(const char *path, int n)
{
    FILE *f = fopen(path, "rb");
    size_t per = 60 * 66;
    float *x = malloc(sizeof(float) * per * n);
    if (!f || fread(x, sizeof(float) * per, (size_t)n, f) != (size_t)n) {
        fprintf(stderr, "%s: cannot read %d windows\n", path, n);
        exit(1);
    }
    fclose(f);
    return x;
}

static double gram_distance(const ls_vae *v, const float *target, int n)
{
    ls_error err;
    float *s = malloc(sizeof(float) * (size_t)n * 7680), *g = malloc(sizeof(float) * 256 * 256);
    die(ls_vae_sample(v, n, 99, s, threads(), &err), &err);
    die(ls_gram_mean(s, n, 30, 256, g, &err), &err);
    double d = 0, t2 = 0;
    for (int i = 0; i < 256 * 256; i++) {
        d += (g[i] - target[i]) * (double)(g[i] - target[i]);
        t2 += (double)target[i] * target[i];
    }
    free(s), free(g);
    return sqrt(d / t2);
}

static void bench_warmstart(const char *pn, int nn, const char *ps, int ns, int epochs)
{
    float *xn = read_windows(pn, nn), *xs = read_windows(ps, ns);
    size_t per = 60 * 66;
    float *all = malloc(sizeof(float) * per * (nn + ns));
    memcpy(all, xn, sizeof(float) * per * nn);
    memcpy(all + per * nn, xs, sizeof(float) * per * ns);
    ls_error err;
    ls_convae_config cc;
    ls_convae_config_default(&cc);
    ls_convae *ae;
    die(ls_convae_create(&ae, &cc, 1, &err), &err);
    ls_train_config tc;
    ls_train_config_default(&tc);
    tc.batch_size = 64;
    tc.epochs = 25;
    tc.threads = threads();
    die(ls_convae_train(ae, all, nn + ns, &tc, NULL, NULL, NULL, &err), &err);
    float *yn = malloc(sizeof(float) * 7680 * nn), *ys = malloc(sizeof(float) * 7680 * ns);
    die(ls_convae_encode(ae, xn, nn, yn, threads(), &err), &err);
    die(ls_convae_encode(ae, xs, ns, ys, threads(), &err), &err);
    float *target = malloc(sizeof(float) * 256 * 256), *gn = malloc(sizeof(float) * 256 * 256);
    die(ls_gram_mean(ys, ns, 30, 256, target, &err), &err);
    die(ls_gram_mean(yn, nn, 30, 256, gn, &err), &err);
    double dn = 0, t2 = 0;
    for (int i = 0; i < 256 * 256; i++) {
        dn += (gn[i] - target[i]) * (double)(gn[i] - target[i]);
        t2 += (double)target[i] * target[i];
    }
    printf("data: neutral %d windows, style %d; relative Gram distance neutral data -> style %.3f\n",
           nn, ns, sqrt(dn / t2));
    ls_vae_config vc;
    ls_vae_config_default(&vc);
    ls_vae *neutral, *warm, *scratch;
    die(ls_vae_create(&neutral, &vc, 1, &err), &err);
    die(ls_vae_create(&warm, &vc, 1, &err), &err);
    die(ls_vae_create(&scratch, &vc, 2, &err), &err);
    tc.batch_size = 32;
    tc.learning_rate = 1e-4f;
    tc.epochs = 3 * epochs;
    die(ls_vae_train(neutral, yn, nn, NULL, &tc, NULL, NULL, NULL, &err), &err);
    printf("neutral VAE (%d epochs): samples' relative Gram distance to style %.3f\n", tc.epochs,
           gram_distance(neutral, target, 500));
    ls_style_target st = {target, 30, 256, 200.0f, 0, 0};
    const char *as = getenv("ALPHA"), *prior = getenv("PRIOR");
    if (as) st.alpha = (float)atof(as);
    if (prior) st.prior_samples = atoi(prior);
    printf("style loss on the posterior z plus %d prior samples per batch\n", st.prior_samples);
    die(ls_vae_copy_params(warm, neutral, &err), &err);
    tc.epochs = epochs;
    float *hw = malloc(sizeof(float) * 4 * epochs), *hs = malloc(sizeof(float) * 4 * epochs);
    die(ls_vae_train(warm, yn, nn, &st, &tc, NULL, NULL, hw, &err), &err);
    die(ls_vae_train(scratch, yn, nn, &st, &tc, NULL, NULL, hs, &err), &err);
    printf("alpha %g; epoch: warm {total, rec, kl, style} | scratch {total, rec, kl, style}\n",
           (double)st.alpha);
    for (int e = 0; e < epochs; e++)
        if (e < 5 || e % 5 == 4 || e == epochs - 1)
            printf("  %3d  %9.1f %9.1f %7.1f %9.2f | %9.1f %9.1f %7.1f %9.2f\n", e + 1, hw[4 * e],
                   hw[4 * e + 1], hw[4 * e + 2], hw[4 * e + 3], hs[4 * e], hs[4 * e + 1],
                   hs[4 * e + 2], hs[4 * e + 3]);
    /* epochs until the scratch model reaches the warm model's style after k epochs */
    for (int k = 1; k <= epochs; k *= 2) {
        int e2 = -1;
        for (int e = 0; e < epochs; e++)
            if (hs[4 * e] <= hw[4 * (k - 1)]) {
                e2 = e + 1;
                break;
            }
        printf("  warm total loss after %d epochs reached by scratch after: %s%d epochs\n", k,
               e2 < 0 ? "> " : "", e2 < 0 ? epochs : e2);
    }
    printf("samples' relative Gram distance to style: warm %.3f, scratch %.3f\n",
           gram_distance(warm, target, 500), gram_distance(scratch, target, 500));
    free(xn), free(xs), free(all), free(yn), free(ys), free(target), free(gn), free(hw), free(hs);
    ls_convae_free(ae);
    ls_vae_free(neutral), ls_vae_free(warm), ls_vae_free(scratch);
}

int main(int argc, char **argv)
{
    setvbuf(stdout, NULL, _IOLBF, 0);
    const char *what = argc > 1 ? argv[1] : "all";
    int b = argc > 2 ? atoi(argv[2]) : 0;
    printf("threads %d\n", threads());
    if (!strcmp(what, "unpool")) {
        if (argc < 4) return fprintf(stderr, "usage: unpool FILE N [EPOCHS]\n"), 2;
        bench_unpool(argv[2], atoi(argv[3]), argc > 4 ? atoi(argv[4]) : 20);
        return 0;
    }
    if (!strcmp(what, "warmstart")) {
        if (argc < 6) return fprintf(stderr, "usage: warmstart NEUTRAL N STYLE M [EPOCHS]\n"), 2;
        bench_warmstart(argv[2], atoi(argv[3]), argv[4], atoi(argv[5]), argc > 6 ? atoi(argv[6]) : 30);
        return 0;
    }
    int all = !strcmp(what, "all");
    if (all || !strcmp(what, "sgemm")) printf("sgemm 64x7680x512       %8.1f GFLOP/s\n", bench_sgemm());
    if (all || !strcmp(what, "cvae")) {
        int bs = b ? b : 32;
        double s = bench_vae(bs, 1, bs * 24, getenv("EPOCHS") ? atoi(getenv("EPOCHS")) : 1);
        printf("cvae train b%-4d        %8.1f samples/s (%.1f GFLOP/s at 53.2 MFLOP/sample)\n", bs, s,
               s * 53.2e-3);
        if (all) {
            s = bench_vae(128, 1, 128 * 8, 1);
            printf("cvae train b128         %8.1f samples/s\n", s);
        }
    }
    if (all || !strcmp(what, "vae")) {
        int bs = b ? b : 32;
        printf("vae train b%-4d         %8.1f samples/s\n", bs, bench_vae(bs, 0, bs * 24, 1));
    }
    if (all || !strcmp(what, "convae")) {
        int bs = b ? b : 64;
        double s = bench_convae(bs, bs * (getenv("STEPS") ? atoi(getenv("STEPS")) : 6), 1);
        printf("convae train b%-4d      %8.1f clips/s (%.1f GFLOP/s-equivalent at 253 MFLOP/clip)\n",
               bs, s, s * 0.253);
    }
    if (all || !strcmp(what, "sample"))
    {
        printf("sample 1000 clips       %8.3f s (ls_vae_sample + ls_convae_decode)\n", bench_sample(1000, 3, 0));
        printf("sample 1000 clips       %8.3f s (ls_sample_motion)\n", bench_sample(1000, 3, 1));
    }
    return 0;
}
