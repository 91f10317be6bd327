/* What a timer tick is in instructions: the ticks of a Thumb-2 loop of known length
 * (2 instructions per iteration: SUBS, BNE), printed on the semihosting console as
 * "calibrate: N iterations T ticks". Under QEMU's -icount shift=S the ticks times
 * 40 / 2^S must be 2 N plus the few instructions of the timer reads; uavmpc.mcu's
 * instructions() rests on that, and tests/test_mcu.py checks it. Cortex-M only. */
#include <stdint.h>

#include "semihost.h"
#include "timer.h"

#define ITERATIONS 1000000u

static char *put_u32(char *c, uint32_t v) {
    char digits[10];
    int n = 0;
    for (; n == 0 || v != 0; v /= 10) digits[n++] = (char)('0' + v % 10);
    while (n > 0) *c++ = digits[--n];
    return c;
}

static char *put_str(char *c, const char *s) {
    while (*s) *c++ = *s++;
    return c;
}

int main(int argc, char **argv) {
    (void)argc;
    (void)argv;
    uint32_t n = ITERATIONS;
    uint32_t t0 = timer_ticks();
    __asm__ volatile("1:\n\tsubs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
    uint32_t ticks = timer_ticks() - t0;
    char line[64], *c = put_str(line, "calibrate: ");
    c = put_str(put_u32(c, ITERATIONS), " iterations ");
    c = put_str(put_u32(c, ticks), " ticks\n");
    *c = '\0';
    semihost_print(line);
    return 0;
}
