/* bind_nn.c - Python binding of the nn part of the core (placeholder). */
#include "bind_util.h"

int ls_bind_nn(PyObject *module)
{
    (void)module;
    return 0;
}
