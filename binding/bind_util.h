/* bind_util.h - helpers shared by the thin Python binding (Limited API). */
#ifndef LS_BIND_UTIL_H
#define LS_BIND_UTIL_H
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include "ls_common.h"

/* Exception classes created by module.c (BVHError and ModelError subclass ValueError). */
typedef struct ls_module_state {
    PyObject *bvh_error;    /* locostyle.BVHError */
    PyObject *model_error;  /* locostyle.ModelError: corrupt/incompatible model or library files */
    PyObject *cancelled;    /* locostyle.Cancelled */
} ls_module_state;

ls_module_state *ls_bind_state(PyObject *module);

/* Raise the Python exception matching an ls_error (BVHError for parse errors,
 * ModelError for format errors, OSError, MemoryError, ValueError, Cancelled...).
 * Always returns NULL. */
PyObject *ls_bind_raise(PyObject *module, const ls_error *err);

/* Each area adds its functions to the module; return 0 or -1 with an exception. */
int ls_bind_bvh(PyObject *module);
int ls_bind_nn(PyObject *module);
int ls_bind_store(PyObject *module);
int ls_bind_motion(PyObject *module);
int ls_bind_pose(PyObject *module);
int ls_bind_crowd(PyObject *module);
#endif
