/* bind_pose.c - Python binding of ls_pose.h (rotation fit, FK, leg IK).
 * Arrays come in through the buffer protocol (C-contiguous float32 / int32);
 * the Python wrapper locostyle.pose allocates outputs and checks shapes. */
#include "bind_util.h"
#include "ls_pose.h"

#include <string.h>

/* Get a C-contiguous buffer of `count` items (count < 0: any number) of format fmt ('f' float32, 'i' int32). */
static int get_buf(PyObject *obj, Py_buffer *view, char fmt, Py_ssize_t count, int writable,
                   const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) return -1;
    const char *f = view->format ? view->format : "B";
    if (f[0] == '=' || f[0] == '<' || f[0] == '@') f++;
    int ok = view->itemsize == 4 && (f[0] == fmt || (fmt == 'i' && f[0] == 'l' && view->itemsize == 4));
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "%s: expected a %s array, got format '%s' with itemsize %zd", name,
                     fmt == 'f' ? "float32" : "int32", view->format ? view->format : "B", view->itemsize);
        PyBuffer_Release(view);
        return -1;
    }
    if (count >= 0 && view->len != count * 4) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd values, got %zd", name, count, view->len / 4);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* pose_fk(parents, offsets, values, n_frames, order, out_positions) */
static PyObject *py_pose_fk(PyObject *module, PyObject *args)
{
    PyObject *op, *oo, *ov, *out;
    int n_frames;
    const char *order;
    if (!PyArg_ParseTuple(args, "OOOisO", &op, &oo, &ov, &n_frames, &order, &out)) return NULL;
    Py_buffer bp, bo, bv, bx;
    if (get_buf(op, &bp, 'i', -1, 0, "parents") < 0) return NULL;
    Py_ssize_t J = bp.len / 4;
    if (n_frames < 0) {
        PyBuffer_Release(&bp);
        return PyErr_Format(PyExc_ValueError, "n_frames: expected >= 0, got %d", n_frames);
    }
    if (get_buf(oo, &bo, 'f', J * 3, 0, "offsets") < 0) { PyBuffer_Release(&bp); return NULL; }
    if (get_buf(ov, &bv, 'f', (Py_ssize_t)n_frames * (3 + 3 * J), 0, "values") < 0) {
        PyBuffer_Release(&bp); PyBuffer_Release(&bo); return NULL;
    }
    if (get_buf(out, &bx, 'f', (Py_ssize_t)n_frames * J * 3, 1, "positions") < 0) {
        PyBuffer_Release(&bp); PyBuffer_Release(&bo); PyBuffer_Release(&bv); return NULL;
    }
    ls_error err = {0};
    int st;
    Py_BEGIN_ALLOW_THREADS
    st = ls_pose_fk(bp.buf, bo.buf, (int)J, bv.buf, n_frames, order, bx.buf, &err);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&bp); PyBuffer_Release(&bo); PyBuffer_Release(&bv); PyBuffer_Release(&bx);
    if (st) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

/* pose_fit(parents, offsets, rules_int[J*6], hints[J*3], positions, n_frames, order, out_values) */
static PyObject *py_pose_fit(PyObject *module, PyObject *args)
{
    PyObject *op, *oo, *ori, *orh, *ox, *out;
    int n_frames;
    const char *order;
    if (!PyArg_ParseTuple(args, "OOOOOisO", &op, &oo, &ori, &orh, &ox, &n_frames, &order, &out)) return NULL;
    if (n_frames < 0) return PyErr_Format(PyExc_ValueError, "n_frames: expected >= 0, got %d", n_frames);
    Py_buffer bp, bo, bri, brh, bx, bv;
    if (get_buf(op, &bp, 'i', -1, 0, "parents") < 0) return NULL;
    Py_ssize_t J = bp.len / 4;
    if (get_buf(oo, &bo, 'f', J * 3, 0, "offsets") < 0) goto fail0;
    if (get_buf(ori, &bri, 'i', J * 6, 0, "rules") < 0) goto fail1;
    if (get_buf(orh, &brh, 'f', J * 3, 0, "hints") < 0) goto fail2;
    if (get_buf(ox, &bx, 'f', (Py_ssize_t)n_frames * J * 3, 0, "positions") < 0) goto fail3;
    if (get_buf(out, &bv, 'f', (Py_ssize_t)n_frames * (3 + 3 * J), 1, "values") < 0) goto fail4;
    ls_pose_rule *rules = PyMem_Calloc((size_t)(J ? J : 1), sizeof(ls_pose_rule));
    if (!rules) { PyErr_NoMemory(); goto fail5; }
    const int *ri = bri.buf;
    const float *rh = brh.buf;
    for (Py_ssize_t j = 0; j < J; j++) {
        rules[j].primary = ri[6 * j];
        rules[j].kind = ri[6 * j + 1];
        rules[j].a = ri[6 * j + 2];
        rules[j].b = ri[6 * j + 3];
        rules[j].c = ri[6 * j + 4];
        rules[j].d = ri[6 * j + 5];
        memcpy(rules[j].hint, rh + 3 * j, 3 * sizeof(float));
    }
    ls_error err = {0};
    int st;
    Py_BEGIN_ALLOW_THREADS
    st = ls_pose_fit(bp.buf, bo.buf, rules, (int)J, bx.buf, n_frames, order, bv.buf, &err);
    Py_END_ALLOW_THREADS
    PyMem_Free(rules);
    PyBuffer_Release(&bv); PyBuffer_Release(&bx); PyBuffer_Release(&brh);
    PyBuffer_Release(&bri); PyBuffer_Release(&bo); PyBuffer_Release(&bp);
    if (st) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
fail5: PyBuffer_Release(&bv);
fail4: PyBuffer_Release(&bx);
fail3: PyBuffer_Release(&brh);
fail2: PyBuffer_Release(&bri);
fail1: PyBuffer_Release(&bo);
fail0: PyBuffer_Release(&bp);
    return NULL;
}

/* pose_leg_ik(positions, n_frames, n_joints, (hip, knee, ankle, toe), targets, weights|None,
 *             upper_len, lower_len)  -- modifies positions in place */
static PyObject *py_pose_leg_ik(PyObject *module, PyObject *args)
{
    PyObject *ox, *ot, *ow;
    int n_frames, n_joints;
    int chain[4];
    float upper, lower;
    if (!PyArg_ParseTuple(args, "Oii(iiii)OOff", &ox, &n_frames, &n_joints, &chain[0], &chain[1],
                          &chain[2], &chain[3], &ot, &ow, &upper, &lower))
        return NULL;
    if (n_frames < 0 || n_joints < 0)
        return PyErr_Format(PyExc_ValueError, "leg_ik: expected n_frames, n_joints >= 0, got %d, %d",
                            n_frames, n_joints);
    Py_buffer bx, bt, bw;
    int has_w = ow != Py_None;
    if (get_buf(ox, &bx, 'f', (Py_ssize_t)n_frames * n_joints * 3, 1, "positions") < 0) return NULL;
    if (get_buf(ot, &bt, 'f', (Py_ssize_t)n_frames * 3, 0, "targets") < 0) { PyBuffer_Release(&bx); return NULL; }
    if (has_w && get_buf(ow, &bw, 'f', n_frames, 0, "weights") < 0) {
        PyBuffer_Release(&bx); PyBuffer_Release(&bt); return NULL;
    }
    ls_error err = {0};
    int st;
    Py_BEGIN_ALLOW_THREADS
    st = ls_pose_leg_ik(bx.buf, n_frames, n_joints, chain, bt.buf, has_w ? bw.buf : NULL, upper, lower, &err);
    Py_END_ALLOW_THREADS
    if (has_w) PyBuffer_Release(&bw);
    PyBuffer_Release(&bt);
    PyBuffer_Release(&bx);
    if (st) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

static PyMethodDef pose_methods[] = {
    {"pose_fk", py_pose_fk, METH_VARARGS,
     "pose_fk(parents, offsets, values, n_frames, order, out_positions): FK over Euler channels."},
    {"pose_fit", py_pose_fit, METH_VARARGS,
     "pose_fit(parents, offsets, rules, hints, positions, n_frames, order, out_values): "
     "fit joint rotations to world positions."},
    {"pose_leg_ik", py_pose_leg_ik, METH_VARARGS,
     "pose_leg_ik(positions, n_frames, n_joints, chain, targets, weights, upper_len, lower_len): "
     "two-bone leg IK in place."},
    {NULL, NULL, 0, NULL},
};

int ls_bind_pose(PyObject *module)
{
    return PyModule_AddFunctions(module, pose_methods);
}
