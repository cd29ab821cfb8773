/* locostyle.h - the public header of the LocoStyle native core (prefix ls_).
 * Pure C11 over flat float buffers; links against OpenBLAS.
 *   ls_common.h  status codes and error records
 *   ls_bvh.h     BVH reading, writing and forward kinematics
 *   ls_nn.h      layers, Adam, ConvAE, VAE and CVAE (training and sampling)
 *   ls_store.h   versioned, checksummed, atomically saved tensor files
 *   ls_motion.h  motion features (66-number frames), contacts
 *   ls_pose.h    rotations from positions, two-bone leg IK
 *   ls_crowd.h   reciprocal collision avoidance (ORCA) for crowds */
#ifndef LOCOSTYLE_H
#define LOCOSTYLE_H
#include "ls_common.h"
#include "ls_bvh.h"
#include "ls_nn.h"
#include "ls_store.h"
#include "ls_motion.h"
#include "ls_pose.h"
#include "ls_crowd.h"
#endif
