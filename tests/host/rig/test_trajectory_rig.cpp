// Trajectories through the rig (docs/protocol.md, "Trajectories"): a lockstep session
// uploads the scenario's trajectory at arming, on the emulated MCU and over the pty,
// records the upload and the firmware's acks, flies kTrajectory frames, uploads again
// after an MCU reset, and tracks better than the setpoint run (the preview fed forward).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/session.hpp"
#include "nmpcm/sim/scenario.hpp"
#include "nmpcm/sim/trajectory.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;
namespace proto = nmpcm::protocol;

namespace {

SessionOptions polynomial_run(const std::string& tag, const std::string& mcu, double duration_s) {
  SessionOptions o;
  o.scenario = "polynomial";
  o.controller = ControllerChoice::parse("pid");
  o.mcu = mcu;
  o.duration_s = duration_s;
  o.seed = 5;
  o.virtual_cycles = true;
  o.command_timeout = std::chrono::milliseconds(1000);
  o.out_dir = scratch_dir(tag);
#ifdef NMPCM_MCU_HOST_EXE
  o.link.firmware_host_exe = NMPCM_MCU_HOST_EXE;
#endif
  return o;
}

// The log holds the upload of the scenario's plan, every message accepted, and each frame
// asks for the trajectory.
void expect_uploaded(const RunLog& log, size_t uploads) {
  const auto plan = nmpcm::sim::trajectory_plan(nmpcm::sim::load_scenario("polynomial"));
  ASSERT_EQ(log.traj_begins.size(), uploads);
  EXPECT_EQ(log.traj_segments.size(), uploads * plan.segments.size());
  EXPECT_EQ(log.traj_acks.size(), uploads * (plan.segments.size() + 1));
  for (const auto& a : log.traj_acks) EXPECT_EQ(a.accepted, 1);
  const auto& last = log.traj_acks.back();
  EXPECT_EQ(last.active_id, log.traj_begins.back().trajectory_id);
  EXPECT_EQ(log.traj_begins.back().segment_count, static_cast<int>(plan.segments.size()));
  // What the MCU was given: the segments as the host converted them.
  for (size_t i = 0; i < plan.segments.size(); ++i) {
    EXPECT_EQ(log.traj_segments[i].duration_us, plan.segments[i].duration_us);
    EXPECT_EQ(log.traj_segments[i].coeff[1], plan.segments[i].coeff[1]);
  }
  ASSERT_FALSE(log.sensors.empty());
  for (const auto& s : log.sensors)
    ASSERT_EQ(s.ref_mode, static_cast<int>(proto::RefMode::kTrajectory));
}

// Position-error-norm RMSE of a run against its reference in effect (the truth records').
double tracking_rmse(const RunLog& log) {
  double sum = 0;
  for (const auto& t : log.truth) {
    double e2 = 0;
    for (int i = 0; i < 3; ++i) e2 += std::pow(t.state[i] - t.ref_pos_W_m[i], 2);
    sum += e2;
  }
  return std::sqrt(sum / static_cast<double>(log.truth.size()));
}

TEST(RigTrajectory, EmulatedLockstepUploadTracksBetterThanTheSetpointRun) {
  SessionResult traj = run_session(polynomial_run("traj-emulated", "emulated", 6.0));
  ASSERT_TRUE(traj.report["ok"].get<bool>()) << traj.report.dump(2);
  const RunLog log = read_log(traj.log_path);
  expect_uploaded(log, 1);
  EXPECT_EQ(traj.report["timing"]["ticks"].get<int>(), 300);

  // The same run with setpoints: the same reference in effect, no feed-forward.
  SessionOptions o = polynomial_run("traj-setpoint", "emulated", 6.0);
  o.upload_trajectory = false;
  SessionResult sp = run_session(o);
  const RunLog slog = read_log(sp.log_path);
  EXPECT_TRUE(slog.traj_begins.empty());
  ASSERT_EQ(slog.truth.size(), log.truth.size());
  for (size_t k = 0; k < log.truth.size(); ++k)
    for (int i = 0; i < 3; ++i)
      ASSERT_EQ(log.truth[k].ref_pos_W_m[i], slog.truth[k].ref_pos_W_m[i]);
  // The preview's velocity and acceleration fed forward: well under half the setpoint run's
  // error, and both moved along the trajectory (from (0, 0, 1) to about (2, 0.8)).
  const double e_traj = tracking_rmse(log), e_sp = tracking_rmse(slog);
  EXPECT_LT(e_traj, 0.5 * e_sp) << "trajectory " << e_traj << " m, setpoints " << e_sp << " m";
  EXPECT_GT(log.truth.back().state[0], 1.0);
}

TEST(RigTrajectory, MCUResetIsFollowedByASecondUpload) {
  SessionOptions o = polynomial_run("traj-reset", "emulated", 4.0);
  o.fault = parse_fault_option("mcu-reset-at:2");
  SessionResult r = run_session(o);
  ASSERT_TRUE(r.report["ok"].get<bool>()) << r.report.dump(2);
  expect_uploaded(read_log(r.log_path), 2);
}

// 20 laps of a climbing helix (5 s a lap, 0.3 m up a lap: 1 m to 7 m) flown by the
// full-state NMPC: fitted over the run it needed about 160 segments and the rig refused it
// before arming; looped with the climb per lap as the loop offset it fits the firmware's
// table, is accepted, and every stage of the horizon is the helix on every lap: within 5 mm
// of it from the third lap to the top (2.0 mm measured; an MCU that ignored the offset would
// fly each lap back at the bottom). The log holds the offset the MCU was given.
TEST(RigTrajectory, TwentyLapClimbingHelixIsAcceptedAndTrackedToTheTop) {
  SessionOptions o = polynomial_run("traj-helix-20", "emulated", 0.0);
  o.controller = ControllerChoice::parse("nmpc-full");
  o.scenario = "helix-20";
  o.scenario_json = R"({"name": "helix-20", "duration_s": 100,
      "initial_state": {"position": [1.5, 0, 1]},
      "reference": {"type": "helix", "center": [0, 0, 1], "radius_m": 1.5, "period_s": 5,
                    "climb_mps": 0.06}})";
  SessionResult r = run_session(o);
  ASSERT_TRUE(r.report["ok"].get<bool>()) << r.report.dump(2);
  const RunLog log = read_log(r.log_path);
  ASSERT_EQ(log.traj_begins.size(), 1u);
  EXPECT_LE(log.traj_begins[0].segment_count, 32);
  EXPECT_NE(log.traj_begins[0].loop_from, proto::kNoLoop);
  EXPECT_FLOAT_EQ(static_cast<float>(log.traj_begins[0].loop_offset[2]), 0.3f);
  for (const auto& a : log.traj_acks) EXPECT_EQ(a.accepted, 1);
  ASSERT_EQ(log.truth.size(), 5001u);  // t = 0 and every tick
  double worst = 0;
  for (const auto& t : log.truth) {
    if (t.utime < 10000000) continue;  // the first two laps: from rest onto the helix
    double e2 = 0;
    for (int i = 0; i < 3; ++i) e2 += std::pow(t.state[i] - t.ref_pos_W_m[i], 2);
    worst = std::max(worst, std::sqrt(e2));
  }
  EXPECT_LT(worst, 0.005);
  EXPECT_NEAR(log.truth.back().ref_pos_W_m[2], 7.0, 1e-6);
  EXPECT_NEAR(log.truth.back().state[2], 7.0, 0.01);
}

TEST(RigTrajectory, PtyLockstepUploadsAtArming) {
  SessionResult r = run_session(polynomial_run("traj-pty", "pty", 2.0));
  ASSERT_TRUE(r.report["ok"].get<bool>()) << r.report.dump(2);
  expect_uploaded(read_log(r.log_path), 1);
}

}  // namespace
