cmake_minimum_required(VERSION 3.25)
project(nmpcm_hil VERSION 0.1.0 LANGUAGES C CXX)

# One project, two configurations:
#  - host (default): protocol, firmware core/app and host board, sim, rig, tests;
#    it also drives the Cortex-M7 cross build below as an external project.
#  - cross (CMAKE_TOOLCHAIN_FILE=cmake/toolchain-arm-none-eabi.cmake): protocol,
#    firmware core/app and the bare-metal boards only.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)

option(NMPCM_BUILD_M7 "Also cross-build the Cortex-M7 firmware (external project in build/m7)" ON)
option(NMPCM_SANITIZE "Build host code with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)

include(NmpcmFlags)   # nmpcm_strict(target), sanitizer setup

if(CMAKE_CROSSCOMPILING)
  add_subdirectory(protocol)
  add_subdirectory(firmware)
  return()
endif()

enable_testing()
include(NmpcmTesting)  # nmpcm_add_test(), nmpcm_add_command_test(), per-label build targets
add_subdirectory(protocol)
add_subdirectory(firmware)
add_subdirectory(sim)
add_subdirectory(host)

# Benchmarks no test runs are built on demand (their scripts build them): `cmake --build build
# --target benchmarks` builds every one.
add_custom_target(benchmarks)
add_dependencies(benchmarks nmpcm-bench nmpcm-app-bench nmpcm-ekf-bench bench_sim)

if(NMPCM_BUILD_M7)
  include(ExternalProject)
  ExternalProject_Add(firmware_m7
    SOURCE_DIR ${CMAKE_CURRENT_SOURCE_DIR}
    BINARY_DIR ${CMAKE_BINARY_DIR}/m7
    CMAKE_GENERATOR Ninja
    CMAKE_ARGS
      -DCMAKE_TOOLCHAIN_FILE=${CMAKE_CURRENT_SOURCE_DIR}/cmake/toolchain-arm-none-eabi.cmake
      -DCMAKE_BUILD_TYPE=Release
    INSTALL_COMMAND ""
    BUILD_ALWAYS ON
    USES_TERMINAL_BUILD ON)
endif()
# Where the host tests find the Cortex-M7 images (the cross build above, or one made by hand).
set(NMPCM_M7_BIN_DIR ${CMAKE_BINARY_DIR}/m7/bin)

add_subdirectory(tests)
nmpcm_add_test_label_targets()
