/* ls_store.h - placeholder, filled in by the store work. */
#ifndef LS_STORE_H
#define LS_STORE_H
#include "ls_common.h"
#endif
