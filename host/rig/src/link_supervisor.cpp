#include "link_supervisor.hpp"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <thread>

#include "nmpcm/rig/emulated_transport.hpp"

namespace nmpcm::rig {

namespace proto = nmpcm::protocol;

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
    case proto::ConfigRefusal::kBadPidGains:
      return "unknown PID gain set";
    case proto::ConfigRefusal::kBadSensorDelay:
      return "flow or range delay beyond what the firmware's EKF holds";
  }
  return "unknown reason";
}

std::string hex32(uint32_t v) {
  char b[16];
  std::snprintf(b, sizeof(b), "0x%08x", v);
  return b;
}

}  // namespace

void ResetWatch::on_status(const proto::Status& s) {
  // A new boot counter (or an uptime that went back) is a reset of the MCU.
  if (armed_expected && s.boot_counter != boot_counter) by_status = true;
  if (armed_expected && have_status_uptime && s.uptime_us < last_status_uptime_us) {
    by_status = true;
    clock_went_back = true;
  }
  have_status_uptime = true;
  last_status_uptime_us = s.uptime_us;
}

void ResetWatch::on_command(const proto::MotorCommand& m) {
  // An MCU that was armed answering unarmed without a failsafe, or whose clock went
  // back, has rebooted (a reset loses the arming; only a Config disarms otherwise).
  if (armed_expected && (m.flags & proto::kFlagArmed) == 0 &&
      (m.flags & proto::kFlagFailsafe) == 0) {
    by_command = true;
  }
  if (armed_expected && have_cmd_rx && m.t_rx_us < last_cmd_rx_us) {
    by_command = true;
    clock_went_back = true;
  }
  have_cmd_rx = true;
  last_cmd_rx_us = m.t_rx_us;
}

void ResetWatch::armed() {
  armed_expected = true;
  by_status = false;
  by_command = false;
  clock_went_back = false;
  have_cmd_rx = false;
  have_status_uptime = false;
}

void LinkSupervisor::open(uint64_t seed, bool realtime) {
  try {
    transport_ = opt_.transport_factory
                     ? opt_.transport_factory()
                     : open_rig_transport(opt_.mcu, opt_.link, opt_.virtual_cycles);
  } catch (const link::LinkError& e) {
    throw SessionError(std::string("link: ") + e.what());
  }
  if (opt_.fault) {
    fault_layer_ = wrap_with_faults(transport_, *opt_.fault, seed);
    // Lockstep: link time is simulation time on every link (mcu-reset-at:T at t = T).
    if (!realtime) fault_layer_->use_rig_time(true);
  }
  hello_nonce_base_ = static_cast<uint32_t>(seed * 2654435761u + 1u);
}

void LinkSupervisor::start(Clock::time_point wall_start, uint16_t sensor_timeout_ms,
                           int64_t period_us) {
  period_us_ = period_us;
  tick_wait_ = opt_.command_timeout;
  if (!virtual_clock() && sensor_timeout_ms > 0) {
    tick_wait_ = std::min(tick_wait_,
                          std::chrono::milliseconds(sensor_timeout_ms / (opt_.resend_limit + 2)));
  }
  host_clock_ = HostClock(wall_start);
  account_ = std::make_unique<LatencyAccount>(virtual_clock());
}

void LinkSupervisor::resend_last() {
  log_.wire(kChWireTx, tx_buf_, tx_len_);
  transport_->write(tx_buf_, tx_len_);
  ++frames_sent_;
}

void LinkSupervisor::feed(size_t n) {
  log_.wire(kChWireRx, rx_buf_, n);
  decoder_.feed(rx_buf_, n, [this](const proto::FrameView& f) { on_frame(f); });
}

// Reads and dispatches frames until done() is true or the timeout passes. False on timeout.
template <class Done>
bool LinkSupervisor::pump_until(Done&& done, std::chrono::milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  while (!done()) {
    const auto now = Clock::now();
    if (now >= deadline) return false;
    const auto left = std::chrono::duration_cast<std::chrono::microseconds>(deadline - now);
    const size_t n = transport_->read(rx_buf_, sizeof(rx_buf_), left);
    if (n == 0) {
      // An in-process MCU answers synchronously: nothing now means nothing ever.
      if (virtual_clock()) return done();
      continue;
    }
    feed(n);
  }
  return true;
}

// Waits for done() after the frame just sent, resending it (same bytes) up to
// resend_limit times; every unanswered wait counts as a timeout. False: no answer.
template <class Done>
bool LinkSupervisor::await_answer(Done&& done, std::chrono::milliseconds wait) {
  for (int attempt = 0;; ++attempt) {
    if (pump_until(done, wait)) return true;
    ++timeouts_;
    ++lockstep_.timeouts;
    if (attempt >= opt_.resend_limit) return false;
    ++lockstep_.resends;
    resend_last();
  }
}

void LinkSupervisor::set_realtime_mcu_clock() {
  if (virtual_clock()) transport_->set_mcu_time_us(static_cast<uint64_t>(host_clock_.now_us()));
}

void LinkSupervisor::poll(std::chrono::microseconds timeout) {
  set_realtime_mcu_clock();
  const size_t n = transport_->read(rx_buf_, sizeof(rx_buf_), timeout);
  if (n == 0) {
    // The in-process MCU answers inside write(): nothing to wait for.
    if (virtual_clock() && timeout.count() > 0) std::this_thread::sleep_for(timeout);
    return;
  }
  feed(n);
}

void LinkSupervisor::on_frame(const proto::FrameView& f) {
  const bool ok = proto::dispatch(f, [this](const auto& m) {
    using M = std::decay_t<decltype(m)>;
    if constexpr (std::is_same_v<M, proto::HelloAck>) {
      hello_ack_ = m;
      have_hello_ack_ = true;
    } else if constexpr (std::is_same_v<M, proto::ConfigAck>) {
      config_ack_ = m;
      have_config_ack_ = true;
    } else if constexpr (std::is_same_v<M, proto::MotorCommand>) {
      on_command(m);
    } else if constexpr (std::is_same_v<M, proto::Pong>) {
      on_pong(m);
    } else if constexpr (std::is_same_v<M, proto::TrajectoryAck>) {
      traj_ack_ = m;
      have_traj_ack_ = true;
      log_.trajectory_ack(m);
    } else if constexpr (std::is_same_v<M, proto::Status>) {
      reset_.on_status(m);
      log_.status(m);
    } else if constexpr (std::is_same_v<M, proto::Log>) {
      char text[sizeof(m.text) + 1] = {};
      std::memcpy(text, m.text, sizeof(m.text));
      firmware_log_.emplace_back(text);
    }
  });
  if (!ok) ++unexpected_;
}

void LinkSupervisor::on_command(const proto::MotorCommand& m) {
  reset_.on_command(m);
  if (rt_loop_) {
    // Real time: an armed answer to a frame sent after the re-arming closes the gap.
    const long seq = static_cast<long>(m.sensor_seq);
    if (reset_.controlled(m)) {
      if (reset_.gap_open && seq >= reset_.open.tick) close_reset_gap(seq, seq);
      reset_.last_controlled_tick = std::max(reset_.last_controlled_tick, seq);
    }
    rt_loop_->on_command(m);
    return;
  }
  if (have_command_ && m.sensor_seq != command_.sensor_seq) ++lockstep_.stale_commands;
  command_ = m;
  have_command_ = true;
}

void LinkSupervisor::on_pong(const proto::Pong& m) {
  if (rt_loop_) {
    rt_loop_->on_pong(m);
    return;
  }
  link::PingSample ps{m.host_tx_us, m.mcu_rx_us, m.mcu_tx_us,
                      static_cast<uint64_t>(host_clock_.now_us())};
  if (account_) {
    account_->add_pong(ps);
    if (!account_->rtts_us().empty()) last_rtt_us_ = account_->rtts_us().back();
  }
  last_pong_id_ = m.ping_id;
}

void LinkSupervisor::ping_once(uint32_t id, long k) {
  proto::Ping p;
  p.ping_id = id;
  p.host_tx_us = static_cast<uint64_t>(host_clock_.now_us());
  try {
    send(p);
    // A lost Ping is a lost clock sample, nothing more: no long wait (the MCU's sensor
    // timeout runs meanwhile on a byte link).
    if (!pump_until([&] { return last_pong_id_ == id; }, std::min(opt_.command_timeout, kPingWait)))
      ++timeouts_;
  } catch (const link::LinkError& e) {
    // An unplug during the Ping: --reconnect waits for the device, re-handshakes and
    // re-arms as at a tick (its own Ping burst gives the clock back); the Pong is lost.
    if (!reconnect_after(k, e, k >= 0 ? "a Ping" : "a Ping burst"))
      throw SessionError(std::string("ping: link: ") + e.what());
  }
}

void LinkSupervisor::ping_burst(uint32_t first_id) {
  if (virtual_clock()) return;  // the in-process MCU's clock is set by the rig
  for (uint32_t id = first_id; id < first_id + 8; ++id) ping_once(id, -1);
}

double LinkSupervisor::take_ping_rtt_us() {
  const double rtt = last_rtt_us_;
  last_rtt_us_ = 0;
  return rtt;
}

void LinkSupervisor::handshake(const std::string& what) {
  proto::Hello hello;
  hello.protocol_version = proto::kProtocolVersion;
  hello.schema_hash = proto::kSchemaHash;
  hello.host_nonce = hello_nonce_base_ + 0x9e3779b9u * hellos_++;
  have_hello_ack_ = false;
  try {
    send(hello);  // a lost Hello/HelloAck is resent (timeout policy's K)
    if (!await_answer([&] { return have_hello_ack_ && hello_ack_.host_nonce == hello.host_nonce; },
                      opt_.command_timeout)) {
      throw SessionError(what + ": no HelloAck from the MCU (" + transport_->describe() +
                         ") within " + std::to_string(opt_.command_timeout.count()) + " ms (" +
                         std::to_string(opt_.resend_limit + 1) +
                         " tries); is the firmware running and speaking "
                         "protocol v" +
                         std::to_string(int{proto::kProtocolVersion}) + "?");
    }
  } catch (const link::LinkError& e) {
    throw SessionError(what + ": link: " + e.what());
  }
  if (hello_ack_.schema_hash != proto::kSchemaHash ||
      hello_ack_.protocol_version != proto::kProtocolVersion) {
    throw SessionError(what + ": firmware schema hash " + hex32(hello_ack_.schema_hash) +
                       " (protocol v" + std::to_string(int{hello_ack_.protocol_version}) +
                       ") differs from the rig's " + hex32(proto::kSchemaHash) + " (protocol v" +
                       std::to_string(int{proto::kProtocolVersion}) +
                       "): rebuild the firmware and the rig from the same messages.def");
  }
}

void LinkSupervisor::first_handshake() {
  handshake("handshake");
  reset_.boot_counter = hello_ack_.boot_counter;
}

void LinkSupervisor::arm(const proto::Config& cfg, const std::string& what) {
  cfg_ = cfg;
  rearm(what);
}

template <class Msg>
const proto::TrajectoryAck& LinkSupervisor::await_trajectory_ack(const Msg& m, uint8_t index,
                                                                 const std::string& what) {
  have_traj_ack_ = false;
  if constexpr (std::is_same_v<Msg, proto::TrajectoryBegin>) {
    log_.trajectory_begin(m);
  } else {
    log_.trajectory_segment(m);
  }
  send(m);  // a lost message or ack is resent (same bytes; the MCU acks a repeat again)
  const uint32_t id = m.trajectory_id;
  if (!await_answer(
          [&] {
            return have_traj_ack_ && traj_ack_.trajectory_id == id && traj_ack_.index == index;
          },
          opt_.command_timeout)) {
    throw SessionError(
        what + ": no TrajectoryAck from the MCU (" + transport_->describe() + ") for " +
        Msg::kName +
        (index == proto::kAckBegin ? std::string() : " " + std::to_string(int{index})) +
        " within " + std::to_string(opt_.command_timeout.count()) + " ms (" +
        std::to_string(opt_.resend_limit + 1) + " tries)");
  }
  return traj_ack_;
}

void LinkSupervisor::upload_trajectory(const std::string& what) {
  const std::string where = what + ": trajectory upload";
  try {
    const proto::TrajectoryAck& a = await_trajectory_ack(traj_.begin, proto::kAckBegin, where);
    if (!a.accepted) {
      // Still armed (a reconnect without a reset) and flying this very trajectory: nothing to do.
      if (a.reason == static_cast<uint8_t>(proto::TrajectoryRefusal::kArmed) &&
          a.active_id == traj_.begin.trajectory_id) {
        return;
      }
      std::string why = sim::trajectory_refusal_name(a.reason);
      if (a.reason == static_cast<uint8_t>(proto::TrajectoryRefusal::kTooManySegments)) {
        why += ": the scenario needs " + std::to_string(int{traj_.begin.segment_count}) +
               " segments, the firmware holds " + std::to_string(int{a.capacity}) +
               " (NMPCM_TRAJ_MAX_SEGMENTS); --reference setpoint flies without an upload";
      }
      throw SessionError(where + ": the firmware refused the trajectory (" + why + ")");
    }
    for (const proto::TrajectorySegment& seg : traj_.segments) {
      const proto::TrajectoryAck& s = await_trajectory_ack(seg, seg.index, where);
      if (!s.accepted) {
        throw SessionError(where + ": the firmware refused segment " +
                           std::to_string(int{seg.index}) + " of " +
                           std::to_string(traj_.segments.size()) + " (" +
                           sim::trajectory_refusal_name(s.reason) + ")");
      }
    }
    if (traj_ack_.active_id != traj_.begin.trajectory_id) {
      throw SessionError(where +
                         ": the firmware took every segment but does not fly the "
                         "trajectory (active id " +
                         std::to_string(traj_ack_.active_id) + ")");
    }
  } catch (const link::LinkError& e) {
    throw SessionError(where + ": link: " + e.what());
  }
}

void LinkSupervisor::rearm(const std::string& what) {
  if (have_traj_) upload_trajectory(what);
  ++cfg_.config_id;
  have_config_ack_ = false;
  try {
    send(cfg_);  // a lost Config/ConfigAck is resent (same bytes)
    if (!await_answer([&] { return have_config_ack_ && config_ack_.config_id == cfg_.config_id; },
                      opt_.command_timeout)) {
      throw SessionError(what + ": no ConfigAck from the MCU (" + transport_->describe() +
                         ") within " + std::to_string(opt_.command_timeout.count()) + " ms (" +
                         std::to_string(opt_.resend_limit + 1) + " tries)");
    }
  } catch (const link::LinkError& e) {
    throw SessionError(what + ": link: " + e.what());
  }
  if (!config_ack_.accepted) {
    std::string detail;
    if (config_ack_.reason == static_cast<uint8_t>(proto::ConfigRefusal::kBadSensorDelay)) {
      char b[128];
      std::snprintf(b, sizeof(b),
                    ": the scenario's sensors give flow %.1f ms, range %.1f ms of reading age",
                    1e3 * static_cast<double>(cfg_.flow_delay_s),
                    1e3 * static_cast<double>(cfg_.range_delay_s));
      detail = b;
    }
    throw SessionError(what + ": the firmware refused the configuration (" +
                       refusal_name(config_ack_.reason) + detail + ") for controller " +
                       opt_.controller.name);
  }
  reset_.armed();
}

TickAnswer LinkSupervisor::exchange(const proto::SensorFrame& sf, long k) {
  const int64_t now_us = log_.now_us;
  transport_->set_mcu_time_us(static_cast<uint64_t>(now_us));
  const bool had_command = have_command_;
  const proto::MotorCommand last_command = command_;
  have_command_ = false;
  TickAnswer a;
  a.t_sent = Clock::now();
  account_->set_known_offset(static_cast<double>(now_us - host_clock_.now_us()));
  // Timeout policy: resend the same frame up to K times, then hold the last
  // command up to L ticks in a row, then abort (docs/reliability.md).
  try {
    send(sf);
    a.answered = await_answer([&] { return have_command_ && command_.sensor_seq == sf.sensor_seq; },
                              tick_wait_);
  } catch (const link::LinkError& e) {
    if (!reconnect_after(k, e)) {
      throw SessionError("lockstep: link lost at SensorFrame " + std::to_string(k) + ": " +
                         e.what());
    }
  }
  if (a.answered) {
    held_streak_ = 0;
    if (reset_.controlled(command_)) {
      close_reset_gap(k, k);  // the first armed answer after a reset's re-arming
      reset_.last_controlled_tick = k;
    }
  } else {
    if (!had_command || held_streak_ >= static_cast<uint64_t>(opt_.hold_limit)) {
      const double t = static_cast<double>(now_us) * 1e-6;
      throw SessionError("lockstep: no MotorCommand answering SensorFrame " + std::to_string(k) +
                         " (t = " + std::to_string(t) + " s) after " +
                         std::to_string(opt_.resend_limit + 1) + " tries of " +
                         std::to_string(tick_wait_.count()) + " ms from " + transport_->describe() +
                         (had_command ? "; the last command was already held for " +
                                            std::to_string(held_streak_) + " ticks"
                                      : std::string("; no earlier command to hold")) +
                         ": the firmware stopped answering");
    }
    ++held_streak_;
    ++lockstep_.held_ticks;
    lockstep_.max_held_streak = std::max(lockstep_.max_held_streak, held_streak_);
    command_ = last_command;  // hold: the plant keeps the last rotors
    have_command_ = true;
  }
  a.t_rx = Clock::now();
  a.command = command_;
  return a;
}

void LinkSupervisor::after_tick(long k) {
  try {
    check_reset(k);
  } catch (const link::LinkError& e) {
    throw SessionError("lockstep: link lost while re-handshaking after tick " + std::to_string(k) +
                       ": " + e.what());
  }
}

// The MCU's clock restarted (byte links): a new offset estimate. In real time the loop
// holds the account and pings every 20 ms itself: the samples start over.
void LinkSupervisor::restart_clock_sync() {
  if (rt_loop_) {
    account_->restart_clock();
    return;
  }
  account_ = std::make_unique<LatencyAccount>(virtual_clock());
  account_->set_steady_clock(hello_ack_.board != static_cast<uint8_t>(proto::Board::kQemuM7));
  ping_burst(1000000u + 1000u * static_cast<uint32_t>(reset_.detected));
}

void LinkSupervisor::check_reset(long k) {
  if (!reset_.seen()) return;
  const char* by = reset_.by_status ? "status" : "command";
  const bool clock_back = reset_.clock_went_back;
  reset_.by_status = false;
  reset_.by_command = false;
  reset_.clock_went_back = false;
  const uint32_t old_boot = reset_.boot_counter;
  const double t = static_cast<double>(log_.now_us) * 1e-6;
  const auto w0 = Clock::now();
  // Who is there now? A fresh Hello; a reset shows as a new boot counter.
  handshake("re-handshake after an MCU reset at tick " + std::to_string(k) +
            " (t = " + std::to_string(t) + " s)");
  if (hello_ack_.boot_counter == old_boot && !clock_back) {
    // Disarmed without a reset (only a Config does that): nothing to re-arm.
    reset_.armed_expected = false;
    firmware_log_.push_back("rig: the MCU answered unarmed at tick " + std::to_string(k) +
                            " with the same boot counter; not a reset, not re-armed");
    return;
  }
  reset_.boot_counter = hello_ack_.boot_counter;
  ++reset_.detected;
  if (reset_.gap_open) close_reset_gap(-1, k);  // a reset before the last one's gap closed
  reset_.gap_open = true;
  // The gap: from the tick after the last armed answer (held ticks count), at the
  // earliest from this tick if an earlier gap ended here.
  reset_.gap_start = reset_.last_controlled_tick + 1;
  nmpcm_lcm::mcu_reset_t& e = reset_.open;
  e = nmpcm_lcm::mcu_reset_t{};
  e.utime = log_.now_us;
  e.tick = static_cast<int32_t>(k);
  e.detected_by = by;
  e.old_boot_counter = static_cast<int32_t>(old_boot);
  e.new_boot_counter = static_cast<int32_t>(hello_ack_.boot_counter);
  e.last_controlled_tick = static_cast<int32_t>(reset_.last_controlled_tick);
  if (opt_.on_reset == OnReset::kStop) {
    e.action = "stop";
    reset_.armed_expected = false;
    stopped_on_reset_ = true;
    stop_message_ = "stopped: MCU reset detected at tick " + std::to_string(k) +
                    " (t = " + std::to_string(t) + " s, boot counter " + std::to_string(old_boot) +
                    " -> " + std::to_string(hello_ack_.boot_counter) + ", seen in a " + by +
                    " frame); --on-reset stop";
    e.rehandshake_wall_s = std::chrono::duration<double>(Clock::now() - w0).count();
    return;
  }
  e.action = "continue";
  rearm("re-arming after an MCU reset at tick " + std::to_string(k));
  restart_clock_sync();
  e.rehandshake_wall_s = std::chrono::duration<double>(Clock::now() - w0).count();
}

// --reconnect: a disconnected device (USB unplugged, EOF/EIO) is waited for; when it is back
// the rig re-handshakes and re-arms, and the tick whose frame was lost is held (timeout policy).
bool LinkSupervisor::reconnect_after(long k, const link::LinkError& e, const char* during) {
  if (!opt_.link.reconnect || e.kind() != link::LinkErrorKind::kDisconnected) return false;
  const auto wait = opt_.link.reconnect_timeout;
  std::string where = during ? std::string(during) : std::string();
  if (k >= 0) where += (during ? " after tick " : "tick ") + std::to_string(k);
  where += " (t = " + std::to_string(static_cast<double>(log_.now_us) * 1e-6) + " s)";
  std::fprintf(stderr, "rig: %s at %s; waiting up to %.1f s for it to come back (--reconnect)\n",
               e.what(), where.c_str(), static_cast<double>(wait.count()) * 1e-3);
  bool back = false;
  try {
    back = transport_->reconnect(wait);
  } catch (const link::LinkError& again) {
    throw SessionError("lockstep: link lost at " + where + ": " + e.what() +
                       "; reconnecting failed: " + again.what());
  }
  if (!back) {
    throw SessionError("lockstep: link lost at " + where + ": " + e.what() +
                       "; it did not come back within " + std::to_string(wait.count()) +
                       " ms (--reconnect)");
  }
  ++reconnects_;
  std::fprintf(stderr, "rig: link back at %s; re-handshaking\n", where.c_str());
  handshake("re-handshake after a reconnect at " + where);
  rearm("re-arming after a reconnect at " + where);
  ping_burst(2000000u + 1000u * static_cast<uint32_t>(reconnects_));
  return true;
}

void LinkSupervisor::close_reset_gap(long first, long end_tick) {
  if (!reset_.gap_open) return;
  reset_.gap_open = false;
  nmpcm_lcm::mcu_reset_t& e = reset_.open;
  e.first_controlled_tick = static_cast<int32_t>(first);
  const long until = first >= 0 ? first : end_tick;
  e.ticks_without_control = static_cast<int32_t>(std::max(0L, until - reset_.gap_start));
  e.sim_time_without_control_s =
      static_cast<double>(e.ticks_without_control) * static_cast<double>(period_us_) * 1e-6;
  log_.mcu_reset(e);
  // A later gap starts after this one.
  reset_.last_controlled_tick = std::max(reset_.last_controlled_tick, until - 1);
}

void LinkSupervisor::fill_end(nmpcm_lcm::session_end_t* end) const {
  const auto& st = decoder_.stats();
  end->frames_sent = static_cast<int64_t>(frames_sent_);
  end->frames_received = st.frames_ok;
  end->crc_errors = st.dropped_for(proto::DropReason::kBadCrc);
  end->dropped = st.dropped_total() - st.dropped_for(proto::DropReason::kBadCrc) + unexpected_;
  end->timeouts = static_cast<int64_t>(timeouts_);
}

nmpcm_lcm::reliability_t LinkSupervisor::reliability() const {
  nmpcm_lcm::reliability_t r =
      reliability_record(fault_layer_, decoder_.stats(), unexpected_, lockstep_);
  r.on_reset = to_string(opt_.on_reset);
  r.mcu_resets_detected = reset_.detected;
  r.stopped_on_reset = stopped_on_reset_ ? 1 : 0;
  return r;
}

}  // namespace nmpcm::rig
