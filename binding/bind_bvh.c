/* bind_bvh.c - Python binding of the bvh part of the core (placeholder). */
#include "bind_util.h"

int ls_bind_bvh(PyObject *module)
{
    (void)module;
    return 0;
}
