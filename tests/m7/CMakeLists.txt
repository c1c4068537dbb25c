# Cortex-M7 under QEMU (label "qemu"). The images come from the cross build
# (<build>/m7/bin, built by the firmware_m7 external project as part of `all`).
if(NOT NMPCM_BUILD_M7)
  return()
endif()
if(NOT NMPCM_M7_BIN_DIR)
  # The top level sets the cache entry after adding tests/ on the first configure.
  set(NMPCM_M7_BIN_DIR ${CMAKE_BINARY_DIR}/m7/bin)
endif()
find_program(NMPCM_QEMU_ARM qemu-system-arm)
if(NOT NMPCM_QEMU_ARM)
  message(WARNING "qemu-system-arm not found: Cortex-M7 tests are not registered")
  return()
endif()
find_program(NMPCM_ARM_OBJDUMP arm-none-eabi-objdump REQUIRED)

set(_run ${CMAKE_CURRENT_SOURCE_DIR}/run_qemu.sh)

# The core's and protocol's checks, and the board's own, on the target.
add_test(NAME m7.target_tests COMMAND ${_run} ${NMPCM_M7_BIN_DIR}/nmpcm-m7-tests.elf)
# The instruction counter's reference loop is what the test assumes.
add_test(NAME m7.calibration_loop_disassembly
  COMMAND ${CMAKE_COMMAND} -DOBJDUMP=${NMPCM_ARM_OBJDUMP}
    -DIMAGE=${NMPCM_M7_BIN_DIR}/nmpcm-m7-tests.elf -P ${CMAKE_CURRENT_SOURCE_DIR}/check_calibration_loop.cmake)
# A filter that matches no test must fail (the runner cannot pass vacuously),
# and a failing check must turn into a failing exit status.
add_test(NAME m7.target_runner_rejects_empty_filter
  COMMAND ${_run} ${NMPCM_M7_BIN_DIR}/nmpcm-m7-tests.elf no_such_test)
set_tests_properties(m7.target_runner_rejects_empty_filter PROPERTIES WILL_FAIL TRUE)
add_test(NAME m7.target_runner_reports_failure
  COMMAND ${_run} ${NMPCM_M7_BIN_DIR}/nmpcm-m7-tests.elf SelfCheck.DeliberateFailure)
set_tests_properties(m7.target_runner_reports_failure PROPERTIES WILL_FAIL TRUE)
# One closed-loop RTI benchmark image completes with a sane result line, and
# scripts/bench_m7.sh turns a run into the JSON record with the documented keys.
add_test(NAME m7.bench_closed_loop_completes
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_bench.sh ${_run} ${NMPCM_M7_BIN_DIR}/nmpcm-m7-bench-N10-S5-float.elf)
add_test(NAME m7.bench_script_json
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_bench_script.sh ${PROJECT_SOURCE_DIR}/scripts/bench_m7.sh
    ${CMAKE_BINARY_DIR})
set_tests_properties(m7.target_tests m7.calibration_loop_disassembly
  m7.target_runner_rejects_empty_filter m7.target_runner_reports_failure
  m7.bench_closed_loop_completes m7.bench_script_json
  PROPERTIES LABELS "qemu" TIMEOUT 150)

# The full firmware image speaking the protocol on UART0 (host side: the real
# codec from protocol/). Only when the App exists (the image needs it).
if(TARGET nmpcm_app)
  add_executable(test_m7_firmware host/test_qemu_firmware.cpp)
  target_link_libraries(test_m7_firmware PRIVATE nmpcm_protocol GTest::gtest_main)
  # The host-side plant uses the core's model (headers only; not nmpcm_core's strict flags).
  target_include_directories(test_m7_firmware PRIVATE
    $<TARGET_PROPERTY:nmpcm_core,INTERFACE_INCLUDE_DIRECTORIES>)
  target_compile_options(test_m7_firmware PRIVATE ${NMPCM_HOST_WARNINGS})
  include(${PROJECT_SOURCE_DIR}/firmware/boards/qemu_m7/budgets.cmake)
  target_compile_definitions(test_m7_firmware PRIVATE
    NMPCM_M7_FIRMWARE_STACK_BYTES=${NMPCM_M7_FIRMWARE_STACK_BYTES}
    NMPCM_QEMU_ARM="${NMPCM_QEMU_ARM}"
    NMPCM_M7_FIRMWARE="${NMPCM_M7_BIN_DIR}/nmpcm-m7-firmware.elf")
  gtest_discover_tests(test_m7_firmware TEST_PREFIX m7.
    PROPERTIES LABELS "qemu" TIMEOUT 60)
endif()

# The Teensy 4.1 image cannot run here (no board): check statically that the
# boot ROM's FCFB, IVT and boot data and the vector table are right.
if(TARGET nmpcm_app)
  add_test(NAME m7.teensy41_boot_image
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_teensy_image.sh
      ${NMPCM_M7_BIN_DIR}/nmpcm-teensy41-firmware.elf ${NMPCM_M7_BIN_DIR}/nmpcm-teensy41-firmware.hex)
  set_tests_properties(m7.teensy41_boot_image PROPERTIES LABELS "qemu" TIMEOUT 60)
endif()

# The size report fails a build whose image exceeds its budget (checked on the
# target test image: over a 1 kB RAM budget it must fail, within 512 kB pass).
find_program(NMPCM_ARM_SIZE arm-none-eabi-size REQUIRED)
add_test(NAME m7.size_budget_exceeded_fails
  COMMAND ${CMAKE_COMMAND} -DSIZE=${NMPCM_ARM_SIZE} -DFILE=${NMPCM_M7_BIN_DIR}/nmpcm-m7-tests.elf
    -DRAM_BUDGET=1024 -DFLASH_BUDGET=0 -P ${PROJECT_SOURCE_DIR}/cmake/size_report.cmake)
set_tests_properties(m7.size_budget_exceeded_fails PROPERTIES WILL_FAIL TRUE)
add_test(NAME m7.size_budget_within_passes
  COMMAND ${CMAKE_COMMAND} -DSIZE=${NMPCM_ARM_SIZE} -DFILE=${NMPCM_M7_BIN_DIR}/nmpcm-m7-tests.elf
    -DRAM_BUDGET=524288 -DFLASH_BUDGET=4194304 -P ${PROJECT_SOURCE_DIR}/cmake/size_report.cmake)
set_tests_properties(m7.size_budget_exceeded_fails m7.size_budget_within_passes
  PROPERTIES LABELS "qemu" TIMEOUT 60)
