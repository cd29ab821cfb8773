/* fuzz_store.c - libFuzzer harness for the tensor store reader (ls_store.h),
 * which every model and style-library file goes through.
 *
 * The store checks CRC32s of the header, entry table, metadata, each entry
 * and the whole file, so random bytes rarely get past the first checksum.
 * The first input byte therefore picks a mode:
 *   even  the remaining bytes are loaded as they are (a damaged file);
 *   odd   the harness first recomputes every checksum it can locate (entry
 *         CRCs, table, metadata, header, trailer), so the mutations reach the
 *         structural checks behind them (a crafted file that lies).
 * The bytes are written to a file in /dev/shm and read with ls_store_load.
 * On success every entry must lie inside the file and match its shape; on
 * failure the status must be one of the documented ones with a message. */
#include "ls_store.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define REQUIRE(c)                                                            \
    do {                                                                      \
        if (!(c)) {                                                           \
            fprintf(stderr, "fuzz_store: invariant failed: %s (line %d)\n", #c, __LINE__); \
            __builtin_trap();                                                 \
        }                                                                     \
    } while (0)

#define HEADER 72
#define TRAILER 8

static char in_path[256];

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    const char *dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    snprintf(in_path, sizeof in_path, "%s/ls_fuzz_store_%ld.lss", dir, (long)getpid());
    return 0;
}

static uint32_t rd32(const uint8_t *p) { return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24; }
static uint64_t rd64(const uint8_t *p) { return (uint64_t)rd32(p) | (uint64_t)rd32(p + 4) << 32; }
static void wr32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) p[i] = (uint8_t)(v >> (8 * i));
}

/* Recompute the checksums of buf[0..n) wherever the declared layout lies
 * inside the buffer (best effort: a lying header just skips a step). */
static void fix_checksums(uint8_t *buf, size_t n)
{
    if (n < HEADER + TRAILER) return;
    uint32_t count = rd32(buf + 12);
    uint64_t toff = rd64(buf + 16), tsize = rd64(buf + 24);
    uint64_t moff = rd64(buf + 32), msize = rd64(buf + 40);
    if (toff <= n && tsize <= n - toff) {
        uint8_t *p = buf + toff, *end = p + tsize;
        for (uint32_t i = 0; i < count && (size_t)(end - p) >= 32; i++) {
            uint32_t name_len = rd32(p), ndim = rd32(p + 8);
            uint64_t off = rd64(p + 16), nb = rd64(p + 24);
            if (off <= n && nb <= n - off) wr32(p + 12, ls_crc32(0, buf + off, (size_t)nb));
            uint64_t step = 32 + 8 * (uint64_t)(ndim & 0xff) + (((uint64_t)name_len + 7) & ~(uint64_t)7);
            if (ndim > 8 || step > (uint64_t)(end - p)) break;
            p += step;
        }
        wr32(buf + 60, ls_crc32(0, buf + toff, (size_t)tsize));
    }
    if (moff <= n && msize <= n - moff) wr32(buf + 56, ls_crc32(0, buf + moff, (size_t)msize));
    wr32(buf + 68, ls_crc32(0, buf, 68));
    wr32(buf + n - 8, ls_crc32(0, buf, n - TRAILER));
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 1) return 0;
    int fix = data[0] & 1;
    size_t n = size - 1;
    uint8_t *buf = malloc(n ? n : 1);
    REQUIRE(buf != NULL);
    if (n) memcpy(buf, data + 1, n);
    if (fix) fix_checksums(buf, n);
    FILE *fp = fopen(in_path, "wb");
    REQUIRE(fp != NULL);
    REQUIRE(n == 0 || fwrite(buf, 1, n, fp) == n);
    REQUIRE(fclose(fp) == 0);
    free(buf);

    ls_error err;
    ls_error_clear(&err);
    ls_store *s = NULL;
    int rc = ls_store_load(in_path, &s, &err);
    if (rc != LS_OK) {
        REQUIRE(rc == LS_ERR_FORMAT || rc == LS_ERR_LIMIT || rc == LS_ERR_NOMEM || rc == LS_ERR_IO);
        REQUIRE(err.code == rc && err.message[0] != '\0');
        REQUIRE(s == NULL);
        return 0;
    }
    int count = ls_store_count(s);
    REQUIRE(count >= 0 && count <= LS_STORE_MAX_ENTRIES);
    uint64_t total = 0;
    for (int i = 0; i < count; i++) {
        const ls_tensor *t = ls_store_entry(s, i);
        REQUIRE(t != NULL && t->name != NULL && t->name[0] != '\0');
        REQUIRE(t->ndim >= 0 && t->ndim <= LS_STORE_MAX_DIMS);
        size_t es = ls_dtype_size(t->dtype);
        REQUIRE(es != 0);
        uint64_t c = 1;
        for (int d = 0; d < t->ndim; d++) {
            REQUIRE(t->shape[d] >= 0);
            c *= (uint64_t)t->shape[d];
        }
        REQUIRE(c * es == t->nbytes);
        REQUIRE(t->nbytes <= n);
        total += t->nbytes;
        REQUIRE(ls_store_find(s, t->name) == t); /* names are unique */
        /* touch every byte: the sanitizers check it lies inside the buffer */
        const volatile uint8_t *b = (const uint8_t *)t->data;
        uint8_t x = 0;
        for (size_t k = 0; k < t->nbytes; k++) x ^= b[k];
        (void)x;
    }
    REQUIRE(total <= n);
    size_t ml = 0;
    const char *meta = ls_store_metadata(s, &ml);
    REQUIRE(meta != NULL && ml <= n && meta[ml] == '\0');
    REQUIRE(ls_store_version(s) == LS_STORE_VERSION);
    ls_store_free(s);
    return 0;
}
