/* bind_pose.c - Python binding of the pose part of the core (placeholder). */
#include "bind_util.h"

int ls_bind_pose(PyObject *module)
{
    (void)module;
    return 0;
}
