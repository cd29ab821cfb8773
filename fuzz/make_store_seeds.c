/* make_store_seeds.c - writes the store seed corpus with our own writer
 * (ls_store_save): a few small files covering every dtype, scalars, empty
 * tensors, many dimensions, namespaced names and metadata.  Each seed is
 * written twice, prefixed by the fuzz_store mode byte: 0 (load as is) and
 * 1 (checksums recomputed after mutation).  Usage: make_store_seeds DIR */
#include "ls_store.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int emit(const char *dir, const char *name, const ls_tensor *t, int n, const char *meta)
{
    char tmp[512], out[512];
    ls_error err;
    snprintf(tmp, sizeof tmp, "%s/.seed.lss", dir);
    if (ls_store_save(tmp, t, n, meta, meta ? strlen(meta) : 0, NULL, NULL, &err)) {
        fprintf(stderr, "make_store_seeds: %s\n", err.message);
        return 1;
    }
    FILE *fp = fopen(tmp, "rb");
    if (!fp) return 1;
    static unsigned char buf[1 << 16];
    size_t len = fread(buf, 1, sizeof buf, fp);
    fclose(fp);
    remove(tmp);
    for (int mode = 0; mode < 2; mode++) {
        snprintf(out, sizeof out, "%s/%s_mode%d.lss", dir, name, mode);
        FILE *o = fopen(out, "wb");
        if (!o) return 1;
        unsigned char m = (unsigned char)mode;
        fwrite(&m, 1, 1, o);
        fwrite(buf, 1, len, o);
        fclose(o);
    }
    return 0;
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: make_store_seeds DIR\n");
        return 2;
    }
    const char *dir = argv[1];
    float w[6] = {0.5f, -1.0f, 2.0f, 3.5f, -0.25f, 1e-3f};
    int32_t idx[4] = {0, -1, 7, 2147483647};
    uint8_t bytes[3] = {1, 2, 255};
    float scalar = 3.0f;
    int rc = 0;

    ls_tensor one = {"w", LS_DTYPE_FLOAT32, 2, {2, 3}, w, 0};
    rc |= emit(dir, "one_float", &one, 1, NULL);

    ls_tensor mixed[4] = {
        {"vae/leftStance/w", LS_DTYPE_FLOAT32, 1, {6}, w, 0},
        {"graph/edges", LS_DTYPE_INT32, 2, {2, 2}, idx, 0},
        {"flags", LS_DTYPE_UINT8, 1, {3}, bytes, 0},
        {"scale", LS_DTYPE_FLOAT32, 0, {0}, &scalar, 0},
    };
    rc |= emit(dir, "mixed", mixed, 4, "{\"kind\": \"library\", \"version\": 1, \"styles\": [\"neutral\"]}");

    ls_tensor empty = {"empty", LS_DTYPE_FLOAT32, 3, {4, 0, 2}, w, 0};
    rc |= emit(dir, "empty_tensor", &empty, 1, "{}");

    ls_tensor deep = {"deep", LS_DTYPE_UINT8, 8, {1, 1, 1, 1, 1, 1, 1, 3}, bytes, 0};
    rc |= emit(dir, "eight_dims", &deep, 1, "{\"note\": \"caf\xc3\xa9\"}");

    rc |= emit(dir, "no_entries", NULL, 0, "{\"kind\": \"vae\"}");
    return rc;
}
