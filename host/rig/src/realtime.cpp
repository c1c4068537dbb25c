#include "nmpcm/rig/realtime.hpp"

#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace nmpcm::rig {

namespace proto = nmpcm::protocol;

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitizedBuild = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kSanitizedBuild = true;
#else
constexpr bool kSanitizedBuild = false;
#endif
#else
constexpr bool kSanitizedBuild = false;
#endif

uint16_t session_sensor_timeout_ms(const std::string& mode, bool virtual_clock) {
  if (mode == "lockstep" && !virtual_clock) return kLockstepSensorTimeoutMs;
  return 0;
}

std::string scenario_with_control_rate(const std::string& scenario_json, double rate_hz) {
  nlohmann::json j = nlohmann::json::parse(scenario_json);
  const double physics_hz = j.value("physics_rate_hz", 1000.0);
  const double steps = physics_hz / rate_hz;
  if (!(rate_hz > 0) || !std::isfinite(rate_hz) || steps < 1.0 || std::fabs(steps - std::round(steps)) > 1e-9) {
    char b[160];
    std::snprintf(b, sizeof(b), "--control-rate %g Hz: must divide the physics rate (%g Hz) into whole steps", rate_hz,
                  physics_hz);
    throw std::invalid_argument(b);
  }
  j["control_period_s"] = std::round(steps) / physics_hz;
  for (const char* s : {"imu", "truth"}) {
    if (!j.contains("sensors") || !j["sensors"].contains(s)) continue;
    auto& sensor = j["sensors"][s];
    if (sensor.value("rate_hz", 0.0) < rate_hz) sensor["rate_hz"] = rate_hz;
  }
  return j.dump();
}

// ---------------------------------------------------------------- RealtimeGuard

RealtimeGuard::RealtimeGuard(bool want) {
  if (!want) {
    notes_ = "not requested";
    return;
  }
  // Lock what is mapped now; future mappings too only without a memlock limit
  // (with a limit, MCL_FUTURE could make later allocations fail).
  rlimit lim{};
  const bool unlimited = ::getrlimit(RLIMIT_MEMLOCK, &lim) == 0 && lim.rlim_cur == RLIM_INFINITY;
  if (kSanitizedBuild) {
    // AddressSanitizer's shadow is terabytes of mapped address space: never lock it.
    notes_ += "mlockall: skipped under AddressSanitizer; ";
  } else if (::mlockall(MCL_CURRENT | (unlimited ? MCL_FUTURE : 0)) == 0) {
    mlock_ = true;
  } else {
    notes_ += std::string("mlockall: ") + std::strerror(errno) + "; ";
  }
  old_policy_ = ::sched_getscheduler(0);
  sched_param old{};
  ::sched_getparam(0, &old);
  old_priority_ = old.sched_priority;
  sched_param p{};
  p.sched_priority = std::min(40, ::sched_get_priority_max(SCHED_FIFO));
  if (::sched_setscheduler(0, SCHED_FIFO, &p) == 0) {
    sched_fifo_ = true;
  } else {
    notes_ += std::string("SCHED_FIFO: ") + std::strerror(errno) + "; ";
  }
}

RealtimeGuard::~RealtimeGuard() {
  if (sched_fifo_) {
    sched_param p{};
    p.sched_priority = old_priority_;
    ::sched_setscheduler(0, old_policy_ < 0 ? SCHED_OTHER : old_policy_, &p);
  }
  if (mlock_) ::munlockall();
}

// ---------------------------------------------------------------- LatencyAccount

void LatencyAccount::add_pong(const link::PingSample& s) {
  samples_.push_back(s);
  if (s.host_rx_us >= s.host_tx_us && s.mcu_tx_us >= s.mcu_rx_us) {
    rtts_.push_back(static_cast<double>(s.host_rx_us - s.host_tx_us) - static_cast<double>(s.mcu_tx_us - s.mcu_rx_us));
  }
  if (samples_.size() > window_) samples_.erase(samples_.begin());
  est_ = link::estimate_clock(samples_, 0.25, 4);
  // A drift fitted over less than kMinDriftSpanUs is noise (8 Pings within a
  // millisecond give any slope): offset only until the samples span enough time.
  const double span = static_cast<double>(samples_.back().host_tx_us) - static_cast<double>(samples_.front().host_tx_us);
  if (est_.valid && span < kMinDriftSpanUs) est_.drift_ppm = 0.0;
}

void LatencyAccount::derive(const TickTimes& x, nmpcm_lcm::timing_t* t) {
  t->host_tx_us = x.host_tx_us;
  t->host_rx_us = x.host_rx_us;
  t->mcu_rx_us = static_cast<int64_t>(x.mcu_rx_us);
  t->mcu_solve_start_us = static_cast<int64_t>(x.mcu_solve_start_us);
  t->mcu_solve_end_us = static_cast<int64_t>(x.mcu_solve_end_us);
  t->mcu_tx_us = static_cast<int64_t>(x.mcu_tx_us);
  t->queue_us = static_cast<double>(t->mcu_solve_start_us - t->mcu_rx_us);
  t->mcu_solve_us = static_cast<double>(t->mcu_solve_end_us - t->mcu_solve_start_us);
  t->total_us = static_cast<double>(x.host_rx_us - x.host_tx_us);
  const double tx = static_cast<double>(x.host_tx_us);
  const double rx = static_cast<double>(x.host_rx_us);
  double mcu_rx_host = 0, mcu_tx_host = 0;
  if (virtual_) {
    t->clock_valid = 1;
    t->clock_offset_us = known_offset_us_;
    t->clock_drift_ppm = 0;
    mcu_rx_host = static_cast<double>(x.mcu_rx_us) - known_offset_us_;
    mcu_tx_host = static_cast<double>(x.mcu_tx_us) - known_offset_us_;
    // Its microsecond clock may stand still inside a write (the rig sets it): the solve
    // is the cycle counter's, and the send is no earlier than receive + solve.
    t->mcu_solve_us = static_cast<double>(x.solve_us);
    mcu_tx_host = std::max(mcu_tx_host, mcu_rx_host + t->mcu_solve_us);
  } else if (est_.valid && (!steady_ || std::fabs(est_.drift_ppm) > kMaxClockDriftPpm)) {
    // Not a crystal next to ours (QEMU's -icount virtual time runs at a fraction of the
    // host's rate, with jumps): no uplink/downlink split; total and solve still hold.
    t->clock_valid = 0;
    t->clock_offset_us = est_.host_to_mcu_us(tx) - tx;
    t->clock_drift_ppm = est_.drift_ppm;
    t->uplink_us = 0;
    t->downlink_us = 0;
    return;
  } else if (est_.valid) {
    t->clock_valid = 1;
    t->clock_offset_us = est_.host_to_mcu_us(tx) - tx;
    t->clock_drift_ppm = est_.drift_ppm;
    mcu_rx_host = est_.mcu_to_host_us(static_cast<double>(x.mcu_rx_us));
    mcu_tx_host = est_.mcu_to_host_us(static_cast<double>(x.mcu_tx_us));
  } else {
    t->clock_valid = 0;
    t->clock_offset_us = 0;
    t->clock_drift_ppm = 0;
    t->uplink_us = 0;
    t->downlink_us = 0;
    return;
  }
  double up = mcu_rx_host - tx;
  double down = rx - mcu_tx_host;
  if (up < 0 || down < 0) ++clamped_;
  t->uplink_us = std::max(0.0, up);
  t->downlink_us = std::max(0.0, down);
}

// ---------------------------------------------------------------- RealtimeLoop

RealtimeLoop::RealtimeLoop(RealtimeIo io, LatencyAccount& account, const HostClock& clock, int64_t physics_dt_us,
                           long steps_per_tick, long ticks, bool ping)
    : io_(std::move(io)),
      account_(account),
      clock_(clock),
      dt_us_(physics_dt_us),
      steps_per_tick_(steps_per_tick),
      ticks_(ticks),
      ping_(ping),
      period_us_(physics_dt_us * steps_per_tick) {}

void RealtimeLoop::on_pong(const proto::Pong& p) {
  link::PingSample s;
  s.host_tx_us = p.host_tx_us;
  s.mcu_rx_us = p.mcu_rx_us;
  s.mcu_tx_us = p.mcu_tx_us;
  s.host_rx_us = static_cast<uint64_t>(clock_.now_us());
  account_.add_pong(s);
  if (!account_.rtts_us().empty()) last_rtt_us_ = account_.rtts_us().back();
  ++st_.pongs;
}

void RealtimeLoop::on_command(const proto::MotorCommand& mc) {
  const int64_t host_rx = clock_.now_us();
  const long seq = static_cast<long>(mc.sensor_seq);
  auto it = std::find_if(outstanding_.begin(), outstanding_.end(), [&](const Outstanding& o) { return o.tick == seq; });
  if (it == outstanding_.end()) {
    ++st_.unmatched;
    return;
  }
  const Outstanding o = *it;
  outstanding_.erase(it);
  ++st_.commands;

  // Applied before the next physics step, unless a newer answer already was.
  const bool stale = seq < newest_applied_;
  double rotor[4];
  for (int i = 0; i < 4; ++i) rotor[i] = mc.rotor_radps[i];
  if (stale) {
    ++st_.stale;
  } else {
    io_.apply(rotor);
    newest_applied_ = seq;
  }

  nmpcm_lcm::motor_command_t ce{};
  ce.utime = sim_us_;
  ce.sensor_seq = mc.sensor_seq;
  std::copy(mc.rotor_radps, mc.rotor_radps + 4, ce.rotor_radps);
  std::copy(mc.u, mc.u + 4, ce.u);
  ce.t_rx_us = static_cast<int64_t>(mc.t_rx_us);
  ce.t_solve_start_us = static_cast<int64_t>(mc.t_solve_start_us);
  ce.t_solve_end_us = static_cast<int64_t>(mc.t_solve_end_us);
  ce.t_tx_us = static_cast<int64_t>(mc.t_tx_us);
  ce.solve_cycles = mc.solve_cycles;
  ce.solve_us = mc.solve_us;
  ce.qp_iterations = mc.qp_iterations;
  ce.solver_status = mc.solver_status;
  ce.controller = mc.controller;
  ce.flags = mc.flags;
  ce.apply_utime = stale ? -1 : sim_us_;

  nmpcm_lcm::timing_t tt{};
  tt.utime = static_cast<int64_t>(seq) * period_us_;
  tt.tick = static_cast<int32_t>(seq);
  tt.round_trip_wall_ns = (host_rx - o.host_tx_us) * 1000;
  tt.delay_us = sim_us_ - tt.utime;
  tt.solve_us = static_cast<int32_t>(mc.solve_us);
  tt.qp_iterations = mc.qp_iterations;
  tt.armed = (mc.flags & proto::kFlagArmed) != 0 ? 1 : 0;
  for (int i = 0; i < 4; ++i) {
    tt.u[i] = mc.u[i];
    tt.rotor_cmd_radps[i] = mc.rotor_radps[i];
  }
  TickTimes times;
  times.host_tx_us = o.host_tx_us;
  times.host_rx_us = host_rx;
  times.mcu_rx_us = mc.t_rx_us;
  times.mcu_solve_start_us = mc.t_solve_start_us;
  times.mcu_solve_end_us = mc.t_solve_end_us;
  times.mcu_tx_us = mc.t_tx_us;
  times.solve_us = mc.solve_us;
  account_.derive(times, &tt);
  tt.ping_rtt_us = last_rtt_us_;
  last_rtt_us_ = 0;
  tt.deadline_miss = tt.total_us > static_cast<double>(period_us_) ? 1 : 0;
  if (tt.deadline_miss) ++st_.late;
  io_.record(ce, tt);
}

RealtimeStats RealtimeLoop::run() {
  const long total_steps = ticks_ * steps_per_tick_;
  constexpr int64_t kPingPeriodUs = 100000;  // [us] one Ping every 100 ms
  const int64_t t0 = clock_.now_us() + 1000;
  int64_t next_ping = t0 + period_us_ / 2;
  uint32_t ping_id = 1000;
  for (long step = 0; step <= total_steps; ++step) {
    sim_us_ = static_cast<int64_t>(step) * dt_us_;
    io_.set_time(sim_us_);
    const int64_t due = t0 + sim_us_;
    for (int64_t now = clock_.now_us(); now < due; now = clock_.now_us()) {
      io_.poll(std::chrono::microseconds(due - now));
    }
    const int64_t lateness = clock_.now_us() - due;
    st_.max_step_lateness_us = std::max(st_.max_step_lateness_us, lateness);
    if (lateness > dt_us_) ++st_.late_steps;
    // Anything that arrived while we were late is applied before this step.
    io_.poll(std::chrono::microseconds(0));

    if (step % steps_per_tick_ == 0) {
      const long k = step / steps_per_tick_;
      if (k == ticks_ || (io_.stop && io_.stop())) {  // the closing truth
        io_.begin_tick(k, nullptr);
        break;
      }
      proto::SensorFrame sf{};
      io_.begin_tick(k, &sf);
      outstanding_.push_back({k, clock_.now_us()});
      io_.send_sensor(sf);
      ++st_.frames;
      io_.progress(k, 0);
    } else if (ping_ && clock_.now_us() >= next_ping) {
      proto::Ping p{};
      p.ping_id = ping_id++;
      p.host_tx_us = static_cast<uint64_t>(clock_.now_us());
      io_.send_ping(p);
      ++st_.pings;
      next_ping += kPingPeriodUs;
    }
    io_.step();
  }
  // Answers still in flight: wait up to two periods, then they are missing.
  const int64_t drain_end = clock_.now_us() + 2 * period_us_;
  for (int64_t now = clock_.now_us(); !outstanding_.empty() && now < drain_end; now = clock_.now_us()) {
    io_.poll(std::chrono::microseconds(drain_end - now));
  }
  st_.missing = outstanding_.size();
  return st_;
}

}  // namespace nmpcm::rig
