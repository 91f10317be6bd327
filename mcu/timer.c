/* CMSDK APB timer 0 (0x40000000 on mps2-an385/386/500): a 32-bit down-counter at PCLK,
 * reloaded with 0xffffffff, never interrupting. */
#include "timer.h"

#include "uavmpc_platform.h"

#define TIMER0_CTRL (*(volatile uint32_t *)0x40000000u)
#define TIMER0_VALUE (*(volatile uint32_t *)0x40000004u)
#define TIMER0_RELOAD (*(volatile uint32_t *)0x40000008u)
#define CTRL_ENABLE 1u

void timer_start(void) {
    TIMER0_CTRL = 0;
    TIMER0_RELOAD = 0xffffffffu;
    TIMER0_VALUE = 0xffffffffu;
    TIMER0_CTRL = CTRL_ENABLE;
}

uint32_t timer_ticks(void) { return 0xffffffffu - TIMER0_VALUE; }

/* Seconds since timer_start(): the 32-bit count extended in software, which holds as long
 * as it is read at least once per wrap (2^32 / 25 MHz = 172 s). Not reentrant. */
double uavmpc_clock_s(void) {
    static uint32_t last;
    static uint64_t high;
    uint32_t now = timer_ticks();
    if (now < last) high += (uint64_t)1 << 32;
    last = now;
    return (double)(high | now) / TIMER_HZ;
}
