// Failsafe latency after link loss, in MCU time (docs/reliability.md): the time from
// the last valid SensorFrame the MCU received to its safe motor command, over many
// trials, on any link (emulated, pty, qemu, serial). `nmpcm-rig failsafe-latency`
// and scripts/failsafe_latency.sh drive it.
//
// One trial: disarm, arm (Config: pid, truth estimator, the sensor timeout asked for),
// a few valid SensorFrames (each answered armed, rotors spinning), then the link
// loses the sensor data: from then on only probe SensorFrames with no valid data
// (valid = 0), one every probe period. A probe does not feed the sensor timeout but
// is answered with the MCU's state: the first answer flagged failsafe with every
// rotor at 0 gives the latency = its t_rx_us - the last valid frame's t_rx_us, both
// on the MCU's clock. The firmware's own time-driven check (service()) may latch
// earlier, between two probes: the figure is an upper bound, at most one probe
// period (plus the link's turnaround) late. On the emulated MCU the clock is
// virtual: the rig advances it by the probe period before each probe (the MCU's
// main loop runs at that period), and the last valid frame falls at a random
// phase of that grid, so the figures are exact and repeatable for a seed.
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
  std::string mcu = "emulated";      // emulated | pty | qemu | serial:PATH
  link::LinkOptions link;
  int trials = 100;
  uint16_t sensor_timeout_ms = 0;    // Config.sensor_timeout_ms (0 = the firmware's default, 50 ms)
  int64_t probe_us = 250;            // [us] between probes after the loss (MCU time on emulated, wall otherwise)
  int valid_frames = 3;              // valid SensorFrames before each loss
  uint64_t seed = 1;                 // phase of the loss on the emulated MCU's grid
  std::chrono::milliseconds answer_timeout{2000};  // wall time to wait for each answer
  // Tests: use this transport instead of opening mcu.
  std::function<std::unique_ptr<link::Transport>()> transport_factory;
};

struct FailsafeLatencyResult {
  std::string mcu;
  std::string describe;                // the link
  uint16_t sensor_timeout_ms = 0;      // the one in effect (50 when the default was kept)
  int64_t probe_us = 0;
  bool virtual_clock = false;          // emulated: exact MCU-time figures
  std::vector<double> latency_us;      // [us, MCU] one per trial: the first probe answered safe
  std::vector<double> not_yet_us;      // [us, MCU] the probe before it (still armed): the latch came after
  double min_us = 0, p50_us = 0, p99_us = 0, max_us = 0;  // nearest-rank percentiles of latency_us
  double not_yet_p99_us = 0, not_yet_max_us = 0;           // the same of not_yet_us (lower bounds)
  uint64_t probes = 0;                 // probe frames sent in all
  uint64_t restarted_trials = 0;       // real links: trials redone because the host stalled before the loss
};

// Runs the trials. Throws SessionError (session.hpp) naming the trial and what failed.
FailsafeLatencyResult measure_failsafe_latency(const FailsafeLatencyOptions& options);

// One line per figure for a human; and the same as JSON.
std::string failsafe_latency_text(const FailsafeLatencyResult& r, double bound_ms = 50.0);
nlohmann::json failsafe_latency_json(const FailsafeLatencyResult& r, double bound_ms = 50.0);

}  // namespace nmpcm::rig
