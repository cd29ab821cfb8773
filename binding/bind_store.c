/* bind_store.c - Python binding of the tensor store (ls_store.h).
 *   store_save(path, entries, meta)   entries: sequence of (name, dtype, shape, buffer)
 *   store_load(path) -> (entries, meta)  entries: list of (name, dtype, shape, bytearray)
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

/* One tensor as (name, dtype, shape, bytearray); the bytearray is allocated but not
 * filled (its bytes are copied later with the GIL released: first-touch page faults
 * of a large library would otherwise stall every other Python thread, such as
 * Blender's user interface while a worker opens a library). */
static PyObject *entry_tuple(const ls_tensor *e, char **data_out)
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
    PyObject *data = PyByteArray_FromStringAndSize(NULL, (Py_ssize_t)e->nbytes);
    if (!data) {
        Py_DECREF(shape);
        return NULL;
    }
    *data_out = PyByteArray_AsString(data);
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
    int n = ls_store_count(s);
    PyObject *list = PyList_New(n);
    if (!list) {
        ls_store_free(s);
        return NULL;
    }
    char **dst = PyMem_Calloc((size_t)(n > 0 ? n : 1), sizeof(char *));
    if (!dst) {
        Py_DECREF(list);
        ls_store_free(s);
        return PyErr_NoMemory();
    }
    for (int i = 0; i < n; i++) {
        PyObject *item = entry_tuple(ls_store_entry(s, i), &dst[i]);
        if (!item) {
            PyMem_Free(dst);
            Py_DECREF(list);
            ls_store_free(s);
            return NULL;
        }
        PyList_SetItem(list, i, item);
    }
    /* the bytearrays are ours alone until returned: fill them without the GIL */
    Py_BEGIN_ALLOW_THREADS
    for (int i = 0; i < n; i++) {
        const ls_tensor *e = ls_store_entry(s, i);
        if (e->nbytes) memcpy(dst[i], e->data, e->nbytes);
    }
    Py_END_ALLOW_THREADS
    PyMem_Free(dst);
    size_t ml;
    const char *meta = ls_store_metadata(s, &ml);
    PyObject *meta_str = PyUnicode_DecodeUTF8(meta, (Py_ssize_t)ml, "strict");
    ls_store_free(s);
    if (!meta_str) {
        Py_DECREF(list);
        return NULL;
    }
    return Py_BuildValue("(NN)", list, meta_str);
}

static PyMethodDef store_methods[] = {
    {"store_save", py_store_save, METH_VARARGS,
     "store_save(path, entries, meta): save [(name, dtype, shape, buffer)] and a str atomically."},
    {"store_load", py_store_load, METH_VARARGS,
     "store_load(path) -> ([(name, dtype, shape, bytearray)], meta): read and validate a store file."},
    {NULL, NULL, 0, NULL},
};

int ls_bind_store(PyObject *module)
{
    if (PyModule_AddFunctions(module, store_methods) < 0) return -1;
    if (PyModule_AddIntConstant(module, "STORE_VERSION", LS_STORE_VERSION) < 0) return -1;
    return 0;
}
