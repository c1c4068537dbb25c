/* Linker script for QEMU mps2-an500 (Cortex-M7). Checked against QEMU 7.2
 * `info mtree`: mps.ssram1 (RAM, executable) at 0x00000000, 4 MB; mps.ssram23
 * at 0x20000000, 4 MB. We use 512 kB of the data RAM, the size of the
 * Teensy 4.1's RAM1 (ITCM+DTCM), so an image that would not fit on the
 * Teensy's tightly coupled RAM does not link here either.
 * The main stack sits at the top of RAM and is not a section, so
 * `arm-none-eabi-size` reports static RAM (.data+.bss) without it. */
ENTRY(Reset_Handler)

MEMORY
{
  CODE (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 512K
}

/* Main stack reserved at the top of RAM [B]; override with
 * -Wl,--defsym=__stack_size=... */
__stack_size = DEFINED(__stack_size) ? __stack_size : 32K;
__stack_top = ORIGIN(RAM) + LENGTH(RAM);
__stack_limit = __stack_top - __stack_size;

SECTIONS
{
  .text :
  {
    KEEP(*(.isr_vector))
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
    __preinit_array_start = .;
    KEEP(*(.preinit_array))
    __preinit_array_end = .;
    __init_array_start = .;
    KEEP(*(SORT(.init_array.*)))
    KEEP(*(.init_array))
    __init_array_end = .;
    . = ALIGN(4);
  } > CODE

  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > CODE
  __text_end = .;

  .data : ALIGN(8)
  {
    __data_start = .;
    *(.data .data.*)
    . = ALIGN(8);
    __data_end = .;
  } > RAM AT > CODE
  __data_load = LOADADDR(.data);

  .bss (NOLOAD) : ALIGN(8)
  {
    __bss_start = .;
    *(.bss .bss.*)
    *(COMMON)
    . = ALIGN(8);
    __bss_end = .;
  } > RAM

  /DISCARD/ : { *(.fini_array*) *(.fini) }
}

ASSERT(__bss_end <= __stack_limit, "static RAM and the main stack do not fit in 512 kB")
