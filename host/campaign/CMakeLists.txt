# Campaigns: many `nmpcm-rig run`s from a spec (grid, lists, seeded samples), in
# parallel child processes or as a Slurm job array, judged by pass criteria and
# gates, summarised in campaign.{json,md,html} (docs/campaigns.md). The command line is
# `nmpcm-rig campaign` (host/cli/src/cmd_campaign.cpp calls run_campaign_cli()).
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
add_library(nmpcm_campaign STATIC
  src/json_path.cpp
  src/expr.cpp
  src/spec.cpp
  src/runner.cpp
  src/summary.cpp
  src/slurm.cpp
  src/cli.cpp)
add_library(nmpcm::campaign ALIAS nmpcm_campaign)
target_include_directories(nmpcm_campaign PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nmpcm_campaign PUBLIC nlohmann_json::nlohmann_json PRIVATE nmpcm::sim CLI11::CLI11)
target_compile_options(nmpcm_campaign PRIVATE ${NMPCM_HOST_WARNINGS})
# The rig's path is only a default (--rig, $NMPCM_RIG and a nmpcm-rig beside the program come first),
# so this adds no build dependency and nmpcm-rig itself may link this library.
target_compile_definitions(nmpcm_campaign PRIVATE
  NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>"
  NMPCM_CAMPAIGN_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plot/nmpcm_campaign.py")
