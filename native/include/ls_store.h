/* ls_store.h - versioned, checksummed, atomically saved files of named tensors.
 *
 * One file holds any number of named tensors (float32, int32 or uint8, up to
 * LS_STORE_MAX_DIMS dimensions) plus one UTF-8 metadata blob (JSON by
 * convention; the store does not parse it).  Names are UTF-8 strings without
 * NUL, unique in a file; a prefix such as "vae/leftStance/" namespaces the
 * entries of one model inside a file that holds many (the style library).
 *
 * Layout (all integers little-endian; format version 1):
 *   header  72 bytes  magic "LSSTORE\0", u32 version, u32 n_entries,
 *                     u64 table_offset, u64 table_size, u64 meta_offset,
 *                     u64 meta_size, u64 file_size, u32 meta_crc,
 *                     u32 table_crc, u32 flags (0), u32 header_crc
 *                     (CRC32 of bytes 0..67)
 *   table            per entry: u32 name_len, u32 dtype, u32 ndim, u32 crc,
 *                     u64 offset, u64 nbytes, u64 shape[ndim], name bytes,
 *                     zero padding to a multiple of 8
 *   metadata         meta_size bytes
 *   data             each entry's bytes at a 64-byte aligned offset
 *   trailer  8 bytes  u32 CRC32 of every byte before it, magic "LSND"
 * Checksums are CRC32 (the zlib polynomial): per entry, for the header,
 * table and metadata, and for the whole file.
 *
 * Reading validates everything before trusting it: size limits are checked
 * before any allocation (the only allocation sized by the file is the file's
 * own size, from stat), and every failure is LS_ERR_FORMAT with a message that
 * names the file and what is wrong ("bad magic", "unsupported format version
 * 7", "entry 'w' truncated at byte 812", "checksum mismatch in entry 'w'").
 * I/O failures are LS_ERR_IO.
 *
 * Saving writes PATH.tmp-HOST-PID-XXXXXX in the same folder, fsyncs it,
 * renames it over PATH and fsyncs the folder, so a crash, a failed write or a
 * cancel never leaves a broken file where a good one was; a save first removes
 * the temporary files of earlier saves of PATH on this host whose process is
 * gone (killed between creating and renaming). */
#ifndef LS_STORE_H
#define LS_STORE_H
#include "ls_common.h"

#ifdef __cplusplus
extern "C" {
#endif

#define LS_STORE_VERSION 1
#define LS_STORE_MAX_DIMS 8
#define LS_STORE_MAX_NAME 4096          /* bytes per entry name */
#define LS_STORE_MAX_ENTRIES 1000000

enum ls_dtype { LS_DTYPE_FLOAT32 = 1, LS_DTYPE_INT32 = 2, LS_DTYPE_UINT8 = 3 };

/* Bytes per element of a dtype, or 0 for an unknown one. */
size_t ls_dtype_size(int dtype);
/* "float32", "int32", "uint8" or "unknown". */
const char *ls_dtype_name(int dtype);

/* One named tensor.  For saving, fill name, dtype, ndim, shape and data
 * (nbytes is computed); a loaded store's entries point into its buffer. */
typedef struct ls_tensor {
    const char *name;
    int dtype;
    int ndim;                          /* 0 (a scalar) .. LS_STORE_MAX_DIMS */
    int64_t shape[LS_STORE_MAX_DIMS];
    const void *data;
    size_t nbytes;                     /* product(shape) * ls_dtype_size(dtype) */
} ls_tensor;

/* Called before each entry is written (done = entries written so far, of
 * total); return non-zero to cancel: the temporary file is removed, PATH is
 * left as it was and the call returns LS_ERR_CANCELLED. */
typedef int (*ls_store_progress_fn)(void *user, int done, int total);

/* Save n tensors and a metadata blob (meta may be NULL when meta_len is 0)
 * atomically to path.  Names must be unique, non-empty, NUL-free UTF-8;
 * meta must be valid UTF-8. */
int ls_store_save(const char *path, const ls_tensor *tensors, int n, const char *meta,
                  size_t meta_len, ls_store_progress_fn progress, void *user, ls_error *err);

typedef struct ls_store ls_store;

/* Read and fully validate a store file. */
int ls_store_load(const char *path, ls_store **out, ls_error *err);
void ls_store_free(ls_store *s);

int ls_store_count(const ls_store *s);
/* Entry i (0 <= i < count) in file order, or NULL. */
const ls_tensor *ls_store_entry(const ls_store *s, int i);
/* The entry with this exact name, or NULL. */
const ls_tensor *ls_store_find(const ls_store *s, const char *name);
/* The metadata blob (NUL-terminated for convenience) and its length. */
const char *ls_store_metadata(const ls_store *s, size_t *len);
/* The loaded file's bytes (every entry's data lies inside them) and their count: lets a
 * binding hand out views of the entries instead of copies. */
unsigned char *ls_store_buffer(const ls_store *s, size_t *size);
/* The format version the file was written with. */
int ls_store_version(const ls_store *s);

/* CRC32 (zlib polynomial); start with crc = 0. */
uint32_t ls_crc32(uint32_t crc, const void *data, size_t n);

#ifdef __cplusplus
}
#endif
#endif /* LS_STORE_H */
