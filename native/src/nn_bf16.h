/* nn_bf16.h - bfloat16 matrix products with float32 accumulation (internal).
 *
 * Mixed precision for the wide layers of the VAE: operands rounded to
 * bfloat16 (round to nearest even), products accumulated in float32 by the
 * CPU's AVX512-BF16 dot-product instruction (two products per 32-bit lane),
 * weights, gradients and Adam state kept in float32.
 *
 * Layouts (all row-major, bf16 values as uint16_t):
 *  - A [M, 2 Kp]: plain rows; the 32-bit word k of a row holds the pair of
 *    columns (2k, 2k + 1).
 *  - B in pair ("VNNI") layout [Kp, ldb] of 32-bit words: word (k, n) holds
 *    (B[2k, n], B[2k + 1, n]).
 * Everything has a portable path; the product is only fast with
 * ls_bf16_available(). */
#ifndef LS_NN_BF16_H
#define LS_NN_BF16_H

#include <stddef.h>
#include <stdint.h>

/* 1 when this CPU runs AVX512F, AVX512BW and AVX512-BF16 (checked once per
 * call, no global state). */
int ls_bf16_available(void);

/* bf16 of x, round to nearest even (NaN stays NaN). */
uint16_t ls_bf16_round(float x);
float ls_bf16_to_f32(uint16_t h);

/* dst[i] = bf16(src[i]) for n values. */
void ls_bf16_convert(uint16_t *dst, const float *src, size_t n);

/* Pair layout of src [rows, cols] (row stride lds floats) as a B operand of
 * Kp = ceil(rows / 2) pairs: word (k, c) of dst (row stride ldw words,
 * ldw >= cols) = (src[2k, c], src[2k + 1, c]); a missing last row is zero;
 * words cols..ldw-1 are not touched (so column blocks can be packed in place). */
void ls_bf16_pack_row_pairs(uint32_t *dst, size_t ldw, const float *src, int rows, int cols,
                            size_t lds);

/* Pair layout of the transpose of src [rows, cols] as a B operand of
 * Kp = cols / 2 pairs (cols even): word (k, r) of dst (row stride ldw words,
 * ldw >= rows) = (src[r, 2k], src[r, 2k + 1]); words rows..ldw-1 are zero. */
void ls_bf16_pack_col_pairs(uint32_t *dst, size_t ldw, const float *src, int rows, int cols,
                            size_t lds);

/* dst [cols, ldd] (bf16) = transpose of src [rows, cols] (fp32, stride lds):
 * dst[c * ldd + r] = bf16(src[r * lds + c]); entries rows..pad-1 of each dst
 * row are set to zero when pad > rows. */
void ls_bf16_transpose(uint16_t *dst, size_t ldd, const float *src, int rows, int cols,
                       size_t lds, int pad);

/* C [M, N] = A [M, 2 Kp] * B (+ C when accumulate), float32 C with row
 * stride ldc; A bf16 with row stride lda (elements, even), B in pair layout
 * with row stride ldb words.  Any M, N, Kp >= 0. */
void ls_gemm_bf16(int M, int N, int Kp, const uint16_t *A, size_t lda, const uint32_t *B,
                  size_t ldb, float *C, size_t ldc, int accumulate);

#endif
