/* nn_train.h - internal helpers shared by the models' training loops. */
#ifndef LS_NN_TRAIN_H
#define LS_NN_TRAIN_H

#include "ls_nn.h"
#include "nn_layers.h"

/* A model's trainable state: parameters, gradients and Adam's two moments, each
 * one allocation of n floats (all zero after ls_param_state_alloc). */
typedef struct ls_param_state {
    float *params, *grads, *adam_m, *adam_v;
} ls_param_state;

/* Allocate the four buffers of n floats; on failure frees what it got and returns
 * LS_ERR_NOMEM (no message: the caller names itself). */
int ls_param_state_alloc(ls_param_state *ps, size_t n);
void ls_param_state_free(ls_param_state *ps);
/* Zero Adam's moments: a fresh optimiser for a new training call. */
void ls_param_state_reset_adam(ls_param_state *ps, size_t n);

/* Check the fields of a training configuration; `who` names the caller in
 * the error message. */
int ls_train_config_check(const ls_train_config *tc, const char *who, ls_error *err);

/* Index of the first non-finite value of x[n], or -1 when all are finite. */
long ls_first_nonfinite(const float *x, size_t n);

/* Rows of x[rows, dim] gathered by idx[0..count) into out[count, dim]. */
void ls_gather_rows(float *out, const float *x, const int *idx, int count, size_t dim);

/* Scale that clips the global norm sqrt(sumsq) to clip (1 when clip <= 0 or
 * the norm is within it). */
float ls_clip_scale(double sumsq, float clip);

#endif
