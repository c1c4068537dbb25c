// Failsafe latency after link loss, in MCU time (docs/reliability.md): the time from
// the last valid SensorFrame the MCU received to its safe motor command, over many
// trials, on any link (emulated, pty, qemu, serial). `nmpcm-rig failsafe-latency`
// and scripts/failsafe_latency.sh drive it.
//
// One trial: disarm, arm (Config: pid, truth estimator, the sensor timeout asked for),
// a few valid SensorFrames (each answered armed, rotors spinning), then the link
// loses the sensor data: from then on only probe SensorFrames with no valid data
// (valid = 0), one every probe period, until one is answered flagged failsafe with
// every rotor at 0; then the rig waits for the next Status. The latency is what the
// firmware measured and reports there: Status.failsafe_us (the MCU time it set the
// motors to the safe command) - Status.last_sensor_us (the MCU time of the last valid
// SensorFrame, checked against the last valid frame's MotorCommand.t_rx_us). The
// probes bracket the latch on the same clock, a consistency check of those figures:
// the probe before the safe one was received before the latch, the safe one was sent
// after it. On the emulated MCU the clock is virtual: the rig advances it by the probe
// period before each probe and the last valid frame falls at a random phase of that
// grid (seeded); EmulatedMcu runs the App at its deadline, so the figures are exact.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "nmpcm/link/transport.hpp"

namespace nmpcm::rig {

struct FailsafeLatencyOptions {
  std::string mcu = "emulated";  // emulated | pty | qemu | serial:PATH
  link::LinkOptions link;
  int trials = 100;
  uint16_t sensor_timeout_ms = 0;  // Config.sensor_timeout_ms (0 = the firmware's default, 50 ms)
  int64_t probe_us =
      250;  // [us] between probes after the loss (MCU time on emulated, wall otherwise)
  int valid_frames = 3;                            // valid SensorFrames before each loss
  uint64_t seed = 1;                               // phase of the loss on the emulated MCU's grid
  std::chrono::milliseconds answer_timeout{2000};  // wall time to wait for each answer
  // Real links: SCHED_FIFO + mlockall + CPU pinning for the rig and, on pty, SCHED_FIFO for
  // nmpcm-mcu-host too (RealtimeGuard, realtime.hpp; never required, what was in effect is
  // reported). Off by default: the figure then includes this host's scheduling.
  bool rt_priority = false;
  // Tests: use this transport instead of opening mcu.
  std::function<std::unique_ptr<link::Transport>()> transport_factory;
};

struct FailsafeLatencyResult {
  std::string mcu;
  std::string describe;            // the link
  uint16_t sensor_timeout_ms = 0;  // the one in effect (50 when the default was kept)
  int64_t probe_us = 0;
  bool virtual_clock = false;  // emulated: exact MCU-time figures
  std::vector<double>
      latency_us;  // [us, MCU] one per trial: Status.failsafe_us - Status.last_sensor_us
  std::vector<double> probe_safe_us;  // [us, MCU] the first probe answered safe: its t_tx_us - the
                                      // last valid t_rx_us
  std::vector<double>
      not_yet_us;  // [us, MCU] the probe before it (still armed): its t_rx_us - the same
  double min_us = 0, p50_us = 0, p99_us = 0, max_us = 0;  // nearest-rank percentiles of latency_us
  double probe_safe_p50_us = 0, probe_safe_p99_us = 0, probe_safe_max_us = 0;  // of probe_safe_us
  double not_yet_p99_us = 0, not_yet_max_us = 0;  // the same of not_yet_us (lower bounds)
  uint64_t probes = 0;                            // probe frames sent in all
  uint64_t restarted_trials =
      0;              // real links: trials redone because the host stalled before the loss
  nlohmann::json rt;  // RealtimeGuard::to_json() when rt_priority was asked for, else null
};

// Runs the trials. Throws SessionError (session.hpp) naming the trial and what failed.
FailsafeLatencyResult measure_failsafe_latency(const FailsafeLatencyOptions& options);

// One line per figure for a human; and the same as JSON.
std::string failsafe_latency_text(const FailsafeLatencyResult& r, double bound_ms = 50.0);
nlohmann::json failsafe_latency_json(const FailsafeLatencyResult& r, double bound_ms = 50.0);

}  // namespace nmpcm::rig
