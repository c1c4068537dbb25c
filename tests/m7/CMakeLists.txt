# Cortex-M7 under QEMU (label "qemu"). The images come from the cross build
# (<build>/m7/bin, built by the firmware_m7 external project as part of `all`).
if(NOT NMPCM_BUILD_M7)
  return()
endif()
find_program(NMPCM_QEMU_ARM qemu-system-arm REQUIRED)
find_program(NMPCM_ARM_OBJDUMP arm-none-eabi-objdump REQUIRED)
find_program(NMPCM_ARM_SIZE arm-none-eabi-size REQUIRED)
find_program(NMPCM_ARM_NM arm-none-eabi-nm REQUIRED)

set(_run ${CMAKE_CURRENT_SOURCE_DIR}/run_qemu.sh)
set(_tests_elf ${NMPCM_M7_BIN_DIR}/nmpcm-m7-tests.elf)

# The core's and protocol's checks, and the board's own, on the target.
nmpcm_add_command_test(m7.target_tests LABEL qemu TIMEOUT 150 DEPENDS firmware_m7
  COMMAND ${_run} ${_tests_elf})
# The instruction counter's reference loop is what the test assumes.
nmpcm_add_command_test(m7.calibration_loop_disassembly LABEL qemu DEPENDS firmware_m7
  COMMAND ${CMAKE_COMMAND} -DOBJDUMP=${NMPCM_ARM_OBJDUMP} -DIMAGE=${_tests_elf}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/check_calibration_loop.cmake)
# A filter that matches no test must fail (the runner cannot pass vacuously), and a failing
# check must turn into a failing exit status; each for that reason, not for any failure.
nmpcm_add_expected_failure_test(m7.target_runner_rejects_empty_filter LABEL qemu
  EXPECT "\\[==========\\] 0 tests ran on the Cortex-M7" DEPENDS firmware_m7
  COMMAND ${_run} ${_tests_elf} no_such_test)
nmpcm_add_expected_failure_test(m7.target_runner_reports_failure LABEL qemu
  EXPECT "1 tests ran on the Cortex-M7, 0 passed, 1 failed"
  DEPENDS firmware_m7
  COMMAND ${_run} ${_tests_elf} SelfCheck.DeliberateFailure)
# One closed-loop RTI benchmark image completes with a sane result line, and
# scripts/bench_m7.sh turns a run into the JSON record with the documented keys.
nmpcm_add_command_test(m7.bench_closed_loop_completes LABEL qemu TIMEOUT 150 DEPENDS firmware_m7
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_bench.sh ${_run}
    ${NMPCM_M7_BIN_DIR}/nmpcm-m7-bench-N10-S5-float.elf)
nmpcm_add_command_test(m7.bench_script_json LABEL qemu TIMEOUT 150 DEPENDS firmware_m7
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_bench_script.sh ${PROJECT_SOURCE_DIR}/scripts/bench_m7.sh
    ${CMAKE_BINARY_DIR})

# The full firmware image speaking the protocol on UART0 (host side: the real
# codec from protocol/; the host-side plant uses the core's model).
include(${PROJECT_SOURCE_DIR}/firmware/boards/qemu_m7/budgets.cmake)
nmpcm_add_test(test_m7_firmware LABEL qemu TIMEOUT 60 TEST_PREFIX m7.
  SOURCES host/test_qemu_firmware.cpp
  LIBS nmpcm::protocol nmpcm::core
  DEFINITIONS
    NMPCM_M7_FIRMWARE_STACK_BYTES=${NMPCM_M7_FIRMWARE_STACK_BYTES}
    NMPCM_QEMU_ARM="${NMPCM_QEMU_ARM}"
    NMPCM_M7_FIRMWARE="${NMPCM_M7_BIN_DIR}/nmpcm-m7-firmware.elf"
  DEPENDS firmware_m7)

# The Teensy 4.1 image cannot run here (no board): check statically that the
# boot ROM's FCFB, IVT and boot data and the vector table are right.
nmpcm_add_command_test(m7.teensy41_boot_image LABEL qemu TIMEOUT 60 DEPENDS firmware_m7
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_teensy_image.sh
    ${NMPCM_M7_BIN_DIR}/nmpcm-teensy41-firmware.elf ${NMPCM_M7_BIN_DIR}/nmpcm-teensy41-firmware.hex)

# The size report fails a build whose image exceeds its budget (checked on the
# target test image: over a 1 kB RAM budget it must fail, within 512 kB pass).
nmpcm_add_expected_failure_test(m7.size_budget_exceeded_fails LABEL qemu
  EXPECT "static RAM [0-9]+ B exceeds the budget of 1024 B" DEPENDS firmware_m7
  COMMAND ${CMAKE_COMMAND} -DSIZE=${NMPCM_ARM_SIZE} -DFILE=${_tests_elf}
    -DRAM_BUDGET=1024 -DFLASH_BUDGET=0 -P ${PROJECT_SOURCE_DIR}/cmake/size_report.cmake)
nmpcm_add_command_test(m7.size_budget_within_passes LABEL qemu DEPENDS firmware_m7
  COMMAND ${CMAKE_COMMAND} -DSIZE=${NMPCM_ARM_SIZE} -DFILE=${_tests_elf}
    -DRAM_BUDGET=524288 -DFLASH_BUDGET=4194304 -P ${PROJECT_SOURCE_DIR}/cmake/size_report.cmake)

# The no-heap check (cmake/no_heap_check.cmake) that every Cortex-M7 image's link runs: the
# shipped images pass it, and an object that calls malloc and operator new fails it.
foreach(_img nmpcm-m7-firmware nmpcm-m7-tests nmpcm-teensy41-firmware)
  nmpcm_add_command_test(m7.no_heap.${_img} LABEL qemu DEPENDS firmware_m7
    COMMAND ${CMAKE_COMMAND} -DNM=${NMPCM_ARM_NM} -DFILE=${NMPCM_M7_BIN_DIR}/${_img}.elf
      -P ${PROJECT_SOURCE_DIR}/cmake/no_heap_check.cmake)
endforeach()
