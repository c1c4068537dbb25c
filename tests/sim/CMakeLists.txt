# Tests of sim/: plant physics and signs, motor model, scenarios, sensors, rendering.
nmpcm_add_test(test_sim LABEL unit
  SOURCES test_plant.cpp test_scenario.cpp test_sensors.cpp test_trajectory.cpp
  LIBS nmpcm::sim)

# Rendering needs EGL (Mesa surfaceless) and ffmpeg; skipped with the reason when EGL cannot start.
# Label "render", not "unit": software GL takes seconds and Mesa's allocations are not ours to
# leak-check under ASan.
nmpcm_add_test(test_sim_render LABEL render
  SOURCES test_render.cpp
  LIBS nmpcm::sim
  TEST_FILTER "-RenderNoEgl.*"
  ENVIRONMENT "EGL_PLATFORM=surfaceless")
# The no-GL path: glvnd finds no EGL vendor, as on a machine without Mesa's EGL.
nmpcm_add_command_test(sim_render_no_egl LABEL unit
  COMMAND test_sim_render --gtest_filter=RenderNoEgl.*
  DEPENDS test_sim_render
  ENVIRONMENT "NMPCM_TEST_NO_EGL=1;__EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent/egl_vendor.json")
