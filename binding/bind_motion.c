/* bind_motion.c - Python binding of ls_motion.h (features, contacts, resampling).
 * Arrays come in through the buffer protocol (C-contiguous); the Python
 * wrappers in locostyle.features / contacts / windows allocate the outputs and
 * check shapes. */
#include "bind_util.h"
#include "ls_motion.h"

/* A C-contiguous buffer with items of format fmt ('f' float32, 'd' float64,
 * 'B' uint8, 'i' int32) and exactly `count` items (count < 0: any). */
static int motion_buf(PyObject *obj, Py_buffer *view, char fmt, Py_ssize_t count, int writable,
                      const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) return -1;
    const char *f = view->format ? view->format : "B";
    if (f[0] == '=' || f[0] == '<' || f[0] == '@') f++;
    Py_ssize_t want = fmt == 'd' ? 8 : (fmt == 'B' ? 1 : 4);
    int ok = view->itemsize == want &&
             (f[0] == fmt || (fmt == 'i' && f[0] == 'l') || (fmt == 'B' && f[0] == '?'));
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "%s: expected a C-contiguous array of format '%c' "
                     "(itemsize %zd), got format '%s' with itemsize %zd",
                     name, fmt, want, view->format ? view->format : "B", view->itemsize);
        PyBuffer_Release(view);
        return -1;
    }
    if (count >= 0 && view->len != count * want) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd values, got %zd", name, count,
                     view->len / want);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* motion_heading(positions f32, n_frames, sigma_frames, out_heading f64) */
static PyObject *py_motion_heading(PyObject *module, PyObject *args)
{
    PyObject *op, *oh;
    int n;
    double sigma;
    if (!PyArg_ParseTuple(args, "OidO", &op, &n, &sigma, &oh)) return NULL;
    if (n < 1) return PyErr_Format(PyExc_ValueError, "n_frames: expected >= 1, got %d", n);
    Py_buffer bp, bh;
    if (motion_buf(op, &bp, 'f', (Py_ssize_t)n * LS_MOTION_JOINTS * 3, 0, "positions") < 0)
        return NULL;
    if (motion_buf(oh, &bh, 'd', n, 1, "heading") < 0) {
        PyBuffer_Release(&bp);
        return NULL;
    }
    ls_error err = {0};
    int st;
    Py_BEGIN_ALLOW_THREADS
    st = ls_motion_heading(bp.buf, n, sigma, bh.buf, &err);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&bp);
    PyBuffer_Release(&bh);
    if (st) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

/* motion_features(positions f32, n_frames, frame_time, floor, sigma_frames,
 *                 out_features f32, out_root f64 | None) */
static PyObject *py_motion_features(PyObject *module, PyObject *args)
{
    PyObject *op, *of, *orr;
    int n;
    double ft, floor_y, sigma;
    if (!PyArg_ParseTuple(args, "OidddOO", &op, &n, &ft, &floor_y, &sigma, &of, &orr))
        return NULL;
    if (n < 1) return PyErr_Format(PyExc_ValueError, "n_frames: expected >= 1, got %d", n);
    Py_buffer bp, bf, br;
    int has_root = orr != Py_None;
    if (motion_buf(op, &bp, 'f', (Py_ssize_t)n * LS_MOTION_JOINTS * 3, 0, "positions") < 0)
        return NULL;
    if (motion_buf(of, &bf, 'f', (Py_ssize_t)n * LS_MOTION_CHANNELS, 1, "features") < 0) {
        PyBuffer_Release(&bp);
        return NULL;
    }
    if (has_root && motion_buf(orr, &br, 'd', (Py_ssize_t)n * 3, 1, "root") < 0) {
        PyBuffer_Release(&bp);
        PyBuffer_Release(&bf);
        return NULL;
    }
    ls_error err = {0};
    int st;
    Py_BEGIN_ALLOW_THREADS
    st = ls_motion_features(bp.buf, n, ft, floor_y, sigma, bf.buf, has_root ? br.buf : NULL,
                            &err);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&bp);
    PyBuffer_Release(&bf);
    if (has_root) PyBuffer_Release(&br);
    if (st) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

/* motion_positions(features f32, n_frames, frame_time, x0, z0, h0, out_positions f32) */
static PyObject *py_motion_positions(PyObject *module, PyObject *args)
{
    PyObject *of, *op;
    int n;
    double ft, x0, z0, h0;
    if (!PyArg_ParseTuple(args, "OiddddO", &of, &n, &ft, &x0, &z0, &h0, &op)) return NULL;
    if (n < 1) return PyErr_Format(PyExc_ValueError, "n_frames: expected >= 1, got %d", n);
    Py_buffer bf, bp;
    if (motion_buf(of, &bf, 'f', (Py_ssize_t)n * LS_MOTION_CHANNELS, 0, "features") < 0)
        return NULL;
    if (motion_buf(op, &bp, 'f', (Py_ssize_t)n * LS_MOTION_JOINTS * 3, 1, "positions") < 0) {
        PyBuffer_Release(&bf);
        return NULL;
    }
    ls_error err = {0};
    int st;
    Py_BEGIN_ALLOW_THREADS
    st = ls_motion_positions(bf.buf, n, ft, x0, z0, h0, bp.buf, NULL, &err);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&bf);
    PyBuffer_Release(&bp);
    if (st) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

/* motion_contacts(positions f32, n_frames, frame_time,
 *   (enter_height, exit_height, enter_speed, exit_speed, min_contact, min_gap,
 *    rest_percentile), out u8 [n, 2]) */
static PyObject *py_motion_contacts(PyObject *module, PyObject *args)
{
    PyObject *op, *oc;
    int n;
    double ft;
    ls_contact_params p;
    if (!PyArg_ParseTuple(args, "Oid(ddddiid)O", &op, &n, &ft, &p.enter_height, &p.exit_height,
                          &p.enter_speed, &p.exit_speed, &p.min_contact, &p.min_gap,
                          &p.rest_percentile, &oc))
        return NULL;
    if (n < 1) return PyErr_Format(PyExc_ValueError, "n_frames: expected >= 1, got %d", n);
    Py_buffer bp, bc;
    if (motion_buf(op, &bp, 'f', (Py_ssize_t)n * LS_MOTION_JOINTS * 3, 0, "positions") < 0)
        return NULL;
    if (motion_buf(oc, &bc, 'B', (Py_ssize_t)n * 2, 1, "contacts") < 0) {
        PyBuffer_Release(&bp);
        return NULL;
    }
    ls_error err = {0};
    int st;
    Py_BEGIN_ALLOW_THREADS
    st = ls_motion_contacts(bp.buf, n, ft, &p, bc.buf, &err);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&bp);
    PyBuffer_Release(&bc);
    if (st) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

/* motion_contact_defaults() -> the default parameter tuple */
static PyObject *py_motion_contact_defaults(PyObject *module, PyObject *noargs)
{
    (void)module;
    (void)noargs;
    ls_contact_params p;
    ls_contact_params_default(&p);
    return Py_BuildValue("(ddddiid)", p.enter_height, p.exit_height, p.enter_speed,
                         p.exit_speed, p.min_contact, p.min_gap, p.rest_percentile);
}

/* motion_resample(x f32, n_in, dim, out f32, n_out, angle_channels i32 | None) */
static PyObject *py_motion_resample(PyObject *module, PyObject *args)
{
    PyObject *ox, *oy, *oa;
    int n_in, dim, n_out;
    if (!PyArg_ParseTuple(args, "OiiOiO", &ox, &n_in, &dim, &oy, &n_out, &oa)) return NULL;
    if (n_in < 1 || dim < 1 || n_out < 1)
        return PyErr_Format(PyExc_ValueError, "n_in, dim, n_out: expected >= 1, got %d, %d, %d",
                            n_in, dim, n_out);
    Py_buffer bx, by, ba;
    int has_a = oa != Py_None;
    if (motion_buf(ox, &bx, 'f', (Py_ssize_t)n_in * dim, 0, "x") < 0) return NULL;
    if (motion_buf(oy, &by, 'f', (Py_ssize_t)n_out * dim, 1, "out") < 0) {
        PyBuffer_Release(&bx);
        return NULL;
    }
    if (has_a && motion_buf(oa, &ba, 'i', -1, 0, "angle_channels") < 0) {
        PyBuffer_Release(&bx);
        PyBuffer_Release(&by);
        return NULL;
    }
    ls_error err = {0};
    int st;
    Py_BEGIN_ALLOW_THREADS
    st = ls_motion_resample(bx.buf, n_in, dim, by.buf, n_out, has_a ? ba.buf : NULL,
                            has_a ? (int)(ba.len / 4) : 0, &err);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&bx);
    PyBuffer_Release(&by);
    if (has_a) PyBuffer_Release(&ba);
    if (st) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

static PyMethodDef motion_methods[] = {
    {"motion_heading", py_motion_heading, METH_VARARGS,
     "motion_heading(positions, n_frames, sigma_frames, out_heading): smoothed heading."},
    {"motion_features", py_motion_features, METH_VARARGS,
     "motion_features(positions, n_frames, frame_time, floor, sigma_frames, out, root|None)."},
    {"motion_positions", py_motion_positions, METH_VARARGS,
     "motion_positions(features, n_frames, frame_time, x0, z0, h0, out_positions)."},
    {"motion_contacts", py_motion_contacts, METH_VARARGS,
     "motion_contacts(positions, n_frames, frame_time, params_tuple, out_contacts_u8)."},
    {"motion_contact_defaults", py_motion_contact_defaults, METH_NOARGS,
     "motion_contact_defaults() -> default contact parameter tuple."},
    {"motion_resample", py_motion_resample, METH_VARARGS,
     "motion_resample(x, n_in, dim, out, n_out, angle_channels|None): linear resampling."},
    {NULL, NULL, 0, NULL},
};

int ls_bind_motion(PyObject *module)
{
    return PyModule_AddFunctions(module, motion_methods);
}
