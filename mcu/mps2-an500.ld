/* QEMU mps2-an500 (Cortex-M7): ZBT SSRAM1 at 0x00000000 (4 MB) holds the image, as flash;
 * ZBT SSRAM2&3 at 0x20000000 (4 MB) is the RAM (QEMU hw/arm/mps2.c). The regions are cut to
 * an STM32H743's (Pixhawk 6) 2 MB of flash and its 512 KB AXI SRAM, so an image that links
 * here fits that chip. */
MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 2048K
    RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 512K
}
STACK_SIZE = 16K;
INCLUDE sections.ld
