/* Stack painting over the linker script's [_sstack, _estack). */
#include "stack.h"

#define PAINT 0xa5a5a5a5u

extern uint32_t _sstack[], _estack[];

/* Every word below the current stack pointer (nothing lives there yet). */
void stack_paint(void) {
    uint32_t *sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    for (volatile uint32_t *w = _sstack; w < sp; ++w) *w = PAINT;
}

uint32_t stack_used(void) {
    const uint32_t *w = _sstack;
    while (w < _estack && *w == PAINT) ++w;
    return (uint32_t)((uintptr_t)_estack - (uintptr_t)w);
}
