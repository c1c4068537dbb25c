// Replay of recorded runs (`nmpcm-rig replay LOG`):
//  --report  : every figure recomputed from the log alone (compute_report; the
//              same function the run used, so the numbers equal its report.json);
//  --redrive : the recorded SensorFrames fed, in order and at their recorded MCU
//              times, to a controller over any link, open loop, in lockstep; each
//              answer compared with the recorded command;
//  --rerun   : the session of the manifest run again, and its log compared with
//              the old one event for event.
#pragma once

#include <array>
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "nmpcm/link/transport.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/session.hpp"

namespace nmpcm::rig {

struct RedriveOptions {
  std::string mcu = "emulated";  // emulated | pty | qemu | serial:PATH
  link::LinkOptions link;
  double tolerance = 1e-4;  // [rad/s for rotors, N / N m for u] per channel, absolute
  std::chrono::milliseconds command_timeout{2000};
  bool virtual_cycles = false;  // emulated MCU's cycle source (commands never depend on it)
  // Tests: use this transport instead of opening mcu.
  std::function<std::unique_ptr<link::Transport>()> transport_factory;
};

// Difference of one command channel over the redrive.
struct ChannelDiff {
  std::string name;        // rotor_radps_0..3, u_0..3
  double max_abs = 0;      // max |new - recorded|
  double rms = 0;          // sqrt(mean (new - recorded)^2)
  long first_exceed = -1;  // first tick (sensor_seq) where |diff| > tolerance; -1 never
};

struct RedriveResult {
  std::vector<ChannelDiff> channels;  // 8 channels
  long ticks = 0;                     // frames redriven
  long first_exceed = -1;             // first tick over the tolerance on any channel
  bool pass = false;
  std::string firmware_build_id;  // of the controller redriven
};

// Redrives the log's sensor frames; throws SessionError (handshake, timeout, link).
RedriveResult redrive(const RunLog& log, const RedriveOptions& options);

// The report lines of a redrive (one per channel, then PASS/FAIL).
std::string redrive_text(const RedriveResult& r, double tolerance);

// Compares two logs event for event, ignoring the host wall-clock fields
// (timing_t.round_trip_wall_ns / host_solve_wall_ns, session_end_t.wall_s) and the
// manifest's scenario origin (path vs "manifest of ..."). Empty when they match,
// else the first difference for a human.
std::string compare_logs(const std::string& path_a, const std::string& path_b);

}  // namespace nmpcm::rig
