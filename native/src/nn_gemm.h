/* nn_gemm.h - a float32 matrix product for the thin shapes of training
 * (internal).
 *
 * OpenBLAS, pinned to its Haswell (AVX2) kernels on these machines, runs the
 * VAE's products with 32 rows (e.g. 32 x 7680 by 7680 x 512) at 65-85
 * GFLOP/s and packs the whole weight matrix for each call.  This kernel
 * needs no packing: C = A B with A's elements broadcast and B's rows loaded
 * as vectors, a 12 x 32 register tile of AVX-512 accumulators, k blocks that
 * keep a B panel in L1.  Measured 145-172 GFLOP/s for those shapes on the
 * AMD EPYC machines here, one thread.
 *
 * Each C element is one float32 sum over k in increasing order (in k blocks
 * of LS_GEMM_KC, added to C in order), so results do not depend on how the
 * work is split and repeat exactly.  Only ever called after
 * ls_gemm_available() returned 1; callers keep OpenBLAS for other CPUs. */
#ifndef LS_NN_GEMM_H
#define LS_NN_GEMM_H

#include <stddef.h>

/* 1 when this CPU runs AVX-512F (checked per call, no global state). */
int ls_gemm_available(void);

/* C [M, N] = A [M, K] B [K, N], or C += A B when accumulate; row-major with
 * row strides lda, ldb, ldc (elements).  Any M, N, K >= 0. */
void ls_gemm(int M, int N, int K, const float *A, size_t lda, const float *B, size_t ldb,
             float *C, size_t ldc, int accumulate);

/* The loop nest shared by the register-tile kernels (this file's float32
 * one and nn_bf16.c's): k blocks of kc_max, 32-column panels (two 16-lane
 * halves with masks m0, m1 for a partial panel), row tiles of mr_max.  A and
 * B elements are 4 bytes (a float, or a pair of bf16); lda and ldb count
 * them.  tile computes C [mr, panel] (+)= A [mr, kc] B [kc, panel]. */
typedef void (*ls_tile_fn)(int mr, int two, int kc, const void *A, size_t lda, const void *B,
                           size_t ldb, float *C, size_t ldc, int acc, unsigned m0, unsigned m1);
void ls_gemm_tiles(int M, int N, int K, const void *A, size_t lda, const void *B, size_t ldb,
                   float *C, size_t ldc, int accumulate, int kc_max, int mr_max, ls_tile_fn tile);

/* dst [cols, rows] = transpose of src [rows, cols]: dst[c * ldd + r] = src[r * lds + c]. */
void ls_transpose(float *dst, size_t ldd, const float *src, int rows, int cols, size_t lds);

#endif
