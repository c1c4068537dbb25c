# Model, integrator and NMPC tests; the strict-flags compile check of every core header.
get_target_property(NMPCM_CORE_INCLUDE nmpcm_core INTERFACE_INCLUDE_DIRECTORIES)
add_executable(test_core_model ${CMAKE_CURRENT_LIST_DIR}/test_model.cpp)
target_include_directories(test_core_model PRIVATE ${NMPCM_CORE_INCLUDE})
target_link_libraries(test_core_model PRIVATE GTest::gtest_main)
target_compile_options(test_core_model PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_core_model PROPERTIES LABELS "unit")

add_executable(test_core_nmpc ${CMAKE_CURRENT_LIST_DIR}/test_nmpc.cpp)
target_include_directories(test_core_nmpc PRIVATE ${NMPCM_CORE_INCLUDE})
target_link_libraries(test_core_nmpc PRIVATE GTest::gtest_main)
target_compile_options(test_core_nmpc PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_core_nmpc PROPERTIES LABELS "unit" DISCOVERY_TIMEOUT 30)

# Every core template instantiated for float and double under nmpcm_strict (the flags of
# the firmware), plus a run where malloc/new abort: the core never touches the heap.
add_executable(test_core_strict ${CMAKE_CURRENT_LIST_DIR}/test_core_strict.cpp)
target_link_libraries(test_core_strict PRIVATE nmpcm_core)
add_test(NAME core.strict_no_heap COMMAND test_core_strict)
set_tests_properties(core.strict_no_heap PROPERTIES LABELS "unit")

# Golden closed-loop trajectories (every tick's u bit for bit, tests/core/golden/);
# NMPCM_REGENERATE_GOLDEN=1 rewrites them (see the test's header).
add_executable(test_core_golden ${CMAKE_CURRENT_LIST_DIR}/test_golden.cpp)
target_include_directories(test_core_golden PRIVATE ${NMPCM_CORE_INCLUDE})
target_link_libraries(test_core_golden PRIVATE GTest::gtest_main)
target_compile_options(test_core_golden PRIVATE ${NMPCM_HOST_WARNINGS})
target_compile_definitions(test_core_golden PRIVATE NMPCM_GOLDEN_DIR="${CMAKE_CURRENT_LIST_DIR}/golden")
gtest_discover_tests(test_core_golden PROPERTIES LABELS "unit")
