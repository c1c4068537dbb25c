# Strict warnings for the code that runs on the MCU (protocol/, firmware/):
# warnings are errors, no exceptions, no RTTI, no silent float->double.
set(NMPCM_STRICT_WARNINGS
  -Wall -Wextra -Werror -Wshadow -Wdouble-promotion -Wconversion -Wsign-conversion
  -Wcast-align -Wnull-dereference -Wformat=2 -Wundef -Wold-style-cast -Wno-psabi)

# PRIVATE to the compiled target: the flags never leak to the code that links it.
function(nmpcm_strict target)
  get_target_property(type ${target} TYPE)
  if(type STREQUAL "INTERFACE_LIBRARY")
    message(FATAL_ERROR "nmpcm_strict(${target}): header-only targets carry no flags; "
      "apply it to the compiled targets that use them")
  endif()
  target_compile_options(${target} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:${NMPCM_STRICT_WARNINGS}>)
  target_compile_options(${target} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-fno-exceptions -fno-rtti>)
endfunction()

# Host code: warnings on, not fatal (third-party headers are noisy).
set(NMPCM_HOST_WARNINGS -Wall -Wextra)

if(NMPCM_SANITIZE AND NOT CMAKE_CROSSCOMPILING)
  # -O1 -g1 after the build type's flags: what the sanitizers need (line tables for their
  # stack traces, the optimisation ASan recommends) at a fraction of -O2 -g's compile time.
  add_compile_options(-O1 -g1)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# nmpcm_m7_size(target [RAM_BUDGET bytes] [FLASH_BUDGET bytes] [STACK_BYTES bytes]): print
# arm-none-eabi-size after each link and fail the build over budget.
function(nmpcm_m7_size target)
  cmake_parse_arguments(ARG "" "RAM_BUDGET;FLASH_BUDGET;STACK_BYTES" "" ${ARGN})
  if(NOT CMAKE_CROSSCOMPILING)
    return()
  endif()
  if(NOT ARG_RAM_BUDGET)
    set(ARG_RAM_BUDGET 0)
  endif()
  if(NOT ARG_FLASH_BUDGET)
    set(ARG_FLASH_BUDGET 0)
  endif()
  if(NOT ARG_STACK_BYTES)
    set(ARG_STACK_BYTES 0)
  endif()
  add_custom_command(TARGET ${target} POST_BUILD
    COMMAND ${CMAKE_COMMAND} -DSIZE=${CMAKE_SIZE} -DFILE=$<TARGET_FILE:${target}>
      -DRAM_BUDGET=${ARG_RAM_BUDGET} -DFLASH_BUDGET=${ARG_FLASH_BUDGET} -DSTACK_BYTES=${ARG_STACK_BYTES}
      -P ${CMAKE_SOURCE_DIR}/cmake/size_report.cmake
    VERBATIM)
endfunction()

# nmpcm_no_heap(target): after each link (or archive), fail the build when the target defines
# or references an allocator (cmake/no_heap_check.cmake says which symbols).
function(nmpcm_no_heap target)
  add_custom_command(TARGET ${target} POST_BUILD
    COMMAND ${CMAKE_COMMAND} -DNM=${CMAKE_NM} -DFILE=$<TARGET_FILE:${target}>
      -P ${PROJECT_SOURCE_DIR}/cmake/no_heap_check.cmake
    VERBATIM)
endfunction()
