/* file_temp.h - the temporary file of an atomic save (internal). */
#ifndef LS_FILE_TEMP_H
#define LS_FILE_TEMP_H

/* Create the temporary file of an atomic save of `path`, beside it (same
 * folder, so the final rename stays on one file system), named
 * "PATH.tmp-HOST-PID-XXXXXX", mode 0600.  It first removes what earlier
 * saves of the same path on this host left behind when their process died
 * between creating and renaming (SIGKILL, power loss): files of that name
 * whose PID no longer runs.  A live writer's file (this process's too) is
 * never touched.  Returns the descriptor and the malloc'd name in *tmp_out
 * (freed by the caller), or -1 with errno set and *tmp_out NULL. */
int ls_temp_beside(const char *path, char **tmp_out);

#endif
