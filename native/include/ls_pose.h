/* ls_pose.h - placeholder, filled in by the pose work (rotation fitting, leg IK). */
#ifndef LS_POSE_H
#define LS_POSE_H
#include "ls_common.h"
#endif
