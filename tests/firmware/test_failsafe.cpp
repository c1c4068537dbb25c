// The failsafe: sensor timeout on MCU time, non-finite input, solver failure streak;
// latched, reported in Status and MotorCommand, cleared only by disarm + arm Config.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <random>
#include <string>

#include "firmware_test_util.hpp"
#include "nmpcm/boards/qemu_m7/qemu_board.hpp"
#include "nmpcm/boards/teensy41/teensy_board.hpp"
#include "teensyduino_board.hpp"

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

// ---- The timeout as a bound: motors safe within T of the last valid frame ----------
//
// One trial on a board with the given service bound B: arm, one valid SensorFrame at t0,
// then the board's main loop runs App::poll() at the times next_pass(prev pass, the App's
// next_deadline_us()) returns, with no more frames. Returns the latch, as the App
// reports it (failsafe_time_us() - last_valid_sensor_us(), and the Status that follows).
struct LoopTrial {
  uint64_t latch_after_us = 0;          // the latch's MCU time - t0
  uint64_t last_pass_unlatched_us = 0;  // the pass before it - t0
  uint64_t status_last_sensor_us = 0;   // Status.last_sensor_us - t0
  uint64_t status_failsafe_after = 0;   // Status.failsafe_us - Status.last_sensor_us
  bool motors_safe_at_latch = false;
};

constexpr uint64_t kT0 = 1001000;  // [us, MCU] the valid frame, 1 ms after arming

using NextPass = std::function<uint64_t(uint64_t prev_us, uint64_t deadline_us)>;

LoopTrial run_loop(uint32_t bound_us, uint16_t timeout_ms, const NextPass& next_pass) {
  MemoryBoard board;
  board.service_bound_us = bound_us;
  board.time_us = 1000000;
  app::App a(board);
  a.boot();
  protocol::Config c = arm_config(ControllerKind::kPid);
  c.sensor_timeout_ms = timeout_ms;
  if (timeout_ms != 0) c.ts_s = 0.005f;  // the timeout must span two control periods
  std::vector<uint8_t> b = encode(c);
  a.on_bytes(b.data(), b.size());
  board.time_us = kT0;
  const uint64_t t0 = board.time_us;
  b = encode(hover_frame(0, 0));
  a.on_bytes(b.data(), b.size());
  LoopTrial r;
  EXPECT_TRUE(a.armed());
  EXPECT_FALSE(all_zero(board.motors));
  uint64_t t = t0;
  while (a.failsafe() == FailsafeReason::kNone && t - t0 < 10000000) {
    const uint64_t next = next_pass(t, a.next_deadline_us());
    EXPECT_GT(next, t);
    t = next;
    board.time_us = t;
    a.poll();
    if (a.failsafe() == FailsafeReason::kNone) r.last_pass_unlatched_us = t - t0;
  }
  EXPECT_EQ(a.failsafe(), FailsafeReason::kSensorTimeout);
  r.motors_safe_at_latch = all_zero(board.motors);
  EXPECT_EQ(a.last_valid_sensor_us(), t0);
  EXPECT_EQ(a.failsafe_time_us(), t) << "the latch is the pass that saw the deadline";
  r.latch_after_us = a.failsafe_time_us() - t0;
  // The next Status (10 Hz) reports both MCU times.
  board.tx.clear();
  board.time_us = t + 100000;
  a.poll();
  FrameSink sink;
  sink.feed(board.tx.data(), board.tx.size());
  const auto st = sink.take<protocol::Status>();
  EXPECT_EQ(st.size(), 1u);
  if (!st.empty()) {
    r.status_last_sensor_us = st.back().last_sensor_us - t0;
    r.status_failsafe_after = st.back().failsafe_us - st.back().last_sensor_us;
    EXPECT_EQ(st.back().failsafe, static_cast<uint8_t>(FailsafeReason::kSensorTimeout));
  }
  return r;
}

// A board's main loop, as a pass schedule whose passes are at most its bound apart (or,
// for a loop that sleeps until the App's deadline, at most its bound late).
struct BoardLoop {
  std::string name;
  uint32_t bound_us;
  // Builds a schedule from a seeded generator (its lateness / phase / work per pass).
  std::function<NextPass(std::mt19937_64&)> schedule;
};

std::vector<BoardLoop> board_loops() {
  std::vector<BoardLoop> v;
  // nmpcm-mcu-host: sleeps until min(2 ms, the App's deadline), wakes up to the bound late.
  v.push_back({"nmpcm-mcu-host", boards::host::kMcuHostServiceBoundUs, [](std::mt19937_64& g) {
                 const uint32_t bound = boards::host::kMcuHostServiceBoundUs;
                 std::uniform_int_distribution<uint64_t> late(0, bound - 1);
                 return NextPass([&g, late](uint64_t prev, uint64_t deadline) mutable {
                   const uint64_t period = boards::host::kMcuHostLoopPeriodUs;
                   const uint64_t wake = deadline > prev ? std::min(prev + period, deadline) : prev;
                   return std::max(wake + late(g), prev + 1);
                 });
               }});
  // qemu_m7 and the bare-metal Teensy glue: a pass after every SysTick (1 kHz, any phase),
  // each starting up to 500 us of work late.
  auto systick = [](uint32_t bound) {
    return [bound](std::mt19937_64& g) {
      const uint64_t phase = std::uniform_int_distribution<uint64_t>(0, 999)(g);
      std::uniform_int_distribution<uint64_t> work(0, bound - 1000);
      return NextPass([&g, phase, work](uint64_t prev, uint64_t) mutable {
        // The next tick after prev's tick: prev - work <= its tick < prev.
        const uint64_t tick = ((prev + 1000 - phase) / 1000) * 1000 + phase;
        return std::max(tick + work(g), prev + 1);
      });
    };
  };
  v.push_back({"qemu_m7", boards::qemu_m7::QemuBoard::kServiceBoundUs,
               systick(boards::qemu_m7::QemuBoard::kServiceBoundUs)});
  v.push_back({"teensy41", boards::teensy41::TeensyBoard::kServiceBoundUs,
               systick(boards::teensy41::TeensyBoard::kServiceBoundUs)});
  // The Teensyduino glue: loop() again and again, each gap up to the bound.
  v.push_back(
      {"teensyduino", boards::teensy41::TeensyduinoBoard::kServiceBoundUs, [](std::mt19937_64& g) {
         std::uniform_int_distribution<uint64_t> gap(
             1, boards::teensy41::TeensyduinoBoard::kServiceBoundUs);
         return NextPass([&g, gap](uint64_t prev, uint64_t) mutable { return prev + gap(g); });
       }});
  return v;
}

TEST(FirmwareFailsafe, EveryBoardsLoopLatchesNoLaterThanTheTimeoutAndNoEarlierThanItsBound) {
  const uint64_t T = 1000u * app::kDefaultSensorTimeoutMs;
  for (const BoardLoop& board : board_loops()) {
    ASSERT_GT(board.bound_us, 0u) << board.name;
    ASSERT_LT(board.bound_us, T / 10) << board.name << ": a margin of more than 10 % of T";
    std::mt19937_64 g(42);
    uint64_t lo = UINT64_MAX;
    uint64_t hi = 0;
    for (int trial = 0; trial < 200; ++trial) {
      const LoopTrial r = run_loop(board.bound_us, 0, board.schedule(g));
      EXPECT_LE(r.latch_after_us, T) << board.name << " trial " << trial << ": late";
      EXPECT_GE(r.latch_after_us, T - board.bound_us)
          << board.name << " trial " << trial << ": earlier than the margin";
      EXPECT_LT(r.last_pass_unlatched_us, T - board.bound_us) << board.name;
      EXPECT_TRUE(r.motors_safe_at_latch) << board.name;
      EXPECT_EQ(r.status_last_sensor_us, 0u) << board.name;
      EXPECT_EQ(r.status_failsafe_after, r.latch_after_us) << board.name;
      lo = std::min(lo, r.latch_after_us);
      hi = std::max(hi, r.latch_after_us);
    }
    std::printf("%-15s bound %4u us: latch after %.3f .. %.3f ms (T = %.0f ms, 200 trials)\n",
                board.name.c_str(), board.bound_us, lo / 1000.0, hi / 1000.0, T / 1000.0);
  }
}

TEST(FirmwareFailsafe, BothEdgesOfTheLatchWindowForEveryBound) {
  const uint64_t T = 1000u * app::kDefaultSensorTimeoutMs;
  std::vector<uint32_t> bounds{boards::host::kEmulatedServiceBoundUs};
  for (const BoardLoop& b : board_loops()) bounds.push_back(b.bound_us);
  for (uint32_t B : bounds) {
    // Early edge: a pass 1 us before T - B does not latch, the one at T - B does.
    const uint64_t early = T - B;
    LoopTrial r = run_loop(B, 0, [&](uint64_t prev, uint64_t) {
      return prev < kT0 + early - 1 ? kT0 + early - 1 : prev + 1;
    });
    EXPECT_EQ(r.last_pass_unlatched_us, early - 1) << "bound " << B;
    EXPECT_EQ(r.latch_after_us, early) << "bound " << B;
    // Late edge: passes exactly B apart (the slowest loop the bound allows) at every phase:
    // never after T. With B = 0 (a board that runs at the deadline) exactly at T.
    const uint64_t step = B == 0 ? 1 : B;
    for (uint64_t phase = 0; phase < step; phase += std::max<uint64_t>(1, step / 97)) {
      r = run_loop(B, 0, [&](uint64_t prev, uint64_t deadline) {
        if (B == 0) {
          return std::max(deadline, prev + 1);
        }
        return prev == kT0 ? prev + 1 + phase : prev + B;
      });
      EXPECT_LE(r.latch_after_us, T) << "bound " << B << " phase " << phase;
      EXPECT_GE(r.latch_after_us, T - B) << "bound " << B << " phase " << phase;
      if (B == 0) {
        EXPECT_EQ(r.latch_after_us, T);
      }
    }
  }
}

TEST(FirmwareFailsafe, ConfiguredTimeoutIsTheBoundAndTheMarginIsAtMostHalfOfIt) {
  // Config.sensor_timeout_ms = 20: latched within [20 ms - B, 20 ms] on a loop B apart.
  for (uint32_t B : {0u, 1000u, 1500u}) {
    const LoopTrial r = run_loop(B, 20, [&](uint64_t prev, uint64_t deadline) {
      return B == 0 ? std::max(deadline, prev + 1) : prev + B;
    });
    EXPECT_LE(r.latch_after_us, 20000u) << B;
    EXPECT_GE(r.latch_after_us, 20000u - B) << B;
  }
  // A bound larger than half the timeout is capped there: never before T / 2.
  const LoopTrial r = run_loop(40000, 20, [](uint64_t prev, uint64_t) { return prev + 100; });
  EXPECT_EQ(r.latch_after_us, 10000u);
}

TEST(FirmwareFailsafe, EmulatedMcuLatchesAtTheDeadlineEvenWhenTheClockJumpsPastIt) {
  // EmulatedMcu's loop wakes at the App's deadline (bound 0): a clock set 1 s past the
  // last frame still latches at exactly T, and Status reports both MCU times.
  McuLink link;
  fly_until(link, 200000);  // last valid frame at t = 200 ms
  ASSERT_TRUE(link.mcu.armed());
  link.drain();
  link.sink.frames().clear();
  link.mcu.set_time_us(1250000);
  EXPECT_FALSE(link.mcu.armed());
  EXPECT_EQ(link.mcu.failsafe(), static_cast<uint8_t>(FailsafeReason::kSensorTimeout));
  const auto st = link.take<protocol::Status>();
  ASSERT_FALSE(st.empty());
  EXPECT_EQ(st.back().last_sensor_us, 200000u);
  EXPECT_EQ(st.back().failsafe_us, 250000u);
  // Before any latch Status carries failsafe_us = 0 and the last valid frame's time.
  McuLink other;
  fly_until(other, 180000);
  other.drain();
  other.sink.frames().clear();
  other.mcu.set_time_us(210000);  // within the timeout; a Status is due at 200 ms
  const auto st2 = other.take<protocol::Status>();
  ASSERT_EQ(st2.size(), 1u);
  EXPECT_EQ(st2[0].failsafe_us, 0u);
  EXPECT_EQ(st2[0].last_sensor_us, 180000u);
  EXPECT_EQ(st2[0].failsafe, 0);
}

TEST(FirmwareFailsafe, LatchTimeIsFrozenUntilReArmedAndClearedByIt) {
  McuLink link;
  fly_until(link, 100000);
  link.mcu.set_time_us(400000);  // latched at 150 ms
  // Valid frames while latched do not move the reported last frame or the latch.
  for (uint32_t k = 0; k < 3; ++k) {
    link.mcu.set_time_us(400000 + 20000 * k);
    link.send(hover_frame(100 + k, 400000 + 20000 * k));
  }
  link.drain();
  link.sink.frames().clear();
  link.mcu.set_time_us(500000);
  auto st = link.take<protocol::Status>();
  ASSERT_FALSE(st.empty());
  EXPECT_EQ(st.back().last_sensor_us, 100000u);
  EXPECT_EQ(st.back().failsafe_us, 150000u);
  // Disarm + arm: the latch is cleared and its time with it.
  link.send(arm_config(ControllerKind::kPid, 20, 0));
  link.send(arm_config(ControllerKind::kPid, 21, 1));
  ASSERT_TRUE(link.mcu.armed());
  for (uint64_t t = 520000; t <= 580000; t += 20000) {
    link.mcu.set_time_us(t);
    link.send(hover_frame(static_cast<uint32_t>(t / 1000), t));
  }
  link.drain();
  link.sink.frames().clear();
  link.mcu.set_time_us(600000);  // the next Status, before the next frame
  st = link.take<protocol::Status>();
  ASSERT_EQ(st.size(), 1u);
  EXPECT_EQ(st[0].failsafe, 0);
  EXPECT_EQ(st[0].armed, 1);
  EXPECT_EQ(st[0].failsafe_us, 0u);
  EXPECT_EQ(st[0].last_sensor_us, 580000u);
}

}  // namespace
}  // namespace nmpcm::test
