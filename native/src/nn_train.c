/* nn_train.c - training configuration defaults and checks, Gram of feature
 * maps (public helpers of ls_nn.h shared by the models). */
#include "nn_train.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void ls_train_config_default(ls_train_config *tc)
{
    if (!tc) return;
    memset(tc, 0, sizeof *tc);
    tc->epochs = 10;
    tc->batch_size = 32;
    tc->learning_rate = 1e-3f;
    tc->beta1 = 0.9f;
    tc->beta2 = 0.999f;
    tc->eps = 1e-8f;
    tc->weight_decay_l1 = 0.0f;
    tc->grad_clip = 0.0f;
    tc->seed = 0;
    tc->threads = 1;
    tc->precision = LS_PRECISION_AUTO;
}

int ls_train_config_check(const ls_train_config *tc, const char *who, ls_error *err)
{
    if (!tc) return ls_error_set(err, LS_ERR_VALUE, "%s: training config is NULL", who);
    if (tc->epochs < 0)
        return ls_error_set(err, LS_ERR_VALUE, "%s: epochs must be >= 0, got %d", who, tc->epochs);
    if (tc->batch_size < 1)
        return ls_error_set(err, LS_ERR_VALUE, "%s: batch_size must be >= 1, got %d", who,
                            tc->batch_size);
    if (!(tc->learning_rate > 0.0f) || !isfinite(tc->learning_rate))
        return ls_error_set(err, LS_ERR_VALUE, "%s: learning_rate must be > 0, got %g", who,
                            (double)tc->learning_rate);
    if (!(tc->beta1 >= 0.0f && tc->beta1 < 1.0f))
        return ls_error_set(err, LS_ERR_VALUE, "%s: beta1 must be in [0, 1), got %g", who,
                            (double)tc->beta1);
    if (!(tc->beta2 >= 0.0f && tc->beta2 < 1.0f))
        return ls_error_set(err, LS_ERR_VALUE, "%s: beta2 must be in [0, 1), got %g", who,
                            (double)tc->beta2);
    if (!(tc->eps > 0.0f) || !isfinite(tc->eps))
        return ls_error_set(err, LS_ERR_VALUE, "%s: eps must be > 0, got %g", who,
                            (double)tc->eps);
    if (!(tc->weight_decay_l1 >= 0.0f) || !isfinite(tc->weight_decay_l1))
        return ls_error_set(err, LS_ERR_VALUE, "%s: weight_decay_l1 must be >= 0, got %g", who,
                            (double)tc->weight_decay_l1);
    if (!(tc->grad_clip >= 0.0f) || !isfinite(tc->grad_clip))
        return ls_error_set(err, LS_ERR_VALUE, "%s: grad_clip must be >= 0, got %g", who,
                            (double)tc->grad_clip);
    if (tc->precision < LS_PRECISION_AUTO || tc->precision > LS_PRECISION_BF16)
        return ls_error_set(err, LS_ERR_VALUE,
                            "%s: precision must be %d (auto), %d (fp32) or %d (bf16), got %d", who,
                            LS_PRECISION_AUTO, LS_PRECISION_FP32, LS_PRECISION_BF16, tc->precision);
    if (tc->threads < 1 || tc->threads > 256)
        return ls_error_set(err, LS_ERR_VALUE, "%s: threads must be in 1..256, got %d", who,
                            tc->threads);
    return LS_OK;
}

int ls_param_state_alloc(ls_param_state *ps, size_t n)
{
    ps->params = calloc(n, sizeof(float));
    ps->grads = calloc(n, sizeof(float));
    ps->adam_m = calloc(n, sizeof(float));
    ps->adam_v = calloc(n, sizeof(float));
    if (!ps->params || !ps->grads || !ps->adam_m || !ps->adam_v) {
        ls_param_state_free(ps);
        return LS_ERR_NOMEM;
    }
    return LS_OK;
}

void ls_param_state_free(ls_param_state *ps)
{
    free(ps->params);
    free(ps->grads);
    free(ps->adam_m);
    free(ps->adam_v);
    ps->params = ps->grads = ps->adam_m = ps->adam_v = NULL;
}

void ls_param_state_reset_adam(ls_param_state *ps, size_t n)
{
    memset(ps->adam_m, 0, sizeof(float) * n);
    memset(ps->adam_v, 0, sizeof(float) * n);
}

long ls_first_nonfinite(const float *x, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(x[i])) return (long)i;
    return -1;
}

void ls_gather_rows(float *out, const float *x, const int *idx, int count, size_t dim)
{
    for (int i = 0; i < count; i++)
        memcpy(out + (size_t)i * dim, x + (size_t)idx[i] * dim, sizeof(float) * dim);
}

float ls_clip_scale(double sumsq, float clip)
{
    if (!(clip > 0.0f)) return 1.0f;
    double norm = sqrt(sumsq);
    return norm > clip ? (float)(clip / norm) : 1.0f;
}

int ls_gram_mean(const float *y, int n, int time, int channels, float *gram, ls_error *err)
{
    if (!y || !gram) return ls_error_set(err, LS_ERR_VALUE, "ls_gram_mean: y and gram must not be NULL");
    if (n < 1 || time < 1 || channels < 1)
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_gram_mean: n, time and channels must be >= 1, got %d, %d, %d", n,
                            time, channels);
    if ((double)n * time > 2147483647.0)
        return ls_error_set(err, LS_ERR_LIMIT, "ls_gram_mean: n * time = %.0f is too large",
                            (double)n * time);
    long bad = ls_first_nonfinite(y, (size_t)n * time * channels);
    if (bad >= 0) {
        size_t per = (size_t)time * channels;
        return ls_error_set(err, LS_ERR_VALUE,
                            "ls_gram_mean: y[map %zu, time %zu, channel %zu] is not finite",
                            (size_t)bad / per, (size_t)bad % per / channels,
                            (size_t)bad % channels);
    }
    ls_gram_mean_compute(gram, y, n, time, channels);
    return LS_OK;
}
