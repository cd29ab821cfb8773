/* file_temp.c - the temporary file of an atomic save, and the removal of
 * those that killed writers left behind (see file_temp.h). */
#include "file_temp.h"

#include <dirent.h>
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <unistd.h>

/* This host's name reduced to [A-Za-z0-9.-] (at most 40 characters). */
static void host_tag(char *out, size_t cap)
{
    char h[256];
    if (gethostname(h, sizeof h) != 0) h[0] = '\0';
    h[sizeof h - 1] = '\0';
    size_t k = 0;
    for (const char *p = h; *p && k + 1 < cap && k < 40; p++)
        if ((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') ||
            *p == '.' || *p == '-')
            out[k++] = *p;
    if (k == 0 && cap > 1) out[k++] = 'h';
    out[k] = '\0';
}

/* Remove dir/NAME for entries "BASE.tmp-HOST-PID-XXXXXX" whose PID is gone. */
static void sweep_dead(const char *dir, const char *prefix)
{
    DIR *d = opendir(dir);
    if (!d) return;
    size_t plen = strlen(prefix);
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        if (strncmp(e->d_name, prefix, plen) != 0) continue;
        const char *s = e->d_name + plen;
        char *end = NULL;
        errno = 0;
        long pid = strtol(s, &end, 10);
        if (errno || end == s || *end != '-' || strlen(end + 1) != 6 || pid <= 0) continue;
        if (kill((pid_t)pid, 0) == 0 || errno != ESRCH) continue; /* alive, or not ours to judge */
        size_t n = strlen(dir) + strlen(e->d_name) + 2;
        char *full = malloc(n);
        if (!full) break;
        snprintf(full, n, "%s/%s", dir, e->d_name);
        (void)unlink(full);
        free(full);
    }
    closedir(d);
}

int ls_temp_beside(const char *path, char **tmp_out)
{
    *tmp_out = NULL;
    char host[48];
    host_tag(host, sizeof host);
    const char *slash = strrchr(path, '/');
    const char *base = slash ? slash + 1 : path;
    size_t dlen = slash ? (size_t)(slash - path) : 0;
    char *dir = malloc(dlen + 2);
    size_t plen = strlen(base) + strlen(host) + 8;
    char *prefix = malloc(plen);
    size_t tlen = strlen(path) + strlen(host) + 40;
    char *tmp = malloc(tlen);
    if (!dir || !prefix || !tmp) {
        free(dir), free(prefix), free(tmp);
        errno = ENOMEM;
        return -1;
    }
    if (slash && dlen == 0) strcpy(dir, "/");
    else if (slash) memcpy(dir, path, dlen), dir[dlen] = '\0';
    else strcpy(dir, ".");
    snprintf(prefix, plen, "%s.tmp-%s-", base, host);
    sweep_dead(dir, prefix);
    snprintf(tmp, tlen, "%s.tmp-%s-%ld-XXXXXX", path, host, (long)getpid());
    free(dir);
    free(prefix);
    int fd = mkstemp(tmp);
    if (fd < 0) {
        int keep = errno;
        free(tmp);
        errno = keep;
        return -1;
    }
    *tmp_out = tmp;
    return fd;
}
