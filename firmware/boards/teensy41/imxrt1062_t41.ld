/* Linker script for the Teensy 4.1 (i.MX RT1062), bare metal, boot from the
 * on-board 8 MB QSPI NOR flash through the boot ROM (FlexSPI, XIP).
 *
 *   0x60000000  FlexSPI NOR configuration block (FCFB, 512 B)   .flashconfig
 *   0x60001000  Image vector table (IVT, 32 B) + boot data       .ivt .bootdata
 *   0x60002000  vector table (1 kB aligned), .text, .rodata, .data load image
 *   0x20000000  DTCM: all 16 FlexRAM banks (512 kB, the paper's "RAM1"),
 *               .data, .bss, main stack at the top
 * Code runs in place from flash (instruction cache on); nothing is copied to
 * ITCM. OCRAM (RAM2, 0x20200000) is not used. The last 256 kB of the flash
 * are left free (Teensyduino keeps EEPROM emulation and its restore program
 * there). */
ENTRY(nmpcm_t41_reset)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x60000000, LENGTH = 8M - 256K
  DTCM  (rwx) : ORIGIN = 0x20000000, LENGTH = 512K
}

__stack_size = DEFINED(__stack_size) ? __stack_size : 32K;
__stack_top = ORIGIN(DTCM) + LENGTH(DTCM);
__stack_limit = __stack_top - __stack_size;

SECTIONS
{
  .boot :
  {
    KEEP(*(.flashconfig))
    . = 0x1000;
    KEEP(*(.ivt))
    KEEP(*(.bootdata))
    . = 0x2000;
  } > FLASH

  .text :
  {
    . = ALIGN(1024);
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
  } > FLASH

  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

  .data : ALIGN(8)
  {
    __data_start = .;
    *(.data .data.*)
    . = ALIGN(8);
    __data_end = .;
  } > DTCM AT > FLASH
  __data_load = LOADADDR(.data);
  __flash_image_end = __data_load + SIZEOF(.data);
  __flash_image_bytes = __flash_image_end - ORIGIN(FLASH);

  .bss (NOLOAD) : ALIGN(8)
  {
    __bss_start = .;
    *(.bss .bss.*)
    *(COMMON)
    . = ALIGN(8);
    __bss_end = .;
  } > DTCM

  /DISCARD/ : { *(.fini_array*) *(.fini) }
}

ASSERT(__bss_end <= __stack_limit, "static RAM and the main stack do not fit in the 512 kB DTCM")
