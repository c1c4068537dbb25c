# Campaigns (host/campaign): parsing, expansion, judging without the rig ("unit"); real
# campaigns of `nmpcm-rig campaign` runs, locally and through a Slurm cluster started by the
# test ("closed-loop").
nmpcm_add_test(test_campaign_unit LABEL unit TIMEOUT 60
  SOURCES test_campaign_unit.cpp
  LIBS nmpcm::campaign
  INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/../rig)
foreach(_t test_campaign_run test_campaign_slurm)
  nmpcm_add_test(${_t} LABEL closed-loop TIMEOUT 300
    SOURCES ${_t}.cpp
    LIBS nmpcm::campaign
    INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/../rig
    DEFINITIONS NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>"
    DEPENDS nmpcm-rig)
endforeach()

# The MCU kinds beside emulated: pty (nmpcm-mcu-host) and qemu (the Cortex-M7 image; label qemu,
# skipped without the image unless the build makes it; $NMPCM_M7_FIRMWARE overrides it).
nmpcm_add_test(test_campaign_pty LABEL closed-loop TIMEOUT 120
  SOURCES test_campaign_mcu.cpp
  LIBS nmpcm::campaign
  INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/../rig
  DEFINITIONS NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>"
  DEPENDS nmpcm-rig nmpcm-mcu-host)
set(_campaign_qemu_deps nmpcm-rig)
if(TARGET firmware_m7)
  list(APPEND _campaign_qemu_deps firmware_m7)
endif()
nmpcm_add_test(test_campaign_qemu LABEL qemu TIMEOUT 300
  SOURCES test_campaign_mcu.cpp
  LIBS nmpcm::campaign
  INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/../rig
  DEFINITIONS NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>" NMPCM_CAMPAIGN_QEMU=1
    NMPCM_M7_FIRMWARE_IMAGE="${NMPCM_M7_BIN_DIR}/nmpcm-m7-firmware.elf"
    NMPCM_M7_IMAGE_REQUIRED=$<BOOL:${NMPCM_BUILD_M7}>
  DEPENDS ${_campaign_qemu_deps})
