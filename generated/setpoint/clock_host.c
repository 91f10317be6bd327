/* Copied from codegen/csrc/clock_host.c by uavmpc-codegen: edit it there. */
/* uavmpc: the time hook of uavmpc_platform.h on a POSIX host (not an onboard source: a
 * flight computer provides uavmpc_clock_s from its own counter). */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include "uavmpc_platform.h"

double uavmpc_clock_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
