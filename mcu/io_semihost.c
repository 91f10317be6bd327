/* replay_io.h on a bare Cortex-M: host files through semihosting, the board's timer
 * (timer.h), the stack painted by startup.c. */
#include "replay_io.h"

#include "semihost.h"
#include "stack.h"
#include "timer.h"

int replay_open(const char *path, int write) {
    return semihost_open(path, write ? SEMIHOST_MODE_WB : SEMIHOST_MODE_RB);
}

int replay_read(int handle, void *buf, size_t n) {
    return semihost_read(handle, buf, n) == 0 ? 0 : -1;
}

int replay_write(int handle, const void *buf, size_t n) {
    return semihost_write(handle, buf, n) == 0 ? 0 : -1;
}

void replay_close(int handle) { (void)semihost_close(handle); }

void replay_print(const char *line) { semihost_print(line); }

uint32_t replay_ticks(void) { return timer_ticks(); }

int32_t replay_stack_used(void) { return (int32_t)stack_used(); }
