# nmpcm_rig: recorder (LCM log), report, lockstep session, replay.
# The recorder and report need only the LCM types; the session needs the
# simulator, the protocol and a link (host/link, or the in-process host board).
add_library(nmpcm_rig_log STATIC src/recorder.cpp src/report.cpp src/compare.cpp src/latency_report.cpp
  src/reliability_report.cpp)
target_include_directories(nmpcm_rig_log PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nmpcm_rig_log PUBLIC nmpcm_lcmtypes nmpcm_metrics nmpcm_protocol)
target_compile_options(nmpcm_rig_log PRIVATE ${NMPCM_HOST_WARNINGS})
# report.cpp: the controller model's mass, g and input bounds (core/quad_params.hpp, a plain
# struct); the include path only, not nmpcm_core's core FP flags.
target_include_directories(nmpcm_rig_log PRIVATE $<TARGET_PROPERTY:nmpcm_core,INTERFACE_INCLUDE_DIRECTORIES>)
target_compile_definitions(nmpcm_rig_log PRIVATE
  NMPCM_REPORT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plot/nmpcm_report.py")

if(TARGET nmpcm_sim AND TARGET nmpcm_link AND TARGET nmpcm_faults)
  add_library(nmpcm_rig STATIC src/session.cpp src/session_options.cpp src/session_log.cpp src/link_supervisor.cpp
    src/realtime.cpp src/timing.cpp src/emulated_transport.cpp src/host_controller.cpp src/replay.cpp
    src/reliability.cpp src/interrupt.cpp src/log_check.cpp src/failsafe_latency.cpp)
  target_link_libraries(nmpcm_rig PUBLIC nmpcm_rig_log nmpcm_sim nmpcm_link nmpcm_faults)
  target_compile_definitions(nmpcm_rig PRIVATE NMPCM_SOURCE_VERSION="${NMPCM_GIT_DESCRIBE}")
  if(TARGET nmpcm_board_host)
    target_link_libraries(nmpcm_rig PRIVATE nmpcm_board_host)
    target_compile_definitions(nmpcm_rig PRIVATE NMPCM_RIG_HAVE_BOARD_HOST=1)
  else()
    target_compile_definitions(nmpcm_rig PRIVATE NMPCM_RIG_HAVE_BOARD_HOST=0)
  endif()
  if(TARGET nmpcm_ipopt)
    target_link_libraries(nmpcm_rig PRIVATE nmpcm_ipopt)
    target_compile_definitions(nmpcm_rig PRIVATE NMPCM_RIG_HAVE_IPOPT=1)
  else()
    target_compile_definitions(nmpcm_rig PRIVATE NMPCM_RIG_HAVE_IPOPT=0)
  endif()
  target_compile_options(nmpcm_rig PRIVATE ${NMPCM_HOST_WARNINGS})
else()
  message(STATUS "host/rig: nmpcm_sim or nmpcm_link missing; building the recorder/report only (no sessions)")
endif()
