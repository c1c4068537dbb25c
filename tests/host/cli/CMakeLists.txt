# nmpcm-rig's command line, run in-process through run_cli().
nmpcm_add_test(test_cli_unit LABEL unit
  SOURCES test_cli.cpp
  LIBS nmpcm::cli
  INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/../rig)

nmpcm_add_test(test_cli_run LABEL closed-loop
  SOURCES test_cli_run.cpp
  LIBS nmpcm::cli
  INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/../rig)

# `nmpcm-rig render` through the executable (EGL surfaceless + ffmpeg); skipped where EGL cannot start.
nmpcm_add_test(test_cli_render LABEL render
  SOURCES test_cli_render.cpp
  LIBS nmpcm::cli
  INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/../rig
  DEFINITIONS NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>"
  DEPENDS nmpcm-rig
  ENVIRONMENT "EGL_PLATFORM=surfaceless")
