/* The MPS2 boards' CMSDK APB timer 0 as a free-running counter, and the solvers' time hook
 * uavmpc_clock_s() on it. */
#ifndef UAVMPC_MCU_TIMER_H
#define UAVMPC_MCU_TIMER_H

#include <stdint.h>

/* Its clock: the boards' PCLK, 25 MHz (QEMU hw/arm/mps2.c, SYSCLK_FRQ). Under QEMU's
 * -icount shift=S a tick is 40 / 2^S executed instructions. */
#define TIMER_HZ 25000000.0

void timer_start(void);
/* Ticks since timer_start(), modulo 2^32. */
uint32_t timer_ticks(void);

#endif
