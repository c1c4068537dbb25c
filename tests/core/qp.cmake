# DenseQp tests. The tests take the core's include path without its strict flags (gtest
# macros are not -Wconversion clean); test_core_strict compiles the headers with them.
get_target_property(NMPCM_CORE_INCLUDE nmpcm_core INTERFACE_INCLUDE_DIRECTORIES)
find_package(Eigen3 REQUIRED NO_MODULE)
add_executable(test_core_qp ${CMAKE_CURRENT_LIST_DIR}/test_qp.cpp)
target_include_directories(test_core_qp PRIVATE ${NMPCM_CORE_INCLUDE})
target_link_libraries(test_core_qp PRIVATE Eigen3::Eigen GTest::gtest_main)
target_compile_options(test_core_qp PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_core_qp PROPERTIES LABELS "unit")

# The vector kernels' compiled forms against their portable reference forms, bit for bit.
add_executable(test_core_kernels ${CMAKE_CURRENT_LIST_DIR}/test_kernels.cpp)
target_include_directories(test_core_kernels PRIVATE ${NMPCM_CORE_INCLUDE})
target_link_libraries(test_core_kernels PRIVATE GTest::gtest_main)
target_compile_options(test_core_kernels PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_core_kernels PROPERTIES LABELS "unit")
