#include "nmpcm/rig/failsafe_latency.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <thread>

#include "nmpcm/protocol/codec.hpp"
#include "nmpcm/rig/emulated_transport.hpp"
#include "nmpcm/rig/realtime.hpp"
#include "nmpcm/rig/session.hpp"

namespace nmpcm::rig {

namespace proto = nmpcm::protocol;
using Clock = std::chrono::steady_clock;

namespace {

constexpr uint16_t kFirmwareDefaultTimeoutMs = 50;  // app.hpp kDefaultSensorTimeoutMs

// A minimal client: frames out, frames in, wait for one answer.
class Client {
 public:
  Client(link::Transport& t, std::chrono::milliseconds timeout) : t_(t), timeout_(timeout) {}

  template <class Msg>
  void send(const Msg& m) {
    const size_t n = proto::encode_frame(m, seq_++, buf_, sizeof(buf_));
    t_.write(buf_, n);
  }

  // Reads until pred(frame) is true for a decoded frame; false on timeout.
  template <class Pred>
  bool wait(Pred&& pred) {
    const auto deadline = Clock::now() + timeout_;
    bool done = false;
    while (!done) {
      const auto now = Clock::now();
      if (now >= deadline) return false;
      const size_t n = t_.read(
          rx_, sizeof(rx_), std::chrono::duration_cast<std::chrono::microseconds>(deadline - now));
      if (n == 0) {
        if (t_.has_virtual_clock()) return false;  // in-process: nothing now is nothing ever
        continue;
      }
      decoder_.feed(rx_, n, [&](const proto::FrameView& f) {
        if (!done && pred(f)) done = true;
      });
    }
    return true;
  }

 private:
  link::Transport& t_;
  std::chrono::milliseconds timeout_;
  proto::Decoder decoder_;
  uint8_t buf_[proto::kMaxFrameBytes];
  uint8_t rx_[4096];
  uint16_t seq_ = 0;
};

double nearest_rank(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  size_t rank = static_cast<size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
  rank = std::clamp<size_t>(rank, 1, v.size());
  return v[rank - 1];
}

// One measurement: the link, the client, the clocks and the trials' figures.
class FailsafeTrials {
 public:
  FailsafeTrials(const FailsafeLatencyOptions& o, link::Transport& t, FailsafeLatencyResult& r)
      : o_(o), t_(t), r_(r), c_(t, o.answer_timeout), rng_(o.seed) {}

  // Hello -> HelloAck (the firmware may still be booting: a few tries).
  void handshake();
  // One trial; false: the host stalled between two valid frames (not a trial, run again).
  bool run_trial(int trial);

 private:
  [[noreturn]] void fail(int trial, const std::string& what) const {
    throw SessionError("failsafe-latency: trial " + std::to_string(trial) + " on " + r_.describe +
                       ": " + what);
  }
  void advance(int64_t us);
  void configure(int trial, uint8_t arm);
  // One SensorFrame and its answer.
  void exchange(int trial, bool valid, proto::MotorCommand* mc);
  // Probes after the loss until the answer is the safe command; returns the receive
  // time of the last probe answered not yet safe (last_valid_us: none).
  uint64_t probe_until_safe(int trial, uint64_t last_valid_us, proto::MotorCommand* mc);
  // The firmware's own figures (the next Status), checked against the probes' bracket.
  void record_status(int trial, uint64_t last_valid_us, uint64_t not_yet_rx, uint64_t safe_tx);

  const FailsafeLatencyOptions& o_;
  link::Transport& t_;
  FailsafeLatencyResult& r_;
  Client c_;
  std::mt19937_64 rng_;
  uint64_t mcu_t_ = 1'000'000;  // virtual clock [us]
  uint64_t sim_t_ = 0;          // SensorFrame sample time [us]
  uint32_t seq_ = 0;
  uint32_t config_id_ = 100;
};

void FailsafeTrials::advance(int64_t us) {
  if (r_.virtual_clock) {
    mcu_t_ += static_cast<uint64_t>(us);
    t_.set_mcu_time_us(mcu_t_);
  } else {
    std::this_thread::sleep_for(std::chrono::microseconds(us));
  }
}

void FailsafeTrials::handshake() {
  t_.set_mcu_time_us(mcu_t_);
  proto::Hello h{};
  h.protocol_version = proto::kProtocolVersion;
  h.schema_hash = proto::kSchemaHash;
  h.host_nonce = static_cast<uint32_t>(o_.seed * 2654435761u + 7u);
  proto::HelloAck ack{};
  for (int tries = 0;; ++tries) {  // the firmware may still be booting
    c_.send(h);
    if (c_.wait([&](const proto::FrameView& f) {
          return proto::decode_payload(f, &ack) && ack.host_nonce == h.host_nonce;
        })) {
      break;
    }
    if (tries >= 3) fail(0, "no HelloAck");
  }
  if (ack.schema_hash != proto::kSchemaHash)
    fail(0, "the firmware's schema hash differs from the rig's");
}

void FailsafeTrials::configure(int trial, uint8_t arm) {
  proto::Config cfg{};
  cfg.config_id = ++config_id_;
  cfg.arm = arm;
  cfg.controller = static_cast<uint8_t>(proto::ControllerKind::kPid);
  cfg.estimator = static_cast<uint8_t>(proto::Estimator::kTruth);
  cfg.sensor_timeout_ms = o_.sensor_timeout_ms;
  cfg.ts_s = 0.02f;
  c_.send(cfg);
  proto::ConfigAck ca{};
  if (!c_.wait([&](const proto::FrameView& f) {
        return proto::decode_payload(f, &ca) && ca.config_id == cfg.config_id;
      })) {
    fail(trial, "no ConfigAck");
  }
  if (!ca.accepted)
    fail(trial,
         "Config (arm = " + std::to_string(arm) + ") refused, reason " + std::to_string(ca.reason));
}

void FailsafeTrials::exchange(int trial, bool valid, proto::MotorCommand* mc) {
  proto::SensorFrame sf{};
  sf.sensor_seq = ++seq_;
  sf.sim_time_us = sim_t_;
  sf.ref_mode = static_cast<uint8_t>(proto::RefMode::kPosition);
  sf.ref_pos_W_m[2] = 1.0f;
  if (valid) {
    sf.valid = proto::kValidTruth;
    sf.truth_state[2] = 1.0f;  // hovering at the setpoint
    sf.accel_B_mps2[2] = 9.81f;
  }
  c_.send(sf);
  if (!c_.wait([&](const proto::FrameView& f) {
        return proto::decode_payload(f, mc) && mc->sensor_seq == sf.sensor_seq;
      })) {
    fail(trial,
         std::string("no MotorCommand answering a ") + (valid ? "valid SensorFrame" : "probe"));
  }
}

uint64_t FailsafeTrials::probe_until_safe(int trial, uint64_t last_valid_us,
                                          proto::MotorCommand* mc) {
  uint64_t not_yet_rx = last_valid_us;  // the last probe answered armed (none yet)
  for (;;) {
    advance(o_.probe_us);
    ++r_.probes;
    exchange(trial, false, mc);
    const bool safe = (mc->flags & proto::kFlagFailsafe) != 0 && mc->rotor_radps[0] == 0.0f &&
                      mc->rotor_radps[1] == 0.0f && mc->rotor_radps[2] == 0.0f &&
                      mc->rotor_radps[3] == 0.0f;
    if (mc->t_rx_us < last_valid_us) fail(trial, "the MCU clock went back (reset?)");
    if (safe) return not_yet_rx;
    not_yet_rx = mc->t_rx_us;
    if (mc->t_rx_us - last_valid_us > 2'000'000) {
      fail(trial, "no failsafe within 2 s of MCU time after the last valid frame");
    }
  }
}

void FailsafeTrials::record_status(int trial, uint64_t last_valid_us, uint64_t not_yet_rx,
                                   uint64_t safe_tx) {
  // The firmware's own figures: the next Status (10 Hz of MCU time).
  proto::Status st{};
  bool got = false;
  for (int k = 0; !got && k < (r_.virtual_clock ? 400 : 1); ++k) {
    if (r_.virtual_clock) advance(1000);
    got = c_.wait([&](const proto::FrameView& f) {
      return proto::decode_payload(f, &st) && st.failsafe != 0;
    });
  }
  if (!got) fail(trial, "no Status reporting the latched failsafe");
  if (st.failsafe != static_cast<uint8_t>(proto::FailsafeReason::kSensorTimeout)) {
    fail(trial, "the failsafe latched for another reason (" + std::to_string(st.failsafe) + ")");
  }
  if (st.last_sensor_us != last_valid_us) {
    fail(trial, "Status.last_sensor_us " + std::to_string(st.last_sensor_us) +
                    " is not the last valid frame's receive time " + std::to_string(last_valid_us));
  }
  // The probes bracket the latch on the MCU's clock: a check of the reported time.
  if (st.failsafe_us <= not_yet_rx || st.failsafe_us > safe_tx) {
    fail(trial, "Status.failsafe_us " + std::to_string(st.failsafe_us) +
                    " outside the probes' bracket (" + std::to_string(not_yet_rx) + ", " +
                    std::to_string(safe_tx) + "]");
  }
  r_.latency_us.push_back(static_cast<double>(st.failsafe_us - st.last_sensor_us));
  r_.probe_safe_us.push_back(static_cast<double>(safe_tx - last_valid_us));
  r_.not_yet_us.push_back(static_cast<double>(not_yet_rx - last_valid_us));
}

bool FailsafeTrials::run_trial(int trial) {
  configure(trial, 0);  // a latched failsafe is cleared only by a disarm, then an arm
  configure(trial, 1);
  proto::MotorCommand mc{};
  bool armed = true;
  for (int j = 0; j < o_.valid_frames && armed; ++j) {
    // Virtual clock: 20 ms apart, as at 50 Hz; a real link: 1 ms apart (a loaded host
    // must not stall past the sensor timeout before the loss even starts).
    advance(r_.virtual_clock ? 20'000 : 1'000);
    sim_t_ += 20'000;
    exchange(trial, true, &mc);
    armed = (mc.flags & proto::kFlagArmed) != 0 && (mc.flags & proto::kFlagFailsafe) == 0;
  }
  if (!armed) {
    // The host stalled between two valid frames (the failsafe did its job): not a trial.
    if (r_.virtual_clock || r_.restarted_trials >= static_cast<uint64_t>(o_.trials)) {
      fail(trial,
           "the MCU did not answer a valid frame armed (flags " + std::to_string(mc.flags) + ")");
    }
    return false;
  }
  if (mc.rotor_radps[0] == 0.0f) fail(trial, "rotors at 0 before the loss: nothing to measure");
  const uint64_t last_valid_us = mc.t_rx_us;
  // The loss, at a random phase of the emulated MCU's probe grid.
  if (r_.virtual_clock) {
    std::uniform_int_distribution<int64_t> phase(0, o_.probe_us - 1);
    mcu_t_ += static_cast<uint64_t>(phase(rng_));
  }
  const uint64_t not_yet_rx = probe_until_safe(trial, last_valid_us, &mc);
  record_status(trial, last_valid_us, not_yet_rx, mc.t_tx_us);
  return true;
}

}  // namespace

FailsafeLatencyResult measure_failsafe_latency(const FailsafeLatencyOptions& o) {
  if (o.trials < 1 || o.valid_frames < 1 || o.probe_us < 1) {
    throw SessionError("failsafe-latency: trials, valid frames and the probe period must be >= 1");
  }
  std::unique_ptr<link::Transport> t;
  try {
    t = o.transport_factory ? o.transport_factory() : open_rig_transport(o.mcu, o.link, true);
  } catch (const link::LinkError& e) {
    throw SessionError(std::string("failsafe-latency: link: ") + e.what());
  }
  FailsafeLatencyResult r;
  r.mcu = o.mcu;
  r.describe = t->describe();
  r.sensor_timeout_ms = o.sensor_timeout_ms == 0 ? kFirmwareDefaultTimeoutMs : o.sensor_timeout_ms;
  r.probe_us = o.probe_us;
  r.virtual_clock = t->has_virtual_clock();
  std::unique_ptr<RealtimeGuard> rt;
  if (o.rt_priority && !r.virtual_clock) {
    rt = std::make_unique<RealtimeGuard>(true, t->mcu_pid(), o.mcu == "pty");
    r.rt = rt->to_json();
  }
  try {
    FailsafeTrials trials(o, *t, r);
    trials.handshake();
    for (int trial = 1; trial <= o.trials;) {
      if (trials.run_trial(trial)) {
        ++trial;
      } else {
        ++r.restarted_trials;
      }
    }
  } catch (const link::LinkError& e) {
    throw SessionError(std::string("failsafe-latency: link: ") + e.what());
  }
  r.min_us = *std::min_element(r.latency_us.begin(), r.latency_us.end());
  r.max_us = *std::max_element(r.latency_us.begin(), r.latency_us.end());
  r.p50_us = nearest_rank(r.latency_us, 50);
  r.p99_us = nearest_rank(r.latency_us, 99);
  r.probe_safe_p50_us = nearest_rank(r.probe_safe_us, 50);
  r.probe_safe_p99_us = nearest_rank(r.probe_safe_us, 99);
  r.probe_safe_max_us = *std::max_element(r.probe_safe_us.begin(), r.probe_safe_us.end());
  r.not_yet_p99_us = nearest_rank(r.not_yet_us, 99);
  r.not_yet_max_us = *std::max_element(r.not_yet_us.begin(), r.not_yet_us.end());
  return r;
}

std::string failsafe_latency_text(const FailsafeLatencyResult& r, double bound_ms) {
  char b[768];
  std::snprintf(
      b, sizeof(b),
      "failsafe latency on %s (%s), %zu trials, sensor timeout %u ms, probe every %lld us%s:\n"
      "  min %.3f ms, p50 %.3f ms, p99 %.3f ms, max %.3f ms (measured by the MCU: "
      "Status.failsafe_us - "
      "last_sensor_us)\n"
      "  probes (MCU clock): the last still armed at p99 %.3f / max %.3f ms, the first safe sent "
      "at p50 "
      "%.3f / p99 %.3f / max %.3f ms\n"
      "  p99 <= %.0f ms: %s%s%s\n",
      r.mcu.c_str(), r.describe.c_str(), r.latency_us.size(), unsigned{r.sensor_timeout_ms},
      static_cast<long long>(r.probe_us),
      r.virtual_clock ? " of virtual MCU time" : " of wall time", r.min_us / 1000, r.p50_us / 1000,
      r.p99_us / 1000, r.max_us / 1000, r.not_yet_p99_us / 1000, r.not_yet_max_us / 1000,
      r.probe_safe_p50_us / 1000, r.probe_safe_p99_us / 1000, r.probe_safe_max_us / 1000, bound_ms,
      r.p99_us <= bound_ms * 1000 ? "yes" : "NO",
      r.rt.is_null()
          ? ""
          : (std::string(" (SCHED_FIFO: rig ") + (r.rt.value("sched_fifo", false) ? "yes" : "no") +
             ", MCU " + (r.rt.value("mcu_sched_fifo", false) ? "yes" : "no") + ")")
                .c_str(),
      r.restarted_trials ? (" (" + std::to_string(r.restarted_trials) +
                            " trials redone: the host stalled past the timeout before the loss)")
                               .c_str()
                         : "");
  return b;
}

nlohmann::json failsafe_latency_json(const FailsafeLatencyResult& r, double bound_ms) {
  return {{"mcu", r.mcu},
          {"link", r.describe},
          {"trials", r.latency_us.size()},
          {"sensor_timeout_ms", r.sensor_timeout_ms},
          {"probe_us", r.probe_us},
          {"virtual_clock", r.virtual_clock},
          {"latency_ms",
           {{"min", r.min_us / 1000},
            {"p50", r.p50_us / 1000},
            {"p99", r.p99_us / 1000},
            {"max", r.max_us / 1000}}},
          {"not_yet_ms", {{"p99", r.not_yet_p99_us / 1000}, {"max", r.not_yet_max_us / 1000}}},
          {"probe_safe_ms",
           {{"p50", r.probe_safe_p50_us / 1000},
            {"p99", r.probe_safe_p99_us / 1000},
            {"max", r.probe_safe_max_us / 1000}}},
          {"bound_ms", bound_ms},
          {"p99_within_bound", r.p99_us <= bound_ms * 1000},
          {"probes", r.probes},
          {"restarted_trials", r.restarted_trials},
          {"rt", r.rt},
          {"latency_us", r.latency_us},
          {"probe_safe_us", r.probe_safe_us},
          {"not_yet_us", r.not_yet_us}};
}

}  // namespace nmpcm::rig
