/* store.c - versioned, checksummed tensor files, saved atomically (ls_store.h). */
#include "ls_store.h"
#include "file_temp.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <unistd.h>

#define HEADER_SIZE 72
#define ENTRY_FIXED 32
#define TRAILER_SIZE 8
#define DATA_ALIGN 64
static const char MAGIC[8] = {'L', 'S', 'S', 'T', 'O', 'R', 'E', '\0'};
static const char END_MAGIC[4] = {'L', 'S', 'N', 'D'};

static const uint32_t CRC_TABLE[256] = {
    0x00000000u, 0x77073096u, 0xee0e612cu, 0x990951bau, 0x076dc419u, 0x706af48fu,
    0xe963a535u, 0x9e6495a3u, 0x0edb8832u, 0x79dcb8a4u, 0xe0d5e91eu, 0x97d2d988u,
    0x09b64c2bu, 0x7eb17cbdu, 0xe7b82d07u, 0x90bf1d91u, 0x1db71064u, 0x6ab020f2u,
    0xf3b97148u, 0x84be41deu, 0x1adad47du, 0x6ddde4ebu, 0xf4d4b551u, 0x83d385c7u,
    0x136c9856u, 0x646ba8c0u, 0xfd62f97au, 0x8a65c9ecu, 0x14015c4fu, 0x63066cd9u,
    0xfa0f3d63u, 0x8d080df5u, 0x3b6e20c8u, 0x4c69105eu, 0xd56041e4u, 0xa2677172u,
    0x3c03e4d1u, 0x4b04d447u, 0xd20d85fdu, 0xa50ab56bu, 0x35b5a8fau, 0x42b2986cu,
    0xdbbbc9d6u, 0xacbcf940u, 0x32d86ce3u, 0x45df5c75u, 0xdcd60dcfu, 0xabd13d59u,
    0x26d930acu, 0x51de003au, 0xc8d75180u, 0xbfd06116u, 0x21b4f4b5u, 0x56b3c423u,
    0xcfba9599u, 0xb8bda50fu, 0x2802b89eu, 0x5f058808u, 0xc60cd9b2u, 0xb10be924u,
    0x2f6f7c87u, 0x58684c11u, 0xc1611dabu, 0xb6662d3du, 0x76dc4190u, 0x01db7106u,
    0x98d220bcu, 0xefd5102au, 0x71b18589u, 0x06b6b51fu, 0x9fbfe4a5u, 0xe8b8d433u,
    0x7807c9a2u, 0x0f00f934u, 0x9609a88eu, 0xe10e9818u, 0x7f6a0dbbu, 0x086d3d2du,
    0x91646c97u, 0xe6635c01u, 0x6b6b51f4u, 0x1c6c6162u, 0x856530d8u, 0xf262004eu,
    0x6c0695edu, 0x1b01a57bu, 0x8208f4c1u, 0xf50fc457u, 0x65b0d9c6u, 0x12b7e950u,
    0x8bbeb8eau, 0xfcb9887cu, 0x62dd1ddfu, 0x15da2d49u, 0x8cd37cf3u, 0xfbd44c65u,
    0x4db26158u, 0x3ab551ceu, 0xa3bc0074u, 0xd4bb30e2u, 0x4adfa541u, 0x3dd895d7u,
    0xa4d1c46du, 0xd3d6f4fbu, 0x4369e96au, 0x346ed9fcu, 0xad678846u, 0xda60b8d0u,
    0x44042d73u, 0x33031de5u, 0xaa0a4c5fu, 0xdd0d7cc9u, 0x5005713cu, 0x270241aau,
    0xbe0b1010u, 0xc90c2086u, 0x5768b525u, 0x206f85b3u, 0xb966d409u, 0xce61e49fu,
    0x5edef90eu, 0x29d9c998u, 0xb0d09822u, 0xc7d7a8b4u, 0x59b33d17u, 0x2eb40d81u,
    0xb7bd5c3bu, 0xc0ba6cadu, 0xedb88320u, 0x9abfb3b6u, 0x03b6e20cu, 0x74b1d29au,
    0xead54739u, 0x9dd277afu, 0x04db2615u, 0x73dc1683u, 0xe3630b12u, 0x94643b84u,
    0x0d6d6a3eu, 0x7a6a5aa8u, 0xe40ecf0bu, 0x9309ff9du, 0x0a00ae27u, 0x7d079eb1u,
    0xf00f9344u, 0x8708a3d2u, 0x1e01f268u, 0x6906c2feu, 0xf762575du, 0x806567cbu,
    0x196c3671u, 0x6e6b06e7u, 0xfed41b76u, 0x89d32be0u, 0x10da7a5au, 0x67dd4accu,
    0xf9b9df6fu, 0x8ebeeff9u, 0x17b7be43u, 0x60b08ed5u, 0xd6d6a3e8u, 0xa1d1937eu,
    0x38d8c2c4u, 0x4fdff252u, 0xd1bb67f1u, 0xa6bc5767u, 0x3fb506ddu, 0x48b2364bu,
    0xd80d2bdau, 0xaf0a1b4cu, 0x36034af6u, 0x41047a60u, 0xdf60efc3u, 0xa867df55u,
    0x316e8eefu, 0x4669be79u, 0xcb61b38cu, 0xbc66831au, 0x256fd2a0u, 0x5268e236u,
    0xcc0c7795u, 0xbb0b4703u, 0x220216b9u, 0x5505262fu, 0xc5ba3bbeu, 0xb2bd0b28u,
    0x2bb45a92u, 0x5cb36a04u, 0xc2d7ffa7u, 0xb5d0cf31u, 0x2cd99e8bu, 0x5bdeae1du,
    0x9b64c2b0u, 0xec63f226u, 0x756aa39cu, 0x026d930au, 0x9c0906a9u, 0xeb0e363fu,
    0x72076785u, 0x05005713u, 0x95bf4a82u, 0xe2b87a14u, 0x7bb12baeu, 0x0cb61b38u,
    0x92d28e9bu, 0xe5d5be0du, 0x7cdcefb7u, 0x0bdbdf21u, 0x86d3d2d4u, 0xf1d4e242u,
    0x68ddb3f8u, 0x1fda836eu, 0x81be16cdu, 0xf6b9265bu, 0x6fb077e1u, 0x18b74777u,
    0x88085ae6u, 0xff0f6a70u, 0x66063bcau, 0x11010b5cu, 0x8f659effu, 0xf862ae69u,
    0x616bffd3u, 0x166ccf45u, 0xa00ae278u, 0xd70dd2eeu, 0x4e048354u, 0x3903b3c2u,
    0xa7672661u, 0xd06016f7u, 0x4969474du, 0x3e6e77dbu, 0xaed16a4au, 0xd9d65adcu,
    0x40df0b66u, 0x37d83bf0u, 0xa9bcae53u, 0xdebb9ec5u, 0x47b2cf7fu, 0x30b5ffe9u,
    0xbdbdf21cu, 0xcabac28au, 0x53b39330u, 0x24b4a3a6u, 0xbad03605u, 0xcdd70693u,
    0x54de5729u, 0x23d967bfu, 0xb3667a2eu, 0xc4614ab8u, 0x5d681b02u, 0x2a6f2b94u,
    0xb40bbe37u, 0xc30c8ea1u, 0x5a05df1bu, 0x2d02ef8du,
};

uint32_t ls_crc32(uint32_t crc, const void *data, size_t n)
{
    const unsigned char *p = (const unsigned char *)data;
    crc = ~crc;
    for (size_t i = 0; i < n; i++) crc = CRC_TABLE[(crc ^ p[i]) & 0xffu] ^ (crc >> 8);
    return ~crc;
}

size_t ls_dtype_size(int dtype)
{
    switch (dtype) {
    case LS_DTYPE_FLOAT32: return 4;
    case LS_DTYPE_INT32: return 4;
    case LS_DTYPE_UINT8: return 1;
    default: return 0;
    }
}

const char *ls_dtype_name(int dtype)
{
    switch (dtype) {
    case LS_DTYPE_FLOAT32: return "float32";
    case LS_DTYPE_INT32: return "int32";
    case LS_DTYPE_UINT8: return "uint8";
    default: return "unknown";
    }
}

/* ---- little-endian helpers -------------------------------------------- */

static void put_u32(unsigned char *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (8 * i));
}
static void put_u64(unsigned char *p, uint64_t v)
{
    for (int i = 0; i < 8; i++) p[i] = (unsigned char)(v >> (8 * i));
}
static uint32_t get_u32(const unsigned char *p)
{
    uint32_t v = 0;
    for (int i = 3; i >= 0; i--) v = (v << 8) | p[i];
    return v;
}
static uint64_t get_u64(const unsigned char *p)
{
    uint64_t v = 0;
    for (int i = 7; i >= 0; i--) v = (v << 8) | p[i];
    return v;
}
static uint64_t align_up(uint64_t v, uint64_t a) { return (v + a - 1) / a * a; }
static uint64_t pad8(uint64_t v) { return align_up(v, 8); }

static void errno_text(int e, char *buf, size_t n)
{
    if (strerror_r(e, buf, n) != 0) snprintf(buf, n, "errno %d", e);
}

/* Valid UTF-8 (no overlongs, no surrogates, <= U+10FFFF); NUL allowed unless no_nul. */
static int utf8_valid(const unsigned char *s, size_t n, int no_nul, size_t *bad_at)
{
    size_t i = 0;
    while (i < n) {
        unsigned c = s[i];
        size_t len;
        uint32_t cp;
        if (c < 0x80) {
            if (c == 0 && no_nul) { *bad_at = i; return 0; }
            i++;
            continue;
        } else if ((c & 0xe0) == 0xc0) { len = 2; cp = c & 0x1f; }
        else if ((c & 0xf0) == 0xe0) { len = 3; cp = c & 0x0f; }
        else if ((c & 0xf8) == 0xf0) { len = 4; cp = c & 0x07; }
        else { *bad_at = i; return 0; }
        if (n - i < len) { *bad_at = i; return 0; }
        for (size_t k = 1; k < len; k++) {
            if ((s[i + k] & 0xc0) != 0x80) { *bad_at = i; return 0; }
            cp = (cp << 6) | (s[i + k] & 0x3f);
        }
        if ((len == 2 && cp < 0x80) || (len == 3 && cp < 0x800) || (len == 4 && cp < 0x10000) ||
            cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) {
            *bad_at = i;
            return 0;
        }
        i += len;
    }
    return 1;
}

/* Elements of a shape, or -1 on a negative dimension or overflow past limit. */
static int shape_count(const int64_t *shape, int ndim, uint64_t limit, uint64_t *count)
{
    uint64_t c = 1;
    for (int d = 0; d < ndim; d++) {
        if (shape[d] < 0) return -1;
        uint64_t s = (uint64_t)shape[d];
        if (s != 0 && c > limit / s) return -1;
        c *= s;
    }
    *count = c;
    return 0;
}

/* ---- saving ----------------------------------------------------------- */

typedef struct writer {
    int fd;
    uint32_t crc;
    uint64_t written;
    const char *path; /* the temporary file, for messages */
    const char *target;
} writer;

static int write_all(writer *w, const void *data, size_t n, ls_error *err)
{
    const unsigned char *p = (const unsigned char *)data;
    w->crc = ls_crc32(w->crc, data, n);
    while (n > 0) {
        size_t chunk = n > ((size_t)1 << 30) ? ((size_t)1 << 30) : n;
        ssize_t k = write(w->fd, p, chunk);
        if (k < 0) {
            if (errno == EINTR) continue;
            char e[128];
            errno_text(errno, e, sizeof e);
            return ls_error_set(err, LS_ERR_IO, "cannot write '%s' (writing its temporary file '%s' at byte %llu): %s",
                                w->target, w->path, (unsigned long long)w->written, e);
        }
        if (k == 0)
            return ls_error_set(err, LS_ERR_IO, "cannot write '%s': no progress at byte %llu",
                                w->target, (unsigned long long)w->written);
        p += k;
        n -= (size_t)k;
        w->written += (uint64_t)k;
    }
    return LS_OK;
}

static int write_zeros(writer *w, uint64_t n, ls_error *err)
{
    static const unsigned char zeros[DATA_ALIGN] = {0};
    while (n > 0) {
        size_t k = n > DATA_ALIGN ? DATA_ALIGN : (size_t)n;
        int rc = write_all(w, zeros, k, err);
        if (rc) return rc;
        n -= k;
    }
    return LS_OK;
}

typedef struct name_ref {
    const char *name;
    size_t len;
    int index;
} name_ref;

static int name_ref_cmp(const void *a, const void *b)
{
    const name_ref *x = (const name_ref *)a, *y = (const name_ref *)b;
    size_t n = x->len < y->len ? x->len : y->len;
    int c = memcmp(x->name, y->name, n);
    if (c) return c;
    return (x->len > y->len) - (x->len < y->len);
}

/* Index of a duplicated name among refs (sorted in place), or -1. */
static int find_duplicate(name_ref *refs, int n)
{
    qsort(refs, (size_t)n, sizeof *refs, name_ref_cmp);
    for (int i = 1; i < n; i++)
        if (name_ref_cmp(&refs[i - 1], &refs[i]) == 0) return refs[i].index;
    return -1;
}

static int check_tensors(const char *path, const ls_tensor *t, int n, uint64_t *nbytes, ls_error *err)
{
    for (int i = 0; i < n; i++) {
        const char *name = t[i].name;
        if (!name || !name[0])
            return ls_error_set(err, LS_ERR_VALUE, "cannot save '%s': tensor %d has an empty name", path, i);
        size_t len = strlen(name), bad;
        if (len > LS_STORE_MAX_NAME)
            return ls_error_set(err, LS_ERR_VALUE, "cannot save '%s': tensor name '%.40s...' is %zu bytes (at most %d)",
                                path, name, len, LS_STORE_MAX_NAME);
        if (!utf8_valid((const unsigned char *)name, len, 1, &bad))
            return ls_error_set(err, LS_ERR_VALUE, "cannot save '%s': tensor name '%s' is not valid UTF-8", path, name);
        size_t es = ls_dtype_size(t[i].dtype);
        if (!es)
            return ls_error_set(err, LS_ERR_VALUE, "cannot save '%s': tensor '%s' has unknown dtype %d", path, name, t[i].dtype);
        if (t[i].ndim < 0 || t[i].ndim > LS_STORE_MAX_DIMS)
            return ls_error_set(err, LS_ERR_VALUE, "cannot save '%s': tensor '%s' has %d dimensions (0..%d)",
                                path, name, t[i].ndim, LS_STORE_MAX_DIMS);
        uint64_t count;
        if (shape_count(t[i].shape, t[i].ndim, UINT64_MAX / 8, &count))
            return ls_error_set(err, LS_ERR_VALUE, "cannot save '%s': tensor '%s' has a negative or too large shape", path, name);
        nbytes[i] = count * es;
        if (nbytes[i] > 0 && !t[i].data)
            return ls_error_set(err, LS_ERR_VALUE, "cannot save '%s': tensor '%s' has no data", path, name);
    }
    if (n > 1) {
        name_ref *refs = (name_ref *)malloc((size_t)n * sizeof *refs);
        if (!refs) return ls_error_set(err, LS_ERR_NOMEM, "cannot save '%s': out of memory", path);
        for (int i = 0; i < n; i++) {
            refs[i].name = t[i].name;
            refs[i].len = strlen(t[i].name);
            refs[i].index = i;
        }
        int dup = find_duplicate(refs, n);
        free(refs);
        if (dup >= 0)
            return ls_error_set(err, LS_ERR_VALUE, "cannot save '%s': the name '%s' is used twice", path, t[dup].name);
    }
    return LS_OK;
}

static void fsync_parent_dir(const char *path)
{
    char dir[4096];
    const char *slash = strrchr(path, '/');
    if (!slash) {
        strcpy(dir, ".");
    } else if (slash == path) {
        strcpy(dir, "/");
    } else {
        size_t n = (size_t)(slash - path);
        if (n >= sizeof dir) return;
        memcpy(dir, path, n);
        dir[n] = '\0';
    }
    int fd = open(dir, O_RDONLY);
    if (fd >= 0) {
        (void)fsync(fd); /* best effort: some filesystems refuse fsync on folders */
        close(fd);
    }
}

int ls_store_save(const char *path, const ls_tensor *tensors, int n, const char *meta,
                  size_t meta_len, ls_store_progress_fn progress, void *user, ls_error *err)
{
    if (!path || !path[0]) return ls_error_set(err, LS_ERR_VALUE, "cannot save a store: empty path");
    if (n < 0 || n > LS_STORE_MAX_ENTRIES || (n > 0 && !tensors))
        return ls_error_set(err, LS_ERR_VALUE, "cannot save '%s': %d tensors (0..%d)", path, n, LS_STORE_MAX_ENTRIES);
    if (meta_len > 0 && !meta) return ls_error_set(err, LS_ERR_VALUE, "cannot save '%s': metadata is NULL", path);
    size_t bad;
    if (!utf8_valid((const unsigned char *)meta, meta_len, 0, &bad))
        return ls_error_set(err, LS_ERR_VALUE, "cannot save '%s': metadata is not valid UTF-8 (byte %zu)", path, bad);

    int rc;
    uint64_t *nbytes = (uint64_t *)malloc(((size_t)n + 1) * sizeof *nbytes);
    uint64_t *offsets = (uint64_t *)malloc(((size_t)n + 1) * sizeof *offsets);
    uint32_t *crcs = (uint32_t *)malloc(((size_t)n + 1) * sizeof *crcs);
    unsigned char *head = NULL;
    char *tmp = NULL;
    int fd = -1;
    if (!nbytes || !offsets || !crcs) {
        rc = ls_error_set(err, LS_ERR_NOMEM, "cannot save '%s': out of memory", path);
        goto done;
    }
    rc = check_tensors(path, tensors, n, nbytes, err);
    if (rc) goto done;

    /* Layout. */
    uint64_t table_size = 0;
    for (int i = 0; i < n; i++)
        table_size += ENTRY_FIXED + 8 * (uint64_t)tensors[i].ndim + pad8(strlen(tensors[i].name));
    uint64_t meta_offset = HEADER_SIZE + table_size;
    uint64_t pos = align_up(meta_offset + meta_len, DATA_ALIGN);
    for (int i = 0; i < n; i++) {
        offsets[i] = pos;
        pos = align_up(pos + nbytes[i], DATA_ALIGN);
        crcs[i] = ls_crc32(0, tensors[i].data, (size_t)nbytes[i]);
    }
    uint64_t data_end = n > 0 ? offsets[n - 1] + nbytes[n - 1] : meta_offset + meta_len;
    uint64_t file_size = data_end + TRAILER_SIZE;

    /* Header, table and metadata in one buffer. */
    size_t head_size = (size_t)(meta_offset + meta_len);
    head = (unsigned char *)calloc(1, head_size ? head_size : 1);
    if (!head) {
        rc = ls_error_set(err, LS_ERR_NOMEM, "cannot save '%s': out of memory", path);
        goto done;
    }
    unsigned char *p = head + HEADER_SIZE;
    for (int i = 0; i < n; i++) {
        size_t len = strlen(tensors[i].name);
        put_u32(p, (uint32_t)len);
        put_u32(p + 4, (uint32_t)tensors[i].dtype);
        put_u32(p + 8, (uint32_t)tensors[i].ndim);
        put_u32(p + 12, crcs[i]);
        put_u64(p + 16, offsets[i]);
        put_u64(p + 24, nbytes[i]);
        p += ENTRY_FIXED;
        for (int d = 0; d < tensors[i].ndim; d++, p += 8) put_u64(p, (uint64_t)tensors[i].shape[d]);
        memcpy(p, tensors[i].name, len);
        p += pad8(len);
    }
    if (meta_len) memcpy(head + meta_offset, meta, meta_len);
    memcpy(head, MAGIC, 8);
    put_u32(head + 8, LS_STORE_VERSION);
    put_u32(head + 12, (uint32_t)n);
    put_u64(head + 16, HEADER_SIZE);
    put_u64(head + 24, table_size);
    put_u64(head + 32, meta_offset);
    put_u64(head + 40, meta_len);
    put_u64(head + 48, file_size);
    put_u32(head + 56, ls_crc32(0, head + meta_offset, meta_len));
    put_u32(head + 60, ls_crc32(0, head + HEADER_SIZE, (size_t)table_size));
    put_u32(head + 64, 0); /* reserved flags */
    put_u32(head + 68, ls_crc32(0, head, 68));

    /* Temporary file beside the target (leftovers of killed saves removed). */
    fd = ls_temp_beside(path, &tmp);
    if (fd < 0) {
        char e[128];
        errno_text(errno, e, sizeof e);
        rc = ls_error_set(err, LS_ERR_IO, "cannot save '%s': cannot create a temporary file beside it: %s", path, e);
        goto done;
    }
    {
        struct stat st;
        mode_t mode = 0644;
        if (stat(path, &st) == 0 && S_ISREG(st.st_mode)) mode = st.st_mode & 07777;
        (void)fchmod(fd, mode);
    }
    writer w = {fd, 0, 0, tmp, path};
    rc = write_all(&w, head, head_size, err);
    for (int i = 0; i < n && !rc; i++) {
        if (progress && progress(user, i, n)) {
            rc = ls_error_set(err, LS_ERR_CANCELLED, "saving '%s' was cancelled; the file was left as it was", path);
            break;
        }
        rc = write_zeros(&w, offsets[i] - w.written, err);
        if (!rc) {
            /* write_all updates the whole-file CRC; the entry CRC was computed above */
            rc = write_all(&w, tensors[i].data, (size_t)nbytes[i], err);
        }
    }
    if (!rc && n == 0) rc = write_zeros(&w, data_end - w.written, err);
    if (!rc) {
        unsigned char trailer[TRAILER_SIZE];
        put_u32(trailer, w.crc);
        memcpy(trailer + 4, END_MAGIC, 4);
        rc = write_all(&w, trailer, TRAILER_SIZE, err);
    }
    if (!rc && fsync(fd) != 0) {
        char e[128];
        errno_text(errno, e, sizeof e);
        rc = ls_error_set(err, LS_ERR_IO, "cannot save '%s': fsync of its temporary file failed: %s", path, e);
    }
    if (close(fd) != 0 && !rc) {
        char e[128];
        errno_text(errno, e, sizeof e);
        rc = ls_error_set(err, LS_ERR_IO, "cannot save '%s': closing its temporary file failed: %s", path, e);
    }
    fd = -1;
    if (!rc && rename(tmp, path) != 0) {
        char e[128];
        errno_text(errno, e, sizeof e);
        rc = ls_error_set(err, LS_ERR_IO, "cannot save '%s': renaming '%s' over it failed: %s", path, tmp, e);
    }
    if (rc) unlink(tmp);
    else fsync_parent_dir(path);

done:
    if (fd >= 0) close(fd);
    free(tmp);
    free(head);
    free(nbytes);
    free(offsets);
    free(crcs);
    return rc;
}

/* ---- loading ---------------------------------------------------------- */

struct ls_store {
    unsigned char *buf; /* the whole file */
    size_t size;
    int version;
    int count;
    ls_tensor *entries;
    char *names;        /* NUL-terminated copies of the names */
    const char *meta;   /* NUL-terminated copy */
    size_t meta_len;
};

void ls_store_free(ls_store *s)
{
    if (!s) return;
    free(s->buf);
    free(s->entries);
    free(s->names);
    free((void *)s->meta);
    free(s);
}

int ls_store_count(const ls_store *s) { return s ? s->count : 0; }
int ls_store_version(const ls_store *s) { return s ? s->version : 0; }

const ls_tensor *ls_store_entry(const ls_store *s, int i)
{
    return s && i >= 0 && i < s->count ? &s->entries[i] : NULL;
}

const ls_tensor *ls_store_find(const ls_store *s, const char *name)
{
    if (!s || !name) return NULL;
    for (int i = 0; i < s->count; i++)
        if (strcmp(s->entries[i].name, name) == 0) return &s->entries[i];
    return NULL;
}

unsigned char *ls_store_buffer(const ls_store *s, size_t *size)
{
    if (size) *size = s ? s->size : 0;
    return s ? s->buf : NULL;
}

const char *ls_store_metadata(const ls_store *s, size_t *len)
{
    if (len) *len = s ? s->meta_len : 0;
    return s ? s->meta : NULL;
}

#define FMT_ERR(...) ls_error_set(err, LS_ERR_FORMAT, __VA_ARGS__)

/* Validate buf[0..len) as a store named path; fill s.  Nothing is allocated
 * from a size the file declares until it is checked against len. */
static int parse_store(const char *path, const unsigned char *buf, size_t len, ls_store *s, ls_error *err)
{
    size_t mlen = len < 8 ? len : 8;
    if (memcmp(buf, MAGIC, mlen) != 0)
        return FMT_ERR("'%s' is not a LocoStyle store file (bad magic)", path);
    if (len < HEADER_SIZE)
        return FMT_ERR("'%s' is truncated at byte %zu: the header needs %d bytes", path, len, HEADER_SIZE);
    uint32_t version = get_u32(buf + 8);
    if (version != LS_STORE_VERSION)
        return FMT_ERR("'%s' has unsupported format version %u (this build reads version %d)", path,
                       version, LS_STORE_VERSION);
    if (get_u32(buf + 68) != ls_crc32(0, buf, 68))
        return FMT_ERR("'%s' is damaged: header checksum mismatch", path);
    uint32_t n = get_u32(buf + 12);
    uint64_t table_offset = get_u64(buf + 16), table_size = get_u64(buf + 24);
    uint64_t meta_offset = get_u64(buf + 32), meta_size = get_u64(buf + 40);
    uint64_t file_size = get_u64(buf + 48);
    uint32_t meta_crc = get_u32(buf + 56), table_crc = get_u32(buf + 60);
    if (get_u32(buf + 64) != 0) return FMT_ERR("'%s' uses unknown flags 0x%x", path, get_u32(buf + 64));
    if (n > LS_STORE_MAX_ENTRIES)
        return FMT_ERR("'%s' declares %u entries (at most %d)", path, n, LS_STORE_MAX_ENTRIES);
    if (file_size > ((uint64_t)1 << 56) || table_offset != HEADER_SIZE || table_size > file_size || meta_offset != table_offset + table_size ||
        meta_size > file_size || meta_offset + meta_size + TRAILER_SIZE > file_size ||
        table_size < (uint64_t)n * ENTRY_FIXED)
        return FMT_ERR("'%s' has an inconsistent header (table %llu+%llu, metadata %llu+%llu, size %llu)", path,
                       (unsigned long long)table_offset, (unsigned long long)table_size,
                       (unsigned long long)meta_offset, (unsigned long long)meta_size,
                       (unsigned long long)file_size);
    if (table_offset + table_size > len)
        return FMT_ERR("'%s' is truncated at byte %zu: the entry table spans bytes %llu..%llu", path, len,
                       (unsigned long long)table_offset, (unsigned long long)(table_offset + table_size));
    if (ls_crc32(0, buf + table_offset, (size_t)table_size) != table_crc)
        return FMT_ERR("'%s' is damaged: checksum mismatch in the entry table", path);

    /* Entries: the table is checksummed, but a crafted file may still lie. */
    s->entries = (ls_tensor *)calloc(n ? n : 1, sizeof *s->entries);
    s->names = (char *)malloc((size_t)table_size + 1);
    if (!s->entries || !s->names) return ls_error_set(err, LS_ERR_NOMEM, "loading '%s': out of memory", path);
    uint32_t *crcs = (uint32_t *)malloc((n ? n : 1) * sizeof *crcs);
    if (!crcs) return ls_error_set(err, LS_ERR_NOMEM, "loading '%s': out of memory", path);
    int rc = LS_OK;
    const unsigned char *p = buf + table_offset, *end = p + table_size;
    char *names = s->names;
    uint64_t data_floor = meta_offset + meta_size, data_end = file_size - TRAILER_SIZE;
    for (uint32_t i = 0; i < n && !rc; i++) {
        ls_tensor *t = &s->entries[i];
        if ((size_t)(end - p) < ENTRY_FIXED) { rc = FMT_ERR("'%s': entry %u runs past the entry table", path, i); break; }
        uint32_t name_len = get_u32(p), dtype = get_u32(p + 4), ndim = get_u32(p + 8);
        crcs[i] = get_u32(p + 12);
        uint64_t offset = get_u64(p + 16), nbytes = get_u64(p + 24);
        p += ENTRY_FIXED;
        if (ndim > LS_STORE_MAX_DIMS) { rc = FMT_ERR("'%s': entry %u has %u dimensions (at most %d)", path, i, ndim, LS_STORE_MAX_DIMS); break; }
        if (name_len == 0 || name_len > LS_STORE_MAX_NAME) { rc = FMT_ERR("'%s': entry %u has a name of %u bytes (1..%d)", path, i, name_len, LS_STORE_MAX_NAME); break; }
        if ((uint64_t)(end - p) < 8 * (uint64_t)ndim + pad8(name_len)) { rc = FMT_ERR("'%s': entry %u runs past the entry table", path, i); break; }
        for (uint32_t d = 0; d < ndim; d++, p += 8) {
            uint64_t v = get_u64(p);
            if (v > (uint64_t)INT64_MAX) { rc = FMT_ERR("'%s': entry %u has a negative dimension", path, i); break; }
            t->shape[d] = (int64_t)v;
        }
        if (rc) break;
        size_t bad;
        if (!utf8_valid(p, name_len, 1, &bad)) { rc = FMT_ERR("'%s': the name of entry %u is not valid UTF-8", path, i); break; }
        memcpy(names, p, name_len);
        names[name_len] = '\0';
        t->name = names;
        names += name_len + 1;
        p += pad8(name_len);
        t->ndim = (int)ndim;
        t->dtype = (int)dtype;
        size_t es = ls_dtype_size((int)dtype);
        if (!es) { rc = FMT_ERR("'%s': entry '%s' has unknown dtype %u", path, t->name, dtype); break; }
        uint64_t count;
        if (shape_count(t->shape, t->ndim, file_size, &count) || count * es != nbytes) {
            rc = FMT_ERR("'%s': entry '%s' has a shape that does not match its %llu bytes of %s", path, t->name,
                         (unsigned long long)nbytes, ls_dtype_name(t->dtype));
            break;
        }
        if (offset % DATA_ALIGN != 0 || offset < data_floor || offset > data_end || nbytes > data_end - offset) {
            rc = FMT_ERR("'%s': entry '%s' has an invalid location (bytes %llu..%llu)", path, t->name,
                         (unsigned long long)offset, (unsigned long long)(offset + nbytes));
            break;
        }
        data_floor = offset + nbytes;
        if (offset + nbytes > len) {
            rc = FMT_ERR("'%s': entry '%s' is truncated at byte %zu (its data spans bytes %llu..%llu)", path, t->name,
                         len, (unsigned long long)offset, (unsigned long long)(offset + nbytes));
            break;
        }
        t->data = buf + offset;
        t->nbytes = (size_t)nbytes;
        s->count = (int)i + 1;
    }
    if (!rc && p != end) rc = FMT_ERR("'%s': the entry table has %td unused bytes", path, end - p);
    if (!rc && n > 1) {
        name_ref *refs = (name_ref *)malloc(n * sizeof *refs);
        if (!refs) rc = ls_error_set(err, LS_ERR_NOMEM, "loading '%s': out of memory", path);
        else {
            for (uint32_t i = 0; i < n; i++) {
                refs[i].name = s->entries[i].name;
                refs[i].len = strlen(s->entries[i].name);
                refs[i].index = (int)i;
            }
            int dup = find_duplicate(refs, (int)n);
            free(refs);
            if (dup >= 0) rc = FMT_ERR("'%s': the name '%s' is used by two entries", path, s->entries[dup].name);
        }
    }
    if (!rc && meta_offset + meta_size > len)
        rc = FMT_ERR("'%s' is truncated at byte %zu: the metadata spans bytes %llu..%llu", path, len,
                     (unsigned long long)meta_offset, (unsigned long long)(meta_offset + meta_size));
    if (!rc && ls_crc32(0, buf + meta_offset, (size_t)meta_size) != meta_crc)
        rc = FMT_ERR("'%s' is damaged: checksum mismatch in the metadata", path);
    if (!rc && len < file_size)
        rc = FMT_ERR("'%s' is truncated at byte %zu (the header says it has %llu bytes)", path, len,
                     (unsigned long long)file_size);
    if (!rc && len > file_size)
        rc = FMT_ERR("'%s' has %zu bytes but its header says %llu (data appended after the end)", path, len,
                     (unsigned long long)file_size);
    for (uint32_t i = 0; i < n && !rc; i++)
        if (ls_crc32(0, s->entries[i].data, s->entries[i].nbytes) != crcs[i])
            rc = FMT_ERR("'%s' is damaged: checksum mismatch in entry '%s'", path, s->entries[i].name);
    free(crcs);
    if (rc) return rc;
    if (memcmp(buf + len - 4, END_MAGIC, 4) != 0)
        return FMT_ERR("'%s' is damaged: bad end marker", path);
    if (get_u32(buf + len - 8) != ls_crc32(0, buf, len - TRAILER_SIZE))
        return FMT_ERR("'%s' is damaged: whole-file checksum mismatch", path);
    size_t bad;
    if (!utf8_valid(buf + meta_offset, (size_t)meta_size, 0, &bad))
        return FMT_ERR("'%s': the metadata is not valid UTF-8 (byte %zu)", path, bad);
    char *meta = (char *)malloc((size_t)meta_size + 1);
    if (!meta) return ls_error_set(err, LS_ERR_NOMEM, "loading '%s': out of memory", path);
    memcpy(meta, buf + meta_offset, (size_t)meta_size);
    meta[meta_size] = '\0';
    s->meta = meta;
    s->meta_len = (size_t)meta_size;
    s->count = (int)n;
    s->version = (int)version;
    return LS_OK;
}

int ls_store_load(const char *path, ls_store **out, ls_error *err)
{
    if (!out) return ls_error_set(err, LS_ERR_VALUE, "ls_store_load: out is NULL");
    *out = NULL;
    if (!path || !path[0]) return ls_error_set(err, LS_ERR_VALUE, "cannot load a store: empty path");
    char e[128];
    int fd = open(path, O_RDONLY);
    if (fd < 0) {
        errno_text(errno, e, sizeof e);
        return ls_error_set(err, LS_ERR_IO, "cannot open '%s': %s", path, e);
    }
    struct stat st;
    if (fstat(fd, &st) != 0) {
        errno_text(errno, e, sizeof e);
        close(fd);
        return ls_error_set(err, LS_ERR_IO, "cannot read '%s': %s", path, e);
    }
    if (S_ISDIR(st.st_mode)) {
        close(fd);
        return ls_error_set(err, LS_ERR_IO, "cannot load '%s': it is a directory, not a store file", path);
    }
    if (!S_ISREG(st.st_mode)) {
        close(fd);
        return ls_error_set(err, LS_ERR_IO, "cannot load '%s': not a regular file", path);
    }
    if (st.st_size == 0) {
        close(fd);
        return ls_error_set(err, LS_ERR_FORMAT, "'%s' is empty (0 bytes): not a LocoStyle store file", path);
    }
    if ((uint64_t)st.st_size > (uint64_t)SIZE_MAX / 2) {
        close(fd);
        return ls_error_set(err, LS_ERR_LIMIT, "cannot load '%s': %lld bytes is too large", path, (long long)st.st_size);
    }
    size_t size = (size_t)st.st_size;
    ls_store *s = (ls_store *)calloc(1, sizeof *s);
    /* 64-byte aligned, so entries (at 64-byte offsets) are aligned for SIMD */
    unsigned char *buf = (unsigned char *)aligned_alloc(DATA_ALIGN, (size_t)align_up(size, DATA_ALIGN));
    if (!s || !buf) {
        close(fd);
        free(s);
        free(buf);
        return ls_error_set(err, LS_ERR_NOMEM, "cannot load '%s': out of memory for %zu bytes", path, size);
    }
    size_t got = 0;
    while (got < size) {
        ssize_t k = read(fd, buf + got, size - got);
        if (k < 0) {
            if (errno == EINTR) continue;
            errno_text(errno, e, sizeof e);
            close(fd);
            free(buf);
            free(s);
            return ls_error_set(err, LS_ERR_IO, "cannot read '%s' at byte %zu: %s", path, got, e);
        }
        if (k == 0) break; /* the file shrank while we read: validate what we have */
        got += (size_t)k;
    }
    close(fd);
    s->buf = buf;
    s->size = got;
    int rc = parse_store(path, buf, got, s, err);
    if (rc) {
        ls_store_free(s);
        return rc;
    }
    *out = s;
    return LS_OK;
}
