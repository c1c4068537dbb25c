/* Image vector table (at flash offset 0x1000) and boot data, read by the
 * i.MX RT1062 boot ROM (RT1060 reference manual, "Program image"). In assembly
 * because both hold link-time addresses. */
  .syntax unified
  .section .ivt, "a"
  .align 2
  .global g_image_vector_table
g_image_vector_table:
  .word 0x432000D1            /* header: tag 0xD1, length 32, version 0x43 */
  .word nmpcm_t41_reset       /* entry (Thumb bit set by the linker) */
  .word 0                     /* reserved */
  .word 0                     /* DCD: none */
  .word g_boot_data           /* boot data */
  .word g_image_vector_table  /* self */
  .word 0                     /* CSF: none (no HAB signature) */
  .word 0                     /* reserved */

  .section .bootdata, "a"
  .align 2
  .global g_boot_data
g_boot_data:
  .word 0x60000000            /* image start: the flash base */
  .word __flash_image_bytes   /* image length [B] */
  .word 0                     /* plugin: no */
