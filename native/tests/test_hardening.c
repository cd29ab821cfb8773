/* test_hardening.c - cross-cutting hardening tests of the native core: the
 * fuzz regression inputs (tests/fuzz_regressions) give clean errors, resource
 * caps refuse absurd sizes before allocating (run under ASan by
 * `make -C native asan`, where a terabyte malloc would be reported), every
 * truncation and byte flip of a BVH file gives a status and no partial
 * object, and two models trained at the same time in two threads end bitwise
 * equal to the same models trained one after the other. */
#include "test.h"
#include "ls_bvh.h"
#include "ls_nn.h"
#include "ls_store.h"

#include <dirent.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* ---- helpers ------------------------------------------------------------ */

static const char *tmp_file(const char *name)
{
    static char buf[256];
    snprintf(buf, sizeof buf, "/tmp/ls_hardening_%ld_%s", (long)getpid(), name);
    return buf;
}

static unsigned char *slurp(const char *path, size_t *n)
{
    FILE *fp = fopen(path, "rb");
    if (!fp) return NULL;
    fseek(fp, 0, SEEK_END);
    long len = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    unsigned char *b = malloc((size_t)len + 1);
    if (b && fread(b, 1, (size_t)len, fp) != (size_t)len) {
        free(b);
        b = NULL;
    }
    fclose(fp);
    *n = (size_t)len;
    return b;
}

static void spit(const char *path, const unsigned char *b, size_t n)
{
    FILE *fp = fopen(path, "wb");
    if (!fp) return;
    if (n) fwrite(b, 1, n, fp);
    fclose(fp);
}

static void put32(unsigned char *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (8 * i));
}
static void put64(unsigned char *p, uint64_t v)
{
    for (int i = 0; i < 8; i++) p[i] = (unsigned char)(v >> (8 * i));
}

/* Recompute the table, header and whole-file checksums of a store buffer so
 * that only the structural checks can refuse it (a crafted file that lies). */
static void store_fix_crcs(unsigned char *b, size_t n, uint64_t table_size)
{
    put32(b + 60, ls_crc32(0, b + 72, (size_t)table_size));
    put32(b + 68, ls_crc32(0, b, 68));
    put32(b + n - 8, ls_crc32(0, b, n - 8));
}

static const char *BVH_SMALL =
    "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition "
    "Zrotation Xrotation Yrotation\n  JOINT Leg\n  {\n    OFFSET 1 -2 0\n    CHANNELS 3 "
    "Zrotation Xrotation Yrotation\n    End Site\n    {\n      OFFSET 0 -3 0\n    }\n  }\n}\n"
    "MOTION\nFrames: 2\nFrame Time: 0.5\n0 1 2 3 4 5 6 7 8\n1.5 -2.25 3e1 4 5 6 7 8 9\n";

/* ---- fuzz regressions ---------------------------------------------------- */

/* The folder of crash inputs, found from the usual working directories. */
static const char *regressions_dir(void)
{
    static const char *cands[] = {"../tests/fuzz_regressions", "tests/fuzz_regressions",
                                  "../../tests/fuzz_regressions"};
    for (size_t i = 0; i < sizeof cands / sizeof cands[0]; i++)
        if (access(cands[i], R_OK) == 0) return cands[i];
    return NULL;
}

static int ends_with(const char *s, const char *suffix)
{
    size_t a = strlen(s), b = strlen(suffix);
    return a >= b && strcmp(s + a - b, suffix) == 0;
}

/* Every regression input reads to a clean, documented error (or, for inputs
 * that were harness finds and are valid files, to a motion FK accepts). */
static void test_hardening_fuzz_regressions(void)
{
    const char *dir = regressions_dir();
    CHECK(dir != NULL);
    if (!dir) return;
    DIR *d = opendir(dir);
    CHECK(d != NULL);
    if (!d) return;
    int seen = 0;
    struct dirent *e;
    char path[1024];
    while ((e = readdir(d)) != NULL) {
        snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
        ls_error err;
        ls_error_clear(&err);
        if (ends_with(e->d_name, ".bvh")) {
            seen++;
            ls_bvh_motion m;
            int rc = ls_bvh_read(path, &m, &err);
            if (rc == LS_OK) {
                size_t n = (size_t)(m.n_frames ? m.n_frames : 1) * (size_t)ls_bvh_fk_points(&m.skeleton, 1) * 3;
                float *pos = malloc(n * sizeof *pos);
                CHECK(ls_bvh_fk(&m.skeleton, m.values, m.n_frames, 1, pos, &err) == LS_OK);
                free(pos);
                ls_bvh_motion_free(&m);
            } else {
                CHECK(rc == LS_ERR_PARSE || rc == LS_ERR_LIMIT);
                CHECK(strstr(err.message, e->d_name) != NULL); /* names the file */
                CHECK(m.file == NULL && m.values == NULL);
            }
        } else if (ends_with(e->d_name, ".lss")) {
            seen++;
            ls_store *s = NULL;
            int rc = ls_store_load(path, &s, &err);
            CHECK(rc == LS_ERR_FORMAT || rc == LS_ERR_LIMIT);
            CHECK(s == NULL && strstr(err.message, e->d_name) != NULL);
            ls_store_free(s);
        }
    }
    closedir(d);
    CHECK(seen > 0);
}

/* ---- resource limits ------------------------------------------------------ */

static void test_hardening_bvh_frame_caps(void)
{
    ls_error err;
    ls_bvh_file *f = NULL;
    /* with channels: the text cannot hold the frames (checked before allocating) */
    const char *a = "HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n}\n"
                    "MOTION\nFrames: 1000000000000\nFrame Time: 0.01\n0 0 0\n";
    int rc = ls_bvh_open_memory(a, strlen(a), "tera.bvh", &f, &err);
    CHECK(rc == LS_ERR_PARSE && f == NULL);
    CHECK(strstr(err.message, "tera.bvh:8: found Frames: 1000000000000, expected at most") != NULL);
    /* without channels the text is no bound: the frame cap applies */
    const char *b = "HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\n"
                    "MOTION\nFrames: 1000000000000\nFrame Time: 0.01\n";
    rc = ls_bvh_open_memory(b, strlen(b), "empty.bvh", &f, &err);
    CHECK(rc == LS_ERR_LIMIT && f == NULL);
    CHECK(strstr(err.message, "empty.bvh:8: found Frames: 1000000000000, expected at most 200000000") != NULL);
    /* a count beyond int64 saturates and is refused the same way */
    const char *c = "HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\n}\n"
                    "MOTION\nFrames: 99999999999999999999999999\nFrame Time: 0.01\n";
    rc = ls_bvh_open_memory(c, strlen(c), "sat.bvh", &f, &err);
    CHECK(rc == LS_ERR_LIMIT && f == NULL);
    /* the memory estimate: values bytes = frames * channels * 4, known before reading */
    const char *d = "HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 2 Xposition Yposition\n}\n"
                    "MOTION\nFrames: 3\nFrame Time: 0.01\n1 2\n3 4\n5 6\n";
    rc = ls_bvh_open_memory(d, strlen(d), "ok.bvh", &f, &err);
    CHECK(rc == LS_OK);
    CHECK(ls_bvh_file_values_bytes(f) == 3 * 2 * sizeof(float));
    ls_bvh_close(f);
}

static char *deep_chain(int joints, size_t *len)
{
    size_t cap = (size_t)joints * 64 + 256, o = 0;
    char *t = malloc(cap);
    o += (size_t)snprintf(t + o, cap - o, "HIERARCHY\n");
    for (int j = 0; j < joints; j++)
        o += (size_t)snprintf(t + o, cap - o, "%s j%d\n{\nOFFSET 0 1 0\nCHANNELS 1 Zrotation\n",
                              j ? "JOINT" : "ROOT", j);
    for (int j = 0; j < joints; j++) t[o++] = '}', t[o++] = '\n';
    o += (size_t)snprintf(t + o, cap - o, "MOTION\nFrames: 1\nFrame Time: 1\n");
    for (int j = 0; j < joints; j++) o += (size_t)snprintf(t + o, cap - o, "%s1", j ? " " : "");
    t[o++] = '\n';
    *len = o;
    return t;
}

static void test_hardening_bvh_joint_caps(void)
{
    ls_error err;
    ls_bvh_motion m;
    size_t len;
    /* a chain nested LS_BVH_MAX_JOINTS deep is read (no recursion) and FK works */
    char *t = deep_chain(LS_BVH_MAX_JOINTS, &len);
    int rc = ls_bvh_read_memory(t, len, "deep.bvh", &m, &err);
    CHECK(rc == LS_OK);
    if (rc == LS_OK) {
        CHECK(m.skeleton.n_joints == LS_BVH_MAX_JOINTS && m.skeleton.parents[9999] == 9998);
        float *pos = malloc(sizeof(float) * 3 * LS_BVH_MAX_JOINTS);
        CHECK(ls_bvh_fk(&m.skeleton, m.values, 1, 0, pos, &err) == LS_OK);
        CHECK(pos[3 * 9999 + 0] == pos[3 * 9999 + 0]); /* finite, not NaN */
        free(pos);
        ls_bvh_motion_free(&m);
    }
    free(t);
    /* one deeper: refused with LS_ERR_LIMIT and the line of the joint */
    t = deep_chain(LS_BVH_MAX_JOINTS + 1, &len);
    rc = ls_bvh_read_memory(t, len, "deeper.bvh", &m, &err);
    CHECK(rc == LS_ERR_LIMIT && m.file == NULL);
    CHECK(strstr(err.message, "deeper.bvh:40002: found joint number 10001, expected at most 10000 joints") != NULL);
    free(t);
    /* a joint name over LS_BVH_MAX_NAME bytes */
    char name[400];
    memset(name, 'n', 256);
    name[256] = '\0';
    char text[800];
    snprintf(text, sizeof text, "HIERARCHY\nROOT %s\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 0\nFrame Time: 1\n", name);
    rc = ls_bvh_read_memory(text, strlen(text), "long.bvh", &m, &err);
    CHECK(rc == LS_ERR_PARSE);
    CHECK(strstr(err.message, "long.bvh:2:") && strstr(err.message, "expected a joint name of at most 255 bytes"));
}

/* A store file whose single entry claims a 1 TB tensor, with every checksum
 * recomputed: refused by the size checks, before any allocation. */
static void test_hardening_store_terabyte_tensor(void)
{
    const char *path = tmp_file("tera.lss");
    float w[4] = {1, 2, 3, 4};
    ls_tensor t = {"w", LS_DTYPE_FLOAT32, 1, {4}, w, 0};
    ls_error err;
    CHECK(ls_store_save(path, &t, 1, "{}", 2, NULL, NULL, &err) == LS_OK);
    size_t n;
    unsigned char *b = slurp(path, &n);
    CHECK(b != NULL);
    if (!b) return;
    /* table entry 0 at byte 72: nbytes at +24, shape[0] at +32 */
    uint64_t tb = (uint64_t)1 << 40;
    put64(b + 72 + 24, tb);
    put64(b + 72 + 32, tb / 4);
    store_fix_crcs(b, n, 32 + 8 + 8);
    spit(path, b, n);
    ls_store *s = NULL;
    int rc = ls_store_load(path, &s, &err);
    CHECK(rc == LS_ERR_FORMAT && s == NULL);
    CHECK(strstr(err.message, "tera.lss") != NULL);
    CHECK(strstr(err.message, "entry 'w'") != NULL);
    /* the header claiming a 1 TB file (start again from a clean file) */
    free(b);
    CHECK(ls_store_save(path, &t, 1, "{}", 2, NULL, NULL, &err) == LS_OK);
    b = slurp(path, &n);
    CHECK(b != NULL);
    if (!b) return;
    put64(b + 48, tb); /* file_size */
    store_fix_crcs(b, n, 32 + 8 + 8);
    spit(path, b, n);
    rc = ls_store_load(path, &s, &err);
    CHECK(rc == LS_ERR_FORMAT && s == NULL);
    CHECK(strstr(err.message, "is truncated at byte") != NULL);
    /* a million entries declared in a tiny table */
    put64(b + 48, n);
    put32(b + 12, 1000000);
    store_fix_crcs(b, n, 32 + 8 + 8);
    spit(path, b, n);
    rc = ls_store_load(path, &s, &err);
    CHECK(rc == LS_ERR_FORMAT && s == NULL);
    CHECK(strstr(err.message, "inconsistent header") != NULL);
    free(b);
    unlink(path);
}

/* ---- every truncation and every byte flip of a BVH file ------------------ */

static void test_hardening_bvh_every_prefix_and_flip(void)
{
    size_t n = strlen(BVH_SMALL);
    char *buf = malloc(n + 1);
    int ok = 0, failed = 0, bad_status = 0;
    for (size_t cut = 0; cut <= n; cut++) {
        ls_bvh_motion m;
        ls_error err;
        ls_error_clear(&err);
        int rc = ls_bvh_read_memory(BVH_SMALL, cut, "cut.bvh", &m, &err);
        if (rc == LS_OK) ok++, ls_bvh_motion_free(&m);
        else {
            failed++;
            if (rc != LS_ERR_PARSE || !strstr(err.message, "cut.bvh") || m.file || m.values) bad_status++;
        }
    }
    CHECK(bad_status == 0);
    CHECK(failed > (int)n - 20); /* only cuts inside the last number(s) can still parse */
    static const unsigned char flips[] = {0x00, 0x01, 0x20, 0x80, 0xff, '{', '}', '\n', '-', 'e'};
    for (size_t i = 0; i < n; i++) {
        for (size_t k = 0; k < sizeof flips; k++) {
            memcpy(buf, BVH_SMALL, n);
            buf[i] = (char)(k < 4 ? buf[i] ^ flips[k] : flips[k]);
            ls_bvh_motion m;
            ls_error err;
            ls_error_clear(&err);
            int rc = ls_bvh_read_memory(buf, n, "flip.bvh", &m, &err);
            if (rc == LS_OK) {
                CHECK(ls_bvh_skeleton_check(&m.skeleton, 0, &err) == LS_OK);
                ls_bvh_motion_free(&m);
            } else if ((rc != LS_ERR_PARSE && rc != LS_ERR_LIMIT) || !err.message[0] || m.file) {
                bad_status++;
            }
        }
    }
    CHECK(bad_status == 0);
    (void)ok;
    free(buf);
}

/* ---- thread safety -------------------------------------------------------- */

typedef struct train_job {
    uint64_t seed;
    int n;
    float *x;
    ls_vae *vae;
    ls_convae *ae;
    float *xw;
    int rc_vae, rc_ae;
} train_job;

static const int TH_D = 24, TH_N = 48, TH_W = 8, TH_C = 5, TH_NW = 20;

static void job_init(train_job *j, uint64_t seed)
{
    memset(j, 0, sizeof *j);
    j->seed = seed;
    j->n = TH_N;
    j->x = malloc(sizeof(float) * TH_N * TH_D);
    j->xw = malloc(sizeof(float) * TH_NW * TH_W * TH_C);
    uint64_t s = seed * 2654435761u + 1;
    for (int i = 0; i < TH_N * TH_D; i++) {
        s = s * 6364136223846793005ULL + 1442695040888963407ULL;
        j->x[i] = (float)((s >> 40) & 0xffff) / 65536.0f - 0.5f;
    }
    for (int i = 0; i < TH_NW * TH_W * TH_C; i++) {
        s = s * 6364136223846793005ULL + 1442695040888963407ULL;
        j->xw[i] = (float)((s >> 40) & 0xffff) / 65536.0f - 0.5f;
    }
    ls_vae_config vc;
    ls_vae_config_default(&vc);
    vc.input_dim = TH_D;
    vc.n_hidden = 2;
    vc.hidden[0] = 16;
    vc.hidden[1] = 8;
    vc.latent = 3;
    ls_convae_config ac;
    ls_convae_config_default(&ac);
    ac.channels = TH_C;
    ac.filters = 6;
    ac.kernel = 3;
    ac.window = TH_W;
    ac.dropout = 0.25f;
    ls_error err;
    if (ls_vae_create(&j->vae, &vc, seed, &err)) j->vae = NULL;
    if (ls_convae_create(&j->ae, &ac, seed, &err)) j->ae = NULL;
}

static void job_free(train_job *j)
{
    ls_vae_free(j->vae);
    ls_convae_free(j->ae);
    free(j->x);
    free(j->xw);
}

static void *job_run(void *arg)
{
    train_job *j = arg;
    ls_train_config tc;
    ls_train_config_default(&tc);
    tc.epochs = 6;
    tc.batch_size = 8;
    tc.learning_rate = 3e-3f;
    tc.seed = j->seed;
    tc.threads = 1;
    ls_error err;
    j->rc_vae = j->vae ? ls_vae_train(j->vae, j->x, j->n, NULL, &tc, NULL, NULL, NULL, &err) : -1;
    j->rc_ae = j->ae ? ls_convae_train(j->ae, j->xw, TH_NW, &tc, NULL, NULL, NULL, &err) : -1;
    return NULL;
}

static void test_hardening_two_threads_bitwise_equal(void)
{
    train_job seq[2], par[2];
    for (int k = 0; k < 2; k++) {
        job_init(&seq[k], 7 + (uint64_t)k);
        job_init(&par[k], 7 + (uint64_t)k);
    }
    job_run(&seq[0]);
    job_run(&seq[1]);
    pthread_t th[2];
    int started[2];
    for (int k = 0; k < 2; k++) started[k] = pthread_create(&th[k], NULL, job_run, &par[k]) == 0;
    for (int k = 0; k < 2; k++)
        if (started[k]) pthread_join(th[k], NULL);
    CHECK(started[0] && started[1]);
    for (int k = 0; k < 2; k++) {
        CHECK(seq[k].rc_vae == LS_OK && par[k].rc_vae == LS_OK);
        CHECK(seq[k].rc_ae == LS_OK && par[k].rc_ae == LS_OK);
        if (!seq[k].vae || !par[k].vae || !seq[k].ae || !par[k].ae) continue;
        size_t nv = ls_vae_num_params(seq[k].vae), na = ls_convae_num_params(seq[k].ae);
        CHECK(memcmp(ls_vae_params(seq[k].vae), ls_vae_params(par[k].vae), nv * sizeof(float)) == 0);
        CHECK(memcmp(ls_convae_params(seq[k].ae), ls_convae_params(par[k].ae), na * sizeof(float)) == 0);
    }
    /* and the two models really differ (the test could fail) */
    if (seq[0].vae && seq[1].vae)
        CHECK(memcmp(ls_vae_params(seq[0].vae), ls_vae_params(seq[1].vae),
                     ls_vae_num_params(seq[0].vae) * sizeof(float)) != 0);
    for (int k = 0; k < 2; k++) {
        job_free(&seq[k]);
        job_free(&par[k]);
    }
}


/* ---- numerical safety ----------------------------------------------------- */

/* Finite but huge inputs (1e20) give a finite loss in double precision and an
 * infinite float gradient: training must stop with LS_ERR_NUMERIC before the
 * update, keeping the weights finite (regression: the ConvAE updated with the
 * infinite gradient and kept NaN weights; with grad_clip the scale inf * 0
 * gave NaN as well). */
static void test_hardening_convae_infinite_gradient_keeps_weights(void)
{
    for (int clip = 0; clip < 2; clip++) {
        train_job j;
        job_init(&j, 3);
        if (!j.ae) {
            CHECK(j.ae != NULL);
            job_free(&j);
            continue;
        }
        for (int i = 0; i < TH_NW * TH_W * TH_C; i++) j.xw[i] *= 1e20f;
        size_t np = ls_convae_num_params(j.ae);
        float *before = malloc(np * sizeof(float));
        memcpy(before, ls_convae_params(j.ae), np * sizeof(float));
        ls_train_config tc;
        ls_train_config_default(&tc);
        tc.epochs = 2;
        tc.batch_size = 8;
        tc.grad_clip = clip ? 1.0f : 0.0f;
        ls_error err;
        ls_error_clear(&err);
        int rc = ls_convae_train(j.ae, j.xw, TH_NW, &tc, NULL, NULL, NULL, &err);
        CHECK(rc == LS_ERR_NUMERIC);
        CHECK(strstr(err.message, "not finite") != NULL);
        const float *p = ls_convae_params(j.ae);
        long bad = 0;
        for (size_t i = 0; i < np; i++) bad += !(p[i] - p[i] == 0.0f);
        CHECK(bad == 0);
        /* the first step already has an infinite gradient: nothing was updated */
        CHECK(memcmp(before, p, np * sizeof(float)) == 0);
        free(before);
        job_free(&j);
    }
}

void tests_hardening(void)
{
    LS_TEST(test_hardening_fuzz_regressions);
    LS_TEST(test_hardening_bvh_frame_caps);
    LS_TEST(test_hardening_bvh_joint_caps);
    LS_TEST(test_hardening_store_terabyte_tensor);
    LS_TEST(test_hardening_bvh_every_prefix_and_flip);
    LS_TEST(test_hardening_two_threads_bitwise_equal);
    LS_TEST(test_hardening_convae_infinite_gradient_keeps_weights);
}
