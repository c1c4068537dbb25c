# Tests of firmware/app and firmware/boards/host: the App through the real codec
# (EmulatedMcu and a memory board), the EKF, and the nmpcm-mcu-host executable.

# The Teensyduino variant built against a real Teensy 4 core with the arm-none-eabi
# toolchain (scripts/check_teensy_core.sh): runs when NMPCM_TEENSY_CORES names a
# checkout of PaulStoffregen/cores (or its teensy4/) at test time, skipped otherwise.
add_test(NAME firmware.teensy_core_build
  COMMAND bash -c "if [ -z \"\${NMPCM_TEENSY_CORES:-}\" ]; then echo 'NMPCM_TEENSY_CORES not set: skipped'; exit 77; fi; exec \"$0\" \"\$NMPCM_TEENSY_CORES\""
    ${PROJECT_SOURCE_DIR}/scripts/check_teensy_core.sh)
set_tests_properties(firmware.teensy_core_build PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 1200
  LABELS "teensy-core")
if(NOT TARGET nmpcm_board_host)
  return()
endif()

add_executable(test_firmware_app test_app.cpp test_failsafe.cpp test_ekf.cpp test_mcu_host.cpp)
target_link_libraries(test_firmware_app PRIVATE nmpcm_board_host nmpcm_app GTest::gtest_main util)
target_compile_options(test_firmware_app PRIVATE ${NMPCM_HOST_WARNINGS})
target_compile_definitions(test_firmware_app PRIVATE
  NMPCM_MCU_HOST_EXE="$<TARGET_FILE:nmpcm-mcu-host>")
add_dependencies(test_firmware_app nmpcm-mcu-host)
# The boards' declared BoardInfo::service_bound_us (constants in their headers; the boards
# themselves are cross-built) for the failsafe's timing tests.
target_include_directories(test_firmware_app PRIVATE
  ${PROJECT_SOURCE_DIR}/firmware/boards/qemu_m7/include
  ${PROJECT_SOURCE_DIR}/firmware/boards/teensy41/include
  ${PROJECT_SOURCE_DIR}/firmware/boards/teensy41/teensyduino/src)
gtest_discover_tests(test_firmware_app PROPERTIES LABELS "unit" DISCOVERY_TIMEOUT 30)

# The App flying the core's own model (RK4) through EmulatedMcu: closed loop, no MuJoCo.
add_executable(test_firmware_closed_loop test_closed_loop.cpp)
target_link_libraries(test_firmware_closed_loop PRIVATE nmpcm_board_host nmpcm_app GTest::gtest_main)
target_compile_options(test_firmware_closed_loop PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_firmware_closed_loop PROPERTIES LABELS "closed-loop" DISCOVERY_TIMEOUT 30)

add_subdirectory(teensyduino)
