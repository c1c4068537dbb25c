# Tests of host/link: serial/pty/qemu transports, child processes, clock offset.
if(NOT TARGET nmpcm_link)
  return()
endif()

add_executable(test_host_link
  test_serial_transport.cpp
  test_process_transport.cpp
  test_clock_sync.cpp)
target_link_libraries(test_host_link PRIVATE nmpcm_link GTest::gtest_main util)
target_compile_options(test_host_link PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_host_link PROPERTIES LABELS "unit" DISCOVERY_TIMEOUT 30)

# End to end against the firmware's host board executable, when this build has it.
if(TARGET nmpcm-mcu-host AND TARGET nmpcm_faults)
  add_executable(test_host_link_e2e test_mcu_host_e2e.cpp)
  target_link_libraries(test_host_link_e2e PRIVATE nmpcm_link nmpcm_faults nmpcm_protocol
    GTest::gtest_main)
  target_compile_options(test_host_link_e2e PRIVATE ${NMPCM_HOST_WARNINGS})
  target_compile_definitions(test_host_link_e2e PRIVATE
    NMPCM_MCU_HOST_EXE="$<TARGET_FILE:nmpcm-mcu-host>")
  add_dependencies(test_host_link_e2e nmpcm-mcu-host)
  gtest_discover_tests(test_host_link_e2e PROPERTIES LABELS "unit" DISCOVERY_TIMEOUT 30)
endif()

# The Cortex-M7 firmware image under QEMU (label qemu). The image is the cross build's
# (NMPCM_BUILD_M7); NMPCM_M7_FIRMWARE in the environment overrides it; skipped without one.
if(NMPCM_M7_BIN_DIR)
  set(_m7_dir ${NMPCM_M7_BIN_DIR})
else()
  set(_m7_dir ${CMAKE_BINARY_DIR}/m7/bin)
endif()
add_executable(test_host_link_qemu test_qemu_e2e.cpp)
target_link_libraries(test_host_link_qemu PRIVATE nmpcm_link nmpcm_protocol GTest::gtest_main)
target_compile_options(test_host_link_qemu PRIVATE ${NMPCM_HOST_WARNINGS})
target_compile_definitions(test_host_link_qemu PRIVATE
  NMPCM_M7_FIRMWARE_IMAGE="${_m7_dir}/nmpcm-m7-firmware.elf")
gtest_discover_tests(test_host_link_qemu PROPERTIES LABELS "qemu" DISCOVERY_TIMEOUT 30)
