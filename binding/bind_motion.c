/* bind_motion.c - Python binding of the motion part of the core (placeholder). */
#include "bind_util.h"

int ls_bind_motion(PyObject *module)
{
    (void)module;
    return 0;
}
