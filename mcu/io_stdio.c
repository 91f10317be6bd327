/* replay_io.h on a hosted C library: stdio files and CLOCK_MONOTONIC. */
#define _POSIX_C_SOURCE 199309L

#include <stdio.h>
#include <time.h>

#include "replay_io.h"

#define MAX_FILES 4

static FILE *files[MAX_FILES];

int replay_open(const char *path, int write) {
    for (int h = 0; h < MAX_FILES; ++h) {
        if (files[h] == NULL) {
            files[h] = fopen(path, write ? "wb" : "rb");
            return files[h] == NULL ? -1 : h;
        }
    }
    return -1;
}

int replay_read(int handle, void *buf, size_t n) {
    return fread(buf, 1, n, files[handle]) == n ? 0 : -1;
}

int replay_write(int handle, const void *buf, size_t n) {
    return fwrite(buf, 1, n, files[handle]) == n ? 0 : -1;
}

void replay_close(int handle) {
    fclose(files[handle]);
    files[handle] = NULL;
}

void replay_print(const char *line) { fputs(line, stdout); }

uint32_t replay_ticks(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint32_t)((uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec);
}

int32_t replay_stack_used(void) { return -1; }
