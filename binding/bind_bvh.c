/* bind_bvh.c - thin Python binding of the BVH reader, writer and forward
 * kinematics (ls_bvh.h). Validation lives in C; the GIL is released around
 * file reading, parsing, writing and FK. The Python side is
 * addon/locostyle/bvh.py. */
#include "bind_util.h"
#include "ls_bvh.h"

#include <string.h>

/* Raise for a BVH failure: limits hit by a file's content are BVHErrors too. */
static PyObject *raise_bvh(PyObject *module, const ls_error *err)
{
    ls_error e = *err;
    if (e.code == LS_ERR_LIMIT) e.code = LS_ERR_PARSE;
    /* the message quotes joint names from the file: keep it valid UTF-8 */
    PyObject *u = PyUnicode_DecodeUTF8(e.message, (Py_ssize_t)strlen(e.message), "strict");
    if (u) {
        Py_DECREF(u);
    } else {
        PyErr_Clear();
        for (char *c = e.message; *c; c++)
            if ((unsigned char)*c >= 0x80) *c = '?';
    }
    return ls_bind_raise(module, &e);
}

static PyObject *bytes_of(const void *p, size_t n)
{
    return PyBytes_FromStringAndSize(n ? (const char *)p : "", (Py_ssize_t)n);
}

/* bvh_read(path) -> (names, parents, offsets, channel_count, channel_types,
 *                    end_site_parents, end_site_offsets, frame_time, n_frames, values)
 * small arrays as bytes (int32 / float32 / uint8), values a bytearray of
 * n_frames x n_channels float32 that numpy views without a copy. */
static PyObject *py_bvh_read(PyObject *module, PyObject *args)
{
    PyObject *pathb = NULL;
    if (!PyArg_ParseTuple(args, "O&:bvh_read", PyUnicode_FSConverter, &pathb)) return NULL;
    const char *path = PyBytes_AsString(pathb);
    if (!path) {
        Py_DECREF(pathb);
        return NULL;
    }
    ls_bvh_file *f = NULL;
    ls_error err;
    ls_error_clear(&err);
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = ls_bvh_open(path, &f, &err);
    Py_END_ALLOW_THREADS
    Py_DECREF(pathb);
    if (rc) return raise_bvh(module, &err);

    size_t nbytes = ls_bvh_file_values_bytes(f);
    if (nbytes > (size_t)PY_SSIZE_T_MAX) {
        ls_bvh_close(f);
        return PyErr_NoMemory();
    }
    PyObject *values = PyByteArray_FromStringAndSize(NULL, (Py_ssize_t)nbytes);
    if (!values) {
        ls_bvh_close(f);
        return NULL;
    }
    float *buf = (float *)PyByteArray_AsString(values);
    Py_BEGIN_ALLOW_THREADS
    rc = ls_bvh_file_read_values(f, buf, &err);
    Py_END_ALLOW_THREADS
    if (rc) {
        Py_DECREF(values);
        ls_bvh_close(f);
        return raise_bvh(module, &err);
    }

    const ls_bvh_skeleton *s = ls_bvh_file_skeleton(f);
    PyObject *names = PyList_New(s->n_joints);
    if (!names) goto fail_values;
    for (int32_t j = 0; j < s->n_joints; j++) {
        PyObject *nm = PyUnicode_DecodeUTF8(s->names[j], (Py_ssize_t)strlen(s->names[j]),
                                            "surrogateescape");
        if (!nm) {
            Py_DECREF(names);
            goto fail_values;
        }
        PyList_SetItem(names, j, nm); /* steals */
    }
    size_t J = (size_t)s->n_joints, E = (size_t)s->n_end_sites, C = (size_t)s->n_channels;
    PyObject *res = Py_BuildValue(
        "(NNNNNNNdLN)", names, bytes_of(s->parents, J * 4), bytes_of(s->offsets, J * 12),
        bytes_of(s->channel_count, J * 4), bytes_of(s->channel_types, C),
        bytes_of(s->end_site_parents, E * 4), bytes_of(s->end_site_offsets, E * 12),
        ls_bvh_file_frame_time(f), (long long)ls_bvh_file_frames(f), values);
    ls_bvh_close(f);
    return res;
fail_values:
    Py_DECREF(values);
    ls_bvh_close(f);
    return NULL;
}

/* A C-contiguous buffer of exactly `count` items of `itemsize` bytes. */
static int get_buf(PyObject *obj, Py_buffer *view, Py_ssize_t itemsize, Py_ssize_t count,
                   int writable, const char *what)
{
    int flags = PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) return -1;
    if (view->len != itemsize * count) {
        PyErr_Format(PyExc_ValueError, "%s: %zd bytes, expected %zd (%zd items of %zd bytes)",
                     what, view->len, itemsize * count, count, itemsize);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* The skeleton arrays every function takes, parsed from Python objects. */
typedef struct skel_args {
    PyObject *o_parents, *o_offsets, *o_count, *o_types, *o_esp, *o_eso;
    Py_buffer parents, offsets, count, types, esp, eso;
    int got;
    ls_bvh_skeleton s;
} skel_args;

static void skel_release(skel_args *a)
{
    Py_buffer *b[6] = {&a->parents, &a->offsets, &a->count, &a->types, &a->esp, &a->eso};
    for (int i = 0; i < a->got; i++) PyBuffer_Release(b[i]);
    a->got = 0;
}

/* Views of the six arrays; sizes from their lengths, checked against each other. */
static int skel_get(skel_args *a)
{
    memset(&a->s, 0, sizeof a->s);
    a->got = 0;
    if (PyObject_GetBuffer(a->o_parents, &a->parents, PyBUF_C_CONTIGUOUS) < 0) return -1;
    a->got = 1;
    Py_ssize_t J = a->parents.len / 4, E, C;
    if (a->parents.len % 4) {
        PyErr_SetString(PyExc_ValueError, "parents: expected int32 items");
        goto fail;
    }
    if (get_buf(a->o_offsets, &a->offsets, 4, 3 * J, 0, "offsets") < 0) goto fail;
    a->got = 2;
    if (get_buf(a->o_count, &a->count, 4, J, 0, "channel_count") < 0) goto fail;
    a->got = 3;
    if (PyObject_GetBuffer(a->o_types, &a->types, PyBUF_C_CONTIGUOUS) < 0) goto fail;
    a->got = 4;
    C = a->types.len;
    if (PyObject_GetBuffer(a->o_esp, &a->esp, PyBUF_C_CONTIGUOUS) < 0) goto fail;
    a->got = 5;
    E = a->esp.len / 4;
    if (a->esp.len % 4) {
        PyErr_SetString(PyExc_ValueError, "end_site_parents: expected int32 items");
        goto fail;
    }
    if (get_buf(a->o_eso, &a->eso, 4, 3 * E, 0, "end_site_offsets") < 0) goto fail;
    a->got = 6;
    if (J > LS_BVH_MAX_JOINTS || E > LS_BVH_MAX_END_SITES || C > 6 * LS_BVH_MAX_JOINTS) {
        PyErr_SetString(PyExc_ValueError, "skeleton: too many joints, end sites or channels");
        goto fail;
    }
    a->s.n_joints = (int32_t)J;
    a->s.n_end_sites = (int32_t)E;
    a->s.n_channels = (int32_t)C;
    a->s.parents = (const int32_t *)a->parents.buf;
    a->s.offsets = (const float *)a->offsets.buf;
    a->s.channel_count = (const int32_t *)a->count.buf;
    a->s.channel_types = (const uint8_t *)a->types.buf;
    a->s.end_site_parents = (const int32_t *)a->esp.buf;
    a->s.end_site_offsets = (const float *)a->eso.buf;
    return 0;
fail:
    skel_release(a);
    return -1;
}

/* bvh_check(parents, offsets, channel_count, channel_types, end_site_parents,
 *           end_site_offsets) -> None; ValueError naming the bad field. */
static PyObject *py_bvh_check(PyObject *module, PyObject *args)
{
    skel_args a;
    if (!PyArg_ParseTuple(args, "OOOOOO:bvh_check", &a.o_parents, &a.o_offsets, &a.o_count,
                          &a.o_types, &a.o_esp, &a.o_eso))
        return NULL;
    if (skel_get(&a) < 0) return NULL;
    ls_error err;
    ls_error_clear(&err);
    int rc = ls_bvh_skeleton_check(&a.s, 0, &err);
    skel_release(&a);
    if (rc) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

/* bvh_fk(parents, offsets, channel_count, channel_types, end_site_parents,
 *        end_site_offsets, values, n_frames, with_end_sites, out) -> None
 * out: writable float32 buffer of n_frames x points x 3. */
static PyObject *py_bvh_fk(PyObject *module, PyObject *args)
{
    skel_args a;
    PyObject *o_values, *o_out;
    long long n_frames;
    int with_es;
    if (!PyArg_ParseTuple(args, "OOOOOOOLpO:bvh_fk", &a.o_parents, &a.o_offsets, &a.o_count,
                          &a.o_types, &a.o_esp, &a.o_eso, &o_values, &n_frames, &with_es, &o_out))
        return NULL;
    if (n_frames < 0) {
        PyErr_SetString(PyExc_ValueError, "bvh_fk: n_frames < 0");
        return NULL;
    }
    if (skel_get(&a) < 0) return NULL;
    Py_buffer values, out;
    int32_t P = ls_bvh_fk_points(&a.s, with_es);
    if (get_buf(o_values, &values, 4, (Py_ssize_t)n_frames * a.s.n_channels, 0, "values") < 0) {
        skel_release(&a);
        return NULL;
    }
    if (get_buf(o_out, &out, 4, (Py_ssize_t)n_frames * P * 3, 1, "out") < 0) {
        PyBuffer_Release(&values);
        skel_release(&a);
        return NULL;
    }
    ls_error err;
    ls_error_clear(&err);
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = ls_bvh_fk(&a.s, (const float *)values.buf, (int64_t)n_frames, with_es, (float *)out.buf,
                   &err);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&out);
    PyBuffer_Release(&values);
    skel_release(&a);
    if (rc) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

/* bvh_write(path, names, parents, offsets, channel_count, channel_types,
 *           end_site_parents, end_site_offsets, frame_time, values, n_frames,
 *           precision) -> None */
static PyObject *py_bvh_write(PyObject *module, PyObject *args)
{
    skel_args a;
    PyObject *pathb = NULL, *names, *o_values;
    double frame_time;
    long long n_frames;
    int precision;
    if (!PyArg_ParseTuple(args, "O&OOOOOOOdOLi:bvh_write", PyUnicode_FSConverter, &pathb, &names,
                          &a.o_parents, &a.o_offsets, &a.o_count, &a.o_types, &a.o_esp, &a.o_eso,
                          &frame_time, &o_values, &n_frames, &precision))
        return NULL;
    PyObject *result = NULL;
    const char **cnames = NULL;
    Py_buffer values;
    int have_values = 0, have_skel = 0;
    if (n_frames < 0) {
        PyErr_SetString(PyExc_ValueError, "bvh_write: n_frames < 0");
        goto done;
    }
    if (skel_get(&a) < 0) goto done;
    have_skel = 1;
    if (!PyList_Check(names) || PyList_Size(names) != a.s.n_joints) {
        PyErr_SetString(PyExc_ValueError, "bvh_write: names must be a list with one str per joint");
        goto done;
    }
    cnames = PyMem_Calloc((size_t)a.s.n_joints + 1, sizeof *cnames);
    if (!cnames) {
        PyErr_NoMemory();
        goto done;
    }
    for (int32_t j = 0; j < a.s.n_joints; j++) {
        PyObject *nm = PyList_GetItem(names, j); /* borrowed; the list keeps it alive */
        if (!nm || !PyUnicode_Check(nm)) {
            PyErr_Format(PyExc_TypeError, "bvh_write: name of joint %d is not a str", (int)j);
            goto done;
        }
        Py_ssize_t len;
        const char *u = PyUnicode_AsUTF8AndSize(nm, &len);
        if (!u) goto done;
        if ((Py_ssize_t)strlen(u) != len) {
            PyErr_Format(PyExc_ValueError, "bvh_write: name of joint %d contains a NUL", (int)j);
            goto done;
        }
        cnames[j] = u;
    }
    a.s.names = cnames;
    if (get_buf(o_values, &values, 4, (Py_ssize_t)n_frames * a.s.n_channels, 0, "values") < 0)
        goto done;
    have_values = 1;
    {
        const char *path = PyBytes_AsString(pathb);
        ls_error err;
        ls_error_clear(&err);
        int rc;
        Py_BEGIN_ALLOW_THREADS
        rc = ls_bvh_write(path, &a.s, frame_time, (int64_t)n_frames, (const float *)values.buf,
                          precision, &err);
        Py_END_ALLOW_THREADS
        if (rc) {
            ls_bind_raise(module, &err);
            goto done;
        }
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    if (have_values) PyBuffer_Release(&values);
    if (have_skel) skel_release(&a);
    PyMem_Free(cnames);
    Py_XDECREF(pathb);
    return result;
}

static PyMethodDef bvh_methods[] = {
    {"bvh_read", py_bvh_read, METH_VARARGS,
     "bvh_read(path) -> (names, parents, offsets, channel_count, channel_types, "
     "end_site_parents, end_site_offsets, frame_time, n_frames, values). Use locostyle.bvh.read."},
    {"bvh_check", py_bvh_check, METH_VARARGS,
     "bvh_check(parents, offsets, channel_count, channel_types, end_site_parents, "
     "end_site_offsets): raise ValueError when the skeleton's structure is invalid."},
    {"bvh_fk", py_bvh_fk, METH_VARARGS,
     "bvh_fk(parents, offsets, channel_count, channel_types, end_site_parents, "
     "end_site_offsets, values, n_frames, with_end_sites, out): world positions into out."},
    {"bvh_write", py_bvh_write, METH_VARARGS,
     "bvh_write(path, names, parents, offsets, channel_count, channel_types, end_site_parents, "
     "end_site_offsets, frame_time, values, n_frames, precision): atomic BVH write."},
    {NULL, NULL, 0, NULL},
};

int ls_bind_bvh(PyObject *module)
{
    return PyModule_AddFunctions(module, bvh_methods);
}
