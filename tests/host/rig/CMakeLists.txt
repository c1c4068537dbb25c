# The rig: recording, reports and session error paths (unit), and closed-loop
# sessions on the in-process emulated MCU.
find_program(NMPCM_LCM_LOGPLAYER lcm-logplayer REQUIRED)
nmpcm_add_test(test_rig_unit LABEL unit
  SOURCES test_recorder.cpp test_session_errors.cpp test_timing.cpp test_kworker_boost.cpp
  LIBS nmpcm::rig
  INCLUDES ${PROJECT_SOURCE_DIR}/firmware/boards/host/include
  DEFINITIONS NMPCM_LCM_LOGPLAYER="${NMPCM_LCM_LOGPLAYER}")

nmpcm_add_test(test_rig_closed_loop LABEL closed-loop
  SOURCES test_closed_loop.cpp test_replay.cpp test_report_plots.cpp test_trajectory_metrics.cpp
  LIBS nmpcm::rig
  # `nmpcm-rig replay --report` on a figure8 run (test_trajectory_metrics.cpp)
  DEFINITIONS NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>"
  DEPENDS nmpcm-rig)

# Reliability: sessions under link faults, the timeout policy (docs/reliability.md); Ctrl-C,
# SIGKILL and `check` on the real executable; MCU reset over pty. The host boards' failsafe
# margins (emulated_mcu.hpp constants) for test_failsafe_latency.cpp.
nmpcm_add_test(test_rig_reliability LABEL closed-loop
  SOURCES test_reliability.cpp test_mcu_reset.cpp test_failsafe_latency.cpp test_reconnect.cpp
    test_reliability_process.cpp
  LIBS nmpcm::rig
  INCLUDES ${PROJECT_SOURCE_DIR}/firmware/boards/host/include
  DEFINITIONS NMPCM_RIG_EXE="$<TARGET_FILE:nmpcm-rig>"
    NMPCM_MCU_HOST_EXE="$<TARGET_FILE:nmpcm-mcu-host>"
  DEPENDS nmpcm-rig nmpcm-mcu-host)

# Trajectory upload through the rig: emulated, after an MCU reset, over the pty.
nmpcm_add_test(test_rig_trajectory LABEL closed-loop
  SOURCES test_trajectory_rig.cpp
  LIBS nmpcm::rig
  DEFINITIONS NMPCM_MCU_HOST_EXE="$<TARGET_FILE:nmpcm-mcu-host>"
  DEPENDS nmpcm-mcu-host)

# Sessions over the pseudo-terminal link to the firmware's host board: lockstep
# with a slow host, realtime mode and the latency accounting.
nmpcm_add_test(test_rig_realtime LABEL closed-loop
  SOURCES test_realtime.cpp
  LIBS nmpcm::rig
  DEFINITIONS NMPCM_MCU_HOST_EXE="$<TARGET_FILE:nmpcm-mcu-host>"
  DEPENDS nmpcm-mcu-host)

# Soak, bounded: scripts/soak.sh for 20 s (real-time paper-step over pty, RSS and
# fds of the rig and its MCU child sampled from /proc; fails on fd growth). The
# 1-hour run is by hand (docs/reliability.md).
nmpcm_add_command_test(soak_short LABEL closed-loop TIMEOUT 90
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/soak.sh --duration 20 --interval 1 --out ${CMAKE_BINARY_DIR}/soak/short
  ENVIRONMENT "NMPCM_RIG=$<TARGET_FILE:nmpcm-rig>"
  DEPENDS nmpcm-rig nmpcm-mcu-host)
