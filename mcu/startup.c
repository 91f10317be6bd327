/* From reset to main() and back, for a Cortex-M3/M4/M7 booting from address 0 (the vector
 * table is the first thing in the linker script's FLASH): initialise .data and .bss,
 * enable the FPU, paint the stack, start the timer, run main(0, NULL) and end the program
 * through semihosting with its status. Any fault ends it with status 1. */
#include <stddef.h>
#include <stdint.h>

#include "semihost.h"
#include "stack.h"
#include "timer.h"

#define SCB_CPACR (*(volatile uint32_t *)0xe000ed88u)
#define CPACR_CP10_CP11_FULL (0xfu << 20)

extern uint32_t _sidata[], _sdata[], _edata[], _sbss[], _ebss[], _estack[];
int main(int argc, char **argv);
void Reset_Handler(void) __attribute__((noreturn));

static void fault(void) {
    semihost_print("replay: fault\n");
    semihost_exit(1);
}

typedef void (*vector)(void);

/* The architecture's 16 system vectors; the program uses no interrupts. */
__attribute__((section(".vectors"), used)) static const vector vectors[16] = {
    (vector)(uintptr_t)_estack, /* initial stack pointer */
    Reset_Handler,              /* reset */
    fault,                      /* NMI */
    fault,                      /* HardFault */
    fault,                      /* MemManage */
    fault,                      /* BusFault */
    fault,                      /* UsageFault */
    NULL,                       /* reserved */
    NULL,                       /* reserved */
    NULL,                       /* reserved */
    NULL,                       /* reserved */
    fault,                      /* SVCall */
    fault,                      /* DebugMonitor */
    NULL,                       /* reserved */
    fault,                      /* PendSV */
    fault,                      /* SysTick */
};

void Reset_Handler(void) {
#if defined(__ARM_FP)
    SCB_CPACR |= CPACR_CP10_CP11_FULL; /* before any floating-point instruction */
    __asm__ volatile("dsb\n\tisb" ::: "memory");
#endif
    for (uint32_t *s = _sidata, *d = _sdata; d < _edata;) *d++ = *s++;
    for (uint32_t *d = _sbss; d < _ebss;) *d++ = 0;
    stack_paint();
    timer_start();
    semihost_exit(main(0, NULL));
}
