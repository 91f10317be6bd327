/* The stack's high-water mark: startup.c paints the stack before main(), stack_used()
 * finds the deepest word that was overwritten. */
#ifndef UAVMPC_MCU_STACK_H
#define UAVMPC_MCU_STACK_H

#include <stdint.h>

void stack_paint(void);
uint32_t stack_used(void);

#endif
