# nmpcm-rig: the rig's command line (CLI11). Built when the session library is.
find_package(CLI11 CONFIG REQUIRED)
if(TARGET nmpcm_rig)
  add_library(nmpcm_cli STATIC src/cli.cpp src/cli_output.cpp
    src/cmd_run.cpp src/cmd_check.cpp src/cmd_failsafe_latency.cpp src/cmd_list_scenarios.cpp src/cmd_export.cpp
    src/cmd_replay.cpp src/cmd_report.cpp src/cmd_compare.cpp src/cmd_render.cpp src/cmd_wakeup.cpp)
  target_include_directories(nmpcm_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(nmpcm_cli PUBLIC nmpcm_rig CLI11::CLI11)
  target_compile_options(nmpcm_cli PRIVATE ${NMPCM_HOST_WARNINGS})

  add_executable(nmpcm-rig src/main.cpp)
  target_link_libraries(nmpcm-rig PRIVATE nmpcm_cli)
  target_compile_options(nmpcm-rig PRIVATE ${NMPCM_HOST_WARNINGS})
  install(TARGETS nmpcm-rig RUNTIME DESTINATION bin)
endif()
