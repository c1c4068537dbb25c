/* A loop of known length for the instruction-counter check.
 * nmpcm_calibration_loop(n): executes exactly 2*n + 1 instructions for n >= 1
 * (the loop body is `subs` + `bne`, then one `bx lr`).
 * tests/m7/check_calibration_loop.cmake reads this function back from the
 * linked image with arm-none-eabi-objdump and checks those three instructions. */
  .syntax unified
  .thumb
  .text
  .global nmpcm_calibration_loop
  .type nmpcm_calibration_loop, %function
  .thumb_func
  .align 2
nmpcm_calibration_loop:
1:
  subs r0, r0, #1
  bne 1b
  bx lr
  .size nmpcm_calibration_loop, . - nmpcm_calibration_loop
