/* The sections of a program for a Cortex-M booting from address 0, shared by the boards'
 * scripts (mps2-an386.ld, mps2-an500.ld), which define the FLASH and RAM regions and
 * STACK_SIZE. The stack is the top STACK_SIZE bytes of RAM; there is no heap. */
ENTRY(Reset_Handler)

SECTIONS
{
    .text : {
        KEEP(*(.vectors))
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH
    .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH
    _sidata = LOADADDR(.data);
    .data : {
        . = ALIGN(4);
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > FLASH
    .bss (NOLOAD) : {
        . = ALIGN(4);
        _sbss = .;
        *(.bss .bss.* COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM
    .stack (NOLOAD) : {
        . = ALIGN(8);
        _sstack = .;
        . += STACK_SIZE;
        _estack = .;
    } > RAM
    ASSERT(_estack <= ORIGIN(RAM) + LENGTH(RAM), "RAM overflow: .data + .bss + stack")
}
