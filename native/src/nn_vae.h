/* nn_vae.h - internal hooks of the VAE (tests; not public API). */
#ifndef LS_NN_VAE_H
#define LS_NN_VAE_H

#include "ls_nn.h"

/* Loss of the batch x[B, D] with the given noise eps [B + prior, latent] and
 * its gradient w.r.t. all parameters into grads (may be NULL). */
double ls_vae_loss_grad(ls_vae *m, const float *x, int B, const float *eps,
                        const ls_style_target *style, float *grads);
/* The same with the matrix products forced: fast = 0 OpenBLAS, 1 ls_gemm
 * (when the CPU has AVX-512; ls_vae_loss_grad does whenever it can), 2 as 1
 * with bf16 products for the wide layers (when the CPU has AVX512-BF16). */
double ls_vae_loss_grad_path(ls_vae *m, const float *x, int B, const float *eps,
                             const ls_style_target *style, float *grads, int fast);

/* ls_decode_motion / ls_sample_motion with the path forced: 0 decodes the
 * feature maps and then the motion, 1 composes the VAE's linear output layer
 * with the linear conv decoder first, -1 picks the cheaper one. */
int ls_motion_decode_path(const ls_vae *vae, const ls_convae *ae, const float *z, int n,
                          uint64_t seed, float *x, int threads, int path, ls_error *err);

#endif
