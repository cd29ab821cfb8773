/* bind_nn.c - Python binding of the neural core (ls_nn.h), thin by design.
 *
 * One heap type, locostyle._native.NNModel, owns an ls_convae* or ls_vae*
 * (freed in its destructor) and exports the model's flat parameter buffer
 * through the buffer protocol, so numpy.frombuffer(handle, float32) is a
 * writable view that keeps the model alive.  Methods take positional
 * arguments prepared by locostyle/nn.py (which validates shapes and dtypes);
 * this file checks the buffers again (size, contiguity, float32, writability).
 *
 * Training releases the GIL; the progress callback reacquires it with
 * PyGILState_Ensure/Release only while it runs.  An exception raised by the
 * callback stops training and is re-raised; a truthy return cancels
 * (locostyle.Cancelled, weights of the last completed step kept).  A handle
 * being trained refuses other calls ("busy") until training returns. */
#include "bind_util.h"
#include "ls_nn.h"

#include <string.h>

enum { KIND_CONVAE = 1, KIND_VAE = 2 };

typedef struct nn_handle {
    PyObject_HEAD
    int kind;
    int busy;     /* training or inference running with the GIL released */
    int exports;  /* live buffer exports of the parameters */
    void *model;
} nn_handle;

/* ---- helpers -------------------------------------------------------------- */

static PyObject *handle_module(PyObject *self) { return PyType_GetModule(Py_TYPE(self)); }

static PyObject *raise_err(PyObject *self, const ls_error *err)
{
    PyObject *m = handle_module(self);
    if (!m) return NULL;
    return ls_bind_raise(m, err);
}

static int check_ready(nn_handle *h)
{
    if (!h->model) {
        PyErr_SetString(PyExc_ValueError, "the model was not created");
        return -1;
    }
    if (h->busy) {
        PyErr_SetString(PyExc_RuntimeError, "the model is busy (training or running in another thread)");
        return -1;
    }
    return 0;
}

static int is_float32_format(const char *fmt)
{
    if (!fmt) return 1; /* no format requested/provided: bytes, trusted from nn.py */
    if (fmt[0] == '<' || fmt[0] == '=' || fmt[0] == '@') fmt++;
    return strcmp(fmt, "f") == 0;
}

/* Get a C-contiguous float32 buffer of exactly count floats. */
static int get_floats(PyObject *obj, Py_buffer *view, Py_ssize_t count, int writable, const char *what)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) {
        PyErr_Format(PyExc_ValueError, "%s must be a %sC-contiguous float32 array", what,
                     writable ? "writable " : "");
        return -1;
    }
    if (!is_float32_format(view->format)) {
        PyErr_Format(PyExc_ValueError, "%s must hold float32 values (got format '%s')", what, view->format);
        PyBuffer_Release(view);
        return -1;
    }
    if (view->len != count * (Py_ssize_t)sizeof(float)) {
        PyErr_Format(PyExc_ValueError, "%s has %zd float32 values, expected %zd", what,
                     view->len / (Py_ssize_t)sizeof(float), count);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* ---- progress callback ------------------------------------------------------ */

typedef struct progress_ctx {
    PyObject *fn;       /* callable or NULL */
    PyObject *exc_type, *exc_value, *exc_tb; /* an exception raised by fn */
} progress_ctx;

static int progress_trampoline(void *user, int epoch, int step, int steps_per_epoch,
                               const float *losses, int n_losses)
{
    progress_ctx *ctx = (progress_ctx *)user;
    if (!ctx->fn) return 0;
    PyGILState_STATE gs = PyGILState_Ensure();
    int stop = 0;
    PyObject *tuple = PyTuple_New(n_losses);
    if (tuple) {
        for (int i = 0; i < n_losses; i++) {
            PyObject *v = PyFloat_FromDouble((double)losses[i]);
            if (!v) {
                Py_CLEAR(tuple);
                break;
            }
            PyTuple_SetItem(tuple, i, v);
        }
    }
    PyObject *res = tuple ? PyObject_CallFunction(ctx->fn, "iiiO", epoch, step, steps_per_epoch, tuple) : NULL;
    Py_XDECREF(tuple);
    if (!res) {
        PyErr_Fetch(&ctx->exc_type, &ctx->exc_value, &ctx->exc_tb);
        stop = 1;
    } else {
        int truth = PyObject_IsTrue(res);
        Py_DECREF(res);
        if (truth < 0) {
            PyErr_Fetch(&ctx->exc_type, &ctx->exc_value, &ctx->exc_tb);
            stop = 1;
        } else {
            stop = truth;
        }
    }
    PyGILState_Release(gs);
    return stop;
}

/* After training: the callback's exception wins over the status. */
static PyObject *finish_training(PyObject *self, progress_ctx *ctx, int rc, const ls_error *err)
{
    if (ctx->exc_type) {
        PyErr_Restore(ctx->exc_type, ctx->exc_value, ctx->exc_tb);
        return NULL;
    }
    if (rc) return raise_err(self, err);
    Py_RETURN_NONE;
}

static void fill_train_config(ls_train_config *tc, int epochs, int batch, double lr, double b1, double b2,
                              double eps, double l1, double clip, unsigned long long seed, int threads)
{
    memset(tc, 0, sizeof *tc);
    tc->epochs = epochs;
    tc->batch_size = batch;
    tc->learning_rate = (float)lr;
    tc->beta1 = (float)b1;
    tc->beta2 = (float)b2;
    tc->eps = (float)eps;
    tc->weight_decay_l1 = (float)l1;
    tc->grad_clip = (float)clip;
    tc->seed = (uint64_t)seed;
    tc->threads = threads;
}

/* ---- the handle type -------------------------------------------------------- */

static void handle_dealloc(PyObject *self)
{
    nn_handle *h = (nn_handle *)self;
    PyTypeObject *tp = Py_TYPE(self);
    if (h->model) {
        if (h->kind == KIND_CONVAE) ls_convae_free((ls_convae *)h->model);
        else ls_vae_free((ls_vae *)h->model);
        h->model = NULL;
    }
    freefunc tp_free = (freefunc)PyType_GetSlot(tp, Py_tp_free);
    tp_free(self);
    Py_DECREF(tp);
}

static int handle_getbuffer(PyObject *self, Py_buffer *view, int flags)
{
    nn_handle *h = (nn_handle *)self;
    if (!h->model) {
        PyErr_SetString(PyExc_BufferError, "the model was not created");
        view->obj = NULL;
        return -1;
    }
    float *p;
    size_t n;
    if (h->kind == KIND_CONVAE) {
        p = ls_convae_params((ls_convae *)h->model);
        n = ls_convae_num_params((ls_convae *)h->model);
    } else {
        p = ls_vae_params((ls_vae *)h->model);
        n = ls_vae_num_params((ls_vae *)h->model);
    }
    if (!p) { /* a model with no parameters: an empty buffer */
        p = (float *)(void *)self;
        n = 0;
    }
    /* exported as bytes ('B'); numpy.frombuffer(handle, numpy.float32) reads it as float32 */
    if (PyBuffer_FillInfo(view, self, p, (Py_ssize_t)(n * sizeof(float)), 0, flags) < 0) return -1;
    h->exports++;
    return 0;
}

static void handle_releasebuffer(PyObject *self, Py_buffer *view)
{
    (void)view;
    ((nn_handle *)self)->exports--;
}

static PyObject *new_handle(PyObject *module, int kind, void *model)
{
    PyObject *tp = PyObject_GetAttrString(module, "NNModel");
    if (!tp) return NULL;
    allocfunc alloc = (allocfunc)PyType_GetSlot((PyTypeObject *)tp, Py_tp_alloc);
    nn_handle *h = (nn_handle *)alloc((PyTypeObject *)tp, 0);
    Py_DECREF(tp);
    if (!h) return NULL;
    h->kind = kind;
    h->busy = 0;
    h->exports = 0;
    h->model = model;
    return (PyObject *)h;
}

/* convae_new(channels, filters, kernel, window, dropout, seed) */
static PyObject *py_convae_new(PyObject *module, PyObject *args)
{
    ls_convae_config cfg;
    unsigned long long seed;
    double dropout;
    memset(&cfg, 0, sizeof cfg);
    if (!PyArg_ParseTuple(args, "iiiidK", &cfg.channels, &cfg.filters, &cfg.kernel, &cfg.window, &dropout, &seed))
        return NULL;
    cfg.dropout = (float)dropout;
    ls_convae *m = NULL;
    ls_error err;
    ls_error_clear(&err);
    int rc = ls_convae_create(&m, &cfg, (uint64_t)seed, &err);
    if (rc) return ls_bind_raise(module, &err);
    PyObject *h = new_handle(module, KIND_CONVAE, m);
    if (!h) ls_convae_free(m);
    return h;
}

/* vae_new(input_dim, hidden_tuple, latent, seed) */
static PyObject *py_vae_new(PyObject *module, PyObject *args)
{
    ls_vae_config cfg;
    PyObject *hidden;
    unsigned long long seed;
    memset(&cfg, 0, sizeof cfg);
    if (!PyArg_ParseTuple(args, "iOiK", &cfg.input_dim, &hidden, &cfg.latent, &seed)) return NULL;
    PyObject *seq = PySequence_Fast(hidden, "hidden must be a sequence of layer widths");
    if (!seq) return NULL;
    Py_ssize_t nh = PySequence_Size(seq);
    if (nh < 1 || nh > LS_VAE_MAX_HIDDEN) {
        Py_DECREF(seq);
        PyErr_Format(PyExc_ValueError, "hidden must have 1..%d layer widths, got %zd", LS_VAE_MAX_HIDDEN, nh);
        return NULL;
    }
    cfg.n_hidden = (int)nh;
    for (Py_ssize_t i = 0; i < nh; i++) {
        PyObject *v = PySequence_GetItem(seq, i);
        long w = v ? PyLong_AsLong(v) : -1;
        Py_XDECREF(v);
        if (w == -1 && PyErr_Occurred()) {
            Py_DECREF(seq);
            return NULL;
        }
        cfg.hidden[i] = (int)w;
    }
    Py_DECREF(seq);
    ls_vae *m = NULL;
    ls_error err;
    ls_error_clear(&err);
    int rc = ls_vae_create(&m, &cfg, (uint64_t)seed, &err);
    if (rc) return ls_bind_raise(module, &err);
    PyObject *h = new_handle(module, KIND_VAE, m);
    if (!h) ls_vae_free(m);
    return h;
}

static int want_kind(nn_handle *h, int kind)
{
    if (h->kind != kind) {
        PyErr_SetString(PyExc_TypeError, kind == KIND_CONVAE ? "not a ConvAE handle" : "not a VAE handle");
        return -1;
    }
    return check_ready(h);
}

/* config() -> ConvAE: (channels, filters, kernel, window, dropout);
 *             VAE: (input_dim, hidden tuple, latent) */
static PyObject *h_config(PyObject *self, PyObject *noargs)
{
    (void)noargs;
    nn_handle *h = (nn_handle *)self;
    if (!h->model) return PyErr_Format(PyExc_ValueError, "the model was not created");
    if (h->kind == KIND_CONVAE) {
        const ls_convae_config *c = ls_convae_get_config((ls_convae *)h->model);
        if (!c) return PyErr_Format(PyExc_ValueError, "ls_convae_get_config: not available");
        return Py_BuildValue("(iiiid)", c->channels, c->filters, c->kernel, c->window, (double)c->dropout);
    }
    const ls_vae_config *c = ls_vae_get_config((ls_vae *)h->model);
    if (!c) return PyErr_Format(PyExc_ValueError, "ls_vae_get_config: not available");
    PyObject *hid = PyTuple_New(c->n_hidden);
    if (!hid) return NULL;
    for (int i = 0; i < c->n_hidden; i++) PyTuple_SetItem(hid, i, PyLong_FromLong(c->hidden[i]));
    return Py_BuildValue("(iNi)", c->input_dim, hid, c->latent);
}

static PyObject *h_num_params(PyObject *self, PyObject *noargs)
{
    (void)noargs;
    nn_handle *h = (nn_handle *)self;
    if (!h->model) return PyErr_Format(PyExc_ValueError, "the model was not created");
    size_t n = h->kind == KIND_CONVAE ? ls_convae_num_params((ls_convae *)h->model)
                                      : ls_vae_num_params((ls_vae *)h->model);
    return PyLong_FromSize_t(n);
}

/* convae_train(x, n, epochs, batch, lr, beta1, beta2, eps, l1, clip, seed, threads, progress, history) */
static PyObject *h_convae_train(PyObject *self, PyObject *args)
{
    nn_handle *h = (nn_handle *)self;
    PyObject *xo, *prog, *histo;
    int n, epochs, batch, threads;
    double lr, b1, b2, eps, l1, clip;
    unsigned long long seed;
    if (!PyArg_ParseTuple(args, "OiiiddddddKiOO", &xo, &n, &epochs, &batch, &lr, &b1, &b2, &eps, &l1, &clip,
                          &seed, &threads, &prog, &histo))
        return NULL;
    if (want_kind(h, KIND_CONVAE) < 0) return NULL;
    const ls_convae_config *c = ls_convae_get_config((ls_convae *)h->model);
    if (!c) return PyErr_Format(PyExc_ValueError, "ls_convae_get_config: not available");
    if (n < 1 || epochs < 0) return PyErr_Format(PyExc_ValueError, "need n >= 1 windows and epochs >= 0");
    Py_buffer xv, hv;
    if (get_floats(xo, &xv, (Py_ssize_t)n * c->window * c->channels, 0, "data") < 0) return NULL;
    if (get_floats(histo, &hv, epochs, 1, "history") < 0) {
        PyBuffer_Release(&xv);
        return NULL;
    }
    ls_train_config tc;
    fill_train_config(&tc, epochs, batch, lr, b1, b2, eps, l1, clip, seed, threads);
    progress_ctx ctx = {prog == Py_None ? NULL : prog, NULL, NULL, NULL};
    ls_error err;
    ls_error_clear(&err);
    int rc;
    h->busy = 1;
    Py_BEGIN_ALLOW_THREADS
    rc = ls_convae_train((ls_convae *)h->model, (const float *)xv.buf, n, &tc, progress_trampoline, &ctx,
                         (float *)hv.buf, &err);
    Py_END_ALLOW_THREADS
    h->busy = 0;
    PyBuffer_Release(&xv);
    PyBuffer_Release(&hv);
    return finish_training(self, &ctx, rc, &err);
}

/* vae_train(x, n, gram or None, time, channels, alpha, prior_samples, batch_mean,
 *           epochs, batch, lr, beta1, beta2, eps, clip, seed, threads, precision, progress, history) */
static PyObject *h_vae_train(PyObject *self, PyObject *args)
{
    nn_handle *h = (nn_handle *)self;
    PyObject *xo, *go, *prog, *histo;
    int n, time, channels, prior, batch_mean, epochs, batch, threads, precision;
    double alpha, lr, b1, b2, eps, clip;
    unsigned long long seed;
    if (!PyArg_ParseTuple(args, "OiOiidiiiidddddKiiOO", &xo, &n, &go, &time, &channels, &alpha, &prior,
                          &batch_mean, &epochs,
                          &batch, &lr, &b1, &b2, &eps, &clip, &seed, &threads, &precision, &prog, &histo))
        return NULL;
    if (want_kind(h, KIND_VAE) < 0) return NULL;
    const ls_vae_config *c = ls_vae_get_config((ls_vae *)h->model);
    if (!c) return PyErr_Format(PyExc_ValueError, "ls_vae_get_config: not available");
    if (n < 1 || epochs < 0) return PyErr_Format(PyExc_ValueError, "need n >= 1 samples and epochs >= 0");
    Py_buffer xv, hv, gv;
    int have_style = go != Py_None;
    if (have_style && ((Py_ssize_t)time * channels != c->input_dim || channels < 1))
        return PyErr_Format(PyExc_ValueError, "style: time %d x channels %d must equal input_dim %d", time, channels,
                            c->input_dim);
    if (get_floats(xo, &xv, (Py_ssize_t)n * c->input_dim, 0, "data") < 0) return NULL;
    if (get_floats(histo, &hv, (Py_ssize_t)epochs * 4, 1, "history") < 0) {
        PyBuffer_Release(&xv);
        return NULL;
    }
    if (have_style && get_floats(go, &gv, (Py_ssize_t)channels * channels, 0, "style gram") < 0) {
        PyBuffer_Release(&xv);
        PyBuffer_Release(&hv);
        return NULL;
    }
    ls_style_target st;
    memset(&st, 0, sizeof st);
    if (have_style) {
        st.gram = (const float *)gv.buf;
        st.time = time;
        st.channels = channels;
        st.alpha = (float)alpha;
        st.prior_samples = prior;
        st.batch_mean = batch_mean != 0;
    }
    ls_train_config tc;
    fill_train_config(&tc, epochs, batch, lr, b1, b2, eps, 0.0, clip, seed, threads);
    tc.precision = precision;
    progress_ctx ctx = {prog == Py_None ? NULL : prog, NULL, NULL, NULL};
    ls_error err;
    ls_error_clear(&err);
    int rc;
    h->busy = 1;
    Py_BEGIN_ALLOW_THREADS
    rc = ls_vae_train((ls_vae *)h->model, (const float *)xv.buf, n, have_style ? &st : NULL, &tc,
                      progress_trampoline, &ctx, (float *)hv.buf, &err);
    Py_END_ALLOW_THREADS
    h->busy = 0;
    PyBuffer_Release(&xv);
    PyBuffer_Release(&hv);
    if (have_style) PyBuffer_Release(&gv);
    return finish_training(self, &ctx, rc, &err);
}

/* Shared shape of the inference calls: in (count_in floats) -> out (count_out floats). */
typedef int (*infer_fn)(nn_handle *h, const float *in, int n, float *out, float *out2, int threads, ls_error *err);

static int do_convae_encode(nn_handle *h, const float *in, int n, float *out, float *out2, int threads, ls_error *err)
{
    (void)out2;
    return ls_convae_encode((ls_convae *)h->model, in, n, out, threads, err);
}
static int do_convae_decode(nn_handle *h, const float *in, int n, float *out, float *out2, int threads, ls_error *err)
{
    (void)out2;
    return ls_convae_decode((ls_convae *)h->model, in, n, out, threads, err);
}
static int do_vae_encode(nn_handle *h, const float *in, int n, float *out, float *out2, int threads, ls_error *err)
{
    return ls_vae_encode((ls_vae *)h->model, in, n, out, out2, threads, err);
}
static int do_vae_decode(nn_handle *h, const float *in, int n, float *out, float *out2, int threads, ls_error *err)
{
    (void)out2;
    return ls_vae_decode((ls_vae *)h->model, in, n, out, threads, err);
}

static PyObject *run_infer(PyObject *self, PyObject *args, int kind, infer_fn fn, int two_outputs,
                           int in_per_item, int out_per_item)
{
    nn_handle *h = (nn_handle *)self;
    PyObject *io, *oo, *o2 = Py_None;
    int n, threads;
    if (two_outputs) {
        if (!PyArg_ParseTuple(args, "OiOOi", &io, &n, &oo, &o2, &threads)) return NULL;
    } else if (!PyArg_ParseTuple(args, "OiOi", &io, &n, &oo, &threads)) {
        return NULL;
    }
    if (n < 0) return PyErr_Format(PyExc_ValueError, "n must be >= 0, got %d", n);
    Py_buffer iv, ov, ov2;
    if (get_floats(io, &iv, (Py_ssize_t)n * in_per_item, 0, "input") < 0) return NULL;
    if (get_floats(oo, &ov, (Py_ssize_t)n * out_per_item, 1, "out") < 0) {
        PyBuffer_Release(&iv);
        return NULL;
    }
    if (two_outputs && get_floats(o2, &ov2, (Py_ssize_t)n * out_per_item, 1, "out2") < 0) {
        PyBuffer_Release(&iv);
        PyBuffer_Release(&ov);
        return NULL;
    }
    (void)kind;
    ls_error err;
    ls_error_clear(&err);
    int rc = LS_OK;
    if (n > 0) {
        h->busy = 1;
        Py_BEGIN_ALLOW_THREADS
        rc = fn(h, (const float *)iv.buf, n, (float *)ov.buf, two_outputs ? (float *)ov2.buf : NULL, threads, &err);
        Py_END_ALLOW_THREADS
        h->busy = 0;
    }
    PyBuffer_Release(&iv);
    PyBuffer_Release(&ov);
    if (two_outputs) PyBuffer_Release(&ov2);
    if (rc) return raise_err(self, &err);
    Py_RETURN_NONE;
}

static PyObject *h_convae_encode(PyObject *self, PyObject *args)
{
    nn_handle *h = (nn_handle *)self;
    if (want_kind(h, KIND_CONVAE) < 0) return NULL;
    const ls_convae_config *c = ls_convae_get_config((ls_convae *)h->model);
    if (!c) return PyErr_Format(PyExc_ValueError, "ls_convae_get_config: not available");
    return run_infer(self, args, KIND_CONVAE, do_convae_encode, 0, c->window * c->channels,
                     (c->window / 2) * c->filters);
}

static PyObject *h_convae_decode(PyObject *self, PyObject *args)
{
    nn_handle *h = (nn_handle *)self;
    if (want_kind(h, KIND_CONVAE) < 0) return NULL;
    const ls_convae_config *c = ls_convae_get_config((ls_convae *)h->model);
    if (!c) return PyErr_Format(PyExc_ValueError, "ls_convae_get_config: not available");
    return run_infer(self, args, KIND_CONVAE, do_convae_decode, 0, (c->window / 2) * c->filters,
                     c->window * c->channels);
}

static PyObject *h_vae_encode(PyObject *self, PyObject *args)
{
    nn_handle *h = (nn_handle *)self;
    if (want_kind(h, KIND_VAE) < 0) return NULL;
    const ls_vae_config *c = ls_vae_get_config((ls_vae *)h->model);
    if (!c) return PyErr_Format(PyExc_ValueError, "ls_vae_get_config: not available");
    return run_infer(self, args, KIND_VAE, do_vae_encode, 1, c->input_dim, c->latent);
}

static PyObject *h_vae_decode(PyObject *self, PyObject *args)
{
    nn_handle *h = (nn_handle *)self;
    if (want_kind(h, KIND_VAE) < 0) return NULL;
    const ls_vae_config *c = ls_vae_get_config((ls_vae *)h->model);
    if (!c) return PyErr_Format(PyExc_ValueError, "ls_vae_get_config: not available");
    return run_infer(self, args, KIND_VAE, do_vae_decode, 0, c->latent, c->input_dim);
}

/* vae_sample(n, seed, out, threads) */
static PyObject *h_vae_sample(PyObject *self, PyObject *args)
{
    nn_handle *h = (nn_handle *)self;
    PyObject *oo;
    int n, threads;
    unsigned long long seed;
    if (!PyArg_ParseTuple(args, "iKOi", &n, &seed, &oo, &threads)) return NULL;
    if (want_kind(h, KIND_VAE) < 0) return NULL;
    const ls_vae_config *c = ls_vae_get_config((ls_vae *)h->model);
    if (!c) return PyErr_Format(PyExc_ValueError, "ls_vae_get_config: not available");
    if (n < 0) return PyErr_Format(PyExc_ValueError, "n must be >= 0, got %d", n);
    Py_buffer ov;
    if (get_floats(oo, &ov, (Py_ssize_t)n * c->input_dim, 1, "out") < 0) return NULL;
    ls_error err;
    ls_error_clear(&err);
    int rc = LS_OK;
    if (n > 0) {
        h->busy = 1;
        Py_BEGIN_ALLOW_THREADS
        rc = ls_vae_sample((ls_vae *)h->model, n, (uint64_t)seed, (float *)ov.buf, threads, &err);
        Py_END_ALLOW_THREADS
        h->busy = 0;
    }
    PyBuffer_Release(&ov);
    if (rc) return raise_err(self, &err);
    Py_RETURN_NONE;
}

/* vae_copy_params(src) */
static PyObject *h_vae_copy_params(PyObject *self, PyObject *src)
{
    nn_handle *h = (nn_handle *)self;
    if (want_kind(h, KIND_VAE) < 0) return NULL;
    if (Py_TYPE(src) != Py_TYPE(self)) return PyErr_Format(PyExc_TypeError, "source must be a VAE handle");
    nn_handle *s = (nn_handle *)src;
    if (want_kind(s, KIND_VAE) < 0) return NULL;
    ls_error err;
    ls_error_clear(&err);
    if (ls_vae_copy_params((ls_vae *)h->model, (const ls_vae *)s->model, &err)) return raise_err(self, &err);
    Py_RETURN_NONE;
}

static PyMethodDef handle_methods[] = {
    {"config", h_config, METH_NOARGS, "The model's sizes as a tuple."},
    {"num_params", h_num_params, METH_NOARGS, "Number of float32 parameters."},
    {"convae_train", h_convae_train, METH_VARARGS, "Train a ConvAE (see locostyle/nn.py)."},
    {"convae_encode", h_convae_encode, METH_VARARGS, "convae_encode(x, n, out, threads)"},
    {"convae_decode", h_convae_decode, METH_VARARGS, "convae_decode(y, n, out, threads)"},
    {"vae_train", h_vae_train, METH_VARARGS, "Train a VAE or CVAE (see locostyle/nn.py)."},
    {"vae_encode", h_vae_encode, METH_VARARGS, "vae_encode(x, n, mu, logvar, threads)"},
    {"vae_decode", h_vae_decode, METH_VARARGS, "vae_decode(z, n, out, threads)"},
    {"vae_sample", h_vae_sample, METH_VARARGS, "vae_sample(n, seed, out, threads)"},
    {"vae_copy_params", h_vae_copy_params, METH_O, "Copy all parameters of another VAE handle (same config)."},
    {NULL, NULL, 0, NULL},
};

static PyType_Slot handle_slots[] = {
    {Py_tp_dealloc, (void *)handle_dealloc},
    {Py_tp_methods, handle_methods},
    {Py_bf_getbuffer, (void *)handle_getbuffer},
    {Py_bf_releasebuffer, (void *)handle_releasebuffer},
    {Py_tp_doc, (void *)"A native ConvAE or VAE; its buffer is the flat float32 parameter array."},
    {0, NULL},
};

static PyType_Spec handle_spec = {
    "locostyle._native.NNModel",
    sizeof(nn_handle),
    0,
    Py_TPFLAGS_DEFAULT | Py_TPFLAGS_DISALLOW_INSTANTIATION,
    handle_slots,
};

/* gram_mean(y, n, time, channels, out) */
static PyObject *py_gram_mean(PyObject *module, PyObject *args)
{
    PyObject *yo, *oo;
    int n, time, channels;
    if (!PyArg_ParseTuple(args, "OiiiO", &yo, &n, &time, &channels, &oo)) return NULL;
    if (n < 1 || time < 1 || channels < 1)
        return PyErr_Format(PyExc_ValueError, "gram_mean: need n, time, channels >= 1 (got %d, %d, %d)", n, time,
                            channels);
    Py_buffer yv, ov;
    if (get_floats(yo, &yv, (Py_ssize_t)n * time * channels, 0, "y") < 0) return NULL;
    if (get_floats(oo, &ov, (Py_ssize_t)channels * channels, 1, "out") < 0) {
        PyBuffer_Release(&yv);
        return NULL;
    }
    ls_error err;
    ls_error_clear(&err);
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = ls_gram_mean((const float *)yv.buf, n, time, channels, (float *)ov.buf, &err);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&yv);
    PyBuffer_Release(&ov);
    if (rc) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

/* A VAE handle and a ConvAE handle for the motion calls, both ready; marks them busy. */
static int motion_pair(PyObject *module, PyObject *vo, PyObject *ao, nn_handle **v, nn_handle **a)
{
    PyObject *tp = PyObject_GetAttrString(module, "NNModel");
    if (!tp) return -1;
    int ok = Py_TYPE(vo) == (PyTypeObject *)tp && Py_TYPE(ao) == (PyTypeObject *)tp;
    Py_DECREF(tp);
    if (!ok) {
        PyErr_SetString(PyExc_TypeError, "need a VAE handle and a ConvAE handle");
        return -1;
    }
    *v = (nn_handle *)vo;
    *a = (nn_handle *)ao;
    if (want_kind(*v, KIND_VAE) < 0 || want_kind(*a, KIND_CONVAE) < 0) return -1;
    const ls_vae_config *vc = ls_vae_get_config((ls_vae *)(*v)->model);
    const ls_convae_config *ac = ls_convae_get_config((ls_convae *)(*a)->model);
    if (!vc || !ac) {
        PyErr_SetString(PyExc_ValueError, "model config not available");
        return -1;
    }
    if (vc->input_dim != (ac->window / 2) * ac->filters) {
        PyErr_Format(PyExc_ValueError, "the VAE's input_dim %d is not the ConvAE's (window/2) x filters = %d",
                     vc->input_dim, (ac->window / 2) * ac->filters);
        return -1;
    }
    return 0;
}

/* sample_motion(vae, convae, n, seed, out, threads) */
static PyObject *py_sample_motion(PyObject *module, PyObject *args)
{
    PyObject *vo, *ao, *oo;
    int n, threads;
    unsigned long long seed;
    if (!PyArg_ParseTuple(args, "OOiKOi", &vo, &ao, &n, &seed, &oo, &threads)) return NULL;
    nn_handle *v, *a;
    if (motion_pair(module, vo, ao, &v, &a) < 0) return NULL;
    if (n < 0) return PyErr_Format(PyExc_ValueError, "n must be >= 0, got %d", n);
    const ls_convae_config *ac = ls_convae_get_config((ls_convae *)a->model);
    Py_buffer ov;
    if (get_floats(oo, &ov, (Py_ssize_t)n * ac->window * ac->channels, 1, "out") < 0) return NULL;
    ls_error err;
    ls_error_clear(&err);
    int rc = LS_OK;
    if (n > 0) {
        v->busy = a->busy = 1;
        Py_BEGIN_ALLOW_THREADS
        rc = ls_sample_motion((ls_vae *)v->model, (ls_convae *)a->model, n, (uint64_t)seed, (float *)ov.buf,
                              threads, &err);
        Py_END_ALLOW_THREADS
        v->busy = a->busy = 0;
    }
    PyBuffer_Release(&ov);
    if (rc) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

/* decode_motion(vae, convae, z, n, out, threads) */
static PyObject *py_decode_motion(PyObject *module, PyObject *args)
{
    PyObject *vo, *ao, *zo, *oo;
    int n, threads;
    if (!PyArg_ParseTuple(args, "OOOiOi", &vo, &ao, &zo, &n, &oo, &threads)) return NULL;
    nn_handle *v, *a;
    if (motion_pair(module, vo, ao, &v, &a) < 0) return NULL;
    if (n < 0) return PyErr_Format(PyExc_ValueError, "n must be >= 0, got %d", n);
    const ls_convae_config *ac = ls_convae_get_config((ls_convae *)a->model);
    const ls_vae_config *vc = ls_vae_get_config((ls_vae *)v->model);
    Py_buffer zv, ov;
    if (get_floats(zo, &zv, (Py_ssize_t)n * vc->latent, 0, "z") < 0) return NULL;
    if (get_floats(oo, &ov, (Py_ssize_t)n * ac->window * ac->channels, 1, "out") < 0) {
        PyBuffer_Release(&zv);
        return NULL;
    }
    ls_error err;
    ls_error_clear(&err);
    int rc = LS_OK;
    if (n > 0) {
        v->busy = a->busy = 1;
        Py_BEGIN_ALLOW_THREADS
        rc = ls_decode_motion((ls_vae *)v->model, (ls_convae *)a->model, (const float *)zv.buf, n,
                              (float *)ov.buf, threads, &err);
        Py_END_ALLOW_THREADS
        v->busy = a->busy = 0;
    }
    PyBuffer_Release(&zv);
    PyBuffer_Release(&ov);
    if (rc) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

/* bf16_available() -> bool: the CPU runs the VAE's bf16 training products */
static PyObject *py_bf16_available(PyObject *module, PyObject *unused)
{
    (void)module;
    (void)unused;
    return PyBool_FromLong(ls_vae_bf16_available());
}

static PyMethodDef nn_methods[] = {
    {"bf16_available", py_bf16_available, METH_NOARGS,
     "bf16_available() -> bool: whether precision='bf16' (and 'auto' -> bf16) can run here."},
    {"convae_new", py_convae_new, METH_VARARGS,
     "convae_new(channels, filters, kernel, window, dropout, seed) -> NNModel"},
    {"vae_new", py_vae_new, METH_VARARGS, "vae_new(input_dim, hidden, latent, seed) -> NNModel"},
    {"gram_mean", py_gram_mean, METH_VARARGS, "gram_mean(y, n, time, channels, out)"},
    {"sample_motion", py_sample_motion, METH_VARARGS, "sample_motion(vae, convae, n, seed, out, threads)"},
    {"decode_motion", py_decode_motion, METH_VARARGS, "decode_motion(vae, convae, z, n, out, threads)"},
    {NULL, NULL, 0, NULL},
};

int ls_bind_nn(PyObject *module)
{
    PyObject *tp = PyType_FromModuleAndSpec(module, &handle_spec, NULL);
    if (!tp) return -1;
    if (PyModule_AddObject(module, "NNModel", tp) < 0) {
        Py_DECREF(tp);
        return -1;
    }
    return PyModule_AddFunctions(module, nn_methods);
}
