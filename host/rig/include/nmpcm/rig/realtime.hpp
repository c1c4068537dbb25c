// Real-time mode and latency accounting of the rig (docs/rig.md, "Real-time mode
// and latency"). The session's link supervisor (src/link_supervisor.cpp) does the
// handshake and arming for both modes; lockstep then runs its own loop
// (session.cpp), --mode realtime runs RealtimeLoop below through the same per-tick
// step: physics paced by the wall clock, sensor frames at the control rate, each
// MotorCommand applied at the first physics step after it arrived, nothing waiting
// on the MCU. Both modes account for where the time of each tick went
// (LatencyAccount::account_tick) and record it in timing_t.
#pragma once

#include <pthread.h>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "nmpcm/link/clock_sync.hpp"
#include "nmpcm/protocol/messages.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/session_options.hpp"
#include "nmpcm/rig/wire_records.hpp"

namespace nmpcm::rig {

// The log's record of a MotorCommand received at utime and applied to the motors at
// apply_utime (-1: never applied); both sessions write it.
inline nmpcm_lcm::motor_command_t motor_command_record(const protocol::MotorCommand& mc,
                                                       int64_t utime, int64_t apply_utime) {
  nmpcm_lcm::motor_command_t ce{};
  ce.utime = utime;
  to_record(mc, &ce);
  ce.apply_utime = apply_utime;
  return ce;
}

// The firmware's largest accepted Config.sensor_timeout_ms (app.hpp kMaxSensorTimeoutMs).
inline constexpr uint16_t kLockstepSensorTimeoutMs = 2000;

// Config.sensor_timeout_ms of a session: in lockstep over a byte link (pty, qemu,
// serial) the MCU's clock is a wall clock that runs while the host computes
// physics, so a slow host would trip the 50 ms default: the firmware's maximum
// (2000 ms). On the in-process MCU (virtual clock = simulation time) and in
// realtime mode: 0 = keep the firmware's default (50 ms).
uint16_t session_sensor_timeout_ms(const std::string& mode, bool virtual_clock);

// A scenario's JSON text with its control rate set to rate_hz (`run --control-rate`):
// control_period_s = 1 / rate_hz, and the IMU and truth sensors sampled at least at
// rate_hz (so every frame carries a fresh sample; flow and range keep their rates).
// Throws std::invalid_argument for a rate <= 0 or not a whole divisor of the physics
// rate, naming both.
std::string scenario_with_control_rate(const std::string& scenario_json, double rate_hz);

// The CPUs the calling thread may run on (sched_getaffinity; 1 if it cannot tell).
int allowed_cpus();

// The poll mode a real-time session runs in (docs/link.md, "Poll modes"): busy and
// sleep as asked; auto is busy when the rig may run on at least kBusyPollMinCpus CPUs
// (the rig's thread and the MCU's process each spin on a CPU of their own, pinned by
// RealtimeGuard), else sleep (one CPU: two spinners would take turns by the
// scheduler's time slice). `why` says which rule decided.
inline constexpr int kBusyPollMinCpus = 2;
struct PollDecision {
  PollMode requested = PollMode::kAuto;
  PollMode mode = PollMode::kSleep;  // kBusy or kSleep
  int cpus = 1;
  std::string why;
  // The manifest's / report's timing.rt.poll: {requested, mode, cpus, why}.
  nlohmann::json to_json() const;
};
PollDecision resolve_poll_mode(PollMode requested, int cpus);

// Busy mode's keepers (docs/link.md, "Poll modes"): one SCHED_IDLE thread per allowed
// CPU that spins (cpu_relax) while the real-time loop runs, so no CPU of the machine
// ever enters its idle state: a wake-up on it (the kernel worker that moves a pty's
// bytes, the process it wakes) then never waits for an idle virtual CPU or a core in
// a deep C-state to come back. SCHED_IDLE yields at once to every other thread
// (SCHED_OTHER compilers too, which get ~99.7 % of a shared CPU), and the scheduler
// places a wake-up on a CPU that runs only SCHED_IDLE threads as on an idle one.
class IdleKeepers {
 public:
  IdleKeepers() = default;
  ~IdleKeepers() { stop(); }
  IdleKeepers(const IdleKeepers&) = delete;
  IdleKeepers& operator=(const IdleKeepers&) = delete;
  // Starts one keeper per online CPU (pinned to it); returns how many were started.
  int start();
  void stop();
  // Keepers that made themselves SCHED_IDLE and spin (one that could not has exited).
  int running() const { return running_.load(); }

 private:
  static void* spin(void* self);
  std::atomic<bool> stop_{false};
  std::atomic<int> running_{0};
  std::vector<pthread_t> threads_;
};

// The rig thread's SCHED_FIFO priority in real-time mode (capped at the system's
// maximum); nmpcm-mcu-host runs one below, the pty's kernel workers (--boost-kworkers,
// kworker_boost.hpp) one above.
inline constexpr int kRigFifoPriority = 40;

// SCHED_FIFO and memory locking for the real-time loop, when permitted (never
// required), and with >= 2 CPUs the calling thread and the MCU's process (pty,
// qemu: every thread of it) pinned to different CPUs, so the firmware's solve
// never waits behind the rig. The destructor undoes what the constructor did to
// the calling thread (the MCU process is stopped with the session).
class RealtimeGuard {
 public:
  static constexpr int kNoChild = -1;
  // mcu_pid: the firmware's process on this machine (kNoChild: in-process or a
  // board); mcu_fifo: also give it SCHED_FIFO (one priority below the rig), for a
  // process that blocks on its link between frames (nmpcm-mcu-host; not QEMU, whose
  // vCPU thread would then hold its CPU).
  explicit RealtimeGuard(bool want, int mcu_pid = kNoChild, bool mcu_fifo = false);
  ~RealtimeGuard();
  RealtimeGuard(const RealtimeGuard&) = delete;
  RealtimeGuard& operator=(const RealtimeGuard&) = delete;
  bool sched_fifo() const { return sched_fifo_; }
  bool mlock() const { return mlock_; }
  std::string notes() const { return notes_; }  // why one was not in effect
  int rig_cpu() const { return rig_cpu_; }      // -1: not pinned
  int mcu_cpu() const { return mcu_cpu_; }      // -1: not pinned
  // The manifest's / report's `rt`: {sched_fifo, mlock, mlock_future, rig_cpu,
  // mcu_cpu, mcu_sched_fifo, notes, machine: {cpus, memlock_limit_kb, rt_runtime_us,
  // rt_period_us, clocksource, kernel}} (what was in effect and what the container allows).
  nlohmann::json to_json() const;

 private:
  bool sched_fifo_ = false;
  bool mlock_ = false;
  bool mlock_future_ = false;
  bool mcu_fifo_ = false;
  int rig_cpu_ = -1;
  int mcu_cpu_ = -1;
  int old_policy_ = 0;
  int old_priority_ = 0;
  bool restore_mask_ = false;
  std::vector<unsigned char> old_mask_;  // cpu_set_t of the calling thread before
  std::string notes_;
};

// Host clock of the latency accounting: steady clock [us] since the session started.
class HostClock {
 public:
  HostClock() : start_(std::chrono::steady_clock::now()) {}
  explicit HostClock(std::chrono::steady_clock::time_point start) : start_(start) {}
  int64_t now_us() const {
    return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() -
                                                                 start_)
        .count();
  }
  std::chrono::steady_clock::time_point start() const { return start_; }

 private:
  std::chrono::steady_clock::time_point start_;
};

// Drift is fitted only once the Ping samples span this long [us, host] (before,
// offset only): a crystal's few ppm need a long baseline.
inline constexpr double kMinDriftSpanUs = 1.0e6;
// An emulator's virtual clock (QEMU -icount: the firmware's microseconds ran at
// ~0.3-0.4x the host's here, its rate changing with the load and with idle time)
// is fitted over a short window of recent exchanges, with a drift from 0.2 s on.
inline constexpr size_t kVirtualClockWindow = 16;
inline constexpr double kVirtualClockMinSpanUs = 2.0e5;

// The times of one control tick and what they give.
struct TickTimes {
  int64_t host_tx_us = 0;  // [us, host] SensorFrame written
  int64_t host_rx_us = 0;  // [us, host] MotorCommand decoded
  uint64_t mcu_rx_us = 0, mcu_solve_start_us = 0, mcu_solve_end_us = 0, mcu_tx_us = 0;  // [us, MCU]
  uint32_t solve_us = 0;  // [us] MotorCommand.solve_us (cycle counter): the in-process MCU's solve
};

// Clock offset (Ping/Pong, with drift, link::estimate_clock over a sliding window)
// and the per-tick derivation: uplink = MCU rx - host tx, queueing = solve start -
// MCU rx, solve = solve end - solve start, downlink = host rx - MCU tx, total =
// host rx - host tx; the MCU times mapped to the host clock by the estimate.
// Link delays below zero (the estimate's error, at most about half the round trip's
// asymmetry) are clamped at 0 and counted.
class LatencyAccount {
 public:
  // virtual_clock: the in-process MCU, whose clock the rig sets before each write
  // (known offset, no Ping/Pong needed): set_known_offset() per tick.
  explicit LatencyAccount(bool virtual_clock, size_t window = 64)
      : virtual_(virtual_clock), window_(window) {}

  void add_pong(const link::PingSample& s);
  // The MCU's clock restarted (an MCU reset on a byte link): the samples and the
  // estimate are dropped, the next Pongs fit anew (the round trips are kept).
  void restart_clock() {
    samples_.clear();
    est_ = link::ClockEstimate{};
  }
  // In-process MCU: MCU time minus host time, as the rig just set it.
  void set_known_offset(double offset_us) { known_offset_us_ = offset_us; }
  // False for an MCU whose clock is an emulator's virtual time (the qemu board): the
  // fit then follows its changing rate over the last kVirtualClockWindow exchanges.
  void set_steady_clock(bool steady) { steady_ = steady; }
  const link::ClockEstimate& estimate() const { return est_; }
  size_t pongs() const { return samples_.size(); }
  const std::vector<double>& rtts_us() const { return rtts_; }  // every Ping round trip [us]

  // Fills the latency fields of t (offset, drift, host/MCU times, derived delays).
  void derive(const TickTimes& times, nmpcm_lcm::timing_t* t);
  // A tick of either loop answered by mc (its frame sent at host_tx_us, the answer
  // decoded at host_rx_us, host clock): derive() on its times, the Ping round trip
  // since the previous tick, a deadline miss when the total exceeds period_us.
  void account_tick(const protocol::MotorCommand& mc, int64_t host_tx_us, int64_t host_rx_us,
                    double ping_rtt_us, int64_t period_us, nmpcm_lcm::timing_t* t);
  uint64_t clamped() const { return clamped_; }

 private:
  bool virtual_;
  size_t window_;
  double known_offset_us_ = 0;
  bool steady_ = true;
  std::vector<link::PingSample> samples_;
  std::vector<double> rtts_;
  link::ClockEstimate est_;
  uint64_t clamped_ = 0;
};

// The rig-side operations the real-time loop drives (the session implements them).
struct RealtimeIo {
  // Sets the session's simulation time [us] (timestamps of recorded events).
  std::function<void(int64_t sim_us)> set_time;
  // Tick k: records the truth; k < ticks: samples the sensors into *sf and records
  // them (sf is null for the closing truth at k == ticks).
  std::function<void(long k, protocol::SensorFrame* sf)> begin_tick;
  std::function<void(const protocol::SensorFrame&)> send_sensor;
  std::function<void(const protocol::Ping&)> send_ping;
  // Reads the link for at most the timeout and dispatches what arrived (the session
  // calls RealtimeLoop::on_command / on_pong for MotorCommand / Pong).
  std::function<void(std::chrono::microseconds)> poll;
  std::function<void(const double rotor[4])> apply;  // rotor command to the motor model
  std::function<void()> step;                        // one physics step (plus sensor observation)
  std::function<void(const nmpcm_lcm::motor_command_t&, const nmpcm_lcm::timing_t&)> record;
  std::function<void(long k, double solve_us)> progress;  // after each tick's frame
  std::function<bool()> stop;  // optional: true ends the run at the next tick (Ctrl-C)
  // Optional: at the start of tick k, before its frame is prepared (the session's MCU
  // reset handling: re-handshake and re-arm, blocking; the physics then catches up).
  std::function<void(long k)> before_tick;
};

// Counters of a real-time run (also in the manifest's realtime section).
struct RealtimeStats {
  uint64_t frames = 0;               // SensorFrames written
  uint64_t commands = 0;             // MotorCommands answering one of them
  uint64_t missing = 0;              // frames never answered (timed out at the end)
  uint64_t late = 0;                 // answers more than one control period after their frame
  uint64_t stale = 0;                // answers older than one already applied (not applied)
  uint64_t unmatched = 0;            // MotorCommands for no outstanding frame
  uint64_t late_steps = 0;           // physics steps started more than one step late
  int64_t max_step_lateness_us = 0;  // [us] worst lateness of a physics step
  uint64_t pings = 0, pongs = 0;
  uint64_t busy_polls = 0;  // busy mode: zero-timeout reads while an answer was awaited
};

// How the real-time loop waits and pings.
struct RealtimeTuning {
  // [us] the last part of every wait before a due time is a busy poll of the link
  // (non-blocking reads), not a sleep: it absorbs the sleep's wake-up latency.
  int64_t spin_us = 150;
  // Read the link while spinning (true) or only watch the clock (false: the frame goes
  // out on time even when a read would block; what arrived is read right after it).
  bool spin_reads = false;
  int64_t ping_period_us = 20000;  // [us] one Ping every 20 ms (sent between frames)
  // --poll busy (docs/link.md, "Poll modes"): while an answer is awaited (a frame sent
  // less than busy_await_us() ago and not answered), and spin_us before each due time,
  // the wait spins on zero-timeout reads (cpu_relax between them) instead of sleeping
  // in the read; the rest of the period it sleeps as in sleep mode.
  bool busy = false;
};

// How long a busy wait spins for an unanswered frame [us]: half the control period, at
// most 1 ms (an answer later than that is late anyway, and the CPU is then left to the
// pty's kernel worker and everything else; the rig sleeps until the answer arrives).
inline int64_t busy_await_us(int64_t period_us) {
  return std::min<int64_t>(period_us / 2, 1000);
}

// Physics paced by the wall clock at physics_dt_us, a SensorFrame every
// steps_per_tick steps, each MotorCommand applied (io.apply) before the first
// physics step after it arrived; Pings every tuning.ping_period_us.
class RealtimeLoop {
 public:
  RealtimeLoop(RealtimeIo io, LatencyAccount& account, const HostClock& clock,
               int64_t physics_dt_us, long steps_per_tick, long ticks, bool ping,
               RealtimeTuning tuning = {});
  // From io.poll(): a MotorCommand or a Pong arrived.
  void on_command(const protocol::MotorCommand& mc);
  void on_pong(const protocol::Pong& p);
  // Runs to the end of the scenario; returns the counters.
  RealtimeStats run();

 private:
  struct Outstanding {
    long tick;
    int64_t host_tx_us;
  };
  void wait_until(int64_t due_us);
  void maybe_ping(int64_t now_us, int64_t due_us);
  // Busy mode: a frame sent less than busy_await_us() before now_us is unanswered.
  bool awaiting_answer(int64_t now_us) const;
  RealtimeIo io_;
  LatencyAccount& account_;
  const HostClock& clock_;
  int64_t dt_us_;
  long steps_per_tick_;
  long ticks_;
  bool ping_;
  RealtimeTuning tuning_;
  int64_t period_us_;
  int64_t next_ping_ = 0;
  uint32_t ping_id_ = 1000;
  int64_t sim_us_ = 0;
  long newest_applied_ = -1;
  double last_rtt_us_ = 0;
  std::vector<Outstanding> outstanding_;
  RealtimeStats st_;
};

}  // namespace nmpcm::rig
