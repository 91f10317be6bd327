/* Arm semihosting over the Thumb BKPT 0xAB trap: r0 the operation, r1 its argument block
 * (32-bit words: uintptr_t on AArch32), the result back in r0. */
#include "semihost.h"

#include <stdint.h>
#include <string.h>

#define SYS_OPEN 0x01
#define SYS_CLOSE 0x02
#define SYS_WRITE0 0x04
#define SYS_WRITE 0x05
#define SYS_READ 0x06
#define SYS_EXIT 0x18
#define ADP_STOPPED_APPLICATION_EXIT 0x20026
#define ADP_STOPPED_RUN_TIME_ERROR 0x20023

static int call(int op, const void *arg) {
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

int semihost_open(const char *path, int mode) {
    const uintptr_t block[3] = {(uintptr_t)path, (uintptr_t)mode, strlen(path)};
    return call(SYS_OPEN, block);
}

size_t semihost_read(int handle, void *buf, size_t n) {
    const uintptr_t block[3] = {(uintptr_t)handle, (uintptr_t)buf, n};
    return (size_t)call(SYS_READ, block);
}

size_t semihost_write(int handle, const void *buf, size_t n) {
    const uintptr_t block[3] = {(uintptr_t)handle, (uintptr_t)buf, n};
    return (size_t)call(SYS_WRITE, block);
}

int semihost_close(int handle) {
    const uintptr_t block[1] = {(uintptr_t)handle};
    return call(SYS_CLOSE, block);
}

void semihost_print(const char *s) { call(SYS_WRITE0, s); }

void semihost_exit(int code) {
    /* AArch32 SYS_EXIT takes the reason itself in r1, not a block */
    call(SYS_EXIT, (const void *)(uintptr_t)(code == 0 ? ADP_STOPPED_APPLICATION_EXIT
                                                       : ADP_STOPPED_RUN_TIME_ERROR));
    for (;;) {
    }
}
