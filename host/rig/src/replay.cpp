#include "nmpcm/rig/replay.hpp"

#include "nmpcm/rig/latency_report.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>

#include "nmpcm/protocol/codec.hpp"
#include "nmpcm/rig/emulated_transport.hpp"
#include "nmpcm/rig/wire_records.hpp"
#include "nmpcm/sim/scenario.hpp"
#include "nmpcm/sim/sensors.hpp"
#include "nmpcm/sim/trajectory.hpp"

namespace nmpcm::rig {

namespace proto = nmpcm::protocol;
using Clock = std::chrono::steady_clock;

namespace {

// A minimal host side of the protocol for the redrive: send frames, wait for
// the answer wanted, keep the last HelloAck / ConfigAck / MotorCommand.
class McuClient {
 public:
  McuClient(std::unique_ptr<link::Transport> t, std::chrono::milliseconds timeout)
      : t_(std::move(t)), timeout_(timeout) {}

  template <class Msg>
  void send(const Msg& m) {
    const size_t n = proto::encode_frame(m, seq_++, buf_, sizeof(buf_));
    t_->write(buf_, n);
  }

  template <class Done>
  bool wait(Done&& done) {
    const auto deadline = Clock::now() + timeout_;
    while (!done()) {
      const auto now = Clock::now();
      if (now >= deadline) return false;
      const size_t n = t_->read(
          rx_, sizeof(rx_), std::chrono::duration_cast<std::chrono::microseconds>(deadline - now));
      if (n == 0) {
        if (t_->has_virtual_clock()) return done();
        continue;
      }
      decoder_.feed(rx_, n, [this](const proto::FrameView& f) {
        proto::dispatch(f, [this](const auto& m) {
          using M = std::decay_t<decltype(m)>;
          if constexpr (std::is_same_v<M, proto::HelloAck>) {
            hello_ack = m;
            have_hello_ack = true;
          } else if constexpr (std::is_same_v<M, proto::ConfigAck>) {
            config_ack = m;
            have_config_ack = true;
          } else if constexpr (std::is_same_v<M, proto::MotorCommand>) {
            command = m;
            have_command = true;
          } else if constexpr (std::is_same_v<M, proto::TrajectoryAck>) {
            traj_ack = m;
            have_traj_ack = true;
          }
        });
      });
    }
    return true;
  }

  link::Transport& transport() { return *t_; }

  bool have_hello_ack = false, have_config_ack = false, have_command = false;
  bool have_traj_ack = false;
  proto::TrajectoryAck traj_ack{};
  proto::HelloAck hello_ack{};
  proto::ConfigAck config_ack{};
  proto::MotorCommand command{};

 private:
  std::unique_ptr<link::Transport> t_;
  std::chrono::milliseconds timeout_;
  proto::Decoder decoder_;
  uint8_t buf_[proto::kMaxFrameBytes];
  uint8_t rx_[4096];
  uint16_t seq_ = 0;
};

proto::SensorFrame to_frame(const nmpcm_lcm::sensor_frame_t& s) {
  proto::SensorFrame f{};
  from_record(s, &f);
  return f;
}

// The last trajectory upload of the log (its Begin and the segments sent after it under its
// id), sent again the same way, each message acknowledged.
void upload_recorded_trajectory(const RunLog& log, McuClient* c, const std::string& who) {
  if (log.traj_begins.empty()) return;
  proto::TrajectoryBegin begin{};
  from_record(log.traj_begins.back(), &begin);
  std::vector<proto::TrajectorySegment> segs;
  for (const auto& r : log.traj_segments) {
    if (r.utime < log.traj_begins.back().utime) continue;
    proto::TrajectorySegment s{};
    from_record(r, &s);
    if (s.trajectory_id == begin.trajectory_id) segs.push_back(s);
  }
  auto acked = [&](const auto& m, uint8_t index) {
    c->have_traj_ack = false;
    c->send(m);
    if (!c->wait([&] {
          return c->have_traj_ack && c->traj_ack.trajectory_id == begin.trajectory_id &&
                 c->traj_ack.index == index;
        }))
      throw SessionError("redrive: no TrajectoryAck from " + who);
    if (!c->traj_ack.accepted)
      throw SessionError(std::string("redrive: the firmware refused the recorded trajectory (") +
                         sim::trajectory_refusal_name(c->traj_ack.reason) + ")");
  };
  acked(begin, proto::kAckBegin);
  for (const auto& s : segs) acked(s, s.index);
  if (c->traj_ack.active_id != begin.trajectory_id)
    throw SessionError("redrive: the log's trajectory upload is incomplete");
}

}  // namespace

RedriveResult redrive(const RunLog& log, const RedriveOptions& opt) {
  const std::string incompatible = check_log_compatible(log);
  if (!incompatible.empty()) throw SessionError("redrive: " + incompatible);
  const nlohmann::json man = nlohmann::json::parse(log.manifest.json, nullptr, false);
  if (man.is_discarded() || !man.contains("controller_mcu_kind"))
    throw SessionError("redrive: the log's manifest has no controller configuration");
  sim::Scenario sc;
  try {
    sc = sim::parse_scenario(man.value("scenario_json", std::string()),
                             "manifest of " + log.manifest.scenario);
  } catch (const std::exception& e) {
    throw SessionError(std::string("redrive: manifest scenario: ") + e.what());
  }
  if (log.sensors.empty()) throw SessionError("redrive: the log holds no sensor frames");

  std::unique_ptr<link::Transport> t;
  try {
    t = opt.transport_factory ? opt.transport_factory()
                              : open_rig_transport(opt.mcu, opt.link, opt.virtual_cycles);
  } catch (const link::LinkError& e) {
    throw SessionError(std::string("redrive: link: ") + e.what());
  }
  McuClient c(std::move(t), opt.command_timeout);
  const std::string who = c.transport().describe();
  try {
    c.transport().set_mcu_time_us(0);
    proto::Hello hello{};
    hello.protocol_version = proto::kProtocolVersion;
    hello.schema_hash = proto::kSchemaHash;
    hello.host_nonce = 0x7e0d7e0du;
    c.send(hello);
    if (!c.wait([&] { return c.have_hello_ack && c.hello_ack.host_nonce == hello.host_nonce; }))
      throw SessionError("redrive: no HelloAck from " + who);
    if (c.hello_ack.schema_hash != proto::kSchemaHash)
      throw SessionError(
          "redrive: the firmware's schema hash differs from the rig's; rebuild both");
    // What the MCU was given at arming: the recorded upload, then the Config.
    upload_recorded_trajectory(log, &c, who);
    proto::Config cfg{};
    cfg.config_id = 1;
    cfg.arm = 1;
    cfg.controller = static_cast<uint8_t>(man["controller_mcu_kind"].get<int>());
    cfg.horizon = static_cast<uint8_t>(man.value("horizon", 0));
    cfg.pid_gains =
        static_cast<uint8_t>(parse_pid_gains(man.value("pid_gains", std::string("tuned"))));
    cfg.estimator = static_cast<uint8_t>(sc.estimator);
    cfg.ts_s = static_cast<float>(sc.control_period_s);
    if (man.value("ekf_delays", std::string("firmware")) == "sensors") {
      sim::set_config_sensor_delays(sc, &cfg);
    }
    c.send(cfg);
    if (!c.wait([&] { return c.have_config_ack && c.config_ack.config_id == cfg.config_id; }))
      throw SessionError("redrive: no ConfigAck from " + who);
    if (!c.config_ack.accepted)
      throw SessionError("redrive: the firmware refused the recorded configuration");
  } catch (const link::LinkError& e) {
    throw SessionError(std::string("redrive: link: ") + e.what());
  }

  RedriveResult r;
  char build_id[sizeof(c.hello_ack.build_id) + 1] = {};
  std::memcpy(build_id, c.hello_ack.build_id, sizeof(c.hello_ack.build_id));
  r.firmware_build_id = build_id;
  const char* names[8] = {"rotor_radps_0", "rotor_radps_1", "rotor_radps_2", "rotor_radps_3",
                          "u_0",           "u_1",           "u_2",           "u_3"};
  r.channels.resize(8);
  for (int i = 0; i < 8; ++i) r.channels[static_cast<size_t>(i)].name = names[i];
  std::vector<double> sum2(8, 0.0);
  // Recorded commands by tick.
  std::map<int64_t, const nmpcm_lcm::motor_command_t*> recorded;
  for (const auto& m : log.commands) recorded[m.sensor_seq] = &m;

  for (const auto& s : log.sensors) {
    const auto it = recorded.find(s.sensor_seq);
    if (it == recorded.end()) continue;  // the run ended before its answer
    const proto::SensorFrame f = to_frame(s);
    try {
      c.transport().set_mcu_time_us(f.sim_time_us);
      c.have_command = false;
      c.send(f);
      if (!c.wait([&] { return c.have_command && c.command.sensor_seq == f.sensor_seq; }))
        throw SessionError("redrive: no MotorCommand answering SensorFrame " +
                           std::to_string(f.sensor_seq) + " within " +
                           std::to_string(opt.command_timeout.count()) + " ms from " + who);
    } catch (const link::LinkError& e) {
      throw SessionError(std::string("redrive: link lost: ") + e.what());
    }
    const nmpcm_lcm::motor_command_t& old = *it->second;
    for (int i = 0; i < 8; ++i) {
      const double a = i < 4 ? c.command.rotor_radps[i] : c.command.u[i - 4];
      const double b = i < 4 ? old.rotor_radps[i] : old.u[i - 4];
      const double d = std::fabs(a - b);
      ChannelDiff& ch = r.channels[static_cast<size_t>(i)];
      // NaN differences count as exceeding.
      if (!(d <= ch.max_abs)) ch.max_abs = std::isnan(d) ? INFINITY : d;
      sum2[static_cast<size_t>(i)] += std::isnan(d) ? INFINITY : d * d;
      if (!(d <= opt.tolerance) && ch.first_exceed < 0)
        ch.first_exceed = static_cast<long>(f.sensor_seq);
      if (!(d <= opt.tolerance) && r.first_exceed < 0)
        r.first_exceed = static_cast<long>(f.sensor_seq);
    }
    ++r.ticks;
  }
  for (size_t i = 0; i < 8; ++i)
    r.channels[i].rms = r.ticks > 0 ? std::sqrt(sum2[i] / static_cast<double>(r.ticks)) : 0.0;
  r.pass = r.ticks > 0 && r.first_exceed < 0;
  return r;
}

std::string redrive_text(const RedriveResult& r, double tolerance) {
  std::ostringstream o;
  o << "redrive: " << r.ticks << " frames against firmware " << r.firmware_build_id
    << ", tolerance " << tolerance << "\n";
  char b[200];
  std::snprintf(b, sizeof(b), "  %-14s %14s %14s %12s\n", "channel", "max |diff|", "rms",
                "first over");
  o << b;
  for (const auto& c : r.channels) {
    std::snprintf(b, sizeof(b), "  %-14s %14.6g %14.6g %12s\n", c.name.c_str(), c.max_abs, c.rms,
                  c.first_exceed < 0 ? "-" : std::to_string(c.first_exceed).c_str());
    o << b;
  }
  if (r.pass) {
    o << "PASS: every command within " << tolerance << " of the recording\n";
  } else if (r.ticks == 0) {
    o << "FAIL: no frame was redriven\n";
  } else {
    o << "FAIL: first difference over " << tolerance << " at tick " << r.first_exceed << "\n";
  }
  return o.str();
}

namespace {

struct RawEvent {
  std::string channel;
  int64_t timestamp;
  std::vector<uint8_t> data;
};

std::vector<RawEvent> raw_events(const std::string& path) {
  lcm::LogFile f(path, "r");
  if (!f.good()) throw LogError("log '" + path + "': not a readable LCM log");
  std::vector<RawEvent> out;
  while (const lcm::LogEvent* ev = f.readNextEvent()) {
    const auto* d = static_cast<const uint8_t*>(ev->data);
    out.push_back(RawEvent{ev->channel, ev->timestamp, std::vector<uint8_t>(d, d + ev->datalen)});
  }
  return out;
}

template <class Msg>
Msg decode(const RawEvent& e) {
  Msg m;
  m.decode(e.data.data(), 0, static_cast<int>(e.data.size()));
  return m;
}

template <class Msg>
std::vector<uint8_t> encode(const Msg& m) {
  std::vector<uint8_t> b(static_cast<size_t>(m.getEncodedSize()));
  m.encode(b.data(), 0, static_cast<int>(b.size()));
  return b;
}

// The event's bytes with the fields that may differ between equal runs cleared.
std::vector<uint8_t> normalised(const RawEvent& e) {
  if (e.channel == kChTiming) {
    auto m = decode<nmpcm_lcm::timing_t>(e);
    clear_wall_clock_fields(&m);
    return encode(m);
  }
  if (e.channel == kChSessionEnd) {
    auto m = decode<nmpcm_lcm::session_end_t>(e);
    m.wall_s = 0;
    return encode(m);
  }
  if (e.channel == kChManifest) {
    auto m = decode<nmpcm_lcm::manifest_t>(e);
    nlohmann::json j = nlohmann::json::parse(m.json, nullptr, false);
    if (!j.is_discarded()) {
      j.erase("scenario_source_path");
      j.erase("scenario_arg");
      m.json = j.dump();
    }
    return encode(m);
  }
  return e.data;
}

}  // namespace

std::string compare_logs(const std::string& a_path, const std::string& b_path) {
  const auto a = raw_events(a_path), b = raw_events(b_path);
  const size_t n = std::min(a.size(), b.size());
  for (size_t i = 0; i < n; ++i) {
    if (a[i].channel != b[i].channel || a[i].timestamp != b[i].timestamp) {
      return "event " + std::to_string(i) + ": " + a[i].channel + " at " +
             std::to_string(a[i].timestamp) + " us vs " + b[i].channel + " at " +
             std::to_string(b[i].timestamp) + " us";
    }
    if (normalised(a[i]) != normalised(b[i])) {
      return "event " + std::to_string(i) + " (" + a[i].channel + " at " +
             std::to_string(a[i].timestamp) + " us): contents differ";
    }
  }
  if (a.size() != b.size()) {
    return "the logs have " + std::to_string(a.size()) + " and " + std::to_string(b.size()) +
           " events (equal for the first " + std::to_string(n) + ")";
  }
  return {};
}

}  // namespace nmpcm::rig
