// The options of one rig session, typed: the command line (host/cli) parses each
// option's text once into these types; run_session() takes them as they are and
// only checks how they combine (e.g. --delay qemu needs --mcu qemu).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include "nmpcm/faults/fault_layer.hpp"
#include "nmpcm/link/transport.hpp"
#include "nmpcm/protocol/messages.hpp"

namespace nmpcm::rig {

// A session that could not run (handshake refused, command timeout, link
// gone, bad option). what() says what happened and what to check.
class SessionError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// How the command of tick k is delayed before it reaches the motor model.
struct DelayPolicy {
  enum class Kind : uint8_t { kZero, kMeasured, kFixed, kQemu };
  Kind kind = Kind::kZero;
  int64_t fixed_us = 0;  // kFixed only
  // kQemu: the Cortex-M7's instructions per solve (solve_cycles under -icount) x cpi / 600 MHz.
  // The default 2.74 cycles per instruction is the paper's calibration (its ACADO code: 1.226 M
  // instructions per RTI at N = 10 against 5.6 ms on the Teensy 4.1, double precision).
  static constexpr double kDefaultCpi = 2.74;
  static constexpr double kTeensyClockMhz = 600.0;
  double cpi = kDefaultCpi;
  // The delay of a solve of `instructions` under kQemu [us], rounded to the nearest us.
  int64_t qemu_delay_us(uint32_t instructions) const;
  // Parses "zero" | "measured" | "fixed:US" | "qemu" | "qemu:CPI"; throws SessionError otherwise.
  static DelayPolicy parse(const std::string& text);
  std::string to_string() const;
};

// A controller name of --controller.
struct ControllerChoice {
  std::string name = "nmpc-pid";  // canonical: pid, nmpc-pid, nmpc-full, nmpc-ipopt
  protocol::ControllerKind mcu_kind = protocol::ControllerKind::kNmpcPid;  // what the MCU runs
  bool host_ipopt = false;  // the host computes u with IpoptNmpc
  // Parses pid | nmpc | nmpc-pid | nmpc-full | nmpc-ipopt ("nmpc" = nmpc-pid); throws SessionError.
  static ControllerChoice parse(const std::string& text);
};

// --mode: lockstep (the physics waits for each command) or realtime (docs/rig.md).
enum class SessionMode : uint8_t { kLockstep, kRealtime };
// Parses lockstep | realtime; throws SessionError.
SessionMode parse_session_mode(const std::string& text);
const char* to_string(SessionMode mode);

// --poll: how the processes on a real-time tick's path wait for their link's bytes
// (docs/link.md, "Poll modes"): kSleep = block in the read until bytes arrive (woken by
// the kernel); kBusy = spin on non-blocking reads while a tick is due (the rig's read of
// the command, nmpcm-mcu-host's read of the frame); kAuto = kBusy when the rig may run
// on >= 2 CPUs (resolve_poll_mode, realtime.hpp), else kSleep. Lockstep always sleeps.
enum class PollMode : uint8_t { kAuto, kBusy, kSleep };
// Parses auto | busy | sleep; throws SessionError.
PollMode parse_poll_mode(const std::string& text);
const char* to_string(PollMode mode);

// --boost-kworkers: whether a real-time run raises the kernel's unbound workqueue
// workers (the pty's flush_to_ldisc) to SCHED_FIFO for its duration (kworker_boost.hpp,
// docs/link.md): kOn = in real-time mode whatever the link; kOff = never; kAuto = over
// the pty when permitted and with >= 2 CPUs. Lockstep never raises them.
enum class BoostMode : uint8_t { kAuto, kOn, kOff };
// Parses auto | on | off; throws SessionError.
BoostMode parse_boost_mode(const std::string& text);
const char* to_string(BoostMode mode);

// --pid-gains: tuned (core::CascadedPid's) | paper (core::PaperPid, the paper's own PID);
// throws SessionError.
protocol::PidGains parse_pid_gains(const std::string& text);

// --on-reset: what a lockstep session does when the MCU resets mid-run (a Status or
// HelloAck with a new boot counter, an unarmed answer, its clock going back):
// kContinue = re-handshake (Hello, Config, arming) and go on, the gap recorded;
// kStop = end the run cleanly there (report.json mcu_resets.stopped, exit status 3).
enum class OnReset : uint8_t { kContinue, kStop };
// Parses continue | stop; throws SessionError.
OnReset parse_on_reset(const std::string& text);
const char* to_string(OnReset policy);

// --fault SPEC: "" = none; otherwise the parsed spec (faults::parse_fault_spec).
// Throws SessionError("--fault: ...") for a spec that does not parse.
std::optional<faults::FaultSpec> parse_fault_option(const std::string& text);

// One progress report (about every 0.25 s of wall time).
struct Progress {
  double sim_time_s = 0;
  double duration_s = 0;
  double wall_s = 0;
  double realtime_factor = 0;
  double solve_us_last = 0;     // [us] last tick's solve time
  double position_error_m = 0;  // [m] |p - p_ref| now
};

struct SessionOptions {
  std::string scenario = "paper-step";  // name or path (sim::load_scenario)
  std::string scenario_json;            // non-empty: use this scenario text instead (rerun)
  ControllerChoice controller;          // default nmpc-pid
  std::string mcu = "emulated";         // link spec: emulated | pty | qemu | serial:PATH
  SessionMode mode = SessionMode::kLockstep;
  bool realtime_priority = true;   // realtime: try SCHED_FIFO and mlockall (never required)
  int64_t realtime_spin_us = 150;  // realtime: busy-poll this long before each due time (--spin-us)
  PollMode poll = PollMode::kAuto;              // realtime: --poll (docs/link.md, "Poll modes")
  BoostMode boost_kworkers = BoostMode::kAuto;  // realtime: --boost-kworkers
  int kworker_priority =
      0;  // realtime: their SCHED_FIFO priority (--kworker-priority; 0: the rig's + 1)
  // realtime: [s] the machine's wake-up latency sampled at the session's start
  // (measure_wakeup, 1 ms interval) into report.json timing.rt.wakeup; 0 = not sampled.
  double wakeup_sample_s = 0.5;
  std::optional<uint64_t> seed;     // default: the scenario's seed
  DelayPolicy delay;                // default zero
  std::string out_dir;              // empty: a fresh folder under runs/
  double duration_s = 0;            // > 0: override the scenario's duration
  int horizon = 0;                  // NMPC horizon N; 0 = firmware default
  std::string pid_gains = "tuned";  // the PID's gain set (pid, nmpc-pid): tuned | paper
  // The EKF's flow and range delays in the arming Config: "sensors" = the scenario's
  // (sim::set_config_sensor_delays); "firmware" = none sent (Ekf::default_noise's 15 ms, 0).
  std::string ekf_delays = "sensors";
  std::chrono::milliseconds command_timeout{2000};  // wall time to wait for each answer
  bool record_wire = true;                          // raw wire bytes in the log
  bool virtual_cycles = false;  // emulated MCU: solve times from its virtual clock (repeatable)
  // The scenario's reference is uploaded as a trajectory at arming and the frames say
  // RefMode::kTrajectory (docs/protocol.md, "Trajectories"); false (--reference setpoint):
  // no upload, each frame carries the setpoint.
  bool upload_trajectory = true;
  link::LinkOptions link;
  // Reliability (docs/reliability.md, "Rig behaviour under faults").
  std::optional<faults::FaultSpec>
      fault;  // --fault: a seeded FaultLayer on the link, both directions
  int resend_limit =
      3;  // K: a SensorFrame whose answer times out is resent (same bytes, same seq) up to K times
  int hold_limit =
      10;  // L: then the last command is held, up to L ticks in a row; then the session aborts
  OnReset on_reset = OnReset::kContinue;  // --on-reset (lockstep)
  // Tests: use this transport instead of opening options.mcu.
  std::function<std::unique_ptr<link::Transport>()> transport_factory;
  // Called about every 0.25 s of wall time.
  std::function<void(const Progress&)> on_progress;
};

// Throws SessionError when the options do not go together (realtime with a host
// controller or a delay, --delay qemu without --mcu qemu, negative limits).
void check_session_options(const SessionOptions& options);

// A fresh directory name under base: base/YYYYmmdd-HHMMSS-<scenario>-<controller>-s<seed>[-n].
std::string fresh_run_dir(const std::string& base, const std::string& scenario,
                          const std::string& controller, uint64_t seed);

}  // namespace nmpcm::rig
