#include "nmpcm/rig/session.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <deque>
#include <filesystem>
#include <fstream>
#include <thread>

#include "nmpcm/core/quad_params.hpp"
#include "nmpcm/protocol/codec.hpp"
#include "nmpcm/rig/emulated_transport.hpp"
#include "nmpcm/rig/host_controller.hpp"
#include "nmpcm/rig/realtime.hpp"
#include "nmpcm/rig/interrupt.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/reliability.hpp"
#include "nmpcm/rig/reliability_report.hpp"
#include "nmpcm/rig/report.hpp"
#include "nmpcm/sim/quad_plant.hpp"
#include "nmpcm/sim/scenario.hpp"
#include "nmpcm/sim/sensors.hpp"

#ifndef NMPCM_SOURCE_VERSION
#define NMPCM_SOURCE_VERSION "unknown"
#endif

namespace nmpcm::rig {

namespace proto = nmpcm::protocol;
using Clock = std::chrono::steady_clock;

// The log's record of the plant's truth and the reference at tick k.
static nmpcm_lcm::truth_t truth_record(const sim::PlantTruth& truth, const sim::ReferenceSample& ref, int64_t utime,
                                       long k) {
  nmpcm_lcm::truth_t te{};
  te.utime = utime;
  te.tick = static_cast<int32_t>(k);
  std::copy(truth.x, truth.x + 12, te.state);
  std::copy(truth.rotor_radps, truth.rotor_radps + 4, te.rotor_radps);
  te.ref_mode = static_cast<int8_t>(ref.mode);
  std::copy(ref.pos_W_m, ref.pos_W_m + 3, te.ref_pos_W_m);
  te.ref_yaw_rad = ref.yaw_rad;
  te.ref_att_rad[0] = ref.att_rad[0];
  te.ref_att_rad[1] = ref.att_rad[1];
  return te;
}

DelayPolicy DelayPolicy::parse(const std::string& text) {
  DelayPolicy d;
  if (text == "zero") return d;
  if (text == "measured") {
    d.kind = Kind::kMeasured;
    return d;
  }
  if (text.rfind("fixed:", 0) == 0) {
    const std::string n = text.substr(6);
    char* end = nullptr;
    const long long us = std::strtoll(n.c_str(), &end, 10);
    if (!n.empty() && end && *end == '\0' && us >= 0) {
      d.kind = Kind::kFixed;
      d.fixed_us = us;
      return d;
    }
  }
  if (text == "qemu" || text.rfind("qemu:", 0) == 0) {
    d.kind = Kind::kQemu;
    if (text.size() > 4) {
      const std::string n = text.substr(5);
      char* end = nullptr;
      const double cpi = std::strtod(n.c_str(), &end);
      if (n.empty() || !end || *end != '\0' || !(cpi > 0.0) || !(cpi < 100.0)) {
        throw SessionError("--delay '" + text + "': the cycles per instruction must be a number in (0, 100)");
      }
      d.cpi = cpi;
    }
    return d;
  }
  throw SessionError("--delay '" + text +
                     "': expected zero, measured, fixed:US (microseconds >= 0) or qemu[:CPI] (--mcu qemu)");
}

int64_t DelayPolicy::qemu_delay_us(uint32_t instructions) const {
  return std::llround(static_cast<double>(instructions) * cpi / kTeensyClockMhz);
}

std::string DelayPolicy::to_string() const {
  switch (kind) {
    case Kind::kZero:
      return "zero";
    case Kind::kMeasured:
      return "measured";
    case Kind::kFixed:
      return "fixed:" + std::to_string(fixed_us);
    case Kind::kQemu: {
      char buf[32];
      std::snprintf(buf, sizeof buf, "qemu:%g", cpi);
      return buf;
    }
  }
  return "?";
}

ControllerChoice ControllerChoice::parse(const std::string& t) {
  ControllerChoice c;
  if (t == "pid") {
    c.name = "pid";
    c.mcu_kind = proto::ControllerKind::kPid;
  } else if (t == "nmpc" || t == "nmpc-pid") {
    c.name = "nmpc-pid";
    c.mcu_kind = proto::ControllerKind::kNmpcPid;
  } else if (t == "nmpc-full") {
    c.name = "nmpc-full";
    c.mcu_kind = proto::ControllerKind::kNmpcFull;
  } else if (t == "nmpc-ipopt") {
    c.name = "nmpc-ipopt";
    c.mcu_kind = proto::ControllerKind::kHold;
    c.host_ipopt = true;
  } else {
    throw SessionError("--controller '" + t + "': expected pid, nmpc, nmpc-pid, nmpc-full or nmpc-ipopt");
  }
  return c;
}

std::string fresh_run_dir(const std::string& base, const std::string& scenario, const std::string& controller,
                          uint64_t seed) {
  std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof(stamp), "%Y%m%d-%H%M%S", &tm);
  std::string name = std::string(stamp) + "-" + scenario + "-" + controller + "-s" + std::to_string(seed);
  for (char& c : name)
    if (c == '/' || c == ' ') c = '_';
  std::string dir = base + "/" + name;
  for (int n = 2; std::filesystem::exists(dir); ++n) dir = base + "/" + name + "-" + std::to_string(n);
  return dir;
}

namespace {

const char* refusal_name(uint8_t r) {
  switch (static_cast<proto::ConfigRefusal>(r)) {
    case proto::ConfigRefusal::kNone:
      return "none";
    case proto::ConfigRefusal::kBadController:
      return "controller not available on this firmware";
    case proto::ConfigRefusal::kBadHorizon:
      return "horizon out of range";
    case proto::ConfigRefusal::kBadTimeout:
      return "bad sensor timeout";
    case proto::ConfigRefusal::kBadPeriod:
      return "bad control period";
    case proto::ConfigRefusal::kBadMass:
      return "bad mass";
    case proto::ConfigRefusal::kBadWeights:
      return "bad weights";
    case proto::ConfigRefusal::kRearmNeedsDisarm:
      return "re-arm needs a disarm first";
  }
  return "unknown reason";
}

std::string hex32(uint32_t v) {
  char b[16];
  std::snprintf(b, sizeof(b), "0x%08x", v);
  return b;
}

// The session's state; one instance per run_session call.
class Session {
 public:
  explicit Session(const SessionOptions& o) : opt_(o) {}

  SessionResult run();

 private:
  // Sends one message as a frame (recorded on NMPCM_WIRE_TX).
  template <class Msg>
  void send(const Msg& m) {
    const size_t n = proto::encode_frame(m, tx_seq_++, tx_buf_, sizeof(tx_buf_));
    if (n == 0) throw SessionError("internal: frame buffer too small for " + std::string(Msg::kName));
    if (rec_ && opt_.record_wire) rec_->write_wire(kChWireTx, now_us_, tx_buf_, n);
    transport_->write(tx_buf_, n);
    tx_len_ = n;
    ++frames_sent_;
  }
  // Sends the last frame again, byte for byte (same seq): the timeout policy's resend.
  void resend_last() {
    if (rec_ && opt_.record_wire) rec_->write_wire(kChWireTx, now_us_, tx_buf_, tx_len_);
    transport_->write(tx_buf_, tx_len_);
    ++frames_sent_;
  }

  // Reads and dispatches frames until done() is true or the timeout passes.
  // Returns false on timeout.
  template <class Done>
  bool pump_until(Done&& done, std::chrono::milliseconds timeout);
  // Waits for done() after the frame just sent, resending it (same bytes) up to
  // resend_limit times; every unanswered wait counts as a timeout. False: no answer.
  template <class Done>
  bool await_answer(Done&& done) {
    for (int attempt = 0;; ++attempt) {
      if (pump_until(done, opt_.command_timeout)) return true;
      ++timeouts_;
      ++lockstep_.timeouts;
      if (attempt >= opt_.resend_limit) return false;
      ++lockstep_.resends;
      resend_last();
    }
  }

  void on_frame(const proto::FrameView& f);
  // Real-time mode and latency accounting (realtime.hpp).
  void ping_once(uint32_t id);
  void run_realtime(const sim::Scenario& sc, sim::QuadPlant& plant, sim::SensorSuite& sensors, long ticks,
                    long steps_per_tick, int64_t physics_dt_us);
  void record_status(const proto::Status& s);
  [[noreturn]] void fail(const std::string& what);
  // Hello -> HelloAck (a fresh nonce each time); `what` names the step in errors.
  void handshake(const std::string& what);
  // Config (the session's cfg_, a fresh config_id) -> ConfigAck, accepted.
  void arm(const std::string& what);
  // Clock offset of a byte link from a burst of 8 Pings (first id given).
  void ping_burst(uint32_t first_id);
  // MCU resets (lockstep): after tick k, acts on what the dispatcher saw.
  void check_reset(long k);
  bool reconnect_after(long k, const link::LinkError& e);
  // The reset whose gap is open ends: first armed command at tick first (-1: none
  // until end_tick, the first tick not run); records the NMPCM_MCU_RESET event.
  void close_reset_gap(long first, long end_tick);
  // The NMPCM_RELIABILITY event (before the session end; also when failing).
  void write_reliability();

  SessionOptions opt_;
  std::unique_ptr<link::Transport> transport_;
  std::unique_ptr<Recorder> rec_;
  proto::Decoder decoder_;
  uint8_t tx_buf_[proto::kMaxFrameBytes];
  uint8_t rx_buf_[4096];
  uint16_t tx_seq_ = 0;
  size_t tx_len_ = 0;
  faults::FaultLayer* fault_layer_ = nullptr;  // owned by transport_, if --fault
  LockstepCounters lockstep_;
  int64_t now_us_ = 0;  // simulation time: every event's timestamp
  uint64_t frames_sent_ = 0;
  uint64_t timeouts_ = 0;
  uint64_t unexpected_ = 0;  // valid frames whose payload did not decode

  // What the dispatcher saw last.
  bool have_hello_ack_ = false;
  proto::HelloAck hello_ack_{};
  bool have_config_ack_ = false;
  proto::ConfigAck config_ack_{};
  bool have_command_ = false;
  proto::MotorCommand command_{};
  std::vector<std::string> firmware_log_;

  std::function<void(bool)> write_manifest_;
  bool manifest_written_ = false;
  RunLog log_;  // what the report is computed from (wire bytes not kept)
  Clock::time_point wall_start_;
  int ticks_done_ = 0;
  uint64_t held_streak_ = 0;
  double duration_s_ = 0;
  HostClock host_clock_;
  std::unique_ptr<LatencyAccount> account_;
  std::unique_ptr<RealtimeGuard> rt_guard_;
  RealtimeLoop* rt_loop_ = nullptr;  // set while the real-time loop runs
  nlohmann::json realtime_stats_;   // RealtimeStats of the run (report.json "realtime")
  uint32_t last_pong_id_ = 0;
  double last_rtt_us_ = 0;  // lockstep: last Ping round trip since the previous tick

  // Handshake and arming (sent again after an MCU reset).
  uint32_t hello_nonce_base_ = 0;  // from the seed
  uint32_t hellos_ = 0;            // Hellos sent (the nonce of the next one derives from it)
  proto::Config cfg_{};            // the arming Config (config_id incremented per send)
  // MCU resets (docs/reliability.md, "MCU reset mid-run").
  bool armed_expected_ = false;    // armed by the session and no reset since
  uint32_t boot_counter_ = 0;      // of the last HelloAck
  bool reset_by_status_ = false;   // a Status with another boot counter, or its uptime went back
  bool reset_by_command_ = false;  // an unarmed answer without failsafe, or the MCU clock went back
  bool clock_went_back_ = false;   // the MCU's clock (Status uptime, MotorCommand t_rx) went back
  bool have_status_uptime_ = false;
  uint64_t last_status_uptime_us_ = 0;
  bool have_cmd_rx_ = false;
  uint64_t last_cmd_rx_us_ = 0;
  long last_controlled_tick_ = -1;  // last tick answered by an armed MCU
  bool reset_gap_open_ = false;
  long reset_gap_start_ = 0;        // first tick of the open gap
  nmpcm_lcm::mcu_reset_t open_reset_{};
  int resets_detected_ = 0;
  int reconnects_ = 0;  // --reconnect: the link came back after a disconnect
  bool stopped_on_reset_ = false;
  std::string stop_message_;
  int64_t period_us_ = 0;
  int interrupted_ = 0;  // the signal that stopped the run, or 0
  std::chrono::milliseconds tick_wait_{2000};  // per try of a tick's SensorFrame
  static constexpr std::chrono::milliseconds kPingWait{200};
};

template <class Done>
bool Session::pump_until(Done&& done, std::chrono::milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  while (!done()) {
    const auto now = Clock::now();
    if (now >= deadline) return false;
    const auto left = std::chrono::duration_cast<std::chrono::microseconds>(deadline - now);
    const size_t n = transport_->read(rx_buf_, sizeof(rx_buf_), left);
    if (n == 0) {
      // An in-process MCU answers synchronously: nothing now means nothing ever.
      if (transport_->has_virtual_clock()) return done();
      continue;
    }
    if (rec_ && opt_.record_wire) rec_->write_wire(kChWireRx, now_us_, rx_buf_, n);
    decoder_.feed(rx_buf_, n, [this](const proto::FrameView& f) { on_frame(f); });
  }
  return true;
}

void Session::on_frame(const proto::FrameView& f) {
  const bool ok = proto::dispatch(f, [this](const auto& m) {
    using M = std::decay_t<decltype(m)>;
    if constexpr (std::is_same_v<M, proto::HelloAck>) {
      hello_ack_ = m;
      have_hello_ack_ = true;
    } else if constexpr (std::is_same_v<M, proto::ConfigAck>) {
      config_ack_ = m;
      have_config_ack_ = true;
    } else if constexpr (std::is_same_v<M, proto::MotorCommand>) {
      // An MCU that was armed answering unarmed without a failsafe, or whose clock went
      // back, has rebooted (a reset loses the arming; only a Config disarms otherwise).
      if (armed_expected_ && (m.flags & proto::kFlagArmed) == 0 && (m.flags & proto::kFlagFailsafe) == 0) {
        reset_by_command_ = true;
      }
      if (armed_expected_ && have_cmd_rx_ && m.t_rx_us < last_cmd_rx_us_) {
        reset_by_command_ = true;
        clock_went_back_ = true;
      }
      have_cmd_rx_ = true;
      last_cmd_rx_us_ = m.t_rx_us;
      if (rt_loop_) {
        // Real time: an armed answer to a frame sent after the re-arming closes the gap.
        const long seq = static_cast<long>(m.sensor_seq);
        if ((m.flags & proto::kFlagArmed) != 0 && !reset_by_command_ && !reset_by_status_) {
          if (reset_gap_open_ && seq >= open_reset_.tick) close_reset_gap(seq, seq);
          last_controlled_tick_ = std::max(last_controlled_tick_, seq);
        }
        rt_loop_->on_command(m);
        return;
      }
      if (have_command_ && m.sensor_seq != command_.sensor_seq) ++lockstep_.stale_commands;
      command_ = m;
      have_command_ = true;
    } else if constexpr (std::is_same_v<M, proto::Pong>) {
      if (rt_loop_) {
        rt_loop_->on_pong(m);
        return;
      }
      link::PingSample ps{m.host_tx_us, m.mcu_rx_us, m.mcu_tx_us, static_cast<uint64_t>(host_clock_.now_us())};
      if (account_) {
        account_->add_pong(ps);
        if (!account_->rtts_us().empty()) last_rtt_us_ = account_->rtts_us().back();
      }
      last_pong_id_ = m.ping_id;
    } else if constexpr (std::is_same_v<M, proto::Status>) {
      record_status(m);
    } else if constexpr (std::is_same_v<M, proto::Log>) {
      char text[sizeof(m.text) + 1] = {};
      std::memcpy(text, m.text, sizeof(m.text));
      firmware_log_.emplace_back(text);
    }
  });
  if (!ok) ++unexpected_;
}

void Session::record_status(const proto::Status& s) {
  // A new boot counter (or an uptime that went back) is a reset of the MCU.
  if (armed_expected_ && s.boot_counter != boot_counter_) reset_by_status_ = true;
  if (armed_expected_ && have_status_uptime_ && s.uptime_us < last_status_uptime_us_) {
    reset_by_status_ = true;
    clock_went_back_ = true;
  }
  have_status_uptime_ = true;
  last_status_uptime_us_ = s.uptime_us;
  nmpcm_lcm::status_t e;
  e.utime = now_us_;
  e.uptime_us = static_cast<int64_t>(s.uptime_us);
  e.boot_counter = s.boot_counter;
  e.armed = s.armed;
  e.failsafe = s.failsafe;
  e.controller = s.controller;
  e.frames_ok = s.frames_ok;
  e.crc_errors = s.crc_errors;
  e.decode_errors = s.decode_errors;
  e.loop_overruns = s.loop_overruns;
  e.solver_failures = s.solver_failures;
  e.sensor_timeouts = s.sensor_timeouts;
  e.stack_free_bytes = s.stack_free_bytes;
  e.last_sensor_us = static_cast<int64_t>(s.last_sensor_us);
  e.failsafe_us = static_cast<int64_t>(s.failsafe_us);
  if (rec_) rec_->write(kChStatus, now_us_, e);
  log_.status.push_back(e);
}

void Session::fail(const std::string& what) {
  // The log says why it ends, then the caller hears it.
  if (rec_) {
    if (!manifest_written_ && write_manifest_) {
      try {
        write_manifest_(have_hello_ack_);
      } catch (const std::exception&) {
      }
    }
    nmpcm_lcm::session_end_t end{};
    end.utime = now_us_;
    end.ticks = ticks_done_;
    end.duration_s = static_cast<double>(now_us_) * 1e-6;
    end.wall_s = std::chrono::duration<double>(Clock::now() - wall_start_).count();
    const auto& st = decoder_.stats();
    end.frames_sent = static_cast<int64_t>(frames_sent_);
    end.frames_received = st.frames_ok;
    end.crc_errors = st.dropped_for(proto::DropReason::kBadCrc);
    end.dropped = st.dropped_total() - st.dropped_for(proto::DropReason::kBadCrc) + unexpected_;
    end.timeouts = static_cast<int64_t>(timeouts_);
    end.ok = 0;
    end.error = what;
    try {
      if (manifest_written_) write_reliability();
      rec_->write(kChSessionEnd, now_us_, end);
      rec_->close();
    } catch (const std::exception&) {
      // The original error matters more than a failed log close.
    }
  }
  throw SessionError(what);
}

void Session::ping_once(uint32_t id) {
  proto::Ping p;
  p.ping_id = id;
  p.host_tx_us = static_cast<uint64_t>(host_clock_.now_us());
  send(p);
  try {
    // A lost Ping is a lost clock sample, nothing more: no long wait (the MCU's sensor
    // timeout runs meanwhile on a byte link).
    if (!pump_until([&] { return last_pong_id_ == id; }, std::min(opt_.command_timeout, kPingWait))) ++timeouts_;
  } catch (const link::LinkError& e) {
    fail(std::string("ping: link: ") + e.what());
  }
}

void Session::ping_burst(uint32_t first_id) {
  if (transport_->has_virtual_clock()) return;  // the in-process MCU's clock is set by the rig
  for (uint32_t id = first_id; id < first_id + 8; ++id) ping_once(id);
}

void Session::handshake(const std::string& what) {
  proto::Hello hello;
  hello.protocol_version = proto::kProtocolVersion;
  hello.schema_hash = proto::kSchemaHash;
  hello.host_nonce = hello_nonce_base_ + 0x9e3779b9u * hellos_++;
  have_hello_ack_ = false;
  try {
    send(hello);  // a lost Hello/HelloAck is resent (timeout policy's K)
    if (!await_answer([&] { return have_hello_ack_ && hello_ack_.host_nonce == hello.host_nonce; })) {
      fail(what + ": no HelloAck from the MCU (" + transport_->describe() + ") within " +
           std::to_string(opt_.command_timeout.count()) + " ms (" + std::to_string(opt_.resend_limit + 1) +
           " tries); is the firmware running and speaking protocol v" +
           std::to_string(int{proto::kProtocolVersion}) + "?");
    }
  } catch (const link::LinkError& e) {
    fail(what + ": link: " + e.what());
  }
  if (hello_ack_.schema_hash != proto::kSchemaHash || hello_ack_.protocol_version != proto::kProtocolVersion) {
    fail(what + ": firmware schema hash " + hex32(hello_ack_.schema_hash) + " (protocol v" +
         std::to_string(int{hello_ack_.protocol_version}) + ") differs from the rig's " + hex32(proto::kSchemaHash) +
         " (protocol v" + std::to_string(int{proto::kProtocolVersion}) +
         "): rebuild the firmware and the rig from the same messages.def");
  }
}

void Session::arm(const std::string& what) {
  ++cfg_.config_id;
  have_config_ack_ = false;
  try {
    send(cfg_);  // a lost Config/ConfigAck is resent (same bytes)
    if (!await_answer([&] { return have_config_ack_ && config_ack_.config_id == cfg_.config_id; })) {
      fail(what + ": no ConfigAck from the MCU (" + transport_->describe() + ") within " +
           std::to_string(opt_.command_timeout.count()) + " ms (" + std::to_string(opt_.resend_limit + 1) +
           " tries)");
    }
  } catch (const link::LinkError& e) {
    fail(what + ": link: " + e.what());
  }
  if (!config_ack_.accepted) {
    fail(what + ": the firmware refused the configuration (" + refusal_name(config_ack_.reason) +
         ") for controller " + opt_.controller);
  }
  armed_expected_ = true;
  reset_by_status_ = false;
  reset_by_command_ = false;
  clock_went_back_ = false;
  have_cmd_rx_ = false;
  have_status_uptime_ = false;
}

void Session::check_reset(long k) {
  if (!armed_expected_ || (!reset_by_status_ && !reset_by_command_)) return;
  const char* by = reset_by_status_ ? "status" : "command";
  const bool clock_back = clock_went_back_;
  reset_by_status_ = false;
  reset_by_command_ = false;
  clock_went_back_ = false;
  const uint32_t old_boot = boot_counter_;
  const double t = static_cast<double>(now_us_) * 1e-6;
  const auto w0 = Clock::now();
  // Who is there now? A fresh Hello; a reset shows as a new boot counter.
  handshake("re-handshake after an MCU reset at tick " + std::to_string(k) + " (t = " + std::to_string(t) + " s)");
  if (hello_ack_.boot_counter == old_boot && !clock_back) {
    // Disarmed without a reset (only a Config does that): nothing to re-arm.
    armed_expected_ = false;
    firmware_log_.push_back("rig: the MCU answered unarmed at tick " + std::to_string(k) +
                            " with the same boot counter; not a reset, not re-armed");
    return;
  }
  boot_counter_ = hello_ack_.boot_counter;
  ++resets_detected_;
  if (reset_gap_open_) close_reset_gap(-1, k);  // a reset before the last one's gap closed
  reset_gap_open_ = true;
  // The gap: from the tick after the last armed answer (held ticks count), at the
  // earliest from this tick if an earlier gap ended here.
  reset_gap_start_ = last_controlled_tick_ + 1;
  open_reset_ = nmpcm_lcm::mcu_reset_t{};
  open_reset_.utime = now_us_;
  open_reset_.tick = static_cast<int32_t>(k);
  open_reset_.detected_by = by;
  open_reset_.old_boot_counter = static_cast<int32_t>(old_boot);
  open_reset_.new_boot_counter = static_cast<int32_t>(hello_ack_.boot_counter);
  open_reset_.last_controlled_tick = static_cast<int32_t>(last_controlled_tick_);
  if (opt_.on_reset == "stop") {
    open_reset_.action = "stop";
    armed_expected_ = false;
    stopped_on_reset_ = true;
    stop_message_ = "stopped: MCU reset detected at tick " + std::to_string(k) + " (t = " + std::to_string(t) +
                    " s, boot counter " + std::to_string(old_boot) + " -> " +
                    std::to_string(hello_ack_.boot_counter) + ", seen in a " + by + " frame); --on-reset stop";
    open_reset_.rehandshake_wall_s = std::chrono::duration<double>(Clock::now() - w0).count();
    return;
  }
  open_reset_.action = "continue";
  arm("re-arming after an MCU reset at tick " + std::to_string(k));
  // The MCU's clock restarted (byte links): a new offset estimate. In real time the loop
  // holds the account and pings every 20 ms itself: the samples start over.
  if (rt_loop_) {
    account_->restart_clock();
  } else {
    account_ = std::make_unique<LatencyAccount>(transport_->has_virtual_clock());
    account_->set_steady_clock(hello_ack_.board != static_cast<uint8_t>(proto::Board::kQemuM7));
    ping_burst(1000000u + 1000u * static_cast<uint32_t>(resets_detected_));
  }
  open_reset_.rehandshake_wall_s = std::chrono::duration<double>(Clock::now() - w0).count();
}

// --reconnect: a disconnected device (USB unplugged, EOF/EIO) is waited for; when it is back
// the rig re-handshakes and re-arms, and the tick whose frame was lost is held (timeout policy).
bool Session::reconnect_after(long k, const link::LinkError& e) {
  if (!opt_.link.reconnect || e.kind() != link::LinkErrorKind::kDisconnected) return false;
  const auto wait = opt_.link.reconnect_timeout;
  const std::string where = "tick " + std::to_string(k) + " (t = " +
                            std::to_string(static_cast<double>(now_us_) * 1e-6) + " s)";
  std::fprintf(stderr, "rig: %s at %s; waiting up to %.1f s for it to come back (--reconnect)\n", e.what(),
               where.c_str(), static_cast<double>(wait.count()) * 1e-3);
  bool back = false;
  try {
    back = transport_->reconnect(wait);
  } catch (const link::LinkError& again) {
    fail("lockstep: link lost at " + where + ": " + e.what() + "; reconnecting failed: " + again.what());
  }
  if (!back) {
    fail("lockstep: link lost at " + where + ": " + e.what() + "; it did not come back within " +
         std::to_string(wait.count()) + " ms (--reconnect)");
  }
  ++reconnects_;
  std::fprintf(stderr, "rig: link back at %s; re-handshaking\n", where.c_str());
  handshake("re-handshake after a reconnect at " + where);
  arm("re-arming after a reconnect at " + where);
  ping_burst(2000000u + 1000u * static_cast<uint32_t>(reconnects_));
  return true;
}

void Session::close_reset_gap(long first, long end_tick) {
  if (!reset_gap_open_) return;
  reset_gap_open_ = false;
  nmpcm_lcm::mcu_reset_t& e = open_reset_;
  e.first_controlled_tick = static_cast<int32_t>(first);
  const long until = first >= 0 ? first : end_tick;
  e.ticks_without_control = static_cast<int32_t>(std::max(0L, until - reset_gap_start_));
  e.sim_time_without_control_s =
      static_cast<double>(e.ticks_without_control) * static_cast<double>(period_us_) * 1e-6;
  if (rec_) rec_->write(kChMcuReset, e.utime, e);
  log_.mcu_resets.push_back(e);
  last_controlled_tick_ = std::max(last_controlled_tick_, until - 1);  // a later gap starts after this one
}

void Session::write_reliability() {
  nmpcm_lcm::reliability_t r = reliability_record(fault_layer_, decoder_.stats(), unexpected_, lockstep_);
  r.utime = now_us_;
  r.interrupted = interrupted_ != 0 ? 1 : 0;
  r.interrupt_signal = interrupted_;
  r.on_reset = opt_.on_reset;
  r.mcu_resets_detected = resets_detected_;
  r.stopped_on_reset = stopped_on_reset_ ? 1 : 0;
  rec_->write(kChReliability, now_us_, r);
  log_.reliability = r;
  log_.has_reliability = true;
}

// --mode realtime: the loop is RealtimeLoop (realtime.cpp); this wires it to the
// plant, the sensors, the link and the recorder.
void Session::run_realtime(const sim::Scenario& sc, sim::QuadPlant& plant, sim::SensorSuite& sensors, long ticks,
                           long steps_per_tick, int64_t physics_dt_us) {
  const bool virtual_clock = transport_->has_virtual_clock();
  // No allocation and no file I/O on the loop's path: the event vectors are sized for
  // the run, and the log is written by the recorder's writer thread.
  const auto n_ticks = static_cast<size_t>(ticks) + 2;
  log_.truth.reserve(n_ticks);
  log_.sensors.reserve(n_ticks);
  log_.commands.reserve(n_ticks);
  log_.timing.reserve(n_ticks);
  rec_->start_writer_thread();
  sim::PlantTruth truth;
  RealtimeIo io;
  io.set_time = [&](int64_t sim_us) { now_us_ = sim_us; };
  io.begin_tick = [&](long k, proto::SensorFrame* sf) {
    const double t = static_cast<double>(now_us_) * 1e-6;
    plant.truth(&truth);
    const sim::ReferenceSample ref = sc.reference_at(t);
    const nmpcm_lcm::truth_t te = truth_record(truth, ref, now_us_, k);
    rec_->write(kChTruth, now_us_, te);
    log_.truth.push_back(te);
    if (!sf) return;
    sensors.sample(t, truth, sf);
    sf->sensor_seq = static_cast<uint32_t>(k);
    sf->sim_time_us = static_cast<uint64_t>(now_us_);
    sf->ref_mode = static_cast<uint8_t>(ref.mode);
    for (int i = 0; i < 3; ++i) sf->ref_pos_W_m[i] = static_cast<float>(ref.pos_W_m[i]);
    sf->ref_yaw_rad = static_cast<float>(ref.yaw_rad);
    sf->ref_att_rad[0] = static_cast<float>(ref.att_rad[0]);
    sf->ref_att_rad[1] = static_cast<float>(ref.att_rad[1]);
    nmpcm_lcm::sensor_frame_t se{};
    se.utime = now_us_;
    se.sensor_seq = sf->sensor_seq;
    se.sim_time_us = static_cast<int64_t>(sf->sim_time_us);
    se.valid = sf->valid;
    std::copy(sf->accel_B_mps2, sf->accel_B_mps2 + 3, se.accel_B_mps2);
    std::copy(sf->gyro_B_radps, sf->gyro_B_radps + 3, se.gyro_B_radps);
    std::copy(sf->flow_B_radps, sf->flow_B_radps + 2, se.flow_B_radps);
    se.range_m = sf->range_m;
    std::copy(sf->truth_state, sf->truth_state + 12, se.truth_state);
    se.ref_mode = sf->ref_mode;
    std::copy(sf->ref_pos_W_m, sf->ref_pos_W_m + 3, se.ref_pos_W_m);
    se.ref_yaw_rad = sf->ref_yaw_rad;
    std::copy(sf->ref_att_rad, sf->ref_att_rad + 2, se.ref_att_rad);
    rec_->write(kChSensor, now_us_, se);
    log_.sensors.push_back(se);
  };
  // The in-process MCU's clock is the host clock here (set before each write).
  auto mcu_clock = [&] {
    if (virtual_clock) transport_->set_mcu_time_us(static_cast<uint64_t>(host_clock_.now_us()));
  };
  io.send_sensor = [&](const proto::SensorFrame& sf) {
    mcu_clock();
    send(sf);
  };
  io.send_ping = [&](const proto::Ping& p) {
    mcu_clock();
    send(p);
  };
  io.poll = [&](std::chrono::microseconds timeout) {
    mcu_clock();
    const size_t n = transport_->read(rx_buf_, sizeof(rx_buf_), timeout);
    if (n == 0) {
      // The in-process MCU answers inside write(): nothing to wait for.
      if (virtual_clock && timeout.count() > 0) std::this_thread::sleep_for(timeout);
      return;
    }
    if (rec_ && opt_.record_wire) rec_->write_wire(kChWireRx, now_us_, rx_buf_, n);
    decoder_.feed(rx_buf_, n, [this](const proto::FrameView& f) { on_frame(f); });
  };
  io.apply = [&](const double rotor[4]) { plant.set_rotor_commands(rotor); };
  io.stop = [this] { return interrupt_signal() != 0 || stopped_on_reset_; };
  // MCU resets (docs/reliability.md): what the answers and Status showed is acted on at
  // the next tick, before its frame: re-handshake, then re-arm or stop (--on-reset).
  io.before_tick = [this](long k) {
    if (!stopped_on_reset_) check_reset(k);
  };
  io.step = [&] {
    plant.step();
    plant.truth(&truth);
    sensors.observe(truth);
  };
  io.record = [&](const nmpcm_lcm::motor_command_t& ce, const nmpcm_lcm::timing_t& tt) {
    rec_->write(kChCommand, now_us_, ce);
    log_.commands.push_back(ce);
    rec_->write(kChTiming, now_us_, tt);
    log_.timing.push_back(tt);
  };
  auto last_progress = Clock::now();
  io.progress = [&](long k, double) {
    ticks_done_ = static_cast<int>(k);
    if (!opt_.on_progress) return;
    const auto wall_now = Clock::now();
    if (wall_now - last_progress < std::chrono::milliseconds(250)) return;
    last_progress = wall_now;
    Progress pr;
    pr.sim_time_s = static_cast<double>(now_us_) * 1e-6;
    pr.duration_s = sc.duration_s;
    pr.wall_s = std::chrono::duration<double>(wall_now - wall_start_).count();
    pr.realtime_factor = pr.wall_s > 0 ? pr.sim_time_s / pr.wall_s : 0;
    pr.solve_us_last = log_.timing.empty() ? 0.0 : static_cast<double>(log_.timing.back().solve_us);
    opt_.on_progress(pr);
  };
  RealtimeTuning tuning;
  tuning.spin_us = opt_.realtime_spin_us;
  RealtimeLoop loop(io, *account_, host_clock_, physics_dt_us, steps_per_tick, ticks, !virtual_clock, tuning);
  rt_loop_ = &loop;
  RealtimeStats st;
  try {
    st = loop.run();
  } catch (const link::LinkError& e) {
    rt_loop_ = nullptr;
    fail("realtime: link lost at t = " + std::to_string(static_cast<double>(now_us_) * 1e-6) + " s: " + e.what());
  }
  rt_loop_ = nullptr;
  rec_->stop_writer_thread();
  rt_guard_.reset();  // back to the normal scheduler before the report
  ticks_done_ = static_cast<int>(st.frames);
  timeouts_ += st.missing;
  realtime_stats_ = {{"frames", st.frames},         {"commands", st.commands},
                     {"missing", st.missing},       {"late", st.late},
                     {"stale", st.stale},           {"unmatched", st.unmatched},
                     {"late_steps", st.late_steps}, {"max_step_lateness_us", st.max_step_lateness_us},
                     {"pings", st.pings},           {"pongs", st.pongs}};
}

SessionResult Session::run() {
  const ControllerChoice ctl = ControllerChoice::parse(opt_.controller);
  const DelayPolicy delay = DelayPolicy::parse(opt_.delay);
  const bool realtime = opt_.mode == "realtime";
  if (opt_.mode != "lockstep" && !realtime) {
    throw SessionError("--mode '" + opt_.mode + "': expected lockstep or realtime");
  }
  if (realtime && ctl.host_ipopt) {
    throw SessionError("--mode realtime: nmpc-ipopt solves on the host inside the loop; use lockstep");
  }
  if (delay.kind == DelayPolicy::Kind::kQemu && opt_.mcu != "qemu") {
    throw SessionError("--delay qemu needs --mcu qemu: only the emulated Cortex-M7 reports instruction counts "
                       "(its solve_cycles under -icount shift=0)");
  }
  if (realtime && delay.kind != DelayPolicy::Kind::kZero) {
    throw SessionError("--mode realtime: the delay is the real one; --delay must be zero");
  }

  sim::Scenario sc;
  try {
    sc = opt_.scenario_json.empty() ? sim::load_scenario(opt_.scenario)
                                    : sim::parse_scenario(opt_.scenario_json, "manifest of " + opt_.scenario);
  } catch (const std::exception& e) {
    throw SessionError(std::string("scenario: ") + e.what());
  }
  if (opt_.duration_s > 0) sc.duration_s = opt_.duration_s;
  const uint64_t seed = opt_.seed ? *opt_.seed : sc.seed;
  const double dt = sc.physics_dt_s;
  const long steps_per_tick = std::lround(sc.control_period_s / dt);
  if (steps_per_tick < 1 || std::fabs(static_cast<double>(steps_per_tick) * dt - sc.control_period_s) > 1e-9) {
    throw SessionError("scenario '" + sc.name + "': control_period_s must be a whole number of physics steps");
  }
  const long ticks = std::lround(sc.duration_s / sc.control_period_s);
  const int64_t physics_dt_us = std::llround(dt * 1e6);
  const int64_t period_us = static_cast<int64_t>(steps_per_tick) * physics_dt_us;

  std::unique_ptr<HostController> host_ctl;
  if (ctl.host_ipopt) host_ctl = make_ipopt_controller(sc, opt_.horizon);  // throws SessionError if not built

  // Output folder and log.
  std::string out = opt_.out_dir.empty() ? fresh_run_dir("runs", sc.name, ctl.name, seed) : opt_.out_dir;
  std::filesystem::create_directories(out);
  SessionResult result;
  result.out_dir = out;
  result.log_path = out + "/run.lcm";

  // Link.
  try {
    if (opt_.transport_factory) {
      transport_ = opt_.transport_factory();
    } else {
      transport_ = open_rig_transport(opt_.mcu, opt_.link, opt_.virtual_cycles);
    }
  } catch (const link::LinkError& e) {
    throw SessionError(std::string("link: ") + e.what());
  }
  try {
    fault_layer_ = wrap_with_faults(transport_, opt_.fault, seed);
    // Lockstep: link time is simulation time on every link (mcu-reset-at:T at t = T).
    if (fault_layer_ && !realtime) fault_layer_->use_rig_time(true);
  } catch (const faults::FaultSpecError& e) {
    throw SessionError(std::string("--fault: ") + e.what());
  }
  if (opt_.resend_limit < 0 || opt_.hold_limit < 0) throw SessionError("--resend/--hold: limits must be >= 0");
  if (opt_.on_reset != "continue" && opt_.on_reset != "stop") {
    throw SessionError("--on-reset '" + opt_.on_reset + "': expected continue or stop");
  }

  // Plant and sensors.
  sim::PlantConfig pc = sim::PlantConfig::from_scenario(sc);
  sim::QuadPlant plant(pc);
  plant.reset(sc.initial_state, true);
  sim::SensorSuite sensors(sc.sensors, seed, sc.faults);

  try {
    rec_ = std::make_unique<Recorder>(result.log_path);
  } catch (const LogError& e) {
    throw SessionError(e.what());
  }
  // Lockstep over a byte link: the MCU's wall clock runs while the host computes
  // physics, so the firmware's sensor timeout is raised to its maximum (realtime.hpp).
  const uint16_t sensor_timeout_ms = session_sensor_timeout_ms(opt_.mode, transport_->has_virtual_clock());
  // Each try of a tick's SensorFrame waits at most a share of the firmware's sensor
  // timeout (byte links: its clock runs while the rig waits), so that K resends and
  // the next tick's frame reach the MCU before its failsafe latches.
  tick_wait_ = opt_.command_timeout;
  if (!transport_->has_virtual_clock() && sensor_timeout_ms > 0) {
    tick_wait_ = std::min(tick_wait_, std::chrono::milliseconds(sensor_timeout_ms / (opt_.resend_limit + 2)));
  }
  rec_->set_holding(true);  // until the manifest is written
  wall_start_ = Clock::now();
  host_clock_ = HostClock(wall_start_);
  account_ = std::make_unique<LatencyAccount>(transport_->has_virtual_clock());
  if (realtime) {
    rt_guard_ = std::make_unique<RealtimeGuard>(opt_.realtime_priority, transport_->mcu_pid(), opt_.mcu == "pty");
  }

  // Manifest: every parameter of the session; the first event of the log. Written
  // after the HelloAck (firmware fields), or by fail() without them.
  write_manifest_ = [&, this](bool have_firmware) {
    if (manifest_written_) return;
    manifest_written_ = true;
    char build_id[sizeof(hello_ack_.build_id) + 1] = {};
    if (have_firmware) std::memcpy(build_id, hello_ack_.build_id, sizeof(hello_ack_.build_id));
    nlohmann::json man;
    man["log_format"] = kLogFormat;
    man["source_version"] = NMPCM_SOURCE_VERSION;
    man["scenario"] = sc.name;
    man["scenario_arg"] = opt_.scenario;
    man["scenario_source_path"] = sc.source_path;
    man["scenario_json"] = sc.source_json.empty() ? opt_.scenario_json : sc.source_json;
    man["controller"] = ctl.name;
    man["controller_mcu_kind"] = static_cast<int>(ctl.mcu_kind);
    man["mcu"] = opt_.mcu;
    man["mcu_describe"] = transport_->describe();
    man["mode"] = opt_.mode;
    man["seed"] = seed;
    man["sensor_seeds"] = {sim::derive_seed(seed, 0), sim::derive_seed(seed, 1), sim::derive_seed(seed, 2),
                           sim::derive_seed(seed, 3), sim::derive_seed(seed, 4)};
    man["delay"] = delay.to_string();
    man["duration_s"] = sc.duration_s;
    man["duration_override_s"] = opt_.duration_s;
    man["physics_dt_s"] = dt;
    man["control_period_s"] = sc.control_period_s;
    man["horizon"] = opt_.horizon;
    man["command_timeout_ms"] = opt_.command_timeout.count();
    man["tick_wait_ms"] = tick_wait_.count();
    man["sensor_timeout_ms"] = sensor_timeout_ms;  // 0 = the firmware's default (50 ms)
    man["rt"] = rt_guard_ ? rt_guard_->to_json()
                          : nlohmann::json{{"sched_fifo", false}, {"mlock", false}, {"notes", "lockstep: not requested"}};
    if (realtime) man["rt"]["spin_us"] = opt_.realtime_spin_us;
    man["record_wire"] = opt_.record_wire;
    man["virtual_cycles"] = opt_.virtual_cycles;
    man["fault"] = opt_.fault;
    man["resend_limit"] = opt_.resend_limit;
    man["hold_limit"] = opt_.hold_limit;
    man["on_reset"] = opt_.on_reset;
    man["host_controller"] = host_ctl ? nlohmann::json(host_ctl->describe()) : nlohmann::json(nullptr);
    man["protocol_version"] = proto::kProtocolVersion;
    man["schema_hash"] = proto::kSchemaHash;
    if (have_firmware) {
      man["firmware"] = {{"build_id", build_id},
                         {"schema_hash", hello_ack_.schema_hash},
                         {"protocol_version", hello_ack_.protocol_version},
                         {"boot_counter", hello_ack_.boot_counter},
                         {"board", hello_ack_.board},
                         {"controller", hello_ack_.controller},
                         {"horizon", hello_ack_.horizon},
                         {"max_horizon", hello_ack_.max_horizon},
                         {"integrator_steps", hello_ack_.integrator_steps},
                         {"scalar_bytes", hello_ack_.scalar_bytes},
                         {"ts_s", hello_ack_.ts_s},
                         {"capabilities", hello_ack_.capabilities},
                         {"cpu_hz", hello_ack_.cpu_hz}};
    } else {
      man["firmware"] = nullptr;  // the handshake did not complete
    }
    result.manifest = man;
    std::ofstream mf(out + "/manifest.json");
    if (mf) mf << man.dump(2) << "\n";

    nmpcm_lcm::manifest_t m;
    m.utime = 0;
    m.log_format = kLogFormat;
    m.source_version = NMPCM_SOURCE_VERSION;
    m.firmware_build_id = build_id;
    m.schema_hash = proto::kSchemaHash;
    m.mcu_schema_hash = have_firmware ? hello_ack_.schema_hash : 0;
    m.protocol_version = proto::kProtocolVersion;
    m.scenario = sc.name;
    m.controller = ctl.name;
    m.mcu = opt_.mcu;
    m.mode = opt_.mode;
    m.seed = static_cast<int64_t>(seed);
    m.json = man.dump();
    rec_->set_holding(false);
    rec_->write(kChManifest, 0, m);
    rec_->release_held();
    log_.manifest = m;
    log_.has_manifest = true;
    if (!mf) fail("cannot write " + out + "/manifest.json");
  };

  // Handshake: Hello -> HelloAck with our nonce and schema.
  now_us_ = 0;
  transport_->set_mcu_time_us(0);
  period_us_ = period_us;
  hello_nonce_base_ = static_cast<uint32_t>(seed * 2654435761u + 1u);
  handshake("handshake");
  boot_counter_ = hello_ack_.boot_counter;

  write_manifest_(true);
  // QEMU's -icount clock is virtual time, not a crystal running beside the host's.
  account_->set_steady_clock(hello_ack_.board != static_cast<uint8_t>(proto::Board::kQemuM7));

  // Arming: controller, horizon, estimator, period (config_id 1; again after a reset).
  cfg_.config_id = 0;
  cfg_.arm = 1;
  cfg_.controller = static_cast<uint8_t>(ctl.mcu_kind);
  cfg_.horizon = static_cast<uint8_t>(opt_.horizon);
  cfg_.estimator = static_cast<uint8_t>(sc.estimator);
  cfg_.sensor_timeout_ms = sensor_timeout_ms;
  cfg_.ts_s = static_cast<float>(sc.control_period_s);
  cfg_.mass_kg = 0.0f;
  arm("arming");

  // Clock offset from a burst of Pings (byte links; the in-process MCU's clock is set by the rig).
  ping_burst(1);
  if (realtime) run_realtime(sc, plant, sensors, ticks, steps_per_tick, physics_dt_us);

  // The lockstep loop (not entered in realtime mode).
  struct Pending {
    long long apply_step;
    double rotor[4];
  };
  std::deque<Pending> pending;
  sim::PlantTruth truth;
  long long step_index = 0;
  if (realtime) interrupted_ = interrupt_signal();  // Ctrl-C ended the real-time loop early
  auto last_progress = wall_start_;
  for (long k = 0; !realtime && k <= ticks; ++k) {
    now_us_ = static_cast<int64_t>(k) * period_us;
    const double t = static_cast<double>(now_us_) * 1e-6;
    plant.truth(&truth);

    const sim::ReferenceSample ref = sc.reference_at(t);
    const nmpcm_lcm::truth_t te = truth_record(truth, ref, now_us_, k);
    rec_->write(kChTruth, now_us_, te);
    log_.truth.push_back(te);
    if (k == ticks) break;  // the last truth closes the run; no command after it
    if (interrupt_signal() != 0) {  // Ctrl-C: this truth closes the run, as the last one would
      interrupted_ = interrupt_signal();
      break;
    }
    if (stopped_on_reset_) break;  // --on-reset stop: this truth closes the run

    proto::SensorFrame sf{};
    sensors.sample(t, truth, &sf);
    sf.sensor_seq = static_cast<uint32_t>(k);
    sf.sim_time_us = static_cast<uint64_t>(now_us_);
    sf.ref_mode = static_cast<uint8_t>(ref.mode);
    for (int i = 0; i < 3; ++i) sf.ref_pos_W_m[i] = static_cast<float>(ref.pos_W_m[i]);
    sf.ref_yaw_rad = static_cast<float>(ref.yaw_rad);
    sf.ref_att_rad[0] = static_cast<float>(ref.att_rad[0]);
    sf.ref_att_rad[1] = static_cast<float>(ref.att_rad[1]);

    nmpcm_lcm::sensor_frame_t se;
    se.utime = now_us_;
    se.sensor_seq = sf.sensor_seq;
    se.sim_time_us = static_cast<int64_t>(sf.sim_time_us);
    se.valid = sf.valid;
    std::copy(sf.accel_B_mps2, sf.accel_B_mps2 + 3, se.accel_B_mps2);
    std::copy(sf.gyro_B_radps, sf.gyro_B_radps + 3, se.gyro_B_radps);
    std::copy(sf.flow_B_radps, sf.flow_B_radps + 2, se.flow_B_radps);
    se.range_m = sf.range_m;
    std::copy(sf.truth_state, sf.truth_state + 12, se.truth_state);
    se.ref_mode = sf.ref_mode;
    std::copy(sf.ref_pos_W_m, sf.ref_pos_W_m + 3, se.ref_pos_W_m);
    se.ref_yaw_rad = sf.ref_yaw_rad;
    std::copy(sf.ref_att_rad, sf.ref_att_rad + 2, se.ref_att_rad);
    rec_->write(kChSensor, now_us_, se);
    log_.sensors.push_back(se);

    // Frame out, wait for its answer.
    transport_->set_mcu_time_us(static_cast<uint64_t>(now_us_));
    const bool had_command = have_command_;
    const proto::MotorCommand last_command = command_;
    have_command_ = false;
    const auto t_sent = Clock::now();
    account_->set_known_offset(static_cast<double>(now_us_ - host_clock_.now_us()));
    // Timeout policy: resend the same frame up to K times, then hold the last
    // command up to L ticks in a row, then abort (docs/reliability.md).
    bool answered = false;
    try {
      send(sf);
      for (int attempt = 0;; ++attempt) {
        if (pump_until([&] { return have_command_ && command_.sensor_seq == sf.sensor_seq; }, tick_wait_)) {
          answered = true;
          break;
        }
        ++timeouts_;
        ++lockstep_.timeouts;
        if (attempt >= opt_.resend_limit) break;
        ++lockstep_.resends;
        resend_last();
      }
    } catch (const link::LinkError& e) {
      if (!reconnect_after(k, e)) fail("lockstep: link lost at SensorFrame " + std::to_string(k) + ": " + e.what());
    }
    if (answered) {
      held_streak_ = 0;
      if ((command_.flags & proto::kFlagArmed) != 0 && !reset_by_command_ && !reset_by_status_) {
        close_reset_gap(k, k);  // the first armed answer after a reset's re-arming
        last_controlled_tick_ = k;
      }
    } else {
      if (!had_command || held_streak_ >= static_cast<uint64_t>(opt_.hold_limit)) {
        fail("lockstep: no MotorCommand answering SensorFrame " + std::to_string(k) + " (t = " +
             std::to_string(t) + " s) after " + std::to_string(opt_.resend_limit + 1) + " tries of " +
             std::to_string(tick_wait_.count()) + " ms from " + transport_->describe() +
             (had_command ? "; the last command was already held for " + std::to_string(held_streak_) + " ticks"
                          : std::string("; no earlier command to hold")) +
             ": the firmware stopped answering");
      }
      ++held_streak_;
      ++lockstep_.held_ticks;
      lockstep_.max_held_streak = std::max(lockstep_.max_held_streak, held_streak_);
      command_ = last_command;  // hold: the plant keeps the last rotors
      have_command_ = true;
    }
    const auto t_rx = Clock::now();
    const proto::MotorCommand& mc = command_;

    // What the plant gets: the MCU's rotors, or the host controller's.
    double rotor[4], u[4];
    int64_t solve_us = mc.solve_us;
    int qp_it = mc.qp_iterations;
    int64_t host_solve_ns = 0;
    bool armed = (mc.flags & proto::kFlagArmed) != 0;
    if (host_ctl) {
      const auto h0 = Clock::now();
      const HostCommand hc = host_ctl->compute(t, truth.x, ref);
      host_solve_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - h0).count();
      std::copy(hc.rotor_radps, hc.rotor_radps + 4, rotor);
      std::copy(hc.u, hc.u + 4, u);
      solve_us = host_solve_ns / 1000;
      qp_it = hc.iterations;
      armed = armed || mc.controller == static_cast<uint8_t>(proto::ControllerKind::kHold);
    } else {
      for (int i = 0; i < 4; ++i) {
        rotor[i] = mc.rotor_radps[i];
        u[i] = mc.u[i];
      }
    }
    int64_t delay_us = 0;
    if (delay.kind == DelayPolicy::Kind::kMeasured) delay_us = solve_us;
    if (delay.kind == DelayPolicy::Kind::kFixed) delay_us = delay.fixed_us;
    if (delay.kind == DelayPolicy::Kind::kQemu) delay_us = delay.qemu_delay_us(mc.solve_cycles);
    // Quantised up to whole physics steps: the plant sees the command at the
    // first physics instant at or after t + delay.
    const long long apply_step =
        static_cast<long long>(k) * steps_per_tick + (delay_us + physics_dt_us - 1) / physics_dt_us;

    nmpcm_lcm::motor_command_t ce = motor_command_record(mc, now_us_, apply_step * physics_dt_us);
    rec_->write(kChCommand, now_us_, ce);
    log_.commands.push_back(ce);

    nmpcm_lcm::timing_t tt{};
    tt.utime = now_us_;
    tt.tick = static_cast<int32_t>(k);
    tt.round_trip_wall_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(t_rx - t_sent).count();
    tt.host_solve_wall_ns = host_solve_ns;
    tt.delay_us = delay_us;
    tt.solve_us = static_cast<int32_t>(solve_us);
    tt.qp_iterations = qp_it;
    tt.armed = armed ? 1 : 0;
    std::copy(u, u + 4, tt.u);
    std::copy(rotor, rotor + 4, tt.rotor_cmd_radps);
    {
      TickTimes times;
      times.host_tx_us = std::chrono::duration_cast<std::chrono::microseconds>(t_sent - wall_start_).count();
      times.host_rx_us = std::chrono::duration_cast<std::chrono::microseconds>(t_rx - wall_start_).count();
      times.mcu_rx_us = mc.t_rx_us;
      times.mcu_solve_start_us = mc.t_solve_start_us;
      times.mcu_solve_end_us = mc.t_solve_end_us;
      times.mcu_tx_us = mc.t_tx_us;
      times.solve_us = mc.solve_us;
      account_->derive(times, &tt);
      tt.ping_rtt_us = last_rtt_us_;
      last_rtt_us_ = 0;
      tt.deadline_miss = tt.total_us > static_cast<double>(period_us) ? 1 : 0;
      if (!answered) {  // held: the MCU times are the old command's; no split, and late
        tt.clock_valid = 0;
        tt.uplink_us = 0;
        tt.downlink_us = 0;
        tt.deadline_miss = 1;
      }
    }
    rec_->write(kChTiming, now_us_, tt);
    log_.timing.push_back(tt);

    Pending p{apply_step, {rotor[0], rotor[1], rotor[2], rotor[3]}};
    pending.push_back(p);
    // A Ping every 5 ticks keeps the clock offset (and its drift) current.
    if (!transport_->has_virtual_clock() && k % 5 == 4) ping_once(static_cast<uint32_t>(100 + k));

    // Physics to the next tick; commands take effect at their step.
    const long long end_step = static_cast<long long>(k + 1) * steps_per_tick;
    while (step_index < end_step) {
      while (!pending.empty() && pending.front().apply_step <= step_index) {
        plant.set_rotor_commands(pending.front().rotor);
        pending.pop_front();
      }
      plant.step();
      ++step_index;
      if (step_index < end_step) {
        plant.truth(&truth);
        sensors.observe(truth);
      }
    }
    ticks_done_ = static_cast<int>(k + 1);
    // An MCU reset seen on the way (Status, this answer): re-handshake before the next tick.
    try {
      check_reset(k);
    } catch (const link::LinkError& e) {
      fail("lockstep: link lost while re-handshaking after tick " + std::to_string(k) + ": " + e.what());
    }

    if (opt_.on_progress) {
      const auto wall_now = Clock::now();
      if (wall_now - last_progress >= std::chrono::milliseconds(250)) {
        last_progress = wall_now;
        Progress pr;
        pr.sim_time_s = static_cast<double>(end_step) * dt;
        pr.duration_s = sc.duration_s;
        pr.wall_s = std::chrono::duration<double>(wall_now - wall_start_).count();
        pr.realtime_factor = pr.wall_s > 0 ? pr.sim_time_s / pr.wall_s : 0;
        pr.solve_us_last = static_cast<double>(solve_us);
        double e2 = 0;
        for (int i = 0; i < 3; ++i) e2 += (truth.x[i] - ref.pos_W_m[i]) * (truth.x[i] - ref.pos_W_m[i]);
        pr.position_error_m = std::sqrt(e2);
        opt_.on_progress(pr);
      }
    }
  }

  // The end: counters, then the report from what was recorded.
  nmpcm_lcm::session_end_t end{};
  end.utime = now_us_;
  end.ticks = ticks_done_;
  end.duration_s = static_cast<double>(now_us_) * 1e-6;
  end.wall_s = std::chrono::duration<double>(Clock::now() - wall_start_).count();
  const auto& st = decoder_.stats();
  end.frames_sent = static_cast<int64_t>(frames_sent_);
  end.frames_received = st.frames_ok;
  end.crc_errors = st.dropped_for(proto::DropReason::kBadCrc);
  end.dropped = st.dropped_total() - st.dropped_for(proto::DropReason::kBadCrc) + unexpected_;
  end.timeouts = static_cast<int64_t>(timeouts_);
  end.ok = interrupted_ || stopped_on_reset_ ? 0 : 1;
  if (interrupted_) end.error = "interrupted by signal " + std::to_string(interrupted_) + " at t = " +
                                std::to_string(static_cast<double>(now_us_) * 1e-6) + " s";
  if (stopped_on_reset_ && !interrupted_) end.error = stop_message_;
  close_reset_gap(-1, ticks_done_);  // a gap still open at the end
  write_reliability();
  rec_->write(kChSessionEnd, now_us_, end);
  rec_->close();
  log_.end = end;
  log_.has_end = true;

  result.report = compute_report(log_);  // faults, mcu_resets, interrupted: from the reliability event
  if (!realtime_stats_.is_null()) result.report["realtime"] = realtime_stats_;
  if (opt_.link.reconnect) result.report["link"]["reconnects"] = reconnects_;
  write_report(out, result.report);
  return result;
}

}  // namespace

SessionResult run_session(const SessionOptions& options) {
  Session s(options);
  return s.run();
}

SessionOptions options_from_manifest(const nlohmann::json& man) {
  SessionOptions o;
  try {
    o.scenario = man.at("scenario").get<std::string>();
    o.scenario_json = man.value("scenario_json", std::string());
    o.controller = man.at("controller").get<std::string>();
    o.mcu = man.at("mcu").get<std::string>();
    o.mode = man.at("mode").get<std::string>();
    o.seed = man.at("seed").get<uint64_t>();
    o.delay = man.value("delay", std::string("zero"));
    o.duration_s = man.value("duration_override_s", 0.0);
    o.horizon = man.value("horizon", 0);
    o.command_timeout = std::chrono::milliseconds(man.value("command_timeout_ms", 2000));
    o.record_wire = man.value("record_wire", true);
    o.virtual_cycles = man.value("virtual_cycles", false);
    o.fault = man.value("fault", std::string());
    o.resend_limit = man.value("resend_limit", 3);
    o.hold_limit = man.value("hold_limit", 10);
    o.on_reset = man.value("on_reset", std::string("continue"));
  } catch (const nlohmann::json::exception& e) {
    throw SessionError(std::string("manifest: missing or malformed key: ") + e.what());
  }
  return o;
}

}  // namespace nmpcm::rig
