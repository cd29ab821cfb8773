/* nn_stubs.c - temporary stand-ins for the neural core API (ls_nn.h) so the
 * module links and imports while the real implementation is written.  Each
 * function returns LS_ERR_VALUE "not implemented yet".  Delete a stub as soon
 * as the real function exists. */
#include "ls_nn.h"

#include <stddef.h>

#define NOT_IMPL return ls_error_set(err, LS_ERR_VALUE, "%s: not implemented yet", __func__)

void ls_convae_config_default(ls_convae_config *cfg) { (void)cfg; }
int ls_convae_create(ls_convae **out, const ls_convae_config *cfg, uint64_t seed, ls_error *err) { (void)out; (void)cfg; (void)seed; NOT_IMPL; }
void ls_convae_free(ls_convae *m) { (void)m; }
const ls_convae_config *ls_convae_get_config(const ls_convae *m) { (void)m; return NULL; }
int ls_convae_train(ls_convae *m, const float *x, int n, const ls_train_config *tc, ls_progress_fn progress, void *user, float *history, ls_error *err) { (void)m; (void)x; (void)n; (void)tc; (void)progress; (void)user; (void)history; NOT_IMPL; }
int ls_convae_encode(const ls_convae *m, const float *x, int n, float *y, int threads, ls_error *err) { (void)m; (void)x; (void)n; (void)y; (void)threads; NOT_IMPL; }
int ls_convae_decode(const ls_convae *m, const float *y, int n, float *x, int threads, ls_error *err) { (void)m; (void)x; (void)n; (void)y; (void)threads; NOT_IMPL; }
size_t ls_convae_num_params(const ls_convae *m) { (void)m; return 0; }
float *ls_convae_params(ls_convae *m) { (void)m; return NULL; }
