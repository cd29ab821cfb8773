/* bind_store.c - Python binding of the store part of the core (placeholder). */
#include "bind_util.h"

int ls_bind_store(PyObject *module)
{
    (void)module;
    return 0;
}
