/* The few Arm semihosting calls the MCU replay needs (Arm "Semihosting for AArch32 and
 * AArch64", version 2.0): the debugger or QEMU (-semihosting-config enable=on) serves them
 * from the host's files. Every call halts the core until the host answers: keep them out of
 * anything timed. */
#ifndef UAVMPC_MCU_SEMIHOST_H
#define UAVMPC_MCU_SEMIHOST_H

#include <stddef.h>

/* SYS_OPEN mode numbers (fopen modes "rb" and "wb"). */
#define SEMIHOST_MODE_RB 1
#define SEMIHOST_MODE_WB 5

/* Handle of a host file, or -1. */
int semihost_open(const char *path, int mode);
/* Bytes NOT transferred (0: all of them), as the protocol returns. */
size_t semihost_read(int handle, void *buf, size_t n);
size_t semihost_write(int handle, const void *buf, size_t n);
int semihost_close(int handle);
/* A NUL-terminated string on the host's console (SYS_WRITE0). */
void semihost_print(const char *s);
/* End the program: QEMU exits with status 0 for code 0, 1 otherwise. */
void semihost_exit(int code) __attribute__((noreturn));

#endif
