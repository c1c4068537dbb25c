# The firmware on the host: nmpcm_board_host (EmulatedMcu, for the rig's in-process
# MCU) and nmpcm-mcu-host (the App over stdin/stdout or a pty/tty).
add_library(nmpcm_board_host STATIC src/emulated_mcu.cpp)
target_include_directories(nmpcm_board_host PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
add_library(nmpcm::board_host ALIAS nmpcm_board_host)
target_link_libraries(nmpcm_board_host PRIVATE nmpcm::app)
target_compile_options(nmpcm_board_host PRIVATE ${NMPCM_HOST_WARNINGS})

find_package(CLI11 CONFIG REQUIRED)
add_executable(nmpcm-mcu-host src/mcu_host_main.cpp)
target_link_libraries(nmpcm-mcu-host PRIVATE nmpcm::app CLI11::CLI11)
target_include_directories(nmpcm-mcu-host PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_options(nmpcm-mcu-host PRIVATE ${NMPCM_HOST_WARNINGS})

# Host figures of the App's tick (prints a table; not a test): built on demand,
# `cmake --build build --target nmpcm-app-bench` (or the `benchmarks` target).
add_executable(nmpcm-app-bench EXCLUDE_FROM_ALL bench/app_tick_bench.cpp)
target_link_libraries(nmpcm-app-bench PRIVATE nmpcm::board_host nmpcm::protocol nmpcm::core CLI11::CLI11)
target_compile_options(nmpcm-app-bench PRIVATE ${NMPCM_HOST_WARNINGS})

# The EKF's instructions per frame at given flow / range delays (callgrind; see the source).
add_executable(nmpcm-ekf-bench EXCLUDE_FROM_ALL bench/ekf_frame_bench.cpp)
target_link_libraries(nmpcm-ekf-bench PRIVATE nmpcm::app)
target_compile_options(nmpcm-ekf-bench PRIVATE ${NMPCM_HOST_WARNINGS})
