// Tracking of moving references on the core's model (tracking_util.hpp): the feed-forward
// of a smooth RefPoint preview (PID: velocity, acceleration, yaw rate, and the attitude
// references' rates from the reference's jerk and snap; full-state NMPC: per-stage
// flatness references; NMPC-PID: the PID's references) and yaw on the circle.
// Figures in docs/results.md ("Trajectory tracking on the core's model").
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "tracking_util.hpp"

namespace nmpcm::core::test {
namespace {

const char* name(Kind k) {
  return k == Kind::kPid ? "pid" : (k == Kind::kNmpcPid ? "nmpc-pid" : "nmpc-full");
}

// The state on the trajectory at t = 0: its position, velocity, and flat attitude and yaw.
void on_trajectory(const Trajectory& tr, double x0[12]) {
  const RefPoint<double> r = tr(0);
  for (int i = 0; i < 12; ++i) x0[i] = 0;
  for (int i = 0; i < 3; ++i) {
    x0[kX + i] = r.pos_W[i];
    x0[kVx + i] = r.vel_W[i];
  }
  double att[2], u1;
  flat_attitude_thrust(r.acc_W, r.yaw, 2.11, 9.8, att, &u1);
  x0[kPhi] = att[0];
  x0[kTheta] = att[1];
  x0[kPsi] = r.yaw;
}

TrackResult fly(Kind k, const Trajectory& tr, double duration_s, const char* what,
                double score_from_s = 2.0, bool from_trajectory = true) {
  double x0[12];
  on_trajectory(tr, x0);
  if (!from_trajectory)  // at rest where the trajectory starts
    for (int i = kPhi; i < 12; ++i) x0[i] = 0;
  const TrackResult r = track(k, tr, x0, duration_s, score_from_s);
  std::printf("[ %s ] %-9s RMSE %.4f m, max %.4f m, yaw RMSE %.4f rad, violation %.2g\n", what,
              name(k), r.rmse_m, r.max_m, r.yaw_rmse_rad, r.max_input_violation);
  return r;
}

// The shipped figure8 (sim/scenarios/figure8.json): 4 m x 2 m at 1.5 m, 10 s per lap.
Trajectory figure8() {
  return figure_eight(2, 1, 1.5, 10, 0);
}
// sim/scenarios/figure8-fast.json: 10 m x 3 m, 10 s per lap.
Trajectory figure8_fast() {
  return figure_eight(5, 1.5, 1.5, 10, 0);
}
// sim/scenarios/helix-yaw.json: r = 2 m, 10 s per lap, climbing 0.1 m/s, yaw 0 -> 90 deg
// over the first lap.
Trajectory helix_yaw() {
  return helix(2, 10, 1, 0.1, 0, kTrackPi / 2, 10);
}

TEST(TrajectoryTracking, Figure8FullStateNmpcWithin1cm) {
  const TrackResult r = fly(Kind::kNmpcFull, figure8(), 20, "figure8");
  EXPECT_LE(r.rmse_m, 0.01);
  EXPECT_EQ(r.failures, 0);
  EXPECT_LE(r.max_input_violation, 1e-4);
}

TEST(TrajectoryTracking, Figure8PidAndNmpcPidWithin10cm) {
  for (Kind k : {Kind::kPid, Kind::kNmpcPid}) {
    const TrackResult r = fly(k, figure8(), 20, "figure8");
    EXPECT_LE(r.rmse_m, 0.05) << name(k);
    EXPECT_EQ(r.failures, 0) << name(k);
    EXPECT_LE(r.max_input_violation, 1e-4) << name(k);
  }
}

// The same figure eight as raw setpoints (smooth false: no feed-forward, the step guidance)
// trails it by a metre or more: the feed-forward is what tracks.
TEST(TrajectoryTracking, Figure8WithoutFeedForwardTrailsTenTimesFarther) {
  const Trajectory smooth = figure8();
  const Trajectory raw = [smooth](double t) {
    RefPoint<double> r = smooth(t);
    return setpoint_ref(r.pos_W, r.yaw, false, static_cast<const double*>(nullptr));
  };
  for (Kind k : {Kind::kPid, Kind::kNmpcPid, Kind::kNmpcFull}) {
    const double with = fly(k, smooth, 20, "figure8").rmse_m;
    const double without = fly(k, raw, 20, "figure8, raw setpoints").rmse_m;
    EXPECT_GT(without, 10 * with) << name(k);
  }
}

// From rest at the figure eight's start (the reference already at 1.8 m/s): the
// full-state NMPC's guidance leads back onto it, within 1 cm from 6 s on.
TEST(TrajectoryTracking, Figure8FromRestFullStateNmpcConvergesWithin6s) {
  const TrackResult r = fly(Kind::kNmpcFull, figure8(), 20, "figure8 from rest", 6.0, false);
  EXPECT_LE(r.rmse_m, 0.01);
  EXPECT_EQ(r.failures, 0);
}

TEST(TrajectoryTracking, FastFigure8FullStateNmpcWithin1cm) {
  const Trajectory tr = figure8_fast();
  double v_max = 0;
  for (double t = 0; t < 10; t += 0.01) {
    const RefPoint<double> r = tr(t);
    v_max = std::max(v_max, std::hypot(r.vel_W[0], r.vel_W[1]));
  }
  EXPECT_GE(v_max, 3.0);  // the scenario's claim: a fast figure eight
  const TrackResult r = fly(Kind::kNmpcFull, tr, 20, "figure8-fast");
  EXPECT_LE(r.rmse_m, 0.01);
  EXPECT_EQ(r.failures, 0);
  EXPECT_LE(r.max_input_violation, 1e-4);
}

TEST(TrajectoryTracking, FastFigure8PidAndNmpcPidWithin10cm) {
  for (Kind k : {Kind::kPid, Kind::kNmpcPid}) {
    const TrackResult r = fly(k, figure8_fast(), 20, "figure8-fast");
    EXPECT_LE(r.rmse_m, 0.10) << name(k);
    EXPECT_LE(r.max_input_violation, 1e-4) << name(k);
  }
}

// 10 m x 3 m in 8 s a lap: up to 3.7 m/s^2 along y (0.38 rad of tilt, 22 N of thrust, 0.9
// rad/s^2 of roll acceleration: inside every bound), beyond the PID's 2.5 m/s^2 clamp of its
// feedback. The reference's acceleration is fed forward past that clamp, so the PID (and the
// NMPC-PID, which tracks its references) follows within 0.16 m RMSE; cut to the clamp with
// the feedback it trailed 0.97 m (2.1 m at most).
TEST(TrajectoryTracking, Figure8BeyondThePidsAccelerationClampPidAndNmpcPidWithin25cm) {
  const Trajectory tr = figure_eight(5, 1.5, 1.5, 8, 0);
  double a_max = 0;
  for (double t = 0; t < 8; t += 0.01) a_max = std::max(a_max, std::fabs(tr(t).acc_W[1]));
  EXPECT_GE(a_max, 3.5);
  for (Kind k : {Kind::kPid, Kind::kNmpcPid}) {
    const TrackResult r = fly(k, tr, 16, "figure8 at 8 s a lap");
    EXPECT_LE(r.rmse_m, 0.25) << name(k);
    EXPECT_LE(r.max_input_violation, 1e-4) << name(k);
  }
}

// A circle r = 3 m, 8 s a lap, turning the yaw by pi over the lap: the PID's roll and pitch
// references are the acceleration rotated by the yaw, so the turn moves them; their rate
// includes the yaw rate's part (fed forward with the jerk's): 5.8 cm RMSE, 0.39 m without.
TEST(TrajectoryTracking, CircleWithAYawTurnOfPiPidAndNmpcPidWithin10cm) {
  const Trajectory tr = helix(3, 8, 1.5, 0, 0, kTrackPi, 8);
  for (Kind k : {Kind::kPid, Kind::kNmpcPid}) {
    const TrackResult r = fly(k, tr, 16, "circle, yaw turn of pi");
    EXPECT_LE(r.rmse_m, 0.10) << name(k);
    EXPECT_LE(r.max_input_violation, 1e-4) << name(k);
  }
}

TEST(TrajectoryTracking, HelixWithYawTurnFullStateNmpcWithin1cm) {
  const TrackResult r = fly(Kind::kNmpcFull, helix_yaw(), 20, "helix-yaw");
  EXPECT_LE(r.rmse_m, 0.01);
  EXPECT_LE(r.yaw_rmse_rad, 0.01);
  EXPECT_EQ(r.failures, 0);
}

TEST(TrajectoryTracking, HelixWithYawTurnPidAndNmpcPidWithin10cm) {
  for (Kind k : {Kind::kPid, Kind::kNmpcPid}) {
    const TrackResult r = fly(k, helix_yaw(), 20, "helix-yaw");
    EXPECT_LE(r.rmse_m, 0.10) << name(k);
    EXPECT_LE(r.yaw_rmse_rad, 0.02) << name(k);
  }
}

// Yaw setpoints 0 -> 3.0 rad (at 1 s) -> -3.0 rad (at 11 s): the second step is 0.28 rad the
// short way (through +pi), 6 rad the long way. Every controller turns the short way: after
// the second step its continuous yaw never falls more than 0.05 rad below where it was at
// the step, and it ends within 0.02 rad (on the circle) of -3.0.
TEST(TrajectoryTracking, YawStepAcrossPiTakesTheShortWayEveryController) {
  const double p[3] = {0, 0, 1};
  const Trajectory tr = yaw_steps(p, {0, 1, 11}, {0, 3.0, -3.0});
  double x0[12] = {};
  x0[kZ] = 1;
  for (Kind k : {Kind::kPid, Kind::kNmpcPid, Kind::kNmpcFull}) {
    const TrackResult r = track(k, tr, x0, 21, 0);
    double at_step = 0, lowest = 1e9;
    for (size_t i = 0; i < r.t_s.size(); ++i) {
      if (r.t_s[i] <= 11) at_step = r.yaw_rad[i];
      if (r.t_s[i] > 11) lowest = std::min(lowest, r.yaw_rad[i]);
    }
    std::printf(
        "[ yaw 0 -> 3 -> -3 ] %-9s yaw %.3f rad at the second step, lowest after %.3f, "
        "final error %.4f\n",
        name(k), at_step, lowest, r.yaw_final_rad);
    EXPECT_GE(lowest, at_step - 0.05) << name(k);
    EXPECT_LE(std::fabs(r.yaw_final_rad), 0.02) << name(k);
    EXPECT_EQ(r.failures, 0) << name(k);
  }
}

// A 3 rad yaw step near the torque bound's pace: 3 rad bang-bang at 0.1 N m / 0.105 kg m^2
// takes 3.6 s. Settling (last time outside 0.05 rad) and overshoot, every controller within
// 4.5 s and 5 % overshoot: the full-state NMPC by its yaw guidance (full_state_reference.hpp),
// the PID by its yaw loop's braking profile (CascadedPid::Gains::yaw_a_brake_radps2; without
// it 15 % overshoot), the NMPC-PID by tracking the PID's braked yaw reference (31 % with the
// raw setpoint).
TEST(TrajectoryTracking, YawStepOfThreeRadiansSettlesNearTheTorqueBoundsPace) {
  const double p[3] = {0, 0, 1};
  const Trajectory tr = yaw_steps(p, {0, 1}, {0, 3.0});
  double x0[12] = {};
  x0[kZ] = 1;
  for (Kind k : {Kind::kPid, Kind::kNmpcPid, Kind::kNmpcFull}) {
    const TrackResult r = track(k, tr, x0, 10, 0);
    double settle = 0, peak = 0;
    for (size_t i = 0; i < r.t_s.size(); ++i) {
      if (std::fabs(r.yaw_rad[i] - 3.0) > 0.05) settle = r.t_s[i] - 1.0;
      peak = std::max(peak, r.yaw_rad[i]);
    }
    const double overshoot_pct = 100 * (peak - 3.0) / 3.0;
    std::printf("[ yaw 0 -> 3 ] %-9s settles (0.05 rad) %.2f s after the step, overshoot %.1f %%\n",
                name(k), settle, overshoot_pct);
    EXPECT_LE(settle, 4.5) << name(k);
    EXPECT_LE(overshoot_pct, 5.0) << name(k);
    EXPECT_LE(r.max_input_violation, 1e-4) << name(k);
  }
}

// The NMPC's own cost takes the yaw residual on the circle: at yaw 3.0 rad with a yaw
// reference of -3.0 rad given as is (not unwrapped next to the yaw), both layouts' first
// yaw torque turns toward +pi (0.28 rad away), not back through 0 (6 rad away).
TEST(TrajectoryTracking, NmpcCostTakesTheYawResidualOnTheCircle) {
  using C = Nmpc<float, 10, 5>;
  static C c;
  for (CostLayout layout : {CostLayout::kPaper, CostLayout::kFullState}) {
    ASSERT_TRUE(c.configure(C::default_settings(layout)));
    float x[12] = {};
    x[kZ] = 1;
    x[kPsi] = 3.0f;
    const float hover = c.model().hover_thrust_N();
    const float u0[4] = {hover, 0, 0, 0};
    c.reset_trajectory(x, u0);
    if (layout == CostLayout::kPaper) {
      const float y[8] = {1, 0, 0, -3.0f, hover, 0, 0, 0};
      const float yN[4] = {1, 0, 0, -3.0f};
      c.set_reference_constant(y, yN);
    } else {
      float y[16] = {}, yN[12] = {};
      y[kZ] = yN[kZ] = 1;
      y[kPsi] = yN[kPsi] = -3.0f;
      y[12 + kU1] = hover;
      c.set_reference_constant(y, yN);
    }
    float u[4];
    c.prepare();
    ASSERT_EQ(c.feedback(x, u), SolverStatus::kOptimal);
    EXPECT_GT(u[kU4], 0.0f) << (layout == CostLayout::kPaper ? "paper" : "full state");
  }
}

}  // namespace
}  // namespace nmpcm::core::test
