# nmpcm-rig: the rig's command line (CLI11), one file per subcommand (src/cmd_*.cpp).
find_package(CLI11 CONFIG REQUIRED)
add_library(nmpcm_cli STATIC src/cli.cpp src/cli_output.cpp
  src/cmd_run.cpp src/cmd_check.cpp src/cmd_failsafe_latency.cpp src/cmd_list_scenarios.cpp src/cmd_export.cpp
  src/cmd_replay.cpp src/cmd_report.cpp src/cmd_compare.cpp src/cmd_render.cpp src/cmd_wakeup.cpp src/cmd_campaign.cpp)
add_library(nmpcm::cli ALIAS nmpcm_cli)
target_include_directories(nmpcm_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nmpcm_cli PUBLIC nmpcm::rig CLI11::CLI11 PRIVATE nmpcm::campaign)
target_compile_options(nmpcm_cli PRIVATE ${NMPCM_HOST_WARNINGS})

add_executable(nmpcm-rig src/main.cpp)
target_link_libraries(nmpcm-rig PRIVATE nmpcm::cli)
target_compile_options(nmpcm-rig PRIVATE ${NMPCM_HOST_WARNINGS})
install(TARGETS nmpcm-rig RUNTIME DESTINATION bin)
