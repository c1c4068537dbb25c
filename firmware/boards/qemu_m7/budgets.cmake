# Footprint of the qemu_m7 firmware image (nmpcm-m7-firmware.elf: the App with the NMPC sized
# for NMPCM_MAX_HORIZON = 20), shared by the cross build (size report budget, linker stack)
# and the host-side QEMU test that reads the firmware's stack use from its Status.
#
# Target (issue 4): the whole image within 96 kB of RAM including the main stack.
set(NMPCM_M7_FIRMWARE_RAM_TOTAL 98304)
# Main stack reserved at the top of RAM: the measured high-water mark with margin
# (docs/performance.md: bench image N = 20 float, and the firmware's own Status.stack_free_bytes
# in m7.QemuFirmware.*).
set(NMPCM_M7_FIRMWARE_STACK_BYTES 6656)
# Static RAM (.data + .bss) budget: what is left. The size report fails the build above it.
math(EXPR NMPCM_M7_FIRMWARE_RAM_BUDGET
  "${NMPCM_M7_FIRMWARE_RAM_TOTAL} - ${NMPCM_M7_FIRMWARE_STACK_BYTES}")
