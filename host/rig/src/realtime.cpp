#include "nmpcm/rig/realtime.hpp"

#include <dirent.h>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <sys/utsname.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <stdexcept>

#include "nmpcm/boards/host/busy_poll.hpp"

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
  if (!(rate_hz > 0) || !std::isfinite(rate_hz) || steps < 1.0 ||
      std::fabs(steps - std::round(steps)) > 1e-9) {
    char b[160];
    std::snprintf(b, sizeof(b),
                  "--control-rate %g Hz: must divide the physics rate (%g Hz) into whole steps",
                  rate_hz, physics_hz);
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

// ---------------------------------------------------------------- poll mode

int allowed_cpus() {
  cpu_set_t mask;
  CPU_ZERO(&mask);
  if (::sched_getaffinity(0, sizeof(mask), &mask) != 0) return 1;
  return std::max(1, CPU_COUNT(&mask));
}

PollDecision resolve_poll_mode(PollMode requested, int cpus) {
  PollDecision d;
  d.requested = requested;
  d.cpus = cpus;
  if (requested == PollMode::kBusy || requested == PollMode::kSleep) {
    d.mode = requested;
    d.why = std::string("--poll ") + to_string(requested);
  } else if (cpus >= kBusyPollMinCpus) {
    d.mode = PollMode::kBusy;
    d.why = "auto: " + std::to_string(cpus) +
            " CPUs allowed (>= " + std::to_string(kBusyPollMinCpus) +
            "): the rig and the MCU spin on CPUs of their own";
  } else {
    d.mode = PollMode::kSleep;
    d.why = "auto: " + std::to_string(cpus) + " CPU allowed (< " +
            std::to_string(kBusyPollMinCpus) + "): two spinners would share it";
  }
  return d;
}

int IdleKeepers::start() {
  stop();
  stop_ = false;
  running_ = 0;
  // Every online CPU (the caller may be pinned already). Each keeper is created
  // SCHED_OTHER and pinned by its attributes (never inheriting a real-time creator's
  // policy, which on the creator's CPU would never yield it), then makes itself
  // SCHED_IDLE before it spins; nobody waits for it.
  const long online = ::sysconf(_SC_NPROCESSORS_ONLN);
  for (int c = 0; c < online && c < CPU_SETSIZE; ++c) {
    pthread_attr_t attr;
    if (::pthread_attr_init(&attr) != 0) break;
    cpu_set_t one;
    CPU_ZERO(&one);
    CPU_SET(c, &one);
    sched_param normal{};
    const bool attr_ok = ::pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED) == 0 &&
                         ::pthread_attr_setschedpolicy(&attr, SCHED_OTHER) == 0 &&
                         ::pthread_attr_setschedparam(&attr, &normal) == 0 &&
                         ::pthread_attr_setaffinity_np(&attr, sizeof(one), &one) == 0;
    pthread_t t{};
    if (attr_ok && ::pthread_create(&t, &attr, &IdleKeepers::spin, this) == 0)
      threads_.push_back(t);
    ::pthread_attr_destroy(&attr);
  }
  return static_cast<int>(threads_.size());
}

void* IdleKeepers::spin(void* self) {
  auto* k = static_cast<IdleKeepers*>(self);
  sched_param idle{};
  if (::sched_setscheduler(0, SCHED_IDLE, &idle) != 0) return nullptr;
  k->running_.fetch_add(1);
  while (!k->stop_.load(std::memory_order_relaxed)) boards::host::cpu_relax();
  return nullptr;
}

void IdleKeepers::stop() {
  stop_ = true;
  // Back to SCHED_OTHER first: on a busy CPU a SCHED_IDLE thread may wait long for the
  // time slice in which it sees the flag.
  sched_param p{};
  for (pthread_t t : threads_) ::pthread_setschedparam(t, SCHED_OTHER, &p);
  for (pthread_t t : threads_) ::pthread_join(t, nullptr);
  threads_.clear();
}

nlohmann::json PollDecision::to_json() const {
  return {
      {"requested", to_string(requested)}, {"mode", to_string(mode)}, {"cpus", cpus}, {"why", why}};
}

// ---------------------------------------------------------------- RealtimeGuard

namespace {

std::string read_first_line(const char* path) {
  std::ifstream f(path);
  std::string line;
  std::getline(f, line);
  return line;
}

// Every thread of process pid (its /proc/pid/task entries).
std::vector<pid_t> threads_of(int pid) {
  std::vector<pid_t> tids;
  DIR* d = ::opendir(("/proc/" + std::to_string(pid) + "/task").c_str());
  if (!d) return {static_cast<pid_t>(pid)};
  while (dirent* e = ::readdir(d)) {
    if (e->d_name[0] >= '0' && e->d_name[0] <= '9')
      tids.push_back(static_cast<pid_t>(std::atoi(e->d_name)));
  }
  ::closedir(d);
  if (tids.empty()) tids.push_back(static_cast<pid_t>(pid));
  return tids;
}

}  // namespace

RealtimeGuard::RealtimeGuard(bool want, int mcu_pid, bool mcu_fifo) {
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
    mlock_future_ = unlimited;
    if (!unlimited) notes_ += "mlockall: MCL_CURRENT only (RLIMIT_MEMLOCK is finite); ";
  } else {
    notes_ += std::string("mlockall: ") + std::strerror(errno) + "; ";
  }
  old_policy_ = ::sched_getscheduler(0);
  sched_param old{};
  ::sched_getparam(0, &old);
  old_priority_ = old.sched_priority;
  sched_param p{};
  p.sched_priority = std::min(kRigFifoPriority, ::sched_get_priority_max(SCHED_FIFO));
  if (::sched_setscheduler(0, SCHED_FIFO, &p) == 0) {
    sched_fifo_ = true;
  } else {
    notes_ += std::string("SCHED_FIFO: ") + std::strerror(errno) + "; ";
  }
  // CPUs: the rig on the last allowed one, the MCU's process on the first.
  cpu_set_t mask;
  CPU_ZERO(&mask);
  if (::sched_getaffinity(0, sizeof(mask), &mask) != 0) {
    notes_ += std::string("sched_getaffinity: ") + std::strerror(errno) + "; ";
    return;
  }
  std::vector<int> cpus;
  for (int c = 0; c < CPU_SETSIZE; ++c) {
    if (CPU_ISSET(c, &mask)) cpus.push_back(c);
  }
  if (cpus.size() < 2) {
    notes_ += "one CPU: nothing pinned; ";
    return;
  }
  old_mask_.assign(reinterpret_cast<const unsigned char*>(&mask),
                   reinterpret_cast<const unsigned char*>(&mask) + sizeof(mask));
  cpu_set_t rig;
  CPU_ZERO(&rig);
  CPU_SET(cpus.back(), &rig);
  if (::sched_setaffinity(0, sizeof(rig), &rig) == 0) {
    rig_cpu_ = cpus.back();
    restore_mask_ = true;
  } else {
    notes_ += std::string("pinning the rig: ") + std::strerror(errno) + "; ";
  }
  if (mcu_pid <= 0) return;
  cpu_set_t mcu;
  CPU_ZERO(&mcu);
  CPU_SET(cpus.front(), &mcu);
  bool pinned = true;
  bool fifo = mcu_fifo;
  for (pid_t tid : threads_of(mcu_pid)) {
    if (::sched_setaffinity(tid, sizeof(mcu), &mcu) != 0) pinned = false;
    if (mcu_fifo) {
      sched_param q{};
      q.sched_priority = std::max(1, p.sched_priority - 1);
      if (::sched_setscheduler(tid, SCHED_FIFO, &q) != 0) fifo = false;
    }
  }
  if (pinned) {
    mcu_cpu_ = cpus.front();
  } else {
    notes_ += std::string("pinning the MCU process: ") + std::strerror(errno) + "; ";
  }
  mcu_fifo_ = fifo;
  if (mcu_fifo && !fifo) notes_ += "SCHED_FIFO for the MCU process: refused; ";
}

RealtimeGuard::~RealtimeGuard() {
  if (sched_fifo_) {
    sched_param p{};
    p.sched_priority = old_priority_;
    ::sched_setscheduler(0, old_policy_ < 0 ? SCHED_OTHER : old_policy_, &p);
  }
  if (restore_mask_ && old_mask_.size() == sizeof(cpu_set_t)) {
    cpu_set_t m;
    std::memcpy(&m, old_mask_.data(), sizeof(m));
    ::sched_setaffinity(0, sizeof(m), &m);
  }
  if (mlock_) ::munlockall();
}

nlohmann::json RealtimeGuard::to_json() const {
  rlimit lim{};
  nlohmann::json memlock = nullptr;
  if (::getrlimit(RLIMIT_MEMLOCK, &lim) == 0) {
    memlock = lim.rlim_cur == RLIM_INFINITY ? nlohmann::json("unlimited")
                                            : nlohmann::json(lim.rlim_cur / 1024);
  }
  cpu_set_t mask;
  CPU_ZERO(&mask);
  int cpus = 0;
  if (!old_mask_.empty()) {
    std::memcpy(&mask, old_mask_.data(), std::min(sizeof(mask), old_mask_.size()));
    cpus = CPU_COUNT(&mask);
  } else if (::sched_getaffinity(0, sizeof(mask), &mask) == 0) {
    cpus = CPU_COUNT(&mask);
  }
  utsname u{};
  ::uname(&u);
  auto num_or_null = [](const std::string& t) {
    return t.empty() ? nlohmann::json(nullptr) : nlohmann::json(std::atoll(t.c_str()));
  };
  return {{"sched_fifo", sched_fifo_},
          {"mlock", mlock_},
          {"mlock_future", mlock_future_},
          {"rig_cpu", rig_cpu_},
          {"mcu_cpu", mcu_cpu_},
          {"mcu_sched_fifo", mcu_fifo_},
          {"notes", notes_},
          {"machine",
           {{"cpus", cpus},
            {"memlock_limit_kb", memlock},
            {"rt_runtime_us", num_or_null(read_first_line("/proc/sys/kernel/sched_rt_runtime_us"))},
            {"rt_period_us", num_or_null(read_first_line("/proc/sys/kernel/sched_rt_period_us"))},
            {"clocksource",
             read_first_line("/sys/devices/system/clocksource/clocksource0/current_clocksource")},
            {"kernel", std::string(u.release) + " " + u.version}}}};
}

// ---------------------------------------------------------------- LatencyAccount

void LatencyAccount::add_pong(const link::PingSample& s) {
  samples_.push_back(s);
  if (s.host_rx_us >= s.host_tx_us && s.mcu_tx_us >= s.mcu_rx_us) {
    rtts_.push_back(static_cast<double>(s.host_rx_us - s.host_tx_us) -
                    static_cast<double>(s.mcu_tx_us - s.mcu_rx_us));
  }
  const size_t window = steady_ ? window_ : std::min(window_, kVirtualClockWindow);
  while (samples_.size() > window) samples_.erase(samples_.begin());
  est_ = link::estimate_clock(samples_, 0.25, 4);
  // A drift fitted over less than the minimum span is noise (8 Pings within a
  // millisecond give any slope): offset only until the samples span enough time.
  const double span = static_cast<double>(samples_.back().host_tx_us) -
                      static_cast<double>(samples_.front().host_tx_us);
  if (est_.valid && span < (steady_ ? kMinDriftSpanUs : kVirtualClockMinSpanUs))
    est_.drift_ppm = 0.0;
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
  } else if (est_.valid) {
    // Offset and drift (rate) from the Ping/Pong fit: the MCU times mapped to the host
    // clock, also for QEMU's virtual time (steady_ = false: a short window).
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
  // The tick is itself a round trip: the true offset puts MCU rx after host tx and MCU
  // tx before host rx. An estimate outside that interval (its error exceeds one link
  // delay) is moved to the interval's nearest end, so uplink + MCU time + downlink
  // still add up to the total.
  if (up < 0 || down < 0) {
    ++clamped_;
    const double residence = std::max(0.0, mcu_tx_host - mcu_rx_host);
    const double links = std::max(0.0, t->total_us - residence);
    up = up < 0 ? 0.0 : links;
    down = links - up;
  }
  t->uplink_us = up;
  t->downlink_us = down;
}

void LatencyAccount::account_tick(const proto::MotorCommand& mc, int64_t host_tx_us,
                                  int64_t host_rx_us, double ping_rtt_us, int64_t period_us,
                                  nmpcm_lcm::timing_t* t) {
  TickTimes times;
  times.host_tx_us = host_tx_us;
  times.host_rx_us = host_rx_us;
  times.mcu_rx_us = mc.t_rx_us;
  times.mcu_solve_start_us = mc.t_solve_start_us;
  times.mcu_solve_end_us = mc.t_solve_end_us;
  times.mcu_tx_us = mc.t_tx_us;
  times.solve_us = mc.solve_us;
  derive(times, t);
  t->ping_rtt_us = ping_rtt_us;
  t->deadline_miss = t->total_us > static_cast<double>(period_us) ? 1 : 0;
}

// ---------------------------------------------------------------- RealtimeLoop

RealtimeLoop::RealtimeLoop(RealtimeIo io, LatencyAccount& account, const HostClock& clock,
                           int64_t physics_dt_us, long steps_per_tick, long ticks, bool ping,
                           RealtimeTuning tuning)
    : io_(std::move(io)),
      account_(account),
      clock_(clock),
      dt_us_(physics_dt_us),
      steps_per_tick_(steps_per_tick),
      ticks_(ticks),
      ping_(ping),
      tuning_(tuning),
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
  auto it = std::find_if(outstanding_.begin(), outstanding_.end(),
                         [&](const Outstanding& o) { return o.tick == seq; });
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

  nmpcm_lcm::motor_command_t ce = motor_command_record(mc, sim_us_, stale ? -1 : sim_us_);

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
  account_.account_tick(mc, o.host_tx_us, host_rx, last_rtt_us_, period_us_, &tt);
  last_rtt_us_ = 0;
  if (tt.deadline_miss) ++st_.late;
  io_.record(ce, tt);
}

bool RealtimeLoop::awaiting_answer(int64_t now) const {
  for (const Outstanding& o : outstanding_) {
    if (now - o.host_tx_us < busy_await_us(period_us_)) return true;
  }
  return false;
}

void RealtimeLoop::wait_until(int64_t due) {
  // Sleep in the link's read (it wakes at once for arriving bytes) until spin_us
  // before the deadline, then poll without blocking: the wake-up latency of the
  // sleep (docs/performance.md, "wake-up latency") is absorbed by the spin. Busy mode
  // also spins while an answer is awaited: its arrival then needs no wake-up either.
  const int64_t spin_from = due - tuning_.spin_us;
  for (int64_t now = clock_.now_us(); now < due; now = clock_.now_us()) {
    maybe_ping(now, due);
    if (tuning_.busy && (now >= spin_from || awaiting_answer(now))) {
      io_.poll(std::chrono::microseconds(0));
      ++st_.busy_polls;
      boards::host::cpu_relax();
    } else if (now < spin_from) {
      int64_t until = spin_from;
      if (ping_ && next_ping_ > now && next_ping_ < until) until = next_ping_;
      io_.poll(std::chrono::microseconds(std::max<int64_t>(1, until - now)));
    } else if (!tuning_.spin_reads) {
      // Busy-wait on the clock alone: a read of a pty can block until a kernel worker
      // of normal priority has moved the bytes (docs/link.md, "Pseudo-terminal latency").
      while (clock_.now_us() < due) {
      }
    } else {
      io_.poll(std::chrono::microseconds(0));
    }
  }
}

void RealtimeLoop::maybe_ping(int64_t now, int64_t due) {
  // A Ping goes out when due and nothing is outstanding (it would queue behind a
  // SensorFrame in the MCU and measure its solve) and far enough from the next
  // frame; after two periods without such a gap, regardless.
  if (!ping_ || now < next_ping_) return;
  const bool quiet = outstanding_.empty() && due - now > period_us_ / 4;
  if (!quiet && now < next_ping_ + 2 * tuning_.ping_period_us) return;
  proto::Ping p{};
  p.ping_id = ping_id_++;
  p.host_tx_us = static_cast<uint64_t>(clock_.now_us());
  io_.send_ping(p);
  ++st_.pings;
  next_ping_ = now + tuning_.ping_period_us;
}

RealtimeStats RealtimeLoop::run() {
  const long total_steps = ticks_ * steps_per_tick_;
  const int64_t t0 = clock_.now_us() + 1000;
  next_ping_ = t0 + period_us_ / 2;
  outstanding_.reserve(64);
  proto::SensorFrame sf{};
  for (long step = 0; step <= total_steps; ++step) {
    sim_us_ = static_cast<int64_t>(step) * dt_us_;
    io_.set_time(sim_us_);
    const bool tick = step % steps_per_tick_ == 0;
    const long k = step / steps_per_tick_;
    if (tick && k < ticks_ && io_.before_tick) io_.before_tick(k);
    if (tick && (k == ticks_ || (io_.stop && io_.stop()))) {  // the closing truth
      io_.begin_tick(k, nullptr);
      break;
    }
    // The plant's state at this step is known now: the frame (truth, sensors, their
    // records) is prepared before its due time and only written when due.
    if (tick) {
      sf = proto::SensorFrame{};
      io_.begin_tick(k, &sf);
    }
    const int64_t due = t0 + sim_us_;
    wait_until(due);
    const int64_t lateness = clock_.now_us() - due;
    st_.max_step_lateness_us = std::max(st_.max_step_lateness_us, lateness);
    if (lateness > dt_us_) ++st_.late_steps;
    if (tick) {  // written at its due time, before anything else
      outstanding_.push_back({k, clock_.now_us()});
      io_.send_sensor(sf);
      ++st_.frames;
    }
    // Anything that arrived meanwhile is applied before this step.
    io_.poll(std::chrono::microseconds(0));
    if (tick) io_.progress(k, 0);
    io_.step();
  }
  // Answers still in flight: wait up to two periods, then they are missing.
  const int64_t drain_end = clock_.now_us() + 2 * period_us_;
  for (int64_t now = clock_.now_us(); !outstanding_.empty() && now < drain_end;
       now = clock_.now_us()) {
    io_.poll(std::chrono::microseconds(drain_end - now));
  }
  st_.missing = outstanding_.size();
  return st_;
}

}  // namespace nmpcm::rig
