# The rig: recording, reports and session error paths (unit), and closed-loop
# sessions on the in-process emulated MCU (when the firmware host board exists).
if(TARGET nmpcm_rig)
  add_executable(test_rig_unit test_recorder.cpp test_session_errors.cpp test_timing.cpp)
  target_link_libraries(test_rig_unit PRIVATE nmpcm_rig GTest::gtest_main)
  target_compile_options(test_rig_unit PRIVATE ${NMPCM_HOST_WARNINGS})
  find_program(NMPCM_LCM_LOGPLAYER lcm-logplayer)
  if(NMPCM_LCM_LOGPLAYER)
    target_compile_definitions(test_rig_unit PRIVATE NMPCM_LCM_LOGPLAYER="${NMPCM_LCM_LOGPLAYER}")
  endif()
  gtest_discover_tests(test_rig_unit PROPERTIES LABELS "unit" DISCOVERY_TIMEOUT 30)

  if(TARGET nmpcm_board_host)
    add_executable(test_rig_closed_loop test_closed_loop.cpp test_replay.cpp test_report_plots.cpp
      test_trajectory_metrics.cpp)
    target_link_libraries(test_rig_closed_loop PRIVATE nmpcm_rig GTest::gtest_main)
    target_compile_options(test_rig_closed_loop PRIVATE ${NMPCM_HOST_WARNINGS})
    if(TARGET nmpcm-rig)  # `nmpcm-rig replay --report` on a figure8 run (test_trajectory_metrics.cpp)
      target_compile_definitions(test_rig_closed_loop PRIVATE NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>")
      add_dependencies(test_rig_closed_loop nmpcm-rig)
    endif()
    gtest_discover_tests(test_rig_closed_loop PROPERTIES LABELS "closed-loop" TIMEOUT 120 DISCOVERY_TIMEOUT 30)

    # Reliability: sessions under link faults, the timeout policy (docs/reliability.md).
    add_executable(test_rig_reliability test_reliability.cpp test_mcu_reset.cpp test_failsafe_latency.cpp test_reconnect.cpp)
    target_link_libraries(test_rig_reliability PRIVATE nmpcm_rig GTest::gtest_main)
    # The host boards' failsafe margins (emulated_mcu.hpp constants) for test_failsafe_latency.cpp.
    target_include_directories(test_rig_reliability PRIVATE ${PROJECT_SOURCE_DIR}/firmware/boards/host/include)
    if(TARGET nmpcm-rig)  # Ctrl-C, SIGKILL and `check` on the real executable
      target_sources(test_rig_reliability PRIVATE test_reliability_process.cpp)
      target_compile_definitions(test_rig_reliability PRIVATE NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>")
      add_dependencies(test_rig_reliability nmpcm-rig)
    endif()
    if(TARGET nmpcm-mcu-host)  # MCU reset over pty (test_mcu_reset.cpp)
      target_compile_definitions(test_rig_reliability PRIVATE NMPCM_MCU_HOST_EXE="$<TARGET_FILE:nmpcm-mcu-host>")
      add_dependencies(test_rig_reliability nmpcm-mcu-host)
    endif()
    target_compile_options(test_rig_reliability PRIVATE ${NMPCM_HOST_WARNINGS})
    gtest_discover_tests(test_rig_reliability PROPERTIES LABELS "closed-loop" TIMEOUT 120 DISCOVERY_TIMEOUT 30)
  endif()
endif()

# Sessions over the pseudo-terminal link to the firmware's host board: lockstep
# with a slow host, realtime mode and the latency accounting.
if(TARGET nmpcm_rig AND TARGET nmpcm-mcu-host)
  add_executable(test_rig_realtime test_realtime.cpp)
  target_link_libraries(test_rig_realtime PRIVATE nmpcm_rig GTest::gtest_main)
  target_compile_options(test_rig_realtime PRIVATE ${NMPCM_HOST_WARNINGS})
  target_compile_definitions(test_rig_realtime PRIVATE NMPCM_MCU_HOST_EXE="$<TARGET_FILE:nmpcm-mcu-host>")
  add_dependencies(test_rig_realtime nmpcm-mcu-host)
  gtest_discover_tests(test_rig_realtime PROPERTIES LABELS "closed-loop" TIMEOUT 120 DISCOVERY_TIMEOUT 30)
endif()

# Soak, bounded: scripts/soak.sh for 20 s (real-time paper-step over pty, RSS and
# fds of the rig and its MCU child sampled from /proc; fails on fd growth). The
# 1-hour run is by hand (docs/reliability.md).
if(TARGET nmpcm-rig AND TARGET nmpcm-mcu-host)
  add_test(NAME soak_short
    COMMAND ${PROJECT_SOURCE_DIR}/scripts/soak.sh --duration 20 --interval 1 --out ${CMAKE_BINARY_DIR}/soak/short)
  set_tests_properties(soak_short PROPERTIES LABELS "closed-loop" TIMEOUT 90
    ENVIRONMENT "NMPCM_RIG=$<TARGET_FILE:nmpcm-rig>")
endif()
