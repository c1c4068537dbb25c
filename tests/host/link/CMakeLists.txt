# Tests of host/link: serial/pty/qemu transports, child processes, clock offset.
nmpcm_add_test(test_host_link LABEL unit
  SOURCES test_serial_transport.cpp test_process_transport.cpp test_clock_sync.cpp
  LIBS nmpcm::link util)

# End to end against the firmware's host board executable.
nmpcm_add_test(test_host_link_e2e LABEL unit
  SOURCES test_mcu_host_e2e.cpp
  LIBS nmpcm::link nmpcm::faults nmpcm::protocol
  DEFINITIONS NMPCM_MCU_HOST_EXE="$<TARGET_FILE:nmpcm-mcu-host>"
  DEPENDS nmpcm-mcu-host)

# The Cortex-M7 firmware image under QEMU (label qemu); NMPCM_M7_FIRMWARE in the environment
# overrides the cross build's image.
set(_qemu_deps)
if(TARGET firmware_m7)
  set(_qemu_deps DEPENDS firmware_m7)
endif()
nmpcm_add_test(test_host_link_qemu LABEL qemu
  SOURCES test_qemu_e2e.cpp
  LIBS nmpcm::link nmpcm::protocol
  DEFINITIONS NMPCM_M7_FIRMWARE_IMAGE="${NMPCM_M7_BIN_DIR}/nmpcm-m7-firmware.elf"
    NMPCM_M7_IMAGE_REQUIRED=$<BOOL:${NMPCM_BUILD_M7}>
  ${_qemu_deps})
