/* ls_nn.h - placeholder, filled in by the nn work. */
#ifndef LS_NN_H
#define LS_NN_H
#include "ls_common.h"
#endif
