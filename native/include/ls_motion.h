/* ls_motion.h - placeholder, filled in by the motion work. */
#ifndef LS_MOTION_H
#define LS_MOTION_H
#include "ls_common.h"
#endif
