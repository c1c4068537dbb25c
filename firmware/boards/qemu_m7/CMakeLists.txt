# Bare metal for QEMU's mps2-an500 (Cortex-M7). Cross build only.
#  - nmpcm_qemu_m7_bsp: startup, vector table, SysTick, UART, semihosting
#  - nmpcm-m7-tests.elf: the target test runner (sources in tests/m7/target)
#  - nmpcm-m7-bench-N<h>-S<s>-<precision>.elf: closed-loop RTI benchmark
#  - nmpcm-m7-firmware.elf: the App speaking the protocol on UART0
enable_language(ASM)

add_library(nmpcm_qemu_m7_bsp OBJECT
  src/startup.cpp src/timing.cpp src/uart.cpp src/semihosting.cpp)
target_include_directories(nmpcm_qemu_m7_bsp PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
nmpcm_strict(nmpcm_qemu_m7_bsp)

set(NMPCM_QEMU_M7_LD ${CMAKE_CURRENT_SOURCE_DIR}/mps2_an500.ld)

# nmpcm_qemu_m7_image(name SOURCES ... [RAM_BUDGET b] [FLASH_BUDGET b]
#                     [STACK_BYTES b] [LIBS ...]): one linked image, bin/<name>.elf.
function(nmpcm_qemu_m7_image name)
  cmake_parse_arguments(ARG "" "RAM_BUDGET;FLASH_BUDGET;STACK_BYTES" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  set_target_properties(${name} PROPERTIES SUFFIX ".elf" LINK_DEPENDS ${NMPCM_QEMU_M7_LD})
  target_link_libraries(${name} PRIVATE nmpcm_qemu_m7_bsp ${ARG_LIBS})
  if(NOT ARG_STACK_BYTES)
    set(ARG_STACK_BYTES 32768)
  endif()
  target_link_options(${name} PRIVATE
    -T${NMPCM_QEMU_M7_LD} -nostartfiles --specs=nano.specs --specs=nosys.specs
    -Wl,--defsym=__stack_size=${ARG_STACK_BYTES}
    -Wl,-Map=$<TARGET_FILE:${name}>.map -Wl,--print-memory-usage)
  nmpcm_strict(${name})
  nmpcm_m7_size(${name} RAM_BUDGET ${ARG_RAM_BUDGET} FLASH_BUDGET ${ARG_FLASH_BUDGET}
    STACK_BYTES ${ARG_STACK_BYTES})
  nmpcm_no_heap(${name})
endfunction()

# ---- Target test runner -----------------------------------------------------
set(_tt ${PROJECT_SOURCE_DIR}/tests/m7/target)
file(GLOB _tt_sources CONFIGURE_DEPENDS ${_tt}/test_*.cpp)
nmpcm_qemu_m7_image(nmpcm-m7-tests
  SOURCES ${_tt}/runner.cpp ${_tt}/calibration_loop.S ${_tt_sources}
  LIBS nmpcm::core nmpcm::protocol
  RAM_BUDGET 262144 FLASH_BUDGET 1048576)
target_include_directories(nmpcm-m7-tests PRIVATE ${_tt})

# ---- Closed-loop RTI benchmark images -----------------------------------------
# One image per "N:steps:precision[:layout]" entry (layout: paper = NMPC-PID, the
# default; full = full-state NMPC; paper-traj, full-traj = the same on the figure eight as a
# smooth RefPoint preview): bin/nmpcm-m7-bench-N<N>-S<steps>-<precision>[-<layout>].elf.
# scripts/bench_m7.sh runs them and builds the ones it selects on demand (it reads the list
# bench-images.txt written here); the set is a horizon sweep at 5 RK4 steps (the paper's), a
# step sweep at N = 10, double precision at a few horizons, the full-state layout, and both
# layouts at N = 10 on the figure eight (the per-stage references' cost).
# Only the images the tests run (NMPCM_M7_BENCH_TESTED) are part of `all`.
set(NMPCM_M7_BENCH_CONFIGS
  "4:5:float;6:5:float;8:5:float;10:5:float;12:5:float;14:5:float;16:5:float;18:5:float;20:5:float;10:1:float;10:3:float;10:7:float;10:9:float;4:5:double;10:5:double;16:5:double;20:5:double;10:5:float:full;20:5:float:full;10:5:float:paper-traj;10:5:float:full-traj"
  CACHE STRING "Benchmark images: N:steps:precision[:layout] entries")
set(NMPCM_M7_BENCH_TESTED "10:5:float;4:5:float")
set(_bench_list "")
foreach(cfg IN LISTS NMPCM_M7_BENCH_CONFIGS)
  string(REPLACE ":" ";" parts "${cfg}")
  list(LENGTH parts nparts)
  list(GET parts 0 bn)
  list(GET parts 1 bs)
  list(GET parts 2 bp)
  set(bl paper)
  if(nparts GREATER 3)
    list(GET parts 3 bl)
  endif()
  set(bname nmpcm-m7-bench-N${bn}-S${bs}-${bp})
  if(NOT bl STREQUAL "paper")
    set(bname ${bname}-${bl})
  endif()
  nmpcm_qemu_m7_image(${bname}
    SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_rti.cpp
    LIBS nmpcm::core
    RAM_BUDGET 524288 FLASH_BUDGET 1048576)
  if(NOT cfg IN_LIST NMPCM_M7_BENCH_TESTED)
    set_target_properties(${bname} PROPERTIES EXCLUDE_FROM_ALL ON)
  endif()
  set(_dbl 0)
  if(bp STREQUAL "double")
    set(_dbl 1)
  endif()
  set(_full 0)
  if(bl MATCHES "^full")
    set(_full 1)
  endif()
  set(_traj 0)
  if(bl MATCHES "-traj$")
    set(_traj 1)
  endif()
  target_compile_definitions(${bname} PRIVATE NMPCM_BENCH_HORIZON=${bn} NMPCM_BENCH_STEPS=${bs}
    NMPCM_BENCH_DOUBLE=${_dbl} NMPCM_BENCH_FULL=${_full} NMPCM_BENCH_TRAJ=${_traj})
  string(APPEND _bench_list "${bname} ${bn} ${bs} ${bp} ${bl}\n")
endforeach()
file(WRITE ${CMAKE_BINARY_DIR}/bench-images.txt "${_bench_list}")

# ---- Full firmware: the App over the qemu_m7 Board, protocol on UART0 ----------
# NMPC sized by the App (NMPCM_MAX_HORIZON, default 20). RAM: 96 kB in all, the main
# stack sized from its measured high-water mark, and a static RAM (.data+.bss) budget of
# the rest, so the size report fails the build when the image outgrows it (budgets.cmake).
include(${CMAKE_CURRENT_SOURCE_DIR}/budgets.cmake)
nmpcm_qemu_m7_image(nmpcm-m7-firmware
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/firmware/main.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/qemu_board.cpp
  LIBS nmpcm::app
  STACK_BYTES ${NMPCM_M7_FIRMWARE_STACK_BYTES}
  RAM_BUDGET ${NMPCM_M7_FIRMWARE_RAM_BUDGET} FLASH_BUDGET 1048576)
