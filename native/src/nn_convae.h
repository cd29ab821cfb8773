/* nn_convae.h - internal hooks of the convolutional autoencoder (tests and
 * the C benchmark; not public API). */
#ifndef LS_NN_CONVAE_H
#define LS_NN_CONVAE_H

#include "ls_nn.h"

/* on != 0: train with Holden's un-pooling (each pooled value to one random
 * slot of its pair) and synthesise with the repeat halved; 0 (default):
 * nearest-neighbour repeat in both, polyphase decoder. */
void ls_convae_set_holden_unpool(ls_convae *m, int on);

/* Reconstruction loss of x[B, window, channels] without dropout and its
 * gradient w.r.t. all parameters (grads may be NULL).  NaN if out of memory. */
double ls_convae_loss_grad(ls_convae *m, const float *x, int B, float *grads);
/* The same with the products forced: fast = 1 ls_gemm (when the CPU has
 * AVX-512; ls_convae_loss_grad does whenever it can), 0 OpenBLAS. */
double ls_convae_loss_grad_path(ls_convae *m, const float *x, int B, float *grads, int fast);

/* The decoder's output bias [channels] (added to every frame). */
const float *ls_convae_output_bias(const ls_convae *m);

/* FLOPs of decoding one feature map (the polyphase decoder GEMM). */
double ls_convae_decode_flops(const ls_convae *m);

#endif
