// The failsafe: sensor timeout on MCU time, non-finite input, solver failure streak;
// latched, reported in Status and MotorCommand, cleared only by disarm + arm Config.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "firmware_test_util.hpp"

namespace nmpcm::test {
namespace {

using protocol::ConfigRefusal;
using protocol::ControllerKind;
using protocol::FailsafeReason;

bool all_zero(const float w[4]) {
  return w[0] == 0.0f && w[1] == 0.0f && w[2] == 0.0f && w[3] == 0.0f;
}

// Arms the PID at t = 0 and flies hover frames every 20 ms until t_end_us (inclusive).
void fly_until(McuLink& link, uint64_t t_end_us, ControllerKind kind = ControllerKind::kPid) {
  link.mcu.set_time_us(0);
  link.send(arm_config(kind));
  uint32_t seq = 0;
  for (uint64_t t = 0; t <= t_end_us; t += 20000) {
    link.mcu.set_time_us(t);
    link.send(hover_frame(seq++, t));
  }
  link.drain();
}

TEST(FirmwareFailsafe, SensorTimeoutLatchesWithinFiftyMsOfMcuTime) {
  McuLink link;
  fly_until(link, 200000);  // last frame at t = 200 ms
  ASSERT_TRUE(link.mcu.armed());
  float w[4];
  link.mcu.motors(w);
  ASSERT_FALSE(all_zero(w));
  // Not yet at 49.999 ms of silence, latched at 50 ms (default sensor_timeout_ms).
  for (uint64_t t = 201000; t < 250000; t += 1000) {
    link.mcu.set_time_us(t);
    ASSERT_TRUE(link.mcu.armed()) << "tripped early at t = " << t;
  }
  link.mcu.set_time_us(249999);
  EXPECT_TRUE(link.mcu.armed());
  link.mcu.set_time_us(250000);
  EXPECT_FALSE(link.mcu.armed());
  EXPECT_EQ(link.mcu.failsafe(), static_cast<uint8_t>(FailsafeReason::kSensorTimeout));
  link.mcu.motors(w);
  EXPECT_TRUE(all_zero(w));
  // Status reports it (the next one is at 300 ms).
  link.drain();
  link.sink.frames().clear();
  link.mcu.set_time_us(300000);
  const auto st = link.take<protocol::Status>();
  ASSERT_EQ(st.size(), 1u);
  EXPECT_EQ(st[0].failsafe, static_cast<uint8_t>(FailsafeReason::kSensorTimeout));
  EXPECT_EQ(st[0].armed, 0);
  EXPECT_EQ(st[0].sensor_timeouts, 1u);
}

TEST(FirmwareFailsafe, ConfiguredTimeoutIsUsed) {
  McuLink link;
  link.mcu.set_time_us(0);
  protocol::Config c = arm_config(ControllerKind::kPid);
  c.sensor_timeout_ms = 120;
  link.send(c);
  link.send(hover_frame(0, 0));
  link.mcu.set_time_us(119000);
  EXPECT_TRUE(link.mcu.armed());
  link.mcu.set_time_us(120000);
  EXPECT_FALSE(link.mcu.armed());
}

TEST(FirmwareFailsafe, LateFrameAfterTheTimeoutDoesNotHideIt) {
  // A push-style board that never calls service(): the gap is seen when the frame arrives.
  MemoryBoard board;
  app::App a(board);
  a.boot();
  std::vector<uint8_t> b = encode(arm_config(ControllerKind::kPid));
  a.on_bytes(b.data(), b.size());
  b = encode(hover_frame(0, 0));
  a.on_bytes(b.data(), b.size());
  board.time_us = 80000;
  b = encode(hover_frame(1, 80000));
  a.on_bytes(b.data(), b.size());
  EXPECT_EQ(a.failsafe(), FailsafeReason::kSensorTimeout);
  EXPECT_TRUE(all_zero(board.motors));
}

TEST(FirmwareFailsafe, NonFiniteInputLatchesAndNoNanReachesTheMotors) {
  const float bad_values[] = {std::numeric_limits<float>::quiet_NaN(),
                              std::numeric_limits<float>::infinity(),
                              -std::numeric_limits<float>::infinity()};
  const int bad_fields[] = {0, 1, 2, 3};  // truth state, accel, reference, range
  for (float bad : bad_values) {
    for (int field : bad_fields) {
      MemoryBoard board;
      app::App a(board);
      a.boot();
      std::vector<uint8_t> b = encode(arm_config(ControllerKind::kNmpcPid));
      a.on_bytes(b.data(), b.size());
      b = encode(hover_frame(0, 0));
      a.on_bytes(b.data(), b.size());
      ASSERT_FALSE(all_zero(board.motors));
      protocol::SensorFrame s = hover_frame(1, 20000);
      if (field == 0) s.truth_state[4] = bad;
      if (field == 1) s.accel_B_mps2[1] = bad;
      if (field == 2) s.ref_pos_W_m[0] = bad;
      if (field == 3) s.range_m = bad;
      board.time_us = 20000;
      board.tx.clear();
      b = encode(s);
      a.on_bytes(b.data(), b.size());
      EXPECT_EQ(a.failsafe(), FailsafeReason::kNonFinite) << "field " << field;
      EXPECT_FALSE(a.armed());
      EXPECT_TRUE(all_zero(board.motors));
      EXPECT_EQ(board.nan_motor_writes, 0);
      EXPECT_EQ(a.counters().nonfinite_inputs, 1u);
      FrameSink sink;
      sink.feed(board.tx.data(), board.tx.size());
      const auto cmds = sink.take<protocol::MotorCommand>();
      ASSERT_EQ(cmds.size(), 1u);
      EXPECT_EQ(cmds[0].sensor_seq, 1u);
      EXPECT_NE(cmds[0].flags & protocol::kFlagFailsafe, 0);
      EXPECT_EQ(cmds[0].flags & protocol::kFlagArmed, 0);
      for (int i = 0; i < 4; ++i) {
        EXPECT_EQ(cmds[0].rotor_radps[i], 0.0f);
        EXPECT_TRUE(std::isfinite(cmds[0].u[i]));
      }
    }
  }
}

TEST(FirmwareFailsafe, NanInAGroupNotMarkedValidIsIgnored) {
  MemoryBoard board;
  app::App a(board);
  a.boot();
  std::vector<uint8_t> b = encode(arm_config(ControllerKind::kPid));
  a.on_bytes(b.data(), b.size());
  protocol::SensorFrame s = hover_frame(0, 0);
  s.valid = protocol::kValidTruth;  // no flow, no range
  s.flow_B_radps[0] = std::nanf("");
  s.range_m = std::nanf("");
  b = encode(s);
  a.on_bytes(b.data(), b.size());
  EXPECT_TRUE(a.armed());
  EXPECT_EQ(a.failsafe(), FailsafeReason::kNone);
}

TEST(FirmwareFailsafe, LatchedUntilDisarmThenArmConfig) {
  McuLink link;
  fly_until(link, 100000);
  link.mcu.set_time_us(200000);  // silence: timeout
  ASSERT_EQ(link.mcu.failsafe(), static_cast<uint8_t>(FailsafeReason::kSensorTimeout));
  link.drain();
  link.sink.frames().clear();

  // Valid frames again: still latched, still the safe command.
  for (uint32_t k = 0; k < 5; ++k) {
    link.mcu.set_time_us(200000 + 20000 * k);
    link.send(hover_frame(100 + k, 200000 + 20000 * k));
  }
  auto cmds = link.take<protocol::MotorCommand>();
  ASSERT_EQ(cmds.size(), 5u);
  for (const auto& c : cmds) {
    EXPECT_NE(c.flags & protocol::kFlagFailsafe, 0);
    EXPECT_TRUE(all_zero(c.rotor_radps));
  }
  // Arm straight away: refused, the failsafe must be acknowledged by a disarm first.
  link.send(arm_config(ControllerKind::kPid, 10, 1));
  auto acks = link.take<protocol::ConfigAck>();
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].accepted, 0);
  EXPECT_EQ(acks[0].reason, static_cast<uint8_t>(ConfigRefusal::kRearmNeedsDisarm));
  EXPECT_EQ(link.mcu.failsafe(), static_cast<uint8_t>(FailsafeReason::kSensorTimeout));
  // Disarm: accepted, the reason stays reported.
  link.send(arm_config(ControllerKind::kPid, 11, 0));
  acks = link.take<protocol::ConfigAck>();
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].accepted, 1);
  EXPECT_EQ(link.mcu.failsafe(), static_cast<uint8_t>(FailsafeReason::kSensorTimeout));
  EXPECT_FALSE(link.mcu.armed());
  // Arm: clears the latch, the next frame flies.
  link.send(arm_config(ControllerKind::kPid, 12, 1));
  acks = link.take<protocol::ConfigAck>();
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].accepted, 1);
  EXPECT_EQ(link.mcu.failsafe(), 0);
  EXPECT_TRUE(link.mcu.armed());
  link.send(hover_frame(200, 300000));
  cmds = link.take<protocol::MotorCommand>();
  ASSERT_EQ(cmds.size(), 1u);
  EXPECT_FALSE(all_zero(cmds[0].rotor_radps));
  EXPECT_EQ(cmds[0].flags & protocol::kFlagFailsafe, 0);
}

TEST(FirmwareFailsafe, DisarmedAppNeverLatches) {
  McuLink link;
  link.send(hover_frame(0, 0));
  link.mcu.set_time_us(5000000);  // 5 s without frames, disarmed
  EXPECT_EQ(link.mcu.failsafe(), 0);
  protocol::SensorFrame s = hover_frame(1, 5000000);
  s.truth_state[0] = std::nanf("");
  link.send(s);
  EXPECT_EQ(link.mcu.failsafe(), 0);
  link.send(arm_config(ControllerKind::kPid));
  EXPECT_TRUE(link.mcu.armed());
}

TEST(FirmwareFailsafe, SolverFailureStreakLatches) {
  // A finite but absurd state (1e30 m, m/s, rad/s): the NMPC's arithmetic overflows every
  // tick (the body rates' products in the rotational dynamics reach 1e60).
  MemoryBoard board;
  app::App a(board);
  a.boot();
  std::vector<uint8_t> b = encode(arm_config(ControllerKind::kNmpcFull));
  a.on_bytes(b.data(), b.size());
  FrameSink sink;
  for (uint32_t k = 0; k < static_cast<uint32_t>(app::kSolverFailureStreak) + 2; ++k) {
    protocol::SensorFrame s = hover_frame(k, 20000u * k);
    s.truth_state[0] = 1e30f;
    s.truth_state[6] = 1e30f;
    for (int i = 9; i < 12; ++i) s.truth_state[i] = 1e30f;
    board.time_us = 20000u * k;
    b = encode(s);
    a.on_bytes(b.data(), b.size());
    EXPECT_EQ(board.nan_motor_writes, 0);
  }
  sink.feed(board.tx.data(), board.tx.size());
  const auto cmds = sink.take<protocol::MotorCommand>();
  ASSERT_EQ(cmds.size(), static_cast<size_t>(app::kSolverFailureStreak) + 2);
  EXPECT_EQ(a.failsafe(), FailsafeReason::kSolverFailures);
  EXPECT_GE(a.counters().solver_failures, static_cast<uint32_t>(app::kSolverFailureStreak));
  // Before the latch: failed solves flagged as PID fallback with their status; finite
  // rotors throughout; from the latch on: the safe command.
  size_t latched_at = cmds.size();
  for (size_t i = 0; i < cmds.size(); ++i) {
    if ((cmds[i].flags & protocol::kFlagFailsafe) != 0) {
      latched_at = i;
      break;
    }
  }
  ASSERT_LT(latched_at, cmds.size());
  EXPECT_NE(cmds[latched_at].flags & protocol::kFlagFallback, 0);
  EXPECT_NE(cmds[latched_at].solver_status, static_cast<uint8_t>(protocol::SolverStatus::kOptimal));
  int fallbacks_before = 0;
  for (size_t i = 0; i < latched_at; ++i) {
    fallbacks_before += (cmds[i].flags & protocol::kFlagFallback) != 0 ? 1 : 0;
  }
  EXPECT_EQ(fallbacks_before, app::kSolverFailureStreak - 1);
  for (size_t i = latched_at; i < cmds.size(); ++i) EXPECT_TRUE(all_zero(cmds[i].rotor_radps));
  for (const auto& c : cmds) {
    for (float w : c.rotor_radps) EXPECT_TRUE(std::isfinite(w));
  }
}

}  // namespace
}  // namespace nmpcm::test
