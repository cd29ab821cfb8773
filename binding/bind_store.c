/* bind_store.c - Python binding of the tensor store (ls_store.h).
 *   store_save(path, entries, meta)   entries: sequence of (name, dtype, shape, buffer)
 *   store_load(path) -> (entries, meta)  entries: list of (name, dtype, shape, memoryview),
 *                                        writable views of one buffer holding the file
 * dtype is the ls_dtype code (1 float32, 2 int32, 3 uint8); locostyle/store.py
 * turns these into numpy arrays.  The GIL is released while the file is read
 * or written. */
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

/* The loaded file, owned by a Python object that exports its bytes (writable): every
 * tensor of store_load is a memoryview slice of it, so a library is read into memory
 * once and never copied (a copy would double the fresh memory a large library needs,
 * and fresh memory is what makes opening one slow). */
typedef struct {
    PyObject_HEAD
    ls_store *store;
} store_buffer;

static PyObject *store_buffer_type = NULL;

static int store_buffer_getbuffer(PyObject *self, Py_buffer *view, int flags)
{
    size_t size = 0;
    unsigned char *buf = ls_store_buffer(((store_buffer *)self)->store, &size);
    return PyBuffer_FillInfo(view, self, buf, (Py_ssize_t)size, 0, flags);
}

static void store_buffer_dealloc(PyObject *self)
{
    PyTypeObject *tp = Py_TYPE(self);
    ls_store_free(((store_buffer *)self)->store);
    freefunc tp_free = (freefunc)PyType_GetSlot(tp, Py_tp_free);
    tp_free(self);
    Py_DECREF(tp);
}

static PyType_Slot store_buffer_slots[] = {
    {Py_bf_getbuffer, (void *)store_buffer_getbuffer},
    {Py_tp_dealloc, (void *)store_buffer_dealloc},
    {Py_tp_doc, (void *)"The bytes of a loaded store file (tensors are views of them)."},
    {0, NULL},
};

static PyType_Spec store_buffer_spec = {
    "locostyle._native.StoreBuffer", sizeof(store_buffer), 0, Py_TPFLAGS_DEFAULT, store_buffer_slots,
};

/* One tensor as (name, dtype, shape, memoryview slice of the loaded file). */
static PyObject *entry_tuple(const ls_tensor *e, PyObject *view, const unsigned char *base)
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
    Py_ssize_t start = e->nbytes ? (Py_ssize_t)((const unsigned char *)e->data - base) : 0;
    PyObject *lo = PyLong_FromSsize_t(start), *hi = PyLong_FromSsize_t(start + (Py_ssize_t)e->nbytes);
    PyObject *slice = lo && hi ? PySlice_New(lo, hi, NULL) : NULL;
    Py_XDECREF(lo);
    Py_XDECREF(hi);
    PyObject *data = slice ? PyObject_GetItem(view, slice) : NULL;
    Py_XDECREF(slice);
    if (!data) {
        Py_DECREF(shape);
        return NULL;
    }
    return Py_BuildValue("(siNN)", e->name, e->dtype, shape, data);
}

static PyObject *py_store_load(PyObject *module, PyObject *args)
{
    PyObject *path_obj, *path_bytes = NULL;
    if (!PyArg_ParseTuple(args, "O", &path_obj)) return NULL;
    if (!parse_path(path_obj, &path_bytes)) return NULL;
    const char *path = PyBytes_AsString(path_bytes);
    if (!path) {
        Py_DECREF(path_bytes);
        return NULL;
    }
    ls_error err;
    ls_error_clear(&err);
    ls_store *s = NULL;
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = ls_store_load(path, &s, &err);
    Py_END_ALLOW_THREADS
    Py_DECREF(path_bytes);
    if (rc) return ls_bind_raise(module, &err);
    store_buffer *owner = PyObject_New(store_buffer, (PyTypeObject *)store_buffer_type);
    if (!owner) {
        ls_store_free(s);
        return NULL;
    }
    owner->store = s;  /* freed with the owner, once no view of it is left */
    size_t ml;
    const char *meta = ls_store_metadata(s, &ml);
    PyObject *meta_str = PyUnicode_DecodeUTF8(meta, (Py_ssize_t)ml, "strict");
    PyObject *view = meta_str ? PyMemoryView_FromObject((PyObject *)owner) : NULL;
    Py_DECREF(owner);
    int n = ls_store_count(s);
    PyObject *list = view ? PyList_New(n) : NULL;
    const unsigned char *base = ls_store_buffer(s, NULL);
    for (int i = 0; list && i < n; i++) {
        PyObject *item = entry_tuple(ls_store_entry(s, i), view, base);
        if (!item) {
            Py_CLEAR(list);
            break;
        }
        PyList_SetItem(list, i, item);
    }
    Py_XDECREF(view);
    if (!list) {
        Py_XDECREF(meta_str);
        return NULL;
    }
    return Py_BuildValue("(NN)", list, meta_str);
}

static PyMethodDef store_methods[] = {
    {"store_save", py_store_save, METH_VARARGS,
     "store_save(path, entries, meta): save [(name, dtype, shape, buffer)] and a str atomically."},
    {"store_load", py_store_load, METH_VARARGS,
     "store_load(path) -> ([(name, dtype, shape, memoryview)], meta): read and validate a store file "
     "(the tensors are writable views of the file read once)."},
    {NULL, NULL, 0, NULL},
};

int ls_bind_store(PyObject *module)
{
    if (PyModule_AddFunctions(module, store_methods) < 0) return -1;
    if (!store_buffer_type) {
        store_buffer_type = PyType_FromSpec(&store_buffer_spec);
        if (!store_buffer_type) return -1;
    }
    Py_INCREF(store_buffer_type);
    if (PyModule_AddObject(module, "StoreBuffer", store_buffer_type) < 0) {
        Py_DECREF(store_buffer_type);
        return -1;
    }
    if (PyModule_AddIntConstant(module, "STORE_VERSION", LS_STORE_VERSION) < 0) return -1;
    return 0;
}
