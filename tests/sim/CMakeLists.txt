# Tests of sim/: plant physics and signs, motor model, scenarios, sensors, rendering.
add_executable(test_sim test_plant.cpp test_scenario.cpp test_sensors.cpp)
target_link_libraries(test_sim PRIVATE nmpcm_sim GTest::gtest_main)
target_include_directories(test_sim PRIVATE ${PROJECT_SOURCE_DIR}/firmware/core/include)
target_compile_options(test_sim PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_sim PROPERTIES LABELS "unit")
