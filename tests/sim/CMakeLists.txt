# Tests of sim/: plant physics and signs, motor model, scenarios, sensors, rendering.
add_executable(test_sim test_plant.cpp test_scenario.cpp test_sensors.cpp)
target_link_libraries(test_sim PRIVATE nmpcm_sim GTest::gtest_main)
target_include_directories(test_sim PRIVATE ${PROJECT_SOURCE_DIR}/firmware/core/include)
target_compile_options(test_sim PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_sim PROPERTIES LABELS "unit")

# Rendering needs EGL (Mesa surfaceless) and ffmpeg; skipped with the reason when EGL cannot start.
# Label "render", not "unit": software GL takes seconds and Mesa's allocations are not ours to
# leak-check under ASan.
add_executable(test_sim_render test_render.cpp)
target_link_libraries(test_sim_render PRIVATE nmpcm_sim GTest::gtest_main)
target_compile_options(test_sim_render PRIVATE ${NMPCM_HOST_WARNINGS})
gtest_discover_tests(test_sim_render TEST_FILTER "-RenderNoEgl.*"
  PROPERTIES LABELS "render" ENVIRONMENT "EGL_PLATFORM=surfaceless")
# The no-GL path: glvnd finds no EGL vendor, as on a machine without Mesa's EGL.
add_test(NAME sim_render_no_egl COMMAND test_sim_render --gtest_filter=RenderNoEgl.*)
set_tests_properties(sim_render_no_egl PROPERTIES LABELS "unit"
  ENVIRONMENT "NMPCM_TEST_NO_EGL=1;__EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent/egl_vendor.json")
