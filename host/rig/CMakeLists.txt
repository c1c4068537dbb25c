# nmpcm_rig: recorder (LCM log), report, lockstep session, replay.
# The recorder and report (nmpcm_rig_log) need only the LCM types; the session needs the
# simulator, the protocol, a link (host/link, or the in-process host board) and the IPOPT
# baseline (--controller nmpc-ipopt).
add_library(nmpcm_rig_log STATIC src/recorder.cpp src/report.cpp src/compare.cpp src/latency_report.cpp
  src/reliability_report.cpp)
add_library(nmpcm::rig_log ALIAS nmpcm_rig_log)
target_include_directories(nmpcm_rig_log PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nmpcm_rig_log PUBLIC nmpcm_lcmtypes nmpcm::metrics nmpcm::protocol)
target_compile_options(nmpcm_rig_log PRIVATE ${NMPCM_HOST_WARNINGS})
# report.cpp: the controller model's mass, g and input bounds (core/quad_params.hpp, a plain
# struct).
target_link_libraries(nmpcm_rig_log PRIVATE nmpcm::core)
target_compile_definitions(nmpcm_rig_log PRIVATE
  NMPCM_REPORT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plot/nmpcm_report.py")

add_library(nmpcm_rig STATIC src/session.cpp src/session_options.cpp src/session_log.cpp src/link_supervisor.cpp
  src/realtime.cpp src/timing.cpp src/emulated_transport.cpp src/host_controller.cpp src/replay.cpp
  src/reliability.cpp src/interrupt.cpp src/log_check.cpp src/failsafe_latency.cpp
  src/kworker_boost.cpp)
add_library(nmpcm::rig ALIAS nmpcm_rig)
target_link_libraries(nmpcm_rig PUBLIC nmpcm::rig_log nmpcm::sim nmpcm::link nmpcm::faults
  PRIVATE nmpcm::board_host nmpcm::ipopt)
# The manifests' source_version is nmpcm::app::kBuildId (the tree, taken at every build).
target_link_libraries(nmpcm_rig PRIVATE nmpcm::app)
target_compile_options(nmpcm_rig PRIVATE ${NMPCM_HOST_WARNINGS})
