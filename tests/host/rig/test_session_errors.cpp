// Session error paths: an MCU that never answers gives a clear error within the
// timeout (never a hang), a firmware of another schema is refused, a refused
// configuration is reported; option parsing.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>
#include <filesystem>
#include <memory>
#include <thread>
#include <vector>

#include "nmpcm/protocol/codec.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/session.hpp"
#include "rig_test_util.hpp"

namespace proto = nmpcm::protocol;
using nmpcm::rig::SessionError;
using nmpcm::rig::SessionOptions;
using namespace nmpcm::rig::test;

namespace {

// A link whose far end never says anything (a board that hangs after boot).
class SilentTransport final : public nmpcm::link::Transport {
 public:
  void write(const uint8_t*, size_t n) override { stats_.bytes_written += n; }
  size_t read(uint8_t*, size_t, std::chrono::microseconds timeout) override {
    std::this_thread::sleep_for(
        std::min<std::chrono::microseconds>(timeout, std::chrono::milliseconds(5)));
    return 0;
  }
  std::string describe() const override { return "silent test link"; }
};

// A scripted far end speaking the real codec: answers Hello with HelloAck
// (schema hash chosen by the test), Config with ConfigAck (accepted or not),
// and never answers a SensorFrame when mute_sensor is set.
class ScriptedMcu final : public nmpcm::link::Transport {
 public:
  uint32_t schema_hash = proto::kSchemaHash;
  bool accept_config = true;
  uint8_t refusal = 0;
  uint8_t traj_capacity = 32;      // TrajectoryAck.capacity: more segments are refused
  float traj_max_offset_m = 1e9f;  // a TrajectoryBegin.loop_offset beyond: kBadLoopOffset
  int lose_traj_acks = 0;          // the first this many TrajectoryAcks are lost
  // TrajectoryBegin and Segment frames received (resends too), in a counter the test owns
  // (the session destroys its transport before expect_error returns).
  std::shared_ptr<int> traj_messages = std::make_shared<int>(0);
  void write(const uint8_t* data, size_t n) override {
    decoder_.feed(data, n, [this](const proto::FrameView& f) {
      proto::dispatch(f, [this](const auto& m) {
        using M = std::decay_t<decltype(m)>;
        if constexpr (std::is_same_v<M, proto::Hello>) {
          proto::HelloAck a{};
          a.protocol_version = proto::kProtocolVersion;
          a.schema_hash = schema_hash;
          a.host_nonce = m.host_nonce;
          std::memcpy(a.build_id, "scripted", 8);
          queue(a);
        } else if constexpr (std::is_same_v<M, proto::Config>) {
          proto::ConfigAck a{};
          a.config_id = m.config_id;
          a.accepted = accept_config ? 1 : 0;
          a.reason = refusal;
          queue(a);
        } else if constexpr (std::is_same_v<M, proto::TrajectoryBegin>) {
          ++*traj_messages;
          segments_ = 0;
          traj_id_ = m.trajectory_id;
          count_ = m.segment_count;
          proto::TrajectoryAck a{};
          a.trajectory_id = m.trajectory_id;
          a.index = proto::kAckBegin;
          a.capacity = traj_capacity;
          a.accepted = m.segment_count <= traj_capacity ? 1 : 0;
          a.reason =
              a.accepted ? 0 : static_cast<uint8_t>(proto::TrajectoryRefusal::kTooManySegments);
          for (float o : m.loop_offset) {
            if (a.accepted && std::fabs(o) > traj_max_offset_m) {
              a.accepted = 0;
              a.reason = static_cast<uint8_t>(proto::TrajectoryRefusal::kBadLoopOffset);
            }
          }
          traj_ack(a);
        } else if constexpr (std::is_same_v<M, proto::TrajectorySegment>) {
          ++*traj_messages;
          if (m.index == segments_) ++segments_;
          proto::TrajectoryAck a{};
          a.trajectory_id = m.trajectory_id;
          a.index = m.index;
          a.accepted = 1;
          a.received = segments_;
          a.capacity = traj_capacity;
          a.active_id = segments_ == count_ ? traj_id_ : 0;
          traj_ack(a);
        }
      });
    });
  }
  size_t read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) override {
    if (rx_.empty()) {
      std::this_thread::sleep_for(
          std::min<std::chrono::microseconds>(timeout, std::chrono::milliseconds(5)));
      return 0;
    }
    size_t n = 0;
    while (n < cap && !rx_.empty()) {
      out[n++] = rx_.front();
      rx_.pop_front();
    }
    return n;
  }
  std::string describe() const override { return "scripted test MCU"; }

 private:
  template <class Msg>
  void queue(const Msg& m) {
    uint8_t buf[proto::kMaxFrameBytes];
    const size_t n = proto::encode_frame(m, seq_++, buf, sizeof(buf));
    rx_.insert(rx_.end(), buf, buf + n);
  }
  void traj_ack(const proto::TrajectoryAck& a) {
    if (lose_traj_acks > 0) {
      --lose_traj_acks;
      return;
    }
    queue(a);
  }
  proto::Decoder decoder_;
  std::deque<uint8_t> rx_;
  uint16_t seq_ = 0;
  uint8_t segments_ = 0, count_ = 0;
  uint32_t traj_id_ = 0;
};

SessionOptions options(const std::string& out) {
  SessionOptions o;
  o.scenario = "test-step";
  o.scenario_json = step_scenario("test-step", 1.0, 1, 0, 1);
  o.controller = nmpcm::rig::ControllerChoice::parse("pid");
  o.out_dir = out;
  o.command_timeout = std::chrono::milliseconds(150);
  return o;
}

// Runs the session expecting a SessionError; returns its message.
std::string expect_error(const SessionOptions& o) {
  try {
    nmpcm::rig::run_session(o);
  } catch (const SessionError& e) {
    return e.what();
  }
  ADD_FAILURE() << "the session did not fail";
  return {};
}

}  // namespace

TEST(SessionErrors, SilentMcuTimesOutWithAClearErrorAndTheLogSaysWhy) {
  const std::string out = scratch_dir("out");
  SessionOptions o = options(out);
  o.transport_factory = [] { return std::make_unique<SilentTransport>(); };
  const auto t0 = std::chrono::steady_clock::now();
  const std::string what = expect_error(o);
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_NE(what.find("no HelloAck"), std::string::npos) << what;
  EXPECT_NE(what.find("silent test link"), std::string::npos) << what;
  EXPECT_NE(what.find("150 ms"), std::string::npos) << what;
  EXPECT_LT(waited, 5.0);
  // The log ends with the reason; no report was written.
  const auto log = nmpcm::rig::read_log(out + "/run.lcm");
  ASSERT_TRUE(log.has_end);
  EXPECT_EQ(log.end.ok, 0);
  EXPECT_EQ(log.end.timeouts,
            1 + o.resend_limit);  // the Hello is resent K times (docs/reliability.md)
  EXPECT_EQ(log.end.error, what);
  EXPECT_FALSE(std::filesystem::exists(out + "/report.json"));
}

TEST(SessionErrors, SensorFrameWithoutAnswerTimesOutNamingTheTick) {
  SessionOptions o = options(scratch_dir("out"));
  o.transport_factory = [] {
    return std::make_unique<ScriptedMcu>();
  };  // never answers SensorFrame
  const std::string what = expect_error(o);
  EXPECT_NE(what.find("no MotorCommand answering SensorFrame 0"), std::string::npos) << what;
}

TEST(SessionErrors, OtherSchemaHashIsRefusedNamingBothHashes) {
  SessionOptions o = options(scratch_dir("out"));
  const uint32_t other = proto::kSchemaHash ^ 0x5a5a5a5au;
  o.transport_factory = [other] {
    auto t = std::make_unique<ScriptedMcu>();
    t->schema_hash = other;
    return t;
  };
  const std::string what = expect_error(o);
  char ours[16], theirs[16];
  std::snprintf(ours, sizeof(ours), "0x%08x", static_cast<unsigned>(proto::kSchemaHash));
  std::snprintf(theirs, sizeof(theirs), "0x%08x", static_cast<unsigned>(other));
  EXPECT_NE(what.find(ours), std::string::npos) << what;
  EXPECT_NE(what.find(theirs), std::string::npos) << what;
}

TEST(SessionErrors, RefusedConfigurationSaysWhy) {
  SessionOptions o = options(scratch_dir("out"));
  o.transport_factory = [] {
    auto t = std::make_unique<ScriptedMcu>();
    t->accept_config = false;
    t->refusal = static_cast<uint8_t>(proto::ConfigRefusal::kBadHorizon);
    return t;
  };
  const std::string what = expect_error(o);
  EXPECT_NE(what.find("refused"), std::string::npos) << what;
  EXPECT_NE(what.find("horizon out of range"), std::string::npos) << what;
}

// An EKF scenario whose flow is 200 ms late (a 205 ms reading age in 20 ms frames): the real
// firmware (the in-process MCU) refuses the arming Config, and the rig names the delays.
TEST(SessionErrors, SensorDelayBeyondTheEkfsHistoryIsRefusedNamingTheDelays) {
  SessionOptions o = options(scratch_dir("out"));
  std::string sc =
      step_scenario("test-step", 1.0, 0, 0, 1, 1, R"(, "sensors": {"flow": {"delay_s": 0.2}})");
  const std::string truth = R"("estimator": "truth")";
  sc.replace(sc.find(truth), truth.size(), R"("estimator": "ekf")");
  o.scenario_json = sc;
  const std::string what = expect_error(o);
  EXPECT_NE(what.find("refused the configuration (flow or range delay beyond what the "
                      "firmware's EKF holds"),
            std::string::npos)
      << what;
  EXPECT_NE(what.find("flow 205.0 ms, range 5.0 ms"), std::string::npos) << what;
}

TEST(SessionErrors, TrajectoryTooLargeForTheFirmwareIsRefusedNamingBothSizes) {
  SessionOptions o = options(scratch_dir("out"));
  o.transport_factory = [] {
    auto t = std::make_unique<ScriptedMcu>();
    t->traj_capacity = 0;  // the step scenario (at t = 0) needs 1: the target, held
    return t;
  };
  const std::string what = expect_error(o);
  EXPECT_NE(what.find("refused the trajectory"), std::string::npos) << what;
  EXPECT_NE(what.find("needs 1 segments, the firmware holds 0"), std::string::npos) << what;
}

// A climbing helix's loop offset (0.3 m a lap) beyond what this MCU takes (0.1 m): the rig
// stops before arming and says why.
TEST(SessionErrors, RefusedLoopOffsetStopsBeforeArmingSayingWhy) {
  SessionOptions o = options(scratch_dir("out"));
  o.scenario = "climbing";
  o.scenario_json = R"({"name": "climbing", "duration_s": 30, "reference": {"type": "helix",
      "center": [0, 0, 1], "radius_m": 1.5, "period_s": 5, "climb_mps": 0.06}})";
  o.transport_factory = [] {
    auto t = std::make_unique<ScriptedMcu>();
    t->traj_max_offset_m = 0.1f;
    return t;
  };
  const std::string what = expect_error(o);
  EXPECT_NE(what.find("refused the trajectory"), std::string::npos) << what;
  EXPECT_NE(what.find("bad loop offset"), std::string::npos) << what;
}

TEST(SessionErrors, LostTrajectoryAcksAreResentAndTheRunStillFails) {
  // The Begin's first two acks are lost: the rig sends it three times, then the segment,
  // and goes on to arming (where this
  // scripted MCU, which never answers a SensorFrame, stops the run at tick 0).
  std::shared_ptr<int> traj_messages;
  SessionOptions o = options(scratch_dir("out"));
  o.transport_factory = [&traj_messages] {
    auto t = std::make_unique<ScriptedMcu>();
    t->lose_traj_acks = 2;
    traj_messages = t->traj_messages;
    return t;
  };
  const std::string what = expect_error(o);
  EXPECT_NE(what.find("no MotorCommand answering SensorFrame 0"), std::string::npos) << what;
  ASSERT_NE(traj_messages, nullptr);
  EXPECT_EQ(*traj_messages, 3 + 1);
}

TEST(SessionErrors, TrajectoryWithoutAnyAckNamesTheMessage) {
  SessionOptions o = options(scratch_dir("out"));
  o.transport_factory = [] {
    auto t = std::make_unique<ScriptedMcu>();
    t->lose_traj_acks = 1000;
    return t;
  };
  const std::string what = expect_error(o);
  EXPECT_NE(what.find("no TrajectoryAck"), std::string::npos) << what;
  EXPECT_NE(what.find("TrajectoryBegin"), std::string::npos) << what;
}

TEST(SessionErrors, BadScenarioAndOptionsAreRejectedBeforeTheLinkOpens) {
  SessionOptions o = options(scratch_dir("out"));
  bool opened = false;
  o.transport_factory = [&opened] {
    opened = true;
    return std::make_unique<SilentTransport>();
  };
  o.scenario_json = R"({"name": "x", "duration_s": 1, "no_such_key": 1})";
  EXPECT_NE(expect_error(o).find("no_such_key"), std::string::npos);
  o.scenario_json = step_scenario("test-step", 1.0, 1, 0, 1);
  // Option text is rejected by its parser (the command line's, before any session) ...
  auto parse_error = [](auto parse) {
    try {
      parse();
    } catch (const SessionError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(parse_error([] { nmpcm::rig::DelayPolicy::parse("later"); }).find("--delay"),
            std::string::npos);
  EXPECT_NE(parse_error([] { nmpcm::rig::ControllerChoice::parse("lqr"); }).find("--controller"),
            std::string::npos);
  EXPECT_NE(parse_error([] { nmpcm::rig::parse_session_mode("fast"); }).find("--mode 'fast'"),
            std::string::npos);
  EXPECT_NE(parse_error([] { nmpcm::rig::parse_fault_option("drop:often"); }).find("--fault"),
            std::string::npos);
  // ... and typed options that do not go together by the session, before the link opens.
  o.controller = nmpcm::rig::ControllerChoice::parse("nmpc-ipopt");
  o.mode = nmpcm::rig::SessionMode::kRealtime;
  EXPECT_NE(expect_error(o).find("--mode realtime"), std::string::npos);
  o.controller = nmpcm::rig::ControllerChoice::parse("pid");
  o.mode = nmpcm::rig::SessionMode::kLockstep;
  o.resend_limit = -1;
  EXPECT_NE(expect_error(o).find("--resend/--hold"), std::string::npos);
  EXPECT_FALSE(opened);
}

TEST(SessionOptionsParsing, DelayPolicy) {
  using nmpcm::rig::DelayPolicy;
  EXPECT_EQ(DelayPolicy::parse("zero").kind, DelayPolicy::Kind::kZero);
  EXPECT_EQ(DelayPolicy::parse("measured").kind, DelayPolicy::Kind::kMeasured);
  const DelayPolicy f = DelayPolicy::parse("fixed:2500");
  EXPECT_EQ(f.kind, DelayPolicy::Kind::kFixed);
  EXPECT_EQ(f.fixed_us, 2500);
  EXPECT_EQ(f.to_string(), "fixed:2500");
  EXPECT_THROW(DelayPolicy::parse("fixed:"), SessionError);
  EXPECT_THROW(DelayPolicy::parse("fixed:-1"), SessionError);
  EXPECT_THROW(DelayPolicy::parse("fixed:12ms"), SessionError);
  // qemu: instructions x cycles per instruction / 600 MHz; the CPI travels in the text (manifest).
  const DelayPolicy q = DelayPolicy::parse("qemu");
  EXPECT_EQ(q.kind, DelayPolicy::Kind::kQemu);
  EXPECT_DOUBLE_EQ(q.cpi, 2.74);
  EXPECT_EQ(q.qemu_delay_us(1226000), 5599);  // the paper's RTI: 1.226 M instructions ~ 5.6 ms
  EXPECT_EQ(q.qemu_delay_us(0), 0);
  const DelayPolicy q2 = DelayPolicy::parse(q.to_string());
  EXPECT_EQ(q2.kind, DelayPolicy::Kind::kQemu);
  EXPECT_DOUBLE_EQ(q2.cpi, 2.74);
  const DelayPolicy q3 = DelayPolicy::parse("qemu:1.5");
  EXPECT_EQ(q3.qemu_delay_us(600000), 1500);
  EXPECT_THROW(DelayPolicy::parse("qemu:"), SessionError);
  EXPECT_THROW(DelayPolicy::parse("qemu:-2"), SessionError);
  EXPECT_THROW(DelayPolicy::parse("qemu:fast"), SessionError);
}

TEST(SessionOptionsParsing, ControllerNames) {
  using nmpcm::rig::ControllerChoice;
  EXPECT_EQ(ControllerChoice::parse("nmpc").name, "nmpc-pid");
  EXPECT_EQ(ControllerChoice::parse("nmpc-pid").mcu_kind, proto::ControllerKind::kNmpcPid);
  EXPECT_EQ(ControllerChoice::parse("nmpc-full").mcu_kind, proto::ControllerKind::kNmpcFull);
  EXPECT_EQ(ControllerChoice::parse("pid").mcu_kind, proto::ControllerKind::kPid);
  EXPECT_TRUE(ControllerChoice::parse("nmpc-ipopt").host_ipopt);
  EXPECT_THROW(ControllerChoice::parse("NMPC"), SessionError);
}

TEST(SessionErrors, QemuDelayNeedsTheQemuLink) {
  SessionOptions o = options(scratch_dir("out"));
  o.mcu = "emulated";
  o.delay = nmpcm::rig::DelayPolicy::parse("qemu");
  const std::string what = expect_error(o);
  EXPECT_NE(what.find("--delay qemu needs --mcu qemu"), std::string::npos) << what;
}
