# Tests mirror the source tree: tests/<part>/... tests <part>/... (tests/core: firmware/core,
# tests/firmware: firmware/app and the boards, tests/m7: the Cortex-M7 images under QEMU).
# Every test is registered through nmpcm_add_test() / nmpcm_add_command_test()
# (cmake/NmpcmTesting.cmake), which labels it; the labels are listed there.
find_package(GTest REQUIRED)
add_subdirectory(protocol)
add_subdirectory(fuzz)
add_subdirectory(core)
add_subdirectory(firmware)
add_subdirectory(sim)
add_subdirectory(host)
add_subdirectory(m7)

# The tree's C++ sources are clang-formatted (.clang-format at the top).
nmpcm_add_command_test(format_check LABEL unit
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/check_format.sh)
