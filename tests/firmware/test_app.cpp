// The App's link behaviour through the real codec: handshake, ping, Config
// validation, MotorCommand contents, corrupted frames, lockstep determinism and the
// NMPC controllers' hover command.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "firmware_test_util.hpp"
#include "nmpcm/core/quad_params.hpp"

namespace nmpcm::test {
namespace {

using boards::host::CycleSource;
using protocol::ConfigRefusal;
using protocol::ControllerKind;

constexpr float kHoverN = 2.11f * 9.8f;

TEST(FirmwareApp, HelloIsAnsweredWithTheFirmwaresIdentityThroughTheCodec) {
  McuLink link;
  link.mcu.set_time_us(1000);
  protocol::Hello h{};
  h.protocol_version = protocol::kProtocolVersion;
  h.schema_hash = protocol::kSchemaHash;
  h.host_nonce = 0xC0FFEEu;
  link.send(h);
  const std::vector<uint8_t> bytes = link.drain();
  // One frame: COBS leaves a single 0x00, the delimiter at the end.
  ASSERT_FALSE(bytes.empty());
  EXPECT_EQ(bytes.back(), 0x00);
  EXPECT_EQ(std::count(bytes.begin(), bytes.end(), uint8_t{0}), 1);
  EXPECT_LE(bytes.size(), protocol::max_frame_size<protocol::HelloAck>());
  EXPECT_EQ(link.sink.stats().dropped_total(), 0u);
  const auto acks = link.sink.take<protocol::HelloAck>();
  ASSERT_EQ(acks.size(), 1u);
  const protocol::HelloAck& a = acks[0];
  EXPECT_EQ(a.protocol_version, protocol::kProtocolVersion);
  EXPECT_EQ(a.schema_hash, protocol::kSchemaHash);
  EXPECT_EQ(a.host_nonce, 0xC0FFEEu);
  const std::string build_id(a.build_id, strnlen(a.build_id, sizeof(a.build_id)));
  EXPECT_FALSE(build_id.empty());
  EXPECT_EQ(build_id, std::string(app::kBuildId).substr(0, sizeof(a.build_id) - 1));
  EXPECT_EQ(a.boot_counter, 1u);
  EXPECT_EQ(a.board, static_cast<uint8_t>(protocol::Board::kHost));
  EXPECT_EQ(a.controller, static_cast<uint8_t>(ControllerKind::kPid));
  EXPECT_EQ(a.horizon, app::kDefaultHorizon);
  EXPECT_EQ(a.max_horizon, app::kMaxHorizon);
  EXPECT_EQ(a.integrator_steps, app::kIntegratorSteps);
  EXPECT_EQ(a.scalar_bytes, 4);
  EXPECT_FLOAT_EQ(a.ts_s, app::kDefaultTsS);
  EXPECT_NE(a.capabilities & protocol::kCapNmpc, 0u);
  EXPECT_NE(a.capabilities & protocol::kCapEkf, 0u);
  EXPECT_EQ(a.cpu_hz, 1000000000u);
}

TEST(FirmwareApp, HelloAckReportsTheConfigurationInForceAndTheBootCounterAfterReset) {
  McuLink link;
  protocol::Config c = arm_config(ControllerKind::kNmpcFull, 5, 0);
  c.horizon = 7;
  c.ts_s = 0.01f;
  link.send(c);
  link.send(protocol::Hello{});
  auto acks = link.take<protocol::HelloAck>();
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].controller, static_cast<uint8_t>(ControllerKind::kNmpcFull));
  EXPECT_EQ(acks[0].horizon, 7);
  EXPECT_FLOAT_EQ(acks[0].ts_s, 0.01f);
  link.mcu.reset();
  link.send(protocol::Hello{});
  acks = link.take<protocol::HelloAck>();
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].boot_counter, 2u);
  EXPECT_EQ(acks[0].controller, static_cast<uint8_t>(ControllerKind::kPid));  // state lost
  EXPECT_EQ(acks[0].horizon, app::kDefaultHorizon);
}

TEST(FirmwareApp, PingIsAnsweredWithMcuTimestamps) {
  McuLink link;
  link.mcu.set_time_us(123456);
  protocol::Ping p{};
  p.ping_id = 42;
  p.host_tx_us = 987654321;
  link.send(p);
  const auto pongs = link.take<protocol::Pong>();
  ASSERT_EQ(pongs.size(), 1u);
  EXPECT_EQ(pongs[0].ping_id, 42u);
  EXPECT_EQ(pongs[0].host_tx_us, 987654321u);
  EXPECT_EQ(pongs[0].mcu_rx_us, 123456u);
  EXPECT_EQ(pongs[0].mcu_tx_us, 123456u);
}

TEST(FirmwareApp, StatusIsSentAtTenHertzOfMcuTime) {
  McuLink link;
  for (uint64_t t = 0; t <= 1000000; t += 1000) link.mcu.set_time_us(t);
  const auto st = link.take<protocol::Status>();
  ASSERT_EQ(st.size(), 10u);  // 0.1, 0.2, ..., 1.0 s
  for (size_t i = 0; i < st.size(); ++i) {
    EXPECT_EQ(st[i].uptime_us, (i + 1) * 100000u);
    EXPECT_EQ(st[i].boot_counter, 1u);
    EXPECT_EQ(st[i].armed, 0);
    EXPECT_EQ(st[i].failsafe, 0);
  }
}

// The ConfigAcks the App sent on board: n of them, each accepted.
std::vector<protocol::ConfigAck> expect_config_acks_accepted(const MemoryBoard& board, size_t n) {
  FrameSink sink;
  sink.feed(board.tx.data(), board.tx.size());
  const auto acks = sink.take<protocol::ConfigAck>();
  EXPECT_EQ(acks.size(), n);
  for (const auto& a : acks) EXPECT_EQ(a.accepted, 1) << a.config_id;
  if (acks.empty()) return {protocol::ConfigAck{}};  // keeps .back() defined; the count failed
  return acks;
}

struct Refusal {
  const char* name;
  void (*mutate)(protocol::Config*);
  ConfigRefusal reason;
};

class ConfigRefusalTest : public ::testing::TestWithParam<Refusal> {};

TEST_P(ConfigRefusalTest, OutOfRangeOrNonFiniteConfigIsRefusedWithItsReasonAndChangesNothing) {
  MemoryBoard board;
  app::App a(board);
  a.boot();
  protocol::Config c = arm_config(ControllerKind::kNmpcPid, 77);
  c.horizon = 8;
  GetParam().mutate(&c);
  const std::vector<uint8_t> b = encode(c);
  a.on_bytes(b.data(), b.size());
  FrameSink sink;
  sink.feed(board.tx.data(), board.tx.size());
  const auto acks = sink.take<protocol::ConfigAck>();
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].config_id, 77u);
  EXPECT_EQ(acks[0].accepted, 0);
  EXPECT_EQ(acks[0].reason, static_cast<uint8_t>(GetParam().reason));
  EXPECT_FALSE(a.armed());
  EXPECT_EQ(a.config().controller, ControllerKind::kPid);
  EXPECT_EQ(a.config().horizon, app::kDefaultHorizon);
  EXPECT_FLOAT_EQ(a.config().ts_s, app::kDefaultTsS);
  EXPECT_EQ(a.ekf().noise().flow_delay_s, app::Ekf<float>::default_noise().flow_delay_s);
  EXPECT_EQ(a.ekf().noise().range_delay_s, app::Ekf<float>::default_noise().range_delay_s);
}

// Config's flow and range delays reach the EKF (up to the history's bound, 90 ms), and a
// Config without them (sensor_delays_valid = 0) brings back the defaults.
TEST(FirmwareApp, ConfigSensorDelaysReachTheEkfAndTheirAbsenceRestoresTheDefaults) {
  MemoryBoard board;
  app::App a(board);
  a.boot();
  EXPECT_FLOAT_EQ(app::kMaxSensorDelayS, 0.09f);
  protocol::Config c = arm_config(ControllerKind::kPid, 5, 1);
  c.estimator = static_cast<uint8_t>(protocol::Estimator::kEkf);
  c.sensor_delays_valid = 1;
  c.flow_delay_s = app::kMaxSensorDelayS;
  c.range_delay_s = 0.035f;
  std::vector<uint8_t> b = encode(c);
  a.on_bytes(b.data(), b.size());
  EXPECT_TRUE(a.armed());
  EXPECT_EQ(a.ekf().noise().flow_delay_s, app::kMaxSensorDelayS);
  EXPECT_EQ(a.ekf().noise().range_delay_s, 0.035f);
  EXPECT_EQ(a.config().range_delay_s, 0.035f);
  protocol::Config none = arm_config(ControllerKind::kPid, 6, 1);
  none.estimator = c.estimator;
  b = encode(none);
  a.on_bytes(b.data(), b.size());
  EXPECT_EQ(a.ekf().noise().flow_delay_s, app::Ekf<float>::default_noise().flow_delay_s);
  EXPECT_EQ(a.ekf().noise().range_delay_s, app::Ekf<float>::default_noise().range_delay_s);
  expect_config_acks_accepted(board, 2);
}

const Refusal kRefusals[] = {
    {"unknown_controller", [](protocol::Config* c) { c->controller = 9; },
     ConfigRefusal::kBadController},
    {"unknown_estimator", [](protocol::Config* c) { c->estimator = 5; },
     ConfigRefusal::kBadController},
    {"arm_not_0_or_1", [](protocol::Config* c) { c->arm = 2; }, ConfigRefusal::kBadController},
    {"unknown_pid_gains", [](protocol::Config* c) { c->pid_gains = 2; },
     ConfigRefusal::kBadPidGains},
    {"horizon_too_long", [](protocol::Config* c) { c->horizon = app::kMaxHorizon + 1; },
     ConfigRefusal::kBadHorizon},
    {"timeout_too_long",
     [](protocol::Config* c) { c->sensor_timeout_ms = app::kMaxSensorTimeoutMs + 1; },
     ConfigRefusal::kBadTimeout},
    {"timeout_under_two_periods", [](protocol::Config* c) { c->ts_s = 0.05f; },
     ConfigRefusal::kBadTimeout},
    {"period_nan", [](protocol::Config* c) { c->ts_s = std::nanf(""); }, ConfigRefusal::kBadPeriod},
    {"period_inf", [](protocol::Config* c) { c->ts_s = INFINITY; }, ConfigRefusal::kBadPeriod},
    {"period_too_short", [](protocol::Config* c) { c->ts_s = 0.0005f; }, ConfigRefusal::kBadPeriod},
    {"period_too_long", [](protocol::Config* c) { c->ts_s = 0.2f; }, ConfigRefusal::kBadPeriod},
    {"period_negative", [](protocol::Config* c) { c->ts_s = -0.02f; }, ConfigRefusal::kBadPeriod},
    {"mass_nan", [](protocol::Config* c) { c->mass_kg = std::nanf(""); }, ConfigRefusal::kBadMass},
    {"mass_negative", [](protocol::Config* c) { c->mass_kg = -2.0f; }, ConfigRefusal::kBadMass},
    {"mass_huge", [](protocol::Config* c) { c->mass_kg = 50.0f; }, ConfigRefusal::kBadMass},
    {"weight_nan",
     [](protocol::Config* c) {
       c->weights_valid = 1;
       c->stage_weights[3] = std::nanf("");
     },
     ConfigRefusal::kBadWeights},
    {"weight_negative",
     [](protocol::Config* c) {
       c->weights_valid = 1;
       c->stage_weights[0] = -1.0f;
     },
     ConfigRefusal::kBadWeights},
    {"weight_huge",
     [](protocol::Config* c) {
       c->weights_valid = 1;
       c->stage_weights[15] = 1e7f;
     },
     ConfigRefusal::kBadWeights},
    {"weights_flag_not_0_or_1", [](protocol::Config* c) { c->weights_valid = 3; },
     ConfigRefusal::kBadWeights},
    {"flow_delay_beyond_the_history",
     [](protocol::Config* c) {
       c->sensor_delays_valid = 1;
       c->flow_delay_s = app::kMaxSensorDelayS + 0.001f;
     },
     ConfigRefusal::kBadSensorDelay},
    {"range_delay_beyond_the_history",
     [](protocol::Config* c) {
       c->sensor_delays_valid = 1;
       c->range_delay_s = 0.2f;
     },
     ConfigRefusal::kBadSensorDelay},
    {"flow_delay_negative",
     [](protocol::Config* c) {
       c->sensor_delays_valid = 1;
       c->flow_delay_s = -0.001f;
     },
     ConfigRefusal::kBadSensorDelay},
    {"range_delay_nan",
     [](protocol::Config* c) {
       c->sensor_delays_valid = 1;
       c->range_delay_s = std::nanf("");
     },
     ConfigRefusal::kBadSensorDelay},
    {"delays_flag_not_0_or_1", [](protocol::Config* c) { c->sensor_delays_valid = 2; },
     ConfigRefusal::kBadSensorDelay},
};

INSTANTIATE_TEST_SUITE_P(Reasons, ConfigRefusalTest, ::testing::ValuesIn(kRefusals),
                         [](const ::testing::TestParamInfo<Refusal>& i) {
                           return std::string(i.param.name);
                         });

TEST(FirmwareApp, ValidConfigIsAppliedAndZeroFieldsKeepTheirValues) {
  MemoryBoard board;
  app::App a(board);
  a.boot();
  protocol::Config c = arm_config(ControllerKind::kNmpcPid, 3, 0);
  c.horizon = 12;
  c.ts_s = 0.01f;
  c.mass_kg = 2.3f;
  c.sensor_timeout_ms = 80;
  c.weights_valid = 1;
  for (float& w : c.stage_weights) w = 2.0f;
  std::vector<uint8_t> b = encode(c);
  a.on_bytes(b.data(), b.size());
  EXPECT_FALSE(a.armed());  // arm = 0
  EXPECT_EQ(a.config().controller, ControllerKind::kNmpcPid);
  EXPECT_EQ(a.config().horizon, 12);
  EXPECT_FLOAT_EQ(a.config().ts_s, 0.01f);
  EXPECT_FLOAT_EQ(a.config().mass_kg, 2.3f);
  EXPECT_EQ(a.config().sensor_timeout_ms, 80);
  EXPECT_TRUE(a.config().weights_valid);
  // Zeros keep; arm = 1 arms.
  protocol::Config keep = arm_config(ControllerKind::kNmpcPid, 4, 1);
  b = encode(keep);
  a.on_bytes(b.data(), b.size());
  EXPECT_TRUE(a.armed());
  EXPECT_EQ(a.config().horizon, 12);
  EXPECT_FLOAT_EQ(a.config().ts_s, 0.01f);
  EXPECT_FLOAT_EQ(a.config().mass_kg, 2.3f);
  EXPECT_EQ(a.config().sensor_timeout_ms, 80);
  EXPECT_FALSE(a.config().weights_valid);
  EXPECT_EQ(expect_config_acks_accepted(board, 2).back().config_id, 4u);
}

TEST(FirmwareApp, DisarmedAppAnswersWithTheSafeCommandAndArmsOnlyByConfig) {
  McuLink link;
  for (uint32_t k = 0; k < 5; ++k) {
    link.mcu.set_time_us(k * 20000u);
    link.send(hover_frame(k, k * 20000u));
  }
  auto cmds = link.take<protocol::MotorCommand>();
  ASSERT_EQ(cmds.size(), 5u);
  for (const auto& c : cmds) {
    EXPECT_EQ(c.flags & protocol::kFlagArmed, 0);
    EXPECT_EQ(c.solver_status, static_cast<uint8_t>(protocol::SolverStatus::kNotRun));
    for (float w : c.rotor_radps) EXPECT_EQ(w, 0.0f);
  }
  EXPECT_FALSE(link.mcu.armed());
  link.send(arm_config(ControllerKind::kPid));
  link.mcu.set_time_us(100000);
  link.send(hover_frame(5, 100000));
  cmds = link.take<protocol::MotorCommand>();
  ASSERT_EQ(cmds.size(), 1u);
  EXPECT_NE(cmds[0].flags & protocol::kFlagArmed, 0);
  for (float w : cmds[0].rotor_radps) EXPECT_GT(w, 100.0f);
  float m[4];
  link.mcu.motors(m);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(m[i], cmds[0].rotor_radps[i]);
}

// A board whose clock advances 1 us on every read, so each timestamp is distinct.
class TickingBoard : public MemoryBoard {
 public:
  uint64_t now_us() override { return time_us++; }
};

TEST(FirmwareApp, MotorCommandAnswersItsSequenceWithOrderedTimestamps) {
  TickingBoard board;
  board.time_us = 5000;
  app::App a(board);
  a.boot();
  std::vector<uint8_t> b = encode(arm_config(ControllerKind::kNmpcPid));
  a.on_bytes(b.data(), b.size());
  const uint32_t seqs[] = {100, 101, 102, 250, 7};
  uint64_t sim = 0;
  for (uint32_t s : seqs) {
    b = encode(hover_frame(s, sim += 20000));
    a.on_bytes(b.data(), b.size());
  }
  FrameSink sink;
  sink.feed(board.tx.data(), board.tx.size());
  const auto cmds = sink.take<protocol::MotorCommand>();
  ASSERT_EQ(cmds.size(), 5u);
  uint64_t prev_tx = 0;
  for (size_t i = 0; i < cmds.size(); ++i) {
    const auto& c = cmds[i];
    EXPECT_EQ(c.sensor_seq, seqs[i]);
    EXPECT_LT(c.t_rx_us, c.t_solve_start_us);
    EXPECT_LT(c.t_solve_start_us, c.t_solve_end_us);
    EXPECT_LT(c.t_solve_end_us, c.t_tx_us);
    EXPECT_GT(c.t_rx_us, prev_tx);
    prev_tx = c.t_tx_us;
    EXPECT_EQ(c.controller, static_cast<uint8_t>(ControllerKind::kNmpcPid));
    EXPECT_EQ(c.solver_status, static_cast<uint8_t>(protocol::SolverStatus::kOptimal));
    for (float w : c.rotor_radps) EXPECT_TRUE(std::isfinite(w));
  }
  EXPECT_EQ(a.counters().control_ticks, 5u);
}

TEST(FirmwareApp, CorruptedFramesAreCountedNotActedOn) {
  MemoryBoard board;
  app::App a(board);
  a.boot();
  std::vector<uint8_t> b = encode(arm_config(ControllerKind::kPid));
  a.on_bytes(b.data(), b.size());
  const size_t tx_after_config = board.tx.size();
  const int writes_after_config = board.motor_writes;

  // A SensorFrame with one payload byte changed (never to 0x00): CRC mismatch.
  std::vector<uint8_t> bad = encode(hover_frame(1, 20000));
  bad[bad.size() / 2] = static_cast<uint8_t>(bad[bad.size() / 2] == 0x55 ? 0x56 : 0x55);
  a.on_bytes(bad.data(), bad.size());
  // Garbage, a truncated frame, and a Config with a flipped byte.
  const uint8_t garbage[] = {0x13, 0x37, 0xFF, 0x00, 0x02, 0x01, 0x00};
  a.on_bytes(garbage, sizeof(garbage));
  std::vector<uint8_t> cut = encode(hover_frame(2, 40000));
  cut.erase(cut.begin() + 10, cut.end() - 1);
  a.on_bytes(cut.data(), cut.size());
  std::vector<uint8_t> bad_cfg = encode(arm_config(ControllerKind::kNmpcFull, 9, 0));
  bad_cfg[5] = static_cast<uint8_t>(bad_cfg[5] ^ 0x40u ? bad_cfg[5] ^ 0x40u : 0x41u);
  a.on_bytes(bad_cfg.data(), bad_cfg.size());

  EXPECT_EQ(board.tx.size(), tx_after_config) << "nothing answered";
  EXPECT_EQ(board.motor_writes, writes_after_config) << "motors untouched";
  EXPECT_EQ(a.counters().control_ticks, 0u);
  EXPECT_TRUE(a.armed());
  EXPECT_EQ(a.config().controller, ControllerKind::kPid);
  EXPECT_GE(a.counters().crc_errors, 2u);
  EXPECT_GE(a.counters().crc_errors + a.counters().decode_errors, 4u);

  // The link recovers: the next valid frame is answered.
  b = encode(hover_frame(3, 60000));
  a.on_bytes(b.data(), b.size());
  FrameSink sink;
  sink.feed(board.tx.data(), board.tx.size());
  const auto cmds = sink.take<protocol::MotorCommand>();
  ASSERT_EQ(cmds.size(), 1u);
  EXPECT_EQ(cmds[0].sensor_seq, 3u);

  // The counters reach the host in Status.
  board.time_us = app::kStatusPeriodUs;
  board.tx.clear();
  a.service();
  sink.feed(board.tx.data(), board.tx.size());
  const auto st = sink.take<protocol::Status>();
  ASSERT_EQ(st.size(), 1u);
  EXPECT_EQ(st[0].crc_errors, a.counters().crc_errors);
  EXPECT_EQ(st[0].decode_errors, a.counters().decode_errors);
  EXPECT_EQ(st[0].frames_ok, a.counters().frames_ok);
}

TEST(FirmwareApp, FramesOnlyTheMcuSendsAreCountedAsDecodeErrors) {
  MemoryBoard board;
  app::App a(board);
  a.boot();
  const std::vector<uint8_t> b = encode(protocol::MotorCommand{});
  a.on_bytes(b.data(), b.size());
  EXPECT_TRUE(board.tx.empty());
  EXPECT_EQ(a.counters().decode_errors, 1u);
  EXPECT_EQ(a.counters().frames_ok, 1u);
}

// A scripted session: handshake, arming, a slowly moving state, a ping, a re-config.
std::vector<uint8_t> run_script(CycleSource cycles) {
  McuLink link(cycles);
  std::vector<uint8_t> out;
  protocol::Hello h{};
  h.host_nonce = 99;
  link.send(h);
  link.send(arm_config(ControllerKind::kNmpcPid, 1));
  for (uint32_t k = 0; k < 60; ++k) {
    const uint64_t t = 20000u * k;
    link.mcu.set_time_us(t);
    protocol::SensorFrame s = hover_frame(k, t);
    const float tt = 0.02f * static_cast<float>(k);
    s.truth_state[0] = 0.3f * std::sin(tt);
    s.truth_state[2] = 1.0f + 0.1f * tt;
    s.truth_state[3] = 0.02f * std::cos(3.0f * tt);
    s.truth_state[8] = 0.1f;
    s.ref_pos_W_m[0] = 1.0f;
    link.send(s);
    if (k == 30) {
      protocol::Ping p{};
      p.ping_id = 5;
      link.send(p);
      link.send(arm_config(ControllerKind::kNmpcFull, 2));
    }
    const std::vector<uint8_t> b = link.drain();
    out.insert(out.end(), b.begin(), b.end());
  }
  return out;
}

TEST(FirmwareApp, EmulatedMcuWithVirtualCyclesIsBitExactlyRepeatable) {
  const std::vector<uint8_t> first = run_script(CycleSource::kVirtual);
  const std::vector<uint8_t> second = run_script(CycleSource::kVirtual);
  // 60 commands + acks + status: several kB, not a trivial equality.
  EXPECT_GT(first.size(), 60u * 80u);
  EXPECT_EQ(first, second);
  FrameSink sink;
  sink.feed(first.data(), first.size());
  const auto cmds = sink.take<protocol::MotorCommand>();
  ASSERT_EQ(cmds.size(), 60u);
  // The rotors did move with the state: the repeatability is not that of a constant.
  EXPECT_NE(cmds[10].rotor_radps[0], cmds[50].rotor_radps[0]);
  EXPECT_EQ(cmds[59].controller, static_cast<uint8_t>(ControllerKind::kNmpcFull));
}

class HoverTest : public ::testing::TestWithParam<ControllerKind> {};

TEST_P(HoverTest, ControllerGivesTheHoverCommandOnTheHoverState) {
  McuLink link;
  link.send(arm_config(GetParam()));
  for (uint32_t k = 0; k < 10; ++k) {
    link.mcu.set_time_us(20000u * k);
    link.send(hover_frame(k, 20000u * k, 1.5f));
  }
  const auto cmds = link.take<protocol::MotorCommand>();
  ASSERT_EQ(cmds.size(), 10u);
  const double expect_w = std::sqrt(kHoverN / (4.0 * core::QuadParams{}.kt_N_per_radps2));
  for (const auto& c : cmds) {
    EXPECT_EQ(c.controller, static_cast<uint8_t>(GetParam()));
    EXPECT_NE(c.flags & protocol::kFlagArmed, 0);
    EXPECT_EQ(
        c.flags & (protocol::kFlagFallback | protocol::kFlagFailsafe | protocol::kFlagSaturated),
        0);
    if (GetParam() != ControllerKind::kPid) {
      EXPECT_EQ(c.solver_status, static_cast<uint8_t>(protocol::SolverStatus::kOptimal));
    }
    EXPECT_NEAR(c.u[0], kHoverN, 0.05f * kHoverN);
    for (int i = 1; i < 4; ++i) EXPECT_NEAR(c.u[i], 0.0f, 1e-3f);
    for (float w : c.rotor_radps) EXPECT_NEAR(w, expect_w, 0.03 * expect_w);
  }
  // At rest on the setpoint the command settles on the hover thrust itself.
  EXPECT_NEAR(cmds.back().u[0], kHoverN, 0.01f * kHoverN);
}

// A board whose link takes only half of each frame.
class ShortWriteBoard : public MemoryBoard {
 public:
  size_t write(const uint8_t* data, size_t n) override { return MemoryBoard::write(data, n / 2); }
};

TEST(FirmwareApp, WritesTheLinkDidNotTakeAreCounted) {
  ShortWriteBoard board;
  app::App a(board);
  a.boot();
  const std::vector<uint8_t> b = encode(protocol::Ping{});
  a.on_bytes(b.data(), b.size());
  a.on_bytes(b.data(), b.size());
  EXPECT_EQ(a.counters().tx_shortfalls, 2u);
}

std::string controller_name(const ::testing::TestParamInfo<ControllerKind>& i) {
  static const char* const kNames[] = {"Pid", "NmpcPid", "NmpcFull", "Hold"};
  return kNames[static_cast<int>(i.param)];
}

INSTANTIATE_TEST_SUITE_P(Controllers, HoverTest,
                         ::testing::Values(ControllerKind::kPid, ControllerKind::kNmpcPid,
                                           ControllerKind::kNmpcFull),
                         controller_name);

TEST(FirmwareApp, HoldModeAnswersWithTheSafeCommand) {
  McuLink link;
  link.send(arm_config(ControllerKind::kHold));
  link.send(hover_frame(1, 20000));
  const auto cmds = link.take<protocol::MotorCommand>();
  ASSERT_EQ(cmds.size(), 1u);
  EXPECT_EQ(cmds[0].controller, static_cast<uint8_t>(ControllerKind::kHold));
  EXPECT_EQ(cmds[0].solver_status, static_cast<uint8_t>(protocol::SolverStatus::kNotRun));
  for (float w : cmds[0].rotor_radps) EXPECT_EQ(w, 0.0f);
}

}  // namespace
}  // namespace nmpcm::test
