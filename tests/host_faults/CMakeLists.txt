# Tests of host/faults: spec parsing, seeded injection, decoder detection of every
# corrupted frame, link events (disconnect, MCU reset) on memory and pty links.
if(NOT TARGET nmpcm_faults)
  return()
endif()
add_executable(test_host_faults test_fault_spec.cpp test_fault_layer.cpp)
target_link_libraries(test_host_faults PRIVATE nmpcm_faults nmpcm_protocol GTest::gtest_main)
target_compile_options(test_host_faults PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_host_faults PROPERTIES LABELS "unit" DISCOVERY_TIMEOUT 30)
