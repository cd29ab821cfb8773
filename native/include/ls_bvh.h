/* ls_bvh.h - placeholder, filled in by the bvh work. */
#ifndef LS_BVH_H
#define LS_BVH_H
#include "ls_common.h"
#endif
