// The App's trajectory upload through the real codec (TrajectoryBegin / Segment / Ack):
// acknowledged and CRC-checked, refused with the right reason (too many segments, bad
// CRC, out of order, NaN, armed, zero duration, bad loop offset), the preview equal to the
// host's evaluation and to the scenario's reference (also over 20 laps of a climbing helix,
// its loop offset), and stage 0 flying today's controllers.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "firmware_test_util.hpp"
#include "nmpcm/sim/scenario.hpp"
#include "nmpcm/sim/trajectory.hpp"

namespace nmpcm::test {
namespace {

using protocol::ControllerKind;
using protocol::TrajectoryAck;
using protocol::TrajectoryRefusal;

// An App on a memory board, and the acks it sent.
struct Mcu {
  Mcu() { a.boot(); }
  template <class Msg>
  void send(const Msg& m) {
    const std::vector<uint8_t> b = encode(m, seq++);
    a.on_bytes(b.data(), b.size());
  }
  std::vector<TrajectoryAck> acks() {
    FrameSink sink;
    sink.feed(board.tx.data(), board.tx.size());
    board.tx.clear();
    return sink.take<TrajectoryAck>();
  }
  // Sends the whole upload; the acks of every message.
  std::vector<TrajectoryAck> upload(const sim::TrajectoryUpload& up) {
    send(up.begin);
    for (const auto& s : up.segments) send(s);
    return acks();
  }
  MemoryBoard board;
  app::App a{board};
  uint16_t seq = 0;
};

sim::TrajectoryUpload upload_of(const std::string& scenario, uint32_t id) {
  return sim::upload_messages(sim::trajectory_plan(sim::load_scenario(scenario)), id);
}

protocol::SensorFrame trajectory_frame(uint64_t t_us) {
  protocol::SensorFrame f = hover_frame(1, t_us);
  f.ref_mode = static_cast<uint8_t>(protocol::RefMode::kTrajectory);
  return f;
}

TEST(FirmwareTrajectory, UploadIsAcknowledgedSegmentBySegmentAndTakesEffectAtTheLast) {
  Mcu m;
  const sim::TrajectoryUpload up = upload_of("figure8", 41);
  m.send(up.begin);
  auto acks = m.acks();
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].index, protocol::kAckBegin);
  EXPECT_EQ(acks[0].accepted, 1);
  EXPECT_EQ(acks[0].capacity, app::kMaxTrajSegments);
  for (size_t i = 0; i < up.segments.size(); ++i) {
    EXPECT_EQ(m.a.trajectory_active_id(), 0u) << "in force before the last segment";
    m.send(up.segments[i]);
    acks = m.acks();
    ASSERT_EQ(acks.size(), 1u);
    EXPECT_EQ(acks[0].index, i);
    EXPECT_EQ(acks[0].accepted, 1);
    EXPECT_EQ(acks[0].received, i + 1);
  }
  EXPECT_EQ(acks[0].active_id, 41u);
  EXPECT_EQ(m.a.trajectory_active_id(), 41u);
  EXPECT_EQ(m.a.trajectory().size(), static_cast<int>(up.segments.size()));
  // The last segment again (its ack lost, the host resends): acked, nothing added.
  m.send(up.segments.back());
  acks = m.acks();
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].accepted, 1);
  EXPECT_EQ(m.a.trajectory().size(), static_cast<int>(up.segments.size()));
  EXPECT_EQ(m.a.trajectory_active_id(), 41u);
}

// The preview of a kTrajectory frame: stage k at t + k Ts, as the host evaluates the plan
// (float against double: within 2 um) and as the scenario defines it (<= 1 mm).
void expect_preview_as_host_and_scenario(const sim::Scenario& sc) {
  const sim::TrajectoryPlan plan = sim::trajectory_plan(sc);
  Mcu m;
  m.send(arm_config(ControllerKind::kPid, 1, 0));  // disarmed, ts = 0.02 s
  const auto acks = m.upload(sim::upload_messages(plan, 9));
  ASSERT_EQ(acks.back().active_id, 9u);
  sim::PlanEvaluator host(plan);
  constexpr int kStages = 21;
  core::RefPoint<float> preview[kStages];
  double worst_host = 0, worst_scenario = 0;
  for (uint64_t t = 0; t <= static_cast<uint64_t>(sc.duration_s * 1e6); t += 20000) {
    m.a.reference_preview(trajectory_frame(t), kStages, preview);
    for (int k = 0; k < kStages; ++k) {
      const int64_t tk = static_cast<int64_t>(t) + 20000 * k;
      const core::RefPoint<double> h = host.at(tk);
      const sim::ReferenceSample r = sc.reference_at(static_cast<double>(tk) * 1e-6);
      ASSERT_EQ(preview[k].attitude, h.attitude);
      ASSERT_EQ(preview[k].smooth, h.smooth);
      for (int i = 0; i < 3; ++i) {
        worst_host = std::max(worst_host, std::fabs(preview[k].pos_W[i] - h.pos_W[i]));
        worst_host = std::max(worst_host, std::fabs(preview[k].vel_W[i] - h.vel_W[i]));
        worst_scenario = std::max(worst_scenario, std::fabs(preview[k].pos_W[i] - r.pos_W_m[i]));
      }
      worst_host = std::max(worst_host, std::fabs(preview[k].yaw - h.yaw));
      worst_scenario = std::max(worst_scenario, std::fabs(preview[k].yaw - r.yaw_rad));
      if (preview[k].attitude) {
        for (int i = 0; i < 2; ++i)
          worst_scenario = std::max(worst_scenario, std::fabs(preview[k].att[i] - r.att_rad[i]));
      }
    }
  }
  EXPECT_LE(worst_host, 2e-6);
  EXPECT_LE(worst_scenario, 1e-3);
}

TEST(FirmwareTrajectory, PreviewEqualsTheHostsEvaluationAndTheScenarioAtEveryStage) {
  for (const char* name : {"figure8", "figure8-fast", "helix-yaw", "yaw-steps-pi", "polynomial",
                           "attitude-steps", "paper-step"}) {
    SCOPED_TRACE(name);
    expect_preview_as_host_and_scenario(sim::load_scenario(name));
  }
}

// 20 laps of a climbing helix (0.3 m a lap, from 1 m to 7 m), and of a descending one: the
// yaw turn and one lap in the table, the MCU's preview the host's and the scenario's at
// every stage of every lap (the laps counted on the MCU as on the host).
sim::Scenario twenty_lap_helix(double climb_mps) {
  return sim::parse_scenario(
      R"({"name": "helix-20", "duration_s": 80, "reference": {"type": "helix",
          "center": [0, 0, )" +
          std::to_string(climb_mps > 0 ? 1.0 : 7.0) +
          R"(], "radius_m": 1.5, "period_s": 4, "yaw": 0, "yaw_end": 1.5708, "yaw_turn_s": 3,
          "climb_mps": )" +
          std::to_string(climb_mps) + "}}",
      "inline");
}

TEST(FirmwareTrajectory, PreviewOfTwentyLapClimbingHelixEqualsTheHostsAndTheScenario) {
  for (double climb : {0.075, -0.075}) {
    SCOPED_TRACE(climb);
    const sim::Scenario sc = twenty_lap_helix(climb);
    const sim::TrajectoryPlan plan = sim::trajectory_plan(sc);
    EXPECT_LE(plan.segments.size(), static_cast<size_t>(app::kMaxTrajSegments));
    EXPECT_NE(plan.loop_offset[2], 0.0f);
    expect_preview_as_host_and_scenario(sc);
  }
}

// A loop offset at its bounds (100 m, 2 pi rad per lap) is taken, and lap n is lap 0 moved
// by n offsets (position and yaw; velocity unchanged); the next upload without one has none.
TEST(FirmwareTrajectory, LoopOffsetAtItsBoundsIsTakenAndMovesEachLapByIt) {
  Mcu m;
  sim::TrajectoryUpload up = upload_of("figure8", 12);
  const float offset[4] = {protocol::kMaxLoopOffsetM, -protocol::kMaxLoopOffsetM, 0.25f,
                           protocol::kMaxLoopOffsetRad};
  std::copy(offset, offset + 4, up.begin.loop_offset);
  ASSERT_EQ(m.upload(up).back().active_id, 12u);
  uint64_t period = 0;
  for (size_t i = up.begin.loop_from; i < up.segments.size(); ++i)
    period += up.segments[i].duration_us;
  core::RefPoint<float> lap0, lap3;
  m.a.reference_preview(trajectory_frame(2345678), 1, &lap0);
  m.a.reference_preview(trajectory_frame(2345678 + 3 * period), 1, &lap3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(lap3.pos_W[i], lap0.pos_W[i] + 3 * offset[i], 1e-4) << i;
    EXPECT_NEAR(lap3.vel_W[i], lap0.vel_W[i], 1e-5) << i;
  }
  EXPECT_NEAR(lap3.yaw, lap0.yaw + 3 * offset[3], 1e-5);
  // The same segments without an offset: every lap where lap 0 is.
  ASSERT_EQ(m.upload(upload_of("figure8", 13)).back().active_id, 13u);
  m.a.reference_preview(trajectory_frame(2345678 + 3 * period), 1, &lap3);
  EXPECT_NEAR(lap3.pos_W[0], lap0.pos_W[0], 1e-5);
  EXPECT_NEAR(lap3.yaw, lap0.yaw, 1e-6);
}

TEST(FirmwareTrajectory, FramesWithoutTrajectoryModeKeepTheirSetpointAtEveryStage) {
  Mcu m;
  m.upload(upload_of("figure8", 3));
  protocol::SensorFrame f = hover_frame(1, 2500000);
  f.ref_pos_W_m[0] = 1.5f;
  f.ref_yaw_rad = 0.25f;
  core::RefPoint<float> p[5];
  m.a.reference_preview(f, 5, p);
  for (const auto& r : p) {
    EXPECT_EQ(r.pos_W[0], 1.5f);
    EXPECT_EQ(r.yaw, 0.25f);
    EXPECT_EQ(r.vel_W[0], 0.0f);
    EXPECT_FALSE(r.smooth);
    EXPECT_FALSE(r.attitude);
  }
  EXPECT_EQ(m.a.counters().trajectory_fallbacks, 0u);
}

// The full-state NMPC plans from the state predicted kFullStateMotorLagS ahead
// (docs/controller.md, "Motor lag and inertia"): its stages are that much later than the
// other controllers' (here stage 0 against the PID's on the figure eight).
TEST(FirmwareTrajectory, FullStateNmpcReadsTheTrajectoryTheMotorLagLater) {
  Mcu full, pid;
  full.upload(upload_of("figure8", 7));
  pid.upload(upload_of("figure8", 7));
  full.send(arm_config(ControllerKind::kNmpcFull, 2));
  pid.send(arm_config(ControllerKind::kPid, 2));
  const uint64_t lead_us = static_cast<uint64_t>(app::kFullStateMotorLagS * 1e6f + 0.5f);
  ASSERT_EQ(lead_us, 20000u);
  const uint64_t t = 3000000;
  core::RefPoint<float> r_full, r_pid_later, r_pid_now;
  full.a.reference_preview(trajectory_frame(t), 1, &r_full);
  pid.a.reference_preview(trajectory_frame(t + lead_us), 1, &r_pid_later);
  Mcu pid_now;
  pid_now.upload(upload_of("figure8", 7));
  pid_now.send(arm_config(ControllerKind::kPid, 2));
  pid_now.a.reference_preview(trajectory_frame(t), 1, &r_pid_now);
  float moved = 0.0f;
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(r_full.pos_W[i], r_pid_later.pos_W[i]) << "axis " << i;
    EXPECT_EQ(r_full.vel_W[i], r_pid_later.vel_W[i]) << "axis " << i;
    moved = std::max(moved, std::fabs(r_full.pos_W[i] - r_pid_now.pos_W[i]));
  }
  EXPECT_GT(moved, 1e-3f);  // the figure eight moves in 20 ms: the lead is seen
}

TEST(FirmwareTrajectory, TrajectoryFrameWithoutATrajectoryFliesItsSetpointAndIsCounted) {
  Mcu m;
  protocol::SensorFrame f = trajectory_frame(1000000);
  f.ref_pos_W_m[1] = -2.0f;
  core::RefPoint<float> p[2];
  m.a.reference_preview(f, 2, p);
  EXPECT_EQ(p[1].pos_W[1], -2.0f);
  EXPECT_EQ(m.a.counters().trajectory_fallbacks, 1u);
}

// Armed, a kTrajectory frame of a held (step) trajectory commands exactly what a position
// frame carrying stage 0 as its setpoint commands (steps keep the setpoint's guidance); a
// smooth one (the figure eight) feeds its derivatives forward, so its commands differ.
TEST(FirmwareTrajectory, HeldTrajectoryCommandsAsItsSetpointAndASmoothOneFeedsForward) {
  struct Case {
    const char* scenario;
    bool smooth;
  };
  for (const Case c : {Case{"paper-step", false}, Case{"figure8", true}}) {
    for (ControllerKind kind : {ControllerKind::kPid, ControllerKind::kNmpcFull}) {
      SCOPED_TRACE(c.scenario);
      Mcu traj, sp;
      float torque_seen = 0.0f, largest_difference = 0.0f;
      traj.upload(upload_of(c.scenario, 5));
      traj.send(arm_config(kind, 2));
      sp.send(arm_config(kind, 2));
      for (uint32_t k = 0; k < 10; ++k) {
        const uint64_t t = 1000000 + 20000u * k;
        protocol::SensorFrame ft = trajectory_frame(t);
        ft.sensor_seq = k;
        core::RefPoint<float> r0;
        traj.a.reference_preview(ft, 1, &r0);
        ASSERT_EQ(r0.smooth, c.smooth);
        protocol::SensorFrame fs = hover_frame(k, t);
        for (int i = 0; i < 3; ++i) fs.ref_pos_W_m[i] = r0.pos_W[i];
        fs.ref_yaw_rad = r0.yaw;
        traj.board.tx.clear();
        sp.board.tx.clear();
        traj.send(ft);
        sp.send(fs);
        FrameSink a, b;
        a.feed(traj.board.tx.data(), traj.board.tx.size());
        b.feed(sp.board.tx.data(), sp.board.tx.size());
        const auto ca = a.take<protocol::MotorCommand>();
        const auto cb = b.take<protocol::MotorCommand>();
        ASSERT_EQ(ca.size(), 1u);
        ASSERT_EQ(cb.size(), 1u);
        for (int i = 0; i < 4; ++i) {
          if (!c.smooth) EXPECT_EQ(ca[0].u[i], cb[0].u[i]) << "tick " << k;
          largest_difference = std::max(largest_difference, std::fabs(ca[0].u[i] - cb[0].u[i]));
        }
        torque_seen = std::max(torque_seen, std::fabs(ca[0].u[1]) + std::fabs(ca[0].u[2]));
      }
      if (c.smooth) EXPECT_GT(largest_difference, 1e-3f);
      // The reference's present point is not where the drone hovers: it is steered there.
      EXPECT_GT(torque_seen, 1e-4f);
    }
  }
}

struct UploadFault {
  const char* name;
  void (*mutate)(sim::TrajectoryUpload*);
  TrajectoryRefusal reason;
};

class TrajectoryRefusalTest : public ::testing::TestWithParam<UploadFault> {};

TEST_P(TrajectoryRefusalTest, BadUploadIsRefusedWithItsReasonAndLeavesNoTrajectory) {
  Mcu m;
  m.upload(upload_of("polynomial", 1));  // a trajectory in force before
  ASSERT_EQ(m.a.trajectory_active_id(), 1u);
  sim::TrajectoryUpload up = upload_of("figure8", 2);
  GetParam().mutate(&up);
  const auto acks = m.upload(up);
  ASSERT_FALSE(acks.empty());
  const auto refused = std::find_if(acks.begin(), acks.end(),
                                    [](const TrajectoryAck& a) { return a.accepted == 0; });
  ASSERT_NE(refused, acks.end());
  EXPECT_EQ(refused->reason, static_cast<uint8_t>(GetParam().reason));
  EXPECT_EQ(refused->active_id, 0u);
  EXPECT_EQ(m.a.trajectory_active_id(), 0u);
  // A kTrajectory frame now flies its setpoint (counted), not a half-uploaded table.
  core::RefPoint<float> p;
  m.a.reference_preview(trajectory_frame(3000000), 1, &p);
  EXPECT_EQ(m.a.counters().trajectory_fallbacks, 1u);
}

const UploadFault kUploadFaults[] = {
    {"too_many_segments",
     [](sim::TrajectoryUpload* u) {
       u->begin.segment_count = static_cast<uint8_t>(app::kMaxTrajSegments + 1);
     },
     TrajectoryRefusal::kTooManySegments},
    {"no_segments", [](sim::TrajectoryUpload* u) { u->begin.segment_count = 0; },
     TrajectoryRefusal::kTooManySegments},
    {"bad_crc", [](sim::TrajectoryUpload* u) { u->begin.segments_crc ^= 1u; },
     TrajectoryRefusal::kBadCrc},
    {"segment_changed_in_transit",  // a bit the frame CRC cannot see: sent as encoded
     [](sim::TrajectoryUpload* u) { u->segments[3].coeff[0] += 1.0f; }, TrajectoryRefusal::kBadCrc},
    {"out_of_order", [](sim::TrajectoryUpload* u) { std::swap(u->segments[1], u->segments[2]); },
     TrajectoryRefusal::kBadIndex},
    {"other_id", [](sim::TrajectoryUpload* u) { u->segments[0].trajectory_id = 99; },
     TrajectoryRefusal::kBadIndex},
    {"nan_coefficient",
     [](sim::TrajectoryUpload* u) {
       u->segments[2].coeff[7] = std::numeric_limits<float>::quiet_NaN();
     },
     TrajectoryRefusal::kNonFinite},
    {"inf_coefficient",
     [](sim::TrajectoryUpload* u) {
       u->segments[0].coeff[23] = std::numeric_limits<float>::infinity();
     },
     TrajectoryRefusal::kNonFinite},
    {"zero_duration", [](sim::TrajectoryUpload* u) { u->segments[4].duration_us = 0; },
     TrajectoryRefusal::kBadSegment},
    {"unknown_flag", [](sim::TrajectoryUpload* u) { u->segments[0].flags = 0x80; },
     TrajectoryRefusal::kBadSegment},
    {"loop_beyond_the_table",
     [](sim::TrajectoryUpload* u) { u->begin.loop_from = u->begin.segment_count; },
     TrajectoryRefusal::kBadSegment},
    {"nan_loop_offset",
     [](sim::TrajectoryUpload* u) {
       u->begin.loop_offset[2] = std::numeric_limits<float>::quiet_NaN();
     },
     TrajectoryRefusal::kBadLoopOffset},
    {"inf_loop_offset",
     [](sim::TrajectoryUpload* u) {
       u->begin.loop_offset[0] = -std::numeric_limits<float>::infinity();
     },
     TrajectoryRefusal::kBadLoopOffset},
    {"loop_offset_beyond_100_m", [](sim::TrajectoryUpload* u) { u->begin.loop_offset[1] = 100.5f; },
     TrajectoryRefusal::kBadLoopOffset},
    {"loop_offset_beyond_a_turn_of_yaw",
     [](sim::TrajectoryUpload* u) { u->begin.loop_offset[3] = -6.3f; },
     TrajectoryRefusal::kBadLoopOffset},
    {"loop_offset_without_a_loop",
     [](sim::TrajectoryUpload* u) {
       u->begin.loop_from = protocol::kNoLoop;
       u->begin.loop_offset[2] = 0.5f;
     },
     TrajectoryRefusal::kBadLoopOffset},
};

INSTANTIATE_TEST_SUITE_P(Faults, TrajectoryRefusalTest, ::testing::ValuesIn(kUploadFaults),
                         [](const ::testing::TestParamInfo<UploadFault>& i) {
                           return std::string(i.param.name);
                         });

TEST(FirmwareTrajectory, UploadWhileArmedIsRefusedAndTheFlownTrajectoryStays) {
  Mcu m;
  m.upload(upload_of("figure8", 6));
  m.send(arm_config(ControllerKind::kPid, 2));
  ASSERT_TRUE(m.a.armed());
  m.acks();
  const auto acks = m.upload(upload_of("polynomial", 7));
  ASSERT_FALSE(acks.empty());
  EXPECT_EQ(acks[0].accepted, 0);
  EXPECT_EQ(acks[0].reason, static_cast<uint8_t>(TrajectoryRefusal::kArmed));
  EXPECT_EQ(acks[0].active_id, 6u);
  EXPECT_EQ(m.a.trajectory_active_id(), 6u);
  // Disarmed, the same upload goes through.
  m.send(arm_config(ControllerKind::kPid, 3, 0));
  m.acks();
  EXPECT_EQ(m.upload(upload_of("polynomial", 7)).back().active_id, 7u);
}

TEST(FirmwareTrajectory, ResetLosesTheTrajectory) {
  Mcu m;
  m.upload(upload_of("figure8", 6));
  ASSERT_EQ(m.a.trajectory_active_id(), 6u);
  m.a.boot();
  EXPECT_EQ(m.a.trajectory_active_id(), 0u);
  EXPECT_TRUE(m.a.trajectory().empty());
}

}  // namespace
}  // namespace nmpcm::test
