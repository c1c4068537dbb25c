// Scenario references as MCU trajectories (sim/trajectory.hpp): the segments, evaluated as
// the firmware does (core::Trajectory<float>), give the scenario's own reference at every
// stage time of a horizon (<= 1 mm, <= 1 mrad), for every reference type; the quintic
// Hermite takes its end conditions; the conversion refuses a table too small; a climbing
// helix is one lap looped with its climb per lap as the loop offset, exact over ten minutes.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <string>

#include "nmpcm/core/trajectory.hpp"
#include "nmpcm/sim/scenario.hpp"
#include "nmpcm/sim/trajectory.hpp"

namespace {

using nmpcm::protocol::RefMode;
using nmpcm::sim::Scenario;
using nmpcm::sim::TrajectoryPlan;
using Table = nmpcm::core::Trajectory<float, 64>;

// The plan in the MCU's table (float coefficients, float evaluation).
std::unique_ptr<Table> mcu_table(const TrajectoryPlan& plan) {
  auto t = std::make_unique<Table>();
  t->clear();
  for (const auto& s : plan.segments) {
    nmpcm::core::TrajSegment<float> seg;
    seg.duration_us = s.duration_us;
    seg.flags = s.flags;
    for (int a = 0; a < 4; ++a)
      for (int k = 0; k < 6; ++k) seg.c[a][k] = s.coeff[a * 6 + k];
    EXPECT_TRUE(t->push(seg));
  }
  EXPECT_TRUE(
      t->set_loop(plan.loop_from == nmpcm::protocol::kNoLoop ? Table::kNoLoop : plan.loop_from));
  t->set_loop_offset(plan.loop_offset);
  return t;
}

struct Worst {
  double pos_m = 0, yaw_rad = 0, att_rad = 0;
};

// Every stage time t_k + j Ts (j = 0..20) of every tick over the run (and 1 s beyond):
// the table against Scenario::reference_at.
Worst check_against_scenario(const Scenario& s) {
  const TrajectoryPlan plan = nmpcm::sim::trajectory_plan(s);
  auto table = mcu_table(plan);
  nmpcm::core::TrajCursor cur;
  const int64_t ts_us = std::llround(s.control_period_s * 1e6);
  const long ticks = std::lround((s.duration_s + 1.0) / s.control_period_s);
  Worst w;
  for (long k = 0; k <= ticks; ++k) {
    for (int j = 0; j <= 20; ++j) {
      const int64_t t_us = (k + j) * ts_us;
      const auto ref = s.reference_at(static_cast<double>(t_us) * 1e-6);
      const auto r = table->at(t_us, &cur);
      EXPECT_EQ(r.attitude, ref.mode == RefMode::kAttitude) << "t_us " << t_us;
      double e2 = 0;
      for (int i = 0; i < 3; ++i) {
        const double d = static_cast<double>(r.pos_W[i]) - ref.pos_W_m[i];
        e2 += d * d;
      }
      w.pos_m = std::max(w.pos_m, std::sqrt(e2));
      w.yaw_rad = std::max(w.yaw_rad, std::fabs(static_cast<double>(r.yaw) - ref.yaw_rad));
      for (int i = 0; i < 2; ++i) {
        const double d = static_cast<double>(r.attitude ? r.att[i] : 0.0f) - ref.att_rad[i];
        w.att_rad = std::max(w.att_rad, std::fabs(d));
      }
    }
  }
  return w;
}

void expect_exact(const std::string& json) {
  const Scenario s = nmpcm::sim::parse_scenario(json, "inline");
  const Worst w = check_against_scenario(s);
  EXPECT_LE(w.pos_m, 1e-3);
  EXPECT_LE(w.yaw_rad, 1e-3);
  EXPECT_LE(w.att_rad, 1e-3);
}

TEST(TrajectoryPlan, EveryShippedScenarioWithinAMillimetreAtTheStageTimes) {
  for (const std::string& n : nmpcm::sim::list_scenarios()) {
    SCOPED_TRACE(n);
    const Scenario s = nmpcm::sim::load_scenario(n);
    const Worst w = check_against_scenario(s);
    EXPECT_LE(w.pos_m, 1e-3);
    EXPECT_LE(w.yaw_rad, 1e-3);
    EXPECT_LE(w.att_rad, 1e-3);
  }
}

TEST(TrajectoryPlan, StepAtAnOddTimeSwitchesOnTheSameTick) {
  // at_s between two whole microseconds and on a tick: the switch lands where reference_at's.
  expect_exact(
      R"({"name": "s", "duration_s": 3, "initial_state": {"position": [1, 2, 0.5], "yaw": 0.3},
    "reference": {"type": "step", "position": [5, -5, 5], "yaw": -2.0, "at_s": 1.0000004}})");
  expect_exact(R"({"name": "s", "duration_s": 3,
    "reference": {"type": "step", "position": [5, 5, 5], "at_s": 1.2}})");
}

TEST(TrajectoryPlan, WaypointsHeldAndLinear) {
  const char* pts =
      R"("points": [{"t_s": 0.5, "position": [0, 0, 1]}, {"t_s": 1.33, "position": [2, 1, 1.5], "yaw": 1},
      {"t_s": 1.33, "position": [3, 1, 1.5], "yaw": 1.5}, {"t_s": 4.01, "position": [-1, 0, 2], "yaw": -3}])";
  expect_exact(
      std::string(
          R"({"name": "w", "duration_s": 6, "reference": {"type": "waypoints", "interpolate": "hold", )") +
      pts + "}}");
  expect_exact(
      std::string(
          R"({"name": "w", "duration_s": 6, "reference": {"type": "waypoints", "interpolate": "linear", )") +
      pts + "}}");
}

TEST(TrajectoryPlan, AttitudeSticksHeldAndLinear) {
  const char* pts =
      R"("points": [{"t_s": 0, "altitude": 1}, {"t_s": 1.07, "altitude": 1.5, "roll": 0.2, "pitch": -0.1, "yaw": 0.4},
      {"t_s": 3, "altitude": 1.2, "roll": -0.3, "pitch": 0.3, "yaw": -0.4}])";
  for (const char* mode : {"hold", "linear"}) {
    SCOPED_TRACE(mode);
    expect_exact(
        std::string(
            R"({"name": "a", "duration_s": 5, "reference": {"type": "attitude", "interpolate": ")") +
        mode + "\", " + pts + "}}");
  }
}

TEST(TrajectoryPlan, FigureEightLoopsOnePeriodWithinATenthOfAMillimetre) {
  const Scenario s = nmpcm::sim::parse_scenario(
      R"({"name": "f", "duration_s": 25, "reference": {"type": "figure8", "center": [1, -1, 2],
          "amplitude_m": [3, 1.5], "period_s": 7.3, "start_s": 0.75, "yaw": 0.2}})",
      "inline");
  const TrajectoryPlan plan = nmpcm::sim::trajectory_plan(s);
  EXPECT_EQ(plan.loop_from, 1);  // the hold before start_s, then one period
  EXPECT_LE(plan.segments.size(), 32u);
  EXPECT_LE(plan.max_fit_error_m, nmpcm::sim::kTrajectoryFitTolerance_m);
  uint64_t period = 0;
  for (size_t i = 1; i < plan.segments.size(); ++i) period += plan.segments[i].duration_us;
  EXPECT_EQ(period, 7300000u);
  const Worst w = check_against_scenario(s);  // three laps and more through the loop
  EXPECT_LE(w.pos_m, 2e-4);
}

// The duration [us] of the looped part of plan, which must loop and fit the firmware's 32
// segments (0 if it does not loop).
uint64_t looped_lap_us(const TrajectoryPlan& plan) {
  EXPECT_NE(plan.loop_from, nmpcm::protocol::kNoLoop);
  EXPECT_LE(plan.segments.size(), 32u);
  if (plan.loop_from == nmpcm::protocol::kNoLoop) return 0;
  uint64_t lap = 0;
  for (size_t i = plan.loop_from; i < plan.segments.size(); ++i)
    lap += plan.segments[i].duration_us;
  return lap;
}

TEST(TrajectoryPlan, CircleLoopsOneLapAfterItsYawTurn) {
  // 20 laps of 3 s: fitted over the whole run it needed about 160 segments (the firmware
  // holds 32); looped, the yaw turn's lap and one lap.
  const Scenario s = nmpcm::sim::parse_scenario(
      R"({"name": "c", "duration_s": 60, "reference": {"type": "helix", "center": [1, -1, 2],
          "radius_m": 2, "period_s": 3, "start_s": 0.5, "yaw": 0.3, "yaw_end": 1.2,
          "yaw_turn_s": 2.5}})",
      "inline");
  const TrajectoryPlan plan = nmpcm::sim::trajectory_plan(s);
  EXPECT_EQ(looped_lap_us(plan), 3000000u);
  const Worst w = check_against_scenario(s);  // every stage time of all 20 laps
  EXPECT_LE(w.pos_m, 1e-3);
  EXPECT_LE(w.yaw_rad, 1e-3);
  for (float o : plan.loop_offset) EXPECT_EQ(o, 0.0f);
}

// A climbing (or descending) helix of 20 laps: fitted over the whole run it needed about
// 160 segments and was refused; now its yaw turn, one lap looped, and the climb per lap as
// the loop offset, within a millimetre of the scenario at every stage time of every lap.
TEST(TrajectoryPlan, ClimbingHelixLoopsOneLapClimbingItsOffsetPerLap) {
  for (const char* climb : {"0.15", "-0.07"}) {
    SCOPED_TRACE(climb);
    const Scenario s = nmpcm::sim::parse_scenario(
        std::string(R"({"name": "h", "duration_s": 80, "reference": {"type": "helix",
          "center": [1, -1, 4], "radius_m": 2, "period_s": 4, "start_s": 0.5, "yaw": 0.3,
          "yaw_end": 1.2, "yaw_turn_s": 2.5, "climb_mps": )") +
            climb + "}}",
        "inline");
    const TrajectoryPlan plan = nmpcm::sim::trajectory_plan(s);
    EXPECT_EQ(looped_lap_us(plan), 4000000u);
    EXPECT_EQ(plan.loop_offset[0], 0.0f);
    EXPECT_EQ(plan.loop_offset[1], 0.0f);
    EXPECT_EQ(plan.loop_offset[2], static_cast<float>(4.0 * std::stod(climb)));
    EXPECT_EQ(plan.loop_offset[3], 0.0f);
    const Worst w = check_against_scenario(s);
    EXPECT_LE(w.pos_m, 1e-3);
    EXPECT_LE(w.yaw_rad, 1e-3);
  }
}

// Ten minutes of a climbing helix (150 laps of 4 s, 0.37 m a lap up to 56 m): the float
// table's laps are counted, not summed, so at every stage time its position is the double
// evaluation of the same coefficients within the float rounding of the result (and the
// scenario within a millimetre), whichever order the times come in.
TEST(TrajectoryPlan, LoopOffsetStaysExactInFloatOverATenMinuteFlight) {
  const Scenario s = nmpcm::sim::parse_scenario(
      R"({"name": "long", "duration_s": 600, "reference": {"type": "helix",
          "center": [0, 0, 1], "radius_m": 1.5, "period_s": 4, "climb_mps": 0.0925}})",
      "inline");
  const TrajectoryPlan plan = nmpcm::sim::trajectory_plan(s);
  ASSERT_NE(plan.loop_from, nmpcm::protocol::kNoLoop);
  auto table = mcu_table(plan);
  nmpcm::sim::PlanEvaluator host(plan);
  nmpcm::core::TrajCursor cur;
  double worst_z_ulps = 0, worst_xy = 0, worst_scenario = 0;
  for (int64_t t = 0; t <= 600000000; t += 9973) {
    const auto f = table->at(t, &cur);
    const auto d = host.at(t);
    const auto ref = s.reference_at(static_cast<double>(t) * 1e-6);
    const double ulp = std::nextafter(f.pos_W[2], 1e9f) - f.pos_W[2];
    worst_z_ulps = std::max(worst_z_ulps, std::fabs(f.pos_W[2] - d.pos_W[2]) / ulp);
    for (int i = 0; i < 3; ++i) {
      if (i < 2) worst_xy = std::max(worst_xy, std::fabs(f.pos_W[i] - d.pos_W[i]));
      worst_scenario = std::max(worst_scenario, std::fabs(f.pos_W[i] - ref.pos_W_m[i]));
    }
  }
  EXPECT_GT(table->at(600000000, &cur).pos_W[2], 56.0f);  // 150 laps up
  EXPECT_LE(worst_z_ulps, 2.0);
  EXPECT_LE(worst_xy, 2e-6);
  EXPECT_LE(worst_scenario, 1e-3);
  // Backwards and jumping (a stale cursor a lap or many ahead): the same points as a fresh
  // cursor gives.
  for (int64_t t : {599999999ll, 7ll, 123456789ll, 4000000ll, 3999999ll, 600000000ll, 0ll}) {
    nmpcm::core::TrajCursor fresh;
    const auto a = table->at(t, &cur);
    const auto b = table->at(t, &fresh);
    EXPECT_EQ(a.pos_W[2], b.pos_W[2]) << t;
    EXPECT_NEAR(a.pos_W[2], s.reference_at(static_cast<double>(t) * 1e-6).pos_W_m[2], 1e-3) << t;
  }
}

// The base scenarios of the envelope-random campaign (sim/campaigns/envelope/, beside the
// scenario directory): each fits the firmware's 32 segments, so every run arms.
TEST(TrajectoryPlan, EnvelopeCampaignScenariosFitTheFirmwaresTable) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(nmpcm::sim::scenario_dir()) / ".." / "campaigns" / "envelope";
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().extension() != ".json") continue;
    SCOPED_TRACE(e.path().string());
    const Scenario s = nmpcm::sim::load_scenario(e.path().string());
    EXPECT_LE(nmpcm::sim::trajectory_plan(s, 32).segments.size(), 32u);
    ++n;
  }
  EXPECT_GE(n, 12);
}

TEST(TrajectoryPlan, PolynomialIsItsOwnQuinticsAndSmooth) {
  const Scenario s = nmpcm::sim::load_scenario("polynomial");
  const TrajectoryPlan plan = nmpcm::sim::trajectory_plan(s);
  // A hold until the first point, four quintics, the last point held.
  ASSERT_EQ(plan.segments.size(), 6u);
  EXPECT_EQ(plan.segments[0].flags & nmpcm::protocol::kSegmentSmooth, 0);
  for (int i = 1; i <= 4; ++i)
    EXPECT_NE(plan.segments[i].flags & nmpcm::protocol::kSegmentSmooth, 0);
  const Worst w = check_against_scenario(s);
  EXPECT_LE(w.pos_m, 1e-4);
  EXPECT_LE(w.yaw_rad, 1e-4);
  // The velocity a point gives is the evaluated slope there (t = 4 s: 0.5, 0.8, 0).
  nmpcm::sim::PlanEvaluator ev(plan);
  const auto r = ev.at(4000000);
  EXPECT_NEAR(r.vel_W[0], 0.5, 1e-5);
  EXPECT_NEAR(r.vel_W[1], 0.8, 1e-5);
  EXPECT_NEAR(r.yaw_rate, 0.2, 1e-5);
  EXPECT_NEAR(r.acc_W[2], 0.0, 1e-4);
}

TEST(TrajectoryPlan, PolynomialPointsMustStrictlyIncreaseAndKeysAreChecked) {
  auto error_of = [](const std::string& pts) {
    try {
      nmpcm::sim::parse_scenario(
          R"({"name": "p", "duration_s": 5, "reference": {"type": "polynomial", "points": [)" +
              pts + "]}}",
          "bad.json");
    } catch (const nmpcm::sim::ScenarioError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error_of(R"({"t_s": 1, "position": [0, 0, 1]}, {"t_s": 1, "position": [1, 0, 1]})")
                .find("reference.points[1].t_s"),
            std::string::npos);
  EXPECT_NE(error_of(R"({"t_s": 1, "position": [0, 0, 1], "velocity": [1, 2]})")
                .find("reference.points[0].velocity"),
            std::string::npos);
  EXPECT_NE(error_of(R"({"t_s": 1, "position": [0, 0, 1], "jerk": [0, 0, 0]})").find("unknown key"),
            std::string::npos);
  EXPECT_EQ(error_of(R"({"t_s": 1, "position": [0, 0, 1], "yaw_rate": 0.5})"), "");
}

TEST(TrajectoryPlan, QuinticHermiteTakesItsEndConditions) {
  double c[6];
  const double h = 1.7;
  nmpcm::sim::quintic_hermite(0.3, -1.0, 2.0, 4.0, 0.5, -3.0, h, c);
  auto p = [&](double t) {
    return c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))));
  };
  auto v = [&](double t) {
    return c[1] + t * (2 * c[2] + t * (3 * c[3] + t * (4 * c[4] + t * 5 * c[5])));
  };
  auto a = [&](double t) { return 2 * c[2] + t * (6 * c[3] + t * (12 * c[4] + t * 20 * c[5])); };
  EXPECT_NEAR(p(0), 0.3, 1e-12);
  EXPECT_NEAR(v(0), -1.0, 1e-12);
  EXPECT_NEAR(a(0), 2.0, 1e-12);
  EXPECT_NEAR(p(h), 4.0, 1e-9);
  EXPECT_NEAR(v(h), 0.5, 1e-9);
  EXPECT_NEAR(a(h), -3.0, 1e-9);
}

TEST(TrajectoryPlan, RefusesMoreSegmentsThanTheTableHolds) {
  const Scenario s = nmpcm::sim::parse_scenario(
      R"({"name": "fast", "duration_s": 10, "reference": {"type": "figure8", "center": [0, 0, 2],
          "amplitude_m": [4, 2], "period_s": 5}})",
      "inline");
  try {
    nmpcm::sim::trajectory_plan(s, 8);
    FAIL() << "expected a ScenarioError";
  } catch (const nmpcm::sim::ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("segments per period"), std::string::npos) << e.what();
  }
  const Scenario wp = nmpcm::sim::parse_scenario(
      R"({"name": "wp", "duration_s": 10, "reference": {"type": "waypoints", "points": [
          {"t_s": 1, "position": [0, 0, 1]}, {"t_s": 2, "position": [1, 0, 1]}, {"t_s": 3, "position": [2, 0, 1]}]}})",
      "inline");
  EXPECT_THROW(nmpcm::sim::trajectory_plan(wp, 3), nmpcm::sim::ScenarioError);
  EXPECT_EQ(nmpcm::sim::trajectory_plan(wp, 4).segments.size(), 4u);
}

// A helix climbing more than the MCU's 100 m per lap: refused before any upload, naming it.
TEST(TrajectoryPlan, RefusesAClimbPerLapBeyondTheMcusBound) {
  auto plan_of = [](const char* climb) {
    return nmpcm::sim::trajectory_plan(nmpcm::sim::parse_scenario(
        std::string(R"({"name": "up", "duration_s": 30, "reference": {"type": "helix",
          "center": [0, 0, 1], "radius_m": 2, "period_s": 10, "climb_mps": )") +
            climb + "}}",
        "inline"));
  };
  EXPECT_EQ(plan_of("-10").loop_offset[2], -100.0f);  // at the bound: taken
  try {
    plan_of("10.5");
    FAIL() << "expected a ScenarioError";
  } catch (const nmpcm::sim::ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("m per lap"), std::string::npos) << e.what();
  }
}

TEST(TrajectoryPlan, UploadCrcCoversTheSegmentsWithTheirId) {
  const Scenario s = nmpcm::sim::load_scenario("figure8");
  const TrajectoryPlan plan = nmpcm::sim::trajectory_plan(s);
  const auto a = nmpcm::sim::upload_messages(plan, 7);
  const auto b = nmpcm::sim::upload_messages(plan, 8);
  EXPECT_EQ(a.begin.segment_count, plan.segments.size());
  EXPECT_EQ(a.begin.loop_from, plan.loop_from);
  for (const auto& seg : a.segments) EXPECT_EQ(seg.trajectory_id, 7u);
  EXPECT_NE(a.begin.segments_crc, b.begin.segments_crc);
}

TEST(FirstUsAtOrAfter, MatchesTheTickComparison) {
  for (double t : {0.0, 1e-7, 0.3, 1.0, 1.0000004, 2.675, 1234.5678912}) {
    const uint64_t u = nmpcm::sim::first_us_at_or_after(t);
    EXPECT_GE(static_cast<double>(u) * 1e-6, t);
    if (u > 0) {
      EXPECT_LT(static_cast<double>(u - 1) * 1e-6, t);
    }
  }
}

}  // namespace
