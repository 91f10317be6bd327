/* What the replay (replay.c) needs from its platform: files, a console line, a counter and
 * the stack's high-water mark. Two implementations: io_stdio.c (a host, stdio and
 * CLOCK_MONOTONIC) and io_semihost.c (a Cortex-M under QEMU or a debugger: semihosting, the
 * board's timer, a painted stack). */
#ifndef UAVMPC_MCU_REPLAY_IO_H
#define UAVMPC_MCU_REPLAY_IO_H

#include <stddef.h>
#include <stdint.h>

/* Handle of a file opened for reading (write = 0) or writing (write = 1), or -1. */
int replay_open(const char *path, int write);
/* 0 when all n bytes were transferred. */
int replay_read(int handle, void *buf, size_t n);
int replay_write(int handle, const void *buf, size_t n);
void replay_close(int handle);
void replay_print(const char *line);
/* A free-running counter (host: nanoseconds; MCU: timer ticks); differences are taken
 * modulo 2^32. */
uint32_t replay_ticks(void);
/* Most stack bytes used so far, or -1 where it is not measured. */
int32_t replay_stack_used(void);

#endif
