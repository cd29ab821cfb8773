/* bind_store.c - Python binding of the tensor store (ls_store.h).
 *   store_save(path, entries, meta)   entries: sequence of (name, dtype, shape, buffer)
 *   store_load(path, widen=False) -> (data, wide, entries, meta)
 *       data: a StoreData object whose (writable) buffer is the whole file as
 *       read, the one copy of its bytes; wide (with widen, else None): one
 *       buffer with the float32 values of every 16-bit float entry; entries:
 *       list of (name, dtype, shape, offset, nbytes, wide_offset) into data
 *       (and, wide_offset >= 0, into wide)
 * dtype is the ls_dtype code (1 float32, 2 int32, 3 uint8, 4 bfloat16,
 * 5 float16); locostyle/store.py turns these into numpy views of the buffer
 * (no per-tensor copy).  The GIL is released while the file is read or
 * written. */
#include "bind_util.h"
#include "ls_store.h"

#include <stdlib.h>
#include <string.h>

static int parse_path(PyObject *obj, PyObject **bytes_out)
{
    /* str or os.PathLike -> filesystem-encoded bytes */
    return PyUnicode_FSConverter(obj, bytes_out);
}

static PyObject *py_store_save(PyObject *module, PyObject *args)
{
    PyObject *path_obj, *entries, *meta_obj, *path_bytes = NULL;
    if (!PyArg_ParseTuple(args, "OOU", &path_obj, &entries, &meta_obj)) return NULL;
    if (!parse_path(path_obj, &path_bytes)) return NULL;
    const char *path = PyBytes_AsString(path_bytes);
    Py_ssize_t meta_len = 0;
    const char *meta = PyUnicode_AsUTF8AndSize(meta_obj, &meta_len);
    PyObject *seq = meta ? PySequence_Fast(entries, "entries must be a sequence of (name, dtype, shape, buffer)") : NULL;
    if (!path || !seq) {
        Py_XDECREF(seq);
        Py_DECREF(path_bytes);
        return NULL;
    }
    Py_ssize_t n = PySequence_Size(seq);
    ls_tensor *t = (ls_tensor *)calloc((size_t)(n > 0 ? n : 1), sizeof *t);
    Py_buffer *views = (Py_buffer *)calloc((size_t)(n > 0 ? n : 1), sizeof *views);
    Py_ssize_t got = 0;
    PyObject *result = NULL;
    if (!t || !views) {
        PyErr_NoMemory();
        goto done;
    }
    for (; got < n; got++) {
        PyObject *item = PySequence_GetItem(seq, got);
        if (!item) goto done;
        const char *name;
        int dtype;
        PyObject *shape, *buf;
        int ok = PyArg_ParseTuple(item, "siOO", &name, &dtype, &shape, &buf);
        if (!ok) {
            Py_DECREF(item);
            goto done;
        }
        /* name points into the tuple's str, kept alive by entries */
        t[got].name = name;
        t[got].dtype = dtype;
        PyObject *shape_seq = PySequence_Fast(shape, "shape must be a sequence of ints");
        if (!shape_seq) {
            Py_DECREF(item);
            goto done;
        }
        Py_ssize_t nd = PySequence_Size(shape_seq);
        if (nd < 0 || nd > LS_STORE_MAX_DIMS) {
            PyErr_Format(PyExc_ValueError, "tensor '%s' has %zd dimensions (at most %d)", name, nd, LS_STORE_MAX_DIMS);
            Py_DECREF(shape_seq);
            Py_DECREF(item);
            goto done;
        }
        t[got].ndim = (int)nd;
        for (Py_ssize_t d = 0; d < nd; d++) {
            PyObject *dim = PySequence_GetItem(shape_seq, d);
            long long v = dim ? PyLong_AsLongLong(dim) : -1;
            Py_XDECREF(dim);
            if (v == -1 && PyErr_Occurred()) {
                Py_DECREF(shape_seq);
                Py_DECREF(item);
                goto done;
            }
            t[got].shape[d] = (int64_t)v;
        }
        Py_DECREF(shape_seq);
        if (PyObject_GetBuffer(buf, &views[got], PyBUF_C_CONTIGUOUS) < 0) {
            Py_DECREF(item);
            goto done;
        }
        Py_DECREF(item);
        t[got].data = views[got].buf;
        size_t es = ls_dtype_size(dtype);
        uint64_t count = 1;
        for (int d = 0; d < t[got].ndim; d++) count *= (uint64_t)(t[got].shape[d] < 0 ? 0 : t[got].shape[d]);
        if (es && (uint64_t)views[got].len != count * es) {
            PyErr_Format(PyExc_ValueError, "tensor '%s': buffer has %zd bytes, shape and dtype need %llu", name,
                         views[got].len, (unsigned long long)(count * es));
            got++;
            goto done;
        }
    }
    {
        ls_error err;
        ls_error_clear(&err);
        int rc;
        Py_BEGIN_ALLOW_THREADS
        rc = ls_store_save(path, t, (int)n, meta, (size_t)meta_len, NULL, NULL, &err);
        Py_END_ALLOW_THREADS
        if (rc) ls_bind_raise(module, &err);
        else result = Py_NewRef(Py_None);
    }
done:
    if (views)
        for (Py_ssize_t i = 0; i < got; i++) PyBuffer_Release(&views[i]);
    free(views);
    free(t);
    Py_DECREF(seq);
    Py_DECREF(path_bytes);
    return result;
}

/* The loaded store, kept alive by the numpy views of its buffer. */
typedef struct store_data {
    PyObject_HEAD
    ls_store *store;   /* the file's buffer, or NULL for ... */
    void *raw;         /* ... a buffer of its own (the widened 16-bit tensors) */
    size_t raw_size;
    Py_ssize_t exports;
} store_data;

static void store_data_dealloc(PyObject *self)
{
    PyTypeObject *tp = Py_TYPE(self);
    ls_store_free(((store_data *)self)->store);
    ((store_data *)self)->store = NULL;
    free(((store_data *)self)->raw);
    ((store_data *)self)->raw = NULL;
    freefunc tp_free = (freefunc)PyType_GetSlot(tp, Py_tp_free);
    tp_free(self);
    Py_DECREF(tp);
}

static int store_data_getbuffer(PyObject *self, Py_buffer *view, int flags)
{
    store_data *d = (store_data *)self;
    size_t size = d->raw_size;
    void *p = d->store ? ls_store_data_mut(d->store, &size) : d->raw;
    if (!p) {
        PyErr_SetString(PyExc_BufferError, "the store was not loaded");
        view->obj = NULL;
        return -1;
    }
    if (PyBuffer_FillInfo(view, self, p, (Py_ssize_t)size, 0, flags) < 0) return -1;
    d->exports++;
    return 0;
}

static void store_data_releasebuffer(PyObject *self, Py_buffer *view)
{
    (void)view;
    ((store_data *)self)->exports--;
}

static PyType_Slot store_data_slots[] = {
    {Py_tp_dealloc, (void *)store_data_dealloc},
    {Py_bf_getbuffer, (void *)store_data_getbuffer},
    {Py_bf_releasebuffer, (void *)store_data_releasebuffer},
    {Py_tp_doc, (void *)"A loaded store file; its buffer is the file's bytes (tensors are views into it)."},
    {0, NULL},
};

static PyType_Spec store_data_spec = {
    "locostyle._native.StoreData",
    sizeof(store_data),
    0,
    Py_TPFLAGS_DEFAULT | Py_TPFLAGS_DISALLOW_INSTANTIATION,
    store_data_slots,
};

static PyObject *entry_tuple(const ls_tensor *e, const unsigned char *base, Py_ssize_t wide)
{
    PyObject *shape = PyTuple_New(e->ndim);
    if (!shape) return NULL;
    for (int d = 0; d < e->ndim; d++) {
        PyObject *v = PyLong_FromLongLong((long long)e->shape[d]);
        if (!v) {
            Py_DECREF(shape);
            return NULL;
        }
        PyTuple_SetItem(shape, d, v);
    }
    Py_ssize_t offset = (Py_ssize_t)((const unsigned char *)e->data - base);
    return Py_BuildValue("(siNnnn)", e->name, e->dtype, shape, offset, (Py_ssize_t)e->nbytes, wide);
}

static PyObject *py_store_load(PyObject *module, PyObject *args)
{
    PyObject *path_obj, *path_bytes = NULL;
    int widen = 0;
    if (!PyArg_ParseTuple(args, "O|p", &path_obj, &widen)) return NULL;
    if (!parse_path(path_obj, &path_bytes)) return NULL;
    const char *path = PyBytes_AsString(path_bytes);
    if (!path) {
        Py_DECREF(path_bytes);
        return NULL;
    }
    ls_error err;
    ls_error_clear(&err);
    ls_store *s = NULL;
    float *wbuf = NULL;
    size_t *woff = NULL, wsize = 0;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = ls_store_load(path, &s, &err);
    if (!rc && widen) {
        int count = ls_store_count(s);
        woff = (size_t *)malloc(sizeof(size_t) * (size_t)(count ? count : 1));
        if (!woff) rc = ls_error_set(&err, LS_ERR_NOMEM, "loading '%s': out of memory", path);
        else rc = ls_store_widen_all(s, &wbuf, woff, &err);
        for (int i = 0; !rc && i < count; i++)
            if (woff[i] != (size_t)-1) wsize = woff[i] + ls_store_entry(s, i)->nbytes * 2;
        if (rc) ls_store_free(s), s = NULL;
    }
    Py_END_ALLOW_THREADS
    Py_DECREF(path_bytes);
    if (rc) {
        free(woff);
        return ls_bind_raise(module, &err);
    }
    PyObject *tp = PyObject_GetAttrString(module, "StoreData");
    if (!tp) {
        ls_store_free(s);
        free(wbuf), free(woff);
        return NULL;
    }
    allocfunc alloc = (allocfunc)PyType_GetSlot((PyTypeObject *)tp, Py_tp_alloc);
    store_data *data = (store_data *)alloc((PyTypeObject *)tp, 0);
    store_data *wide = wbuf ? (store_data *)alloc((PyTypeObject *)tp, 0) : NULL;
    Py_DECREF(tp);
    if (!data || (wbuf && !wide)) {
        ls_store_free(s);
        free(wbuf), free(woff);
        Py_XDECREF((PyObject *)data);
        Py_XDECREF((PyObject *)wide);
        return NULL;
    }
    data->store = s; /* owned by data from here on */
    data->raw = NULL;
    data->raw_size = 0;
    data->exports = 0;
    if (wide) {
        wide->store = NULL;
        wide->raw = wbuf; /* owned by wide */
        wide->raw_size = wsize;
        wide->exports = 0;
    }
    const unsigned char *base = ls_store_data(s, NULL);
    int n = ls_store_count(s);
    PyObject *list = PyList_New(n);
    if (!list) {
        Py_DECREF((PyObject *)data);
        Py_XDECREF((PyObject *)wide);
        free(woff);
        return NULL;
    }
    for (int i = 0; i < n; i++) {
        Py_ssize_t wo = woff && woff[i] != (size_t)-1 ? (Py_ssize_t)woff[i] : -1;
        PyObject *item = entry_tuple(ls_store_entry(s, i), base, wo);
        if (!item) {
            Py_DECREF(list);
            Py_DECREF((PyObject *)data);
            Py_XDECREF((PyObject *)wide);
            free(woff);
            return NULL;
        }
        PyList_SetItem(list, i, item);
    }
    free(woff);
    size_t ml;
    const char *meta = ls_store_metadata(s, &ml);
    PyObject *meta_str = PyUnicode_DecodeUTF8(meta, (Py_ssize_t)ml, "strict");
    if (!meta_str) {
        Py_DECREF(list);
        Py_DECREF((PyObject *)data);
        Py_XDECREF((PyObject *)wide);
        return NULL;
    }
    return Py_BuildValue("(NNNN)", (PyObject *)data, wide ? (PyObject *)wide : Py_NewRef(Py_None), list,
                         meta_str);
}

/* store_convert(src, dtype, n, out, widen): out = float32 of the n 16-bit values
 * of src (widen), or src's n float32 values rounded into the 16-bit out. */
static PyObject *py_store_convert(PyObject *module, PyObject *args)
{
    PyObject *so, *oo;
    int dtype, widen;
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "OinOp", &so, &dtype, &n, &oo, &widen)) return NULL;
    if (n < 0 || (dtype != LS_DTYPE_FLOAT16 && dtype != LS_DTYPE_BFLOAT16))
        return PyErr_Format(PyExc_ValueError, "store_convert: dtype %d n %zd", dtype, n);
    Py_buffer sv, ov;
    if (PyObject_GetBuffer(so, &sv, PyBUF_SIMPLE) < 0) return NULL;
    if (PyObject_GetBuffer(oo, &ov, PyBUF_WRITABLE) < 0) {
        PyBuffer_Release(&sv);
        return NULL;
    }
    Py_ssize_t src_need = n * (widen ? 2 : 4), out_need = n * (widen ? 4 : 2);
    PyObject *result = NULL;
    if (sv.len < src_need || ov.len < out_need) {
        PyErr_Format(PyExc_ValueError, "store_convert: buffers of %zd and %zd bytes, need %zd and %zd", sv.len,
                     ov.len, src_need, out_need);
    } else {
        ls_error err;
        ls_error_clear(&err);
        int rc;
        Py_BEGIN_ALLOW_THREADS
        rc = widen ? ls_store_widen((float *)ov.buf, sv.buf, dtype, (size_t)n, &err)
                   : ls_store_narrow(ov.buf, dtype, (const float *)sv.buf, (size_t)n, &err);
        Py_END_ALLOW_THREADS
        if (rc) ls_bind_raise(module, &err);
        else result = Py_NewRef(Py_None);
    }
    PyBuffer_Release(&sv);
    PyBuffer_Release(&ov);
    return result;
}

static PyMethodDef store_methods[] = {
    {"store_convert", py_store_convert, METH_VARARGS,
     "store_convert(src, dtype, n, out, widen): 16-bit floats <-> float32 (round to nearest even)."},
    {"store_save", py_store_save, METH_VARARGS,
     "store_save(path, entries, meta): save [(name, dtype, shape, buffer)] and a str atomically."},
    {"store_load", py_store_load, METH_VARARGS,
     "store_load(path, widen=False) -> (data, wide, [(name, dtype, shape, offset, nbytes, wide_offset)], meta): "
     "read and validate a store file; the entries are byte ranges of data's buffer (and of wide's)."},
    {NULL, NULL, 0, NULL},
};

int ls_bind_store(PyObject *module)
{
    if (PyModule_AddFunctions(module, store_methods) < 0) return -1;
    PyObject *tp = PyType_FromModuleAndSpec(module, &store_data_spec, NULL);
    if (!tp) return -1;
    if (PyModule_AddObject(module, "StoreData", tp) < 0) {
        Py_DECREF(tp);
        return -1;
    }
    if (PyModule_AddIntConstant(module, "STORE_VERSION", LS_STORE_VERSION) < 0) return -1;
    return 0;
}
