/* bind_crowd.c - Python binding of ls_crowd.h (ORCA reciprocal collision avoidance).
 * Arrays come in through the buffer protocol (C-contiguous float32); the Python
 * wrapper locostyle.avoidance allocates the output and checks shapes. */
#include "bind_util.h"
#include "ls_crowd.h"

/* A C-contiguous float32 buffer of exactly `count` items. */
static int crowd_buf(PyObject *obj, Py_buffer *view, Py_ssize_t count, int writable, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) return -1;
    const char *f = view->format ? view->format : "B";
    if (f[0] == '=' || f[0] == '<' || f[0] == '@') f++;
    if (view->itemsize != 4 || f[0] != 'f') {
        PyErr_Format(PyExc_TypeError, "%s: expected a C-contiguous float32 array, got format '%s' with itemsize %zd",
                     name, view->format ? view->format : "B", view->itemsize);
        PyBuffer_Release(view);
        return -1;
    }
    if (view->len != count * 4) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd values, got %zd", name, count, view->len / 4);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* orca_velocities(pos, vel, pref, radius, max_speed, responsibility|None, n, time_horizon,
 *                 neighbor_dist, max_neighbors, dt, out[, search[, dense_pass[, contact_iterations
 *                 [, forward_only[, forward|None, forward_count]]]]])
 *   -- fills out (n*2) */
static PyObject *py_orca_velocities(PyObject *module, PyObject *args)
{
    PyObject *obj[8]; /* pos, vel, pref, radius, max_speed, responsibility, out, forward */
    int n, max_neighbors, search = LS_ORCA_GRID, dense_pass = 1, contact_iterations = 4,
        forward_only = 0, forward_count = 0;
    float time_horizon, neighbor_dist, dt;
    obj[7] = Py_None;
    if (!PyArg_ParseTuple(args, "OOOOOOiffifO|iiiiOi", &obj[0], &obj[1], &obj[2], &obj[3], &obj[4], &obj[5], &n,
                          &time_horizon, &neighbor_dist, &max_neighbors, &dt, &obj[6], &search, &dense_pass,
                          &contact_iterations, &forward_only, &obj[7], &forward_count))
        return NULL;
    if (n < 0) return PyErr_Format(PyExc_ValueError, "orca: n is %d; expected >= 0", n);
    if (forward_count < 0 || forward_count > LS_ORCA_MAX_FORWARD)
        return PyErr_Format(PyExc_ValueError, "orca: forward_count is %d; expected 0..%d", forward_count,
                            LS_ORCA_MAX_FORWARD);
    static const char *const names[8] = {"pos", "vel", "pref", "radius", "max_speed", "responsibility", "out",
                                         "forward"};
    const Py_ssize_t counts[8] = {2 * (Py_ssize_t)n, 2 * (Py_ssize_t)n, 2 * (Py_ssize_t)n, n, n, n,
                                  2 * (Py_ssize_t)n, 2 * (Py_ssize_t)n * forward_count};
    Py_buffer view[8];
    int have[8] = {0};
    for (int a = 0; a < 8; a++) {
        if ((a == 5 || a == 7) && obj[a] == Py_None) continue;
        if (crowd_buf(obj[a], &view[a], counts[a], a == 6, names[a]) < 0) {
            for (int b = 0; b < a; b++)
                if (have[b]) PyBuffer_Release(&view[b]);
            return NULL;
        }
        have[a] = 1;
    }
    ls_orca_params p;
    p.time_horizon = time_horizon;
    p.neighbor_dist = neighbor_dist;
    p.max_neighbors = max_neighbors;
    p.dt = dt;
    p.search = search;
    p.dense_pass = dense_pass;
    p.contact_iterations = contact_iterations;
    p.forward_only = forward_only;
    p.forward = have[7] ? view[7].buf : NULL;
    p.forward_count = have[7] ? forward_count : 0;
    ls_error err = {0};
    int st;
    Py_BEGIN_ALLOW_THREADS
    st = ls_orca_velocities(view[0].buf, view[1].buf, view[2].buf, view[3].buf, view[4].buf,
                            have[5] ? view[5].buf : NULL, n, &p, view[6].buf, &err);
    Py_END_ALLOW_THREADS
    for (int a = 0; a < 8; a++)
        if (have[a]) PyBuffer_Release(&view[a]);
    if (st) return ls_bind_raise(module, &err);
    Py_RETURN_NONE;
}

static PyMethodDef crowd_methods[] = {
    {"orca_velocities", py_orca_velocities, METH_VARARGS,
     "orca_velocities(pos, vel, pref, radius, max_speed, responsibility, n, time_horizon, neighbor_dist, "
     "max_neighbors, dt, out, search=0, dense_pass=1, contact_iterations=4, forward_only=0, forward=None, forward_count=0): ORCA velocities of n agents "
     "into out (float32, n*2); responsibility may be None; search 0 = grid, 1 = all pairs; dense_pass 0 and "
     "contact_iterations 0 = plain RVO2; forward_only 1: never against the preferred velocity (nor against any of forward, "
     "n*forward_count*2, where given and not zero)."},
    {NULL, NULL, 0, NULL},
};

int ls_bind_crowd(PyObject *module)
{
    return PyModule_AddFunctions(module, crowd_methods);
}
