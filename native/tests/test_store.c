/* test_store.c - unit tests of the tensor store (ls_store.h). */
#include "ls_store.h"
#include "test.h"

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

static char tmpdir[256];

static const char *tmp_path(const char *name)
{
    static char buf[512]; /* test-only scratch, single threaded runner */
    if (!tmpdir[0]) {
        strcpy(tmpdir, "/tmp/ls_test_store_XXXXXX");
        if (!mkdtemp(tmpdir)) return NULL;
    }
    snprintf(buf, sizeof buf, "%s/%s", tmpdir, name);
    return buf;
}

static unsigned char *read_file(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long sz = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *b = malloc((size_t)sz + 1);
    *n = fread(b, 1, (size_t)sz, f);
    fclose(f);
    return b;
}

static void write_file(const char *path, const unsigned char *b, size_t n)
{
    FILE *f = fopen(path, "wb");
    if (!f) return;
    fwrite(b, 1, n, f);
    fclose(f);
}

/* A small store: a 2x3 float matrix, an int vector, a uint8 scalar-ish array, a scalar. */
static float f_data[6] = {1.5f, -2.0f, 3.25f, 0.0f, 1e-7f, -1e7f};
static int32_t i_data[4] = {1, -2, 2147483647, -2147483647 - 1};
static uint8_t u_data[3] = {0, 128, 255};
static float s_data[1] = {42.0f};

static int save_small(const char *path, ls_error *err)
{
    ls_tensor t[4];
    memset(t, 0, sizeof t);
    t[0].name = "convae/w"; t[0].dtype = LS_DTYPE_FLOAT32; t[0].ndim = 2; t[0].shape[0] = 2; t[0].shape[1] = 3; t[0].data = f_data;
    t[1].name = "convae/idx"; t[1].dtype = LS_DTYPE_INT32; t[1].ndim = 1; t[1].shape[0] = 4; t[1].data = i_data;
    t[2].name = "bytes"; t[2].dtype = LS_DTYPE_UINT8; t[2].ndim = 1; t[2].shape[0] = 3; t[2].data = u_data;
    t[3].name = "scalar"; t[3].dtype = LS_DTYPE_FLOAT32; t[3].ndim = 0; t[3].data = s_data;
    const char *meta = "{\"kind\": \"convae\", \"style\": \"\xc3\xa9l\xc3\xa9gant\"}";
    return ls_store_save(path, t, 4, meta, strlen(meta), NULL, NULL, err);
}

static void test_store_round_trip(void)
{
    ls_error err = {0};
    const char *path = tmp_path("small.lss");
    CHECK(save_small(path, &err) == LS_OK);
    ls_store *s = NULL;
    CHECK(ls_store_load(path, &s, &err) == LS_OK);
    if (!s) return;
    CHECK(ls_store_count(s) == 4);
    CHECK(ls_store_version(s) == 1); /* float32/int32/uint8 only: version 1 */
    const ls_tensor *w = ls_store_find(s, "convae/w");
    CHECK(w && w->dtype == LS_DTYPE_FLOAT32 && w->ndim == 2 && w->shape[0] == 2 && w->shape[1] == 3);
    CHECK(w && w->nbytes == 24 && memcmp(w->data, f_data, 24) == 0);
    CHECK(w && ((uintptr_t)w->data % 64) == 0);
    const ls_tensor *ix = ls_store_find(s, "convae/idx");
    CHECK(ix && ix->dtype == LS_DTYPE_INT32 && memcmp(ix->data, i_data, sizeof i_data) == 0);
    const ls_tensor *b = ls_store_entry(s, 2);
    CHECK(b && strcmp(b->name, "bytes") == 0 && b->nbytes == 3 && memcmp(b->data, u_data, 3) == 0);
    const ls_tensor *sc = ls_store_find(s, "scalar");
    CHECK(sc && sc->ndim == 0 && sc->nbytes == 4 && ((const float *)sc->data)[0] == 42.0f);
    CHECK(ls_store_find(s, "missing") == NULL);
    CHECK(ls_store_entry(s, 4) == NULL);
    size_t ml;
    const char *meta = ls_store_metadata(s, &ml);
    CHECK(meta && strstr(meta, "\"convae\"") && ml == strlen(meta));
    ls_store_free(s);
}

static void test_store_truncation_every_byte(void)
{
    ls_error err = {0};
    const char *path = tmp_path("trunc_src.lss");
    CHECK(save_small(path, &err) == LS_OK);
    size_t n;
    unsigned char *b = read_file(path, &n);
    CHECK(b && n > 100);
    if (!b) return;
    char cut[512];
    snprintf(cut, sizeof cut, "%s/cut.lss", tmpdir);
    int all_format = 1, named = 1;
    for (size_t len = 1; len < n; len++) {
        write_file(cut, b, len);
        ls_store *s = NULL;
        ls_error e = {0};
        int rc = ls_store_load(cut, &s, &e);
        if (rc != LS_ERR_FORMAT || s) { all_format = 0; printf("  length %zu: rc %d\n", len, rc); }
        if (!strstr(e.message, "cut.lss")) named = 0;
        ls_store_free(s);
    }
    CHECK(all_format);
    CHECK(named);
    /* a cut inside the data of an entry names that entry */
    write_file(cut, b, n - 20);
    ls_store *s = NULL;
    CHECK(ls_store_load(cut, &s, &err) == LS_ERR_FORMAT);
    CHECK(strstr(err.message, "truncated") != NULL);
    free(b);
}

static void test_store_flipped_bytes(void)
{
    ls_error err = {0};
    const char *path = tmp_path("flip_src.lss");
    CHECK(save_small(path, &err) == LS_OK);
    size_t n;
    unsigned char *b = read_file(path, &n);
    if (!b) { CHECK(0); return; }
    char bad[512];
    snprintf(bad, sizeof bad, "%s/flip.lss", tmpdir);
    int all_format = 1;
    for (size_t i = 0; i < n; i++) {
        for (int bit = 0; bit < 8; bit += 7) {
            b[i] ^= (unsigned char)(1u << bit);
            write_file(bad, b, n);
            b[i] ^= (unsigned char)(1u << bit);
            ls_store *s = NULL;
            ls_error e = {0};
            if (ls_store_load(bad, &s, &e) != LS_ERR_FORMAT || s) { all_format = 0; printf("  byte %zu bit %d accepted\n", i, bit); }
            ls_store_free(s);
        }
    }
    CHECK(all_format);
    /* a flipped byte inside the float data names the entry */
    ls_store *s = NULL;
    for (size_t i = 0; i + 24 <= n; i++) {
        if (memcmp(b + i, f_data, 24) == 0) {
            b[i + 5] ^= 0x10;
            write_file(bad, b, n);
            CHECK(ls_store_load(bad, &s, &err) == LS_ERR_FORMAT);
            CHECK(strstr(err.message, "checksum mismatch in entry 'convae/w'") != NULL);
            break;
        }
    }
    free(b);
}

static void test_store_empty_dir_missing(void)
{
    ls_error err = {0};
    ls_store *s = NULL;
    const char *path = tmp_path("empty.lss");
    write_file(path, (const unsigned char *)"", 0);
    CHECK(ls_store_load(path, &s, &err) == LS_ERR_FORMAT);
    CHECK(strstr(err.message, "empty") && strstr(err.message, "empty.lss"));
    CHECK(ls_store_load(tmpdir, &s, &err) == LS_ERR_IO);
    CHECK(strstr(err.message, "directory") != NULL);
    CHECK(ls_store_load(tmp_path("nope.lss"), &s, &err) == LS_ERR_IO);
    CHECK(strstr(err.message, "nope.lss") != NULL);
    path = tmp_path("text.lss");
    write_file(path, (const unsigned char *)"hello world, not a store", 24);
    CHECK(ls_store_load(path, &s, &err) == LS_ERR_FORMAT);
    CHECK(strstr(err.message, "bad magic") != NULL);
    CHECK(s == NULL);
}

static void test_store_wrong_version(void)
{
    ls_error err = {0};
    const char *path = tmp_path("version.lss");
    CHECK(save_small(path, &err) == LS_OK);
    size_t n;
    unsigned char *b = read_file(path, &n);
    if (!b) { CHECK(0); return; }
    b[8] = 3; /* version 3, header checksum recomputed so only the version is wrong */
    uint32_t c = ls_crc32(0, b, 68);
    for (int i = 0; i < 4; i++) b[68 + i] = (unsigned char)(c >> (8 * i));
    write_file(path, b, n);
    ls_store *s = NULL;
    CHECK(ls_store_load(path, &s, &err) == LS_ERR_FORMAT);
    CHECK(strstr(err.message, "unsupported format version 3 (this build reads versions 1 to 2)") != NULL);
    free(b);
}

/* Byte-wise CRC32, the reference the slice-by-8 loop must agree with. */
static uint32_t crc_bytewise(uint32_t crc, const unsigned char *p, size_t n)
{
    crc = ~crc;
    for (size_t i = 0; i < n; i++) {
        crc ^= p[i];
        for (int k = 0; k < 8; k++) crc = (crc & 1u) ? (crc >> 1) ^ 0xedb88320u : crc >> 1;
    }
    return ~crc;
}

static void test_store_crc32_slices_and_combine(void)
{
    enum { N = 4099 };
    unsigned char *b = malloc(N);
    if (!b) { CHECK(0); return; }
    uint32_t x = 12345u;
    for (int i = 0; i < N; i++) b[i] = (unsigned char)((x = x * 1103515245u + 12345u) >> 16);
    int bad = 0, bad_combine = 0;
    for (size_t len = 0; len < 80; len++) /* every remainder of the 8-byte steps, any alignment */
        for (size_t start = 0; start < 9; start++)
            if (ls_crc32(7u, b + start, len) != crc_bytewise(7u, b + start, len)) bad++;
    CHECK(ls_crc32(0, b, N) == crc_bytewise(0, b, N));
    for (size_t cut = 0; cut <= N; cut += 97) {
        uint32_t whole = ls_crc32(0, b, N);
        uint32_t c = ls_crc32_combine(ls_crc32(0, b, cut), ls_crc32(0, b + cut, N - cut), N - cut);
        if (c != whole) bad_combine++;
    }
    CHECK(bad == 0);
    CHECK(bad_combine == 0);
    CHECK(ls_crc32_combine(0xdeadbeefu, 0, 0) == 0xdeadbeefu);
    free(b);
}

/* 16-bit tensors: written as version 2 and read back bit for bit; a file
 * without them stays version 1; a version 1 file cannot declare them. */
static void test_store_16bit_dtypes_and_versions(void)
{
    ls_error err = {0};
    const char *path = tmp_path("half.lss");
    uint16_t h[5] = {0x3f80, 0xc000, 0x0000, 0x7f7f, 0x0001}; /* bf16 1, -2, 0, max, tiny */
    uint16_t f[3] = {0x3c00, 0xbc00, 0x7bff};                 /* fp16 1, -1, 65504 */
    ls_tensor t[3];
    memset(t, 0, sizeof t);
    t[0].name = "w/bf16"; t[0].dtype = LS_DTYPE_BFLOAT16; t[0].ndim = 1; t[0].shape[0] = 5; t[0].data = h;
    t[1].name = "w/fp16"; t[1].dtype = LS_DTYPE_FLOAT16; t[1].ndim = 2; t[1].shape[0] = 1; t[1].shape[1] = 3; t[1].data = f;
    t[2].name = "f32"; t[2].dtype = LS_DTYPE_FLOAT32; t[2].ndim = 1; t[2].shape[0] = 6; t[2].data = f_data;
    CHECK(ls_store_save(path, t, 3, "{}", 2, NULL, NULL, &err) == LS_OK);
    ls_store *s = NULL;
    CHECK(ls_store_load(path, &s, &err) == LS_OK);
    if (!s) return;
    CHECK(ls_store_version(s) == 2);
    const ls_tensor *a = ls_store_find(s, "w/bf16"), *b = ls_store_find(s, "w/fp16");
    CHECK(a && a->dtype == LS_DTYPE_BFLOAT16 && a->nbytes == 10 && memcmp(a->data, h, 10) == 0);
    CHECK(b && b->dtype == LS_DTYPE_FLOAT16 && b->nbytes == 6 && memcmp(b->data, f, 6) == 0);
    size_t size = 0;
    const unsigned char *buf = ls_store_data(s, &size);
    CHECK(buf && (const unsigned char *)a->data > buf && (const unsigned char *)a->data + a->nbytes <= buf + size);
    CHECK(strcmp(ls_dtype_name(LS_DTYPE_FLOAT16), "float16") == 0 && ls_dtype_size(LS_DTYPE_BFLOAT16) == 2);
    ls_store_free(s);

    /* the same file relabelled version 1 (header checksum fixed): the dtype is refused */
    size_t n;
    unsigned char *raw = read_file(path, &n);
    if (!raw) { CHECK(0); return; }
    raw[8] = 1;
    uint32_t c = ls_crc32(0, raw, 68);
    for (int i = 0; i < 4; i++) raw[68 + i] = (unsigned char)(c >> (8 * i));
    write_file(path, raw, n);
    s = NULL;
    CHECK(ls_store_load(path, &s, &err) == LS_ERR_FORMAT);
    CHECK(strstr(err.message, "entry 'w/bf16' has dtype bfloat16, which format version 1 does not have") != NULL);
    free(raw);

    /* float32 only: still written as version 1 */
    CHECK(save_small(path, &err) == LS_OK);
    s = NULL;
    CHECK(ls_store_load(path, &s, &err) == LS_OK);
    if (s) CHECK(ls_store_version(s) == 1);
    ls_store_free(s);
}

static void test_store_huge_declared_sizes(void)
{
    /* A header that declares enormous sizes (with a valid checksum) must be
     * rejected before any allocation. */
    ls_error err = {0};
    const char *path = tmp_path("huge.lss");
    CHECK(save_small(path, &err) == LS_OK);
    size_t n;
    unsigned char *b = read_file(path, &n);
    if (!b) { CHECK(0); return; }
    for (int i = 0; i < 8; i++) b[24 + i] = 0xff; /* table_size */
    for (int i = 0; i < 8; i++) b[48 + i] = 0x7f; /* file_size */
    uint32_t c = ls_crc32(0, b, 68);
    for (int i = 0; i < 4; i++) b[68 + i] = (unsigned char)(c >> (8 * i));
    write_file(path, b, n);
    ls_store *s = NULL;
    CHECK(ls_store_load(path, &s, &err) == LS_ERR_FORMAT);
    CHECK(strstr(err.message, "inconsistent header") != NULL);
    free(b);
}

static void test_store_save_rejects_bad_input(void)
{
    ls_error err = {0};
    float x = 1;
    ls_tensor t[2];
    memset(t, 0, sizeof t);
    t[0].name = "a"; t[0].dtype = LS_DTYPE_FLOAT32; t[0].ndim = 1; t[0].shape[0] = 1; t[0].data = &x;
    t[1] = t[0];
    CHECK(ls_store_save(tmp_path("dup.lss"), t, 2, NULL, 0, NULL, NULL, &err) == LS_ERR_VALUE);
    CHECK(strstr(err.message, "'a' is used twice") != NULL);
    t[1].name = "b";
    t[1].dtype = 99;
    CHECK(ls_store_save(tmp_path("dup.lss"), t, 2, NULL, 0, NULL, NULL, &err) == LS_ERR_VALUE);
    t[1].dtype = LS_DTYPE_FLOAT32;
    t[1].shape[0] = -3;
    CHECK(ls_store_save(tmp_path("dup.lss"), t, 2, NULL, 0, NULL, NULL, &err) == LS_ERR_VALUE);
    CHECK(ls_store_save(tmp_path("dup.lss"), t, 1, "\xff", 1, NULL, NULL, &err) == LS_ERR_VALUE);
    CHECK(access(tmp_path("dup.lss"), F_OK) != 0);
}

static int cancel_at_second(void *user, int done, int total)
{
    (void)user; (void)total;
    return done == 1;
}

static void test_store_atomic_cancel_and_failure(void)
{
    ls_error err = {0};
    const char *p = tmp_path("atomic.lss");
    char path[512];
    strcpy(path, p);
    CHECK(save_small(path, &err) == LS_OK);
    size_t n0;
    unsigned char *before = read_file(path, &n0);

    static float big[1 << 16];
    for (int i = 0; i < (1 << 16); i++) big[i] = (float)i;
    ls_tensor t[2];
    memset(t, 0, sizeof t);
    t[0].name = "a"; t[0].dtype = LS_DTYPE_FLOAT32; t[0].ndim = 1; t[0].shape[0] = 1 << 16; t[0].data = big;
    t[1] = t[0];
    t[1].name = "b";
    /* cancel between entries */
    CHECK(ls_store_save(path, t, 2, "{}", 2, cancel_at_second, NULL, &err) == LS_ERR_CANCELLED);
    size_t n1;
    unsigned char *after = read_file(path, &n1);
    CHECK(after && n1 == n0 && memcmp(before, after, n0) == 0);
    free(after);

    /* a write that fails part way (file size limit), as a full disk would */
    struct rlimit old;
    getrlimit(RLIMIT_FSIZE, &old);
    void (*old_handler)(int) = signal(SIGXFSZ, SIG_IGN);
    struct rlimit lim = old;
    lim.rlim_cur = 100000;
    setrlimit(RLIMIT_FSIZE, &lim);
    int rc = ls_store_save(path, t, 2, "{}", 2, NULL, NULL, &err);
    setrlimit(RLIMIT_FSIZE, &old);
    signal(SIGXFSZ, old_handler);
    CHECK(rc == LS_ERR_IO);
    CHECK(strstr(err.message, "atomic.lss") != NULL);
    after = read_file(path, &n1);
    CHECK(after && n1 == n0 && memcmp(before, after, n0) == 0);
    free(after);
    free(before);

    /* no temporary files are left behind */
    char cmd[600];
    snprintf(cmd, sizeof cmd, "ls %s | grep -q 'atomic.lss.tmp'", tmpdir);
    CHECK(system(cmd) != 0);

    /* and a good save replaces the file */
    CHECK(ls_store_save(path, t, 2, "{}", 2, NULL, NULL, &err) == LS_OK);
    ls_store *s = NULL;
    CHECK(ls_store_load(path, &s, &err) == LS_OK);
    CHECK(s && ls_store_count(s) == 2 && ((const float *)ls_store_find(s, "b")->data)[65535] == 65535.0f);
    ls_store_free(s);
}

/* A save removes the temporary files that killed saves of the same path
 * left (their process is gone) and keeps those of live writers. */
static void test_store_save_removes_dead_writers_temp_files(void)
{
    const char *p = tmp_path("swept.lss");
    char path[512], host[256];
    snprintf(path, sizeof path, "%s", p);
    ls_error err;
    CHECK(save_small(path, &err) == LS_OK);
    /* the file name a save makes carries this host's name and its PID */
    char cmd[800];
    snprintf(cmd, sizeof cmd, "ls %s | grep -q 'swept.lss.tmp'", tmpdir);
    CHECK(system(cmd) != 0);
    if (gethostname(host, sizeof host) != 0) host[0] = '\0';
    host[sizeof host - 1] = '\0';
    char clean[48];
    size_t k = 0;
    for (const char *c = host; *c && k < 40; c++)
        if ((*c >= 'a' && *c <= 'z') || (*c >= 'A' && *c <= 'Z') || (*c >= '0' && *c <= '9') || *c == '.' || *c == '-')
            clean[k++] = *c;
    if (k == 0) clean[k++] = 'h';
    clean[k] = '\0';
    pid_t child = fork();
    if (child == 0) _exit(0);
    CHECK(child > 0);
    int status;
    waitpid(child, &status, 0); /* a PID that no longer runs */
    char dead[600], live[600], other[600];
    snprintf(dead, sizeof dead, "%s.tmp-%s-%ld-AbC123", path, clean, (long)child);
    snprintf(live, sizeof live, "%s.tmp-%s-%ld-XyZ789", path, clean, (long)getppid());
    snprintf(other, sizeof other, "%s.tmp-otherhost-%ld-QwE456", path, (long)child);
    const char *names[3] = {dead, live, other};
    for (int i = 0; i < 3; i++) {
        FILE *f = fopen(names[i], "wb");
        CHECK(f != NULL);
        if (f) fclose(f);
    }
    CHECK(save_small(path, &err) == LS_OK);
    CHECK(access(dead, F_OK) != 0);  /* its writer is gone: removed */
    CHECK(access(live, F_OK) == 0);  /* a running process's: kept */
    CHECK(access(other, F_OK) == 0); /* another host's: not ours to judge */
    unlink(live);
    unlink(other);
}

static void test_store_many_entries(void)
{
    enum { N = 3000 };
    ls_error err = {0};
    static ls_tensor t[N];
    static char names[N][48];
    static int32_t vals[N];
    memset(t, 0, sizeof t);
    for (int i = 0; i < N; i++) {
        snprintf(names[i], sizeof names[i], "vae/style%03d/primitive%d/w", i / 6, i % 6);
        vals[i] = i * 7;
        t[i].name = names[i];
        t[i].dtype = LS_DTYPE_INT32;
        t[i].ndim = 1;
        t[i].shape[0] = 1;
        t[i].data = &vals[i];
    }
    const char *path = tmp_path("many.lss");
    CHECK(ls_store_save(path, t, N, "{\"n\": 3000}", 11, NULL, NULL, &err) == LS_OK);
    ls_store *s = NULL;
    CHECK(ls_store_load(path, &s, &err) == LS_OK);
    CHECK(ls_store_count(s) == N);
    const ls_tensor *e = ls_store_find(s, "vae/style321/primitive3/w");
    CHECK(e && ((const int32_t *)e->data)[0] == (321 * 6 + 3) * 7);
    ls_store_free(s);
}

static void test_store_crc32_reference(void)
{
    /* the zlib/PNG CRC32 check value */
    CHECK(ls_crc32(0, "123456789", 9) == 0xcbf43926u);
    CHECK(ls_crc32(ls_crc32(0, "1234", 4), "56789", 5) == 0xcbf43926u);
}

void tests_store(void)
{
    LS_TEST(test_store_crc32_reference);
    LS_TEST(test_store_round_trip);
    LS_TEST(test_store_truncation_every_byte);
    LS_TEST(test_store_flipped_bytes);
    LS_TEST(test_store_empty_dir_missing);
    LS_TEST(test_store_wrong_version);
    LS_TEST(test_store_crc32_slices_and_combine);
    LS_TEST(test_store_16bit_dtypes_and_versions);
    LS_TEST(test_store_huge_declared_sizes);
    LS_TEST(test_store_save_rejects_bad_input);
    LS_TEST(test_store_atomic_cancel_and_failure);
    LS_TEST(test_store_many_entries);
    LS_TEST(test_store_save_removes_dead_writers_temp_files);
    if (tmpdir[0]) {
        char cmd[300];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
        if (system(cmd) != 0) printf("  could not remove %s\n", tmpdir);
    }
}
