/* QEMU mps2-an386 (Cortex-M4F): ZBT SSRAM1 at 0x00000000 (4 MB) holds the image, as flash;
 * ZBT SSRAM2&3 at 0x20000000 (4 MB) is the RAM (QEMU hw/arm/mps2.c). The regions are cut to
 * an STM32F405's (Crazyflie 2.1) 1 MB of flash and 128 KB of SRAM (its 64 KB CCM aside), so
 * an image that links here fits that chip. */
MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 1024K
    RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}
STACK_SIZE = 16K;
INCLUDE sections.ld
