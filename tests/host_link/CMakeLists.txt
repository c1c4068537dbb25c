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
