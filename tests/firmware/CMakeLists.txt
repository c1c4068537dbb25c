# Tests of firmware/app and firmware/boards/host: the App through the real codec
# (EmulatedMcu and a memory board), the EKF, and the nmpcm-mcu-host executable.
# The boards' declared BoardInfo::service_bound_us (constants in their headers; the boards
# themselves are cross-built) for the failsafe's timing tests.
nmpcm_add_test(test_firmware_app LABEL unit
  SOURCES test_app.cpp test_failsafe.cpp test_ekf.cpp test_mcu_host.cpp
  LIBS nmpcm::board_host nmpcm::app util
  INCLUDES
    ${PROJECT_SOURCE_DIR}/firmware/boards/qemu_m7/include
    ${PROJECT_SOURCE_DIR}/firmware/boards/teensy41/include
    ${PROJECT_SOURCE_DIR}/firmware/boards/teensy41/teensyduino/src
  DEFINITIONS NMPCM_MCU_HOST_EXE="$<TARGET_FILE:nmpcm-mcu-host>"
  DEPENDS nmpcm-mcu-host)

# The trajectory upload and the reference preview, against the host's conversion (sim).
nmpcm_add_test(test_firmware_trajectory LABEL unit
  SOURCES test_trajectory_upload.cpp
  LIBS nmpcm::board_host nmpcm::app nmpcm::sim)

# The App flying the core's own model (RK4) through EmulatedMcu: closed loop, no MuJoCo.
nmpcm_add_test(test_firmware_closed_loop LABEL closed-loop
  SOURCES test_closed_loop.cpp
  LIBS nmpcm::board_host nmpcm::app)

# The no-heap check that every link of the App and of the Cortex-M7 images runs
# (nmpcm_no_heap()): the App passes it, and a library that calls malloc and new fails it.
add_library(nmpcm_heap_probe STATIC heap_probe.cpp)
nmpcm_add_command_test(no_heap.app LABEL unit DEPENDS nmpcm_app
  COMMAND ${CMAKE_COMMAND} -DNM=${CMAKE_NM} -DFILE=$<TARGET_FILE:nmpcm_app>
    -P ${PROJECT_SOURCE_DIR}/cmake/no_heap_check.cmake)
nmpcm_add_expected_failure_test(no_heap.check_rejects_allocators LABEL unit
  EXPECT "heap_probe[^ ]*: +U malloc$" DEPENDS nmpcm_heap_probe
  COMMAND ${CMAKE_COMMAND} -DNM=${CMAKE_NM} -DFILE=$<TARGET_FILE:nmpcm_heap_probe>
    -P ${PROJECT_SOURCE_DIR}/cmake/no_heap_check.cmake)

# The Teensyduino glue on the host, over a fake of the core calls it makes.
add_subdirectory(teensyduino)

# The Teensyduino variant built against a real Teensy 4 core with the arm-none-eabi
# toolchain (scripts/check_teensy_core.sh): runs when NMPCM_TEENSY_CORES names a
# checkout of PaulStoffregen/cores (or its teensy4/) at test time, skipped otherwise.
nmpcm_add_command_test(firmware.teensy_core_build LABEL board TIMEOUT 1200 SKIP_RETURN_CODE 77
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/check_teensy_core.sh --from-env)

# The build id every image and manifest carries, taken at each build (cmake/nmpcm_build_id.cmake)
# in a scratch git repository: a new commit, an edit (-dirty), no checkout ("unknown").
nmpcm_add_command_test(firmware.build_id_follows_the_tree LABEL board
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_build_id.sh)

# The EKF along a fast figure eight through the rig's sensor models (sim::SensorSuite).
nmpcm_add_test(test_firmware_ekf_flight LABEL unit
  SOURCES test_ekf_flight.cpp
  LIBS nmpcm::app nmpcm::sim)
