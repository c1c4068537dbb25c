# CascadedPid and Mixer tests.
get_target_property(NMPCM_CORE_INCLUDE nmpcm_core INTERFACE_INCLUDE_DIRECTORIES)
add_executable(test_core_pid ${CMAKE_CURRENT_LIST_DIR}/test_pid.cpp)
target_include_directories(test_core_pid PRIVATE ${NMPCM_CORE_INCLUDE})
target_link_libraries(test_core_pid PRIVATE GTest::gtest_main)
target_compile_options(test_core_pid PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_core_pid PROPERTIES LABELS "unit")
