/* module.c - the locostyle._native extension module: creates the exception
 * classes and lets each area (bvh, nn, store, motion, pose, crowd) add its functions. */
#include "bind_util.h"

ls_module_state *ls_bind_state(PyObject *module)
{
    return (ls_module_state *)PyModule_GetState(module);
}

PyObject *ls_bind_raise(PyObject *module, const ls_error *err)
{
    ls_module_state *st = ls_bind_state(module);
    const char *msg = err && err->message[0] ? err->message : ls_status_name(err ? err->code : -1);
    PyObject *type = PyExc_RuntimeError;
    switch (err ? err->code : -1) {
    case LS_ERR_PARSE: type = st->bvh_error; break;
    case LS_ERR_FORMAT: type = st->model_error; break;
    case LS_ERR_IO: type = PyExc_OSError; break;
    case LS_ERR_NOMEM: type = PyExc_MemoryError; break;
    case LS_ERR_VALUE: case LS_ERR_LIMIT: case LS_ERR_NUMERIC: type = PyExc_ValueError; break;
    case LS_ERR_CANCELLED: type = st->cancelled; break;
    default: break;
    }
    PyErr_SetString(type, msg);
    return NULL;
}

static int module_exec(PyObject *m)
{
    ls_module_state *st = ls_bind_state(m);
    st->bvh_error = PyErr_NewExceptionWithDoc(
        "locostyle._native.BVHError",
        "A BVH file is malformed; the message names the file, the line and what was expected.",
        PyExc_ValueError, NULL);
    st->model_error = PyErr_NewExceptionWithDoc(
        "locostyle._native.ModelError",
        "A model or library file is corrupt, truncated or incompatible.",
        PyExc_ValueError, NULL);
    st->cancelled = PyErr_NewExceptionWithDoc(
        "locostyle._native.Cancelled", "Long work was cancelled by its progress callback.",
        PyExc_Exception, NULL);
    if (!st->bvh_error || !st->model_error || !st->cancelled) return -1;
    Py_INCREF(st->bvh_error);
    Py_INCREF(st->model_error);
    Py_INCREF(st->cancelled);
    if (PyModule_AddObject(m, "BVHError", st->bvh_error) < 0) return -1;
    if (PyModule_AddObject(m, "ModelError", st->model_error) < 0) return -1;
    if (PyModule_AddObject(m, "Cancelled", st->cancelled) < 0) return -1;
    if (ls_bind_bvh(m) < 0 || ls_bind_nn(m) < 0 || ls_bind_store(m) < 0 || ls_bind_motion(m) < 0 ||
        ls_bind_pose(m) < 0 || ls_bind_crowd(m) < 0)
        return -1;
    return 0;
}

static int module_traverse(PyObject *m, visitproc visit, void *arg)
{
    ls_module_state *st = ls_bind_state(m);
    Py_VISIT(st->bvh_error);
    Py_VISIT(st->model_error);
    Py_VISIT(st->cancelled);
    return 0;
}

static int module_clear(PyObject *m)
{
    ls_module_state *st = ls_bind_state(m);
    Py_CLEAR(st->bvh_error);
    Py_CLEAR(st->model_error);
    Py_CLEAR(st->cancelled);
    return 0;
}

static PyModuleDef_Slot module_slots[] = {
    {Py_mod_exec, (void *)module_exec},
    {0, NULL},
};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT,
    "locostyle._native",
    "LocoStyle native core: BVH, forward kinematics, neural models, tensor files.",
    sizeof(ls_module_state),
    NULL,
    module_slots,
    module_traverse,
    module_clear,
    NULL,
};

PyMODINIT_FUNC PyInit__native(void)
{
    return PyModuleDef_Init(&module_def);
}
