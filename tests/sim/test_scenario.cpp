// Scenario files: every shipped file loads and validates, the named scenarios
// say what the issue asks, and bad files fail with the offending key named.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "nmpcm/sim/scenario.hpp"

namespace {

using nmpcm::sim::parse_scenario;
using nmpcm::sim::Scenario;
using nmpcm::sim::ScenarioError;

// The what() of the ScenarioError that parsing `text` throws ("" if none).
std::string error_of(const std::string& text) {
  try {
    parse_scenario(text, "bad.json");
  } catch (const ScenarioError& e) {
    return e.what();
  }
  return "";
}

const char* kMinimal = R"({"name": "m", "duration_s": 5})";

TEST(Scenario, ListsTheShippedScenarios) {
  const auto names = nmpcm::sim::list_scenarios();
  for (const char* n : {"paper-step", "hover", "figure8", "attitude-steps", "wind-gust"})
    EXPECT_NE(std::find(names.begin(), names.end(), n), names.end()) << n;
  EXPECT_TRUE(std::is_sorted(names.begin(), names.end()));
}

TEST(Scenario, EveryFileLoadsAndValidates) {
  for (const std::string& n : nmpcm::sim::list_scenarios()) {
    SCOPED_TRACE(n);
    Scenario s;
    ASSERT_NO_THROW(s = nmpcm::sim::load_scenario(n));
    EXPECT_EQ(s.name, n);  // the file's name matches its "name"
    EXPECT_FALSE(s.description.empty());
    EXPECT_GT(s.duration_s, 0);
    EXPECT_DOUBLE_EQ(s.physics_dt_s, 0.001);  // 1 kHz physics
    const double ratio = s.control_period_s / s.physics_dt_s;
    EXPECT_NEAR(ratio, std::round(ratio), 1e-9);
    // Same scenario by path.
    const Scenario by_path =
        nmpcm::sim::load_scenario(nmpcm::sim::scenario_dir() + "/" + n + ".json");
    EXPECT_EQ(by_path.source_json, s.source_json);
    // The reference is finite over the whole run.
    for (double t = 0; t <= s.duration_s; t += 0.1) {
      const auto r = s.reference_at(t);
      for (double v :
           {r.pos_W_m[0], r.pos_W_m[1], r.pos_W_m[2], r.yaw_rad, r.att_rad[0], r.att_rad[1]})
        ASSERT_TRUE(std::isfinite(v)) << "t = " << t;
    }
  }
}

TEST(Scenario, PaperStepIsThePapersExperiment) {
  const Scenario s = nmpcm::sim::load_scenario("paper-step");
  EXPECT_DOUBLE_EQ(s.duration_s, 20);
  EXPECT_DOUBLE_EQ(s.initial_state[0], 0);
  EXPECT_DOUBLE_EQ(s.initial_state[1], 0);
  EXPECT_DOUBLE_EQ(s.initial_state[2], 0.15);
  const auto r = s.reference_at(1.0);
  EXPECT_EQ(r.mode, nmpcm::protocol::RefMode::kPosition);
  EXPECT_DOUBLE_EQ(r.pos_W_m[0], 5);
  EXPECT_DOUBLE_EQ(r.pos_W_m[1], 5);
  EXPECT_DOUBLE_EQ(r.pos_W_m[2], 5);
  EXPECT_DOUBLE_EQ(r.yaw_rad, 0);
  EXPECT_DOUBLE_EQ(s.motor.time_constant_s, 0);  // the paper's ideal motors
}

TEST(Scenario, AttitudeStepsGiveStickLikeAttitudeReferences) {
  const Scenario s = nmpcm::sim::load_scenario("attitude-steps");
  EXPECT_EQ(s.reference_at(0).mode, nmpcm::protocol::RefMode::kAttitude);
  EXPECT_DOUBLE_EQ(s.reference_at(1.0).att_rad[0], 0);
  EXPECT_DOUBLE_EQ(s.reference_at(2.5).att_rad[0], 0.1);  // held, not interpolated
  EXPECT_DOUBLE_EQ(s.reference_at(5.0).att_rad[0], -0.1);
  EXPECT_DOUBLE_EQ(s.reference_at(9.0).att_rad[1], 0.1);
  EXPECT_DOUBLE_EQ(s.reference_at(15.0).yaw_rad, 0.5);
  EXPECT_DOUBLE_EQ(s.reference_at(5.0).pos_W_m[2], 1.0);  // altitude
}

TEST(Scenario, Figure8AndWindGust) {
  const Scenario f = nmpcm::sim::load_scenario("figure8");
  const auto a = f.reference_at(2.5);  // quarter period: x at +amplitude, y back at centre
  EXPECT_NEAR(a.pos_W_m[0], f.reference.center_W_m[0] + f.reference.amplitude_m[0], 1e-12);
  EXPECT_NEAR(a.pos_W_m[1], f.reference.center_W_m[1], 1e-12);
  const Scenario w = nmpcm::sim::load_scenario("wind-gust");
  EXPECT_GT(std::fabs(w.disturbances.wind_W_N[0]), 0);
  EXPECT_FALSE(w.disturbances.gusts.empty());
}

// helix-yaw: r = 2 m around (0, 0) from (2, 0, 1), 10 s a lap, 0.1 m/s up, yaw 0 -> pi/2
// over the first lap (half-cosine), then held; the fast figure eight reaches 3 m/s.
TEST(Scenario, HelixAndFastFigure8) {
  const Scenario h = nmpcm::sim::load_scenario("helix-yaw");
  const auto a = h.reference_at(0.0);
  EXPECT_NEAR(a.pos_W_m[0], 2.0, 1e-12);
  EXPECT_NEAR(a.pos_W_m[1], 0.0, 1e-12);
  EXPECT_NEAR(a.pos_W_m[2], 1.0, 1e-12);
  EXPECT_NEAR(a.yaw_rad, 0.0, 1e-12);
  const auto q =
      h.reference_at(2.5);  // a quarter lap: at (0, 2), 0.25 m up, yaw pi/4 * (1 - 1/sqrt2)
  EXPECT_NEAR(q.pos_W_m[0], 0.0, 1e-12);
  EXPECT_NEAR(q.pos_W_m[1], 2.0, 1e-12);
  EXPECT_NEAR(q.pos_W_m[2], 1.25, 1e-12);
  EXPECT_NEAR(q.yaw_rad, M_PI / 4 * (1 - std::sqrt(0.5)), 1e-12);
  EXPECT_NEAR(h.reference_at(5.0).yaw_rad, M_PI / 4, 1e-12);
  EXPECT_NEAR(h.reference_at(15.0).yaw_rad, M_PI / 2, 1e-12);
  const Scenario f = nmpcm::sim::load_scenario("figure8-fast");
  const auto p0 = f.reference_at(0.0), p1 = f.reference_at(0.001);
  EXPECT_GE(std::hypot(p1.pos_W_m[0] - p0.pos_W_m[0], p1.pos_W_m[1] - p0.pos_W_m[1]) / 0.001, 3.0);
  EXPECT_NE(error_of(R"({"name": "m", "duration_s": 5, "reference": {"type": "helix",
                        "center": [0, 0, 1], "period_s": 10}})")
                .find("radius_m"),
            std::string::npos);
}

TEST(Scenario, DefaultsAndBothPhysicsKeys) {
  const Scenario s = parse_scenario(kMinimal, "min.json");
  EXPECT_EQ(s.seed, 1u);
  EXPECT_DOUBLE_EQ(s.physics_dt_s, 0.001);
  const Scenario r = parse_scenario(R"({"name": "m", "duration_s": 5, "physics_rate_hz": 2000,
                                        "control_period_s": 0.01})",
                                    "r.json");
  EXPECT_DOUBLE_EQ(r.physics_dt_s, 0.0005);
  EXPECT_NE(
      error_of(R"({"name": "m", "duration_s": 5, "physics_rate_hz": 2000, "physics_dt_s": 0.001})")
          .find("physics_dt_s"),
      std::string::npos);
}

TEST(Scenario, ScoringWindowIsOptionalAndRead) {
  const Scenario d = parse_scenario(kMinimal, "min.json");
  EXPECT_TRUE(std::isnan(d.scoring.start_s));
  EXPECT_TRUE(std::isnan(d.scoring.end_s));
  const Scenario s = parse_scenario(
      R"({"name": "m", "duration_s": 5, "scoring": {"start_s": 2, "end_s": 4.5}})", "s.json");
  EXPECT_DOUBLE_EQ(s.scoring.start_s, 2.0);
  EXPECT_DOUBLE_EQ(s.scoring.end_s, 4.5);
  const Scenario e =
      parse_scenario(R"({"name": "m", "duration_s": 5, "scoring": {"end_s": 5}})", "e.json");
  EXPECT_TRUE(std::isnan(e.scoring.start_s));
  EXPECT_DOUBLE_EQ(e.scoring.end_s, 5.0);
}

TEST(Scenario, BadFilesNameTheField) {
  struct Case {
    const char* json;
    const char* key;
  } cases[] = {
      {R"({"duration_s": 5})", "'name'"},
      {R"({"name": "m"})", "'duration_s'"},
      {R"({"name": "m", "duration_s": -1})", "'duration_s'"},
      {R"({"name": "m", "duration_s": "long"})", "'duration_s'"},
      {R"({"name": "m", "duration_s": 5, "sensors": {"imu": {"rate_hzz": 100}}})",
       "'sensors.imu.rate_hzz'"},
      {R"({"name": "m", "duration_s": 5, "sensors": {"imu": {"rate_hz": 0}}})",
       "'sensors.imu.rate_hz'"},
      {R"({"name": "m", "duration_s": 5, "sensors": {"range": {"min_m": 3, "max_m": 2}}})",
       "'sensors.range.max_m'"},
      {R"({"name": "m", "duration_s": 5, "reference": {"type": "spiral"}})", "'reference.type'"},
      {R"({"name": "m", "duration_s": 5, "reference": {"type": "step"}})", "'reference.position'"},
      {R"({"name": "m", "duration_s": 5, "reference": {"type": "step", "position": [1, 2]}})",
       "'reference.position'"},
      {R"({"name": "m", "duration_s": 5, "reference": {"type": "waypoints", "points": [
          {"t_s": 1, "position": [0, 0, 1]}, {"t_s": 0.5, "position": [0, 0, 1]}]}})",
       "'reference.points[1].t_s'"},
      {R"({"name": "m", "duration_s": 5, "disturbances": {"gusts": [{"t_s": 1, "duration_s": 1}]}})",
       "'disturbances.gusts[0].force_N'"},
      {R"({"name": "m", "duration_s": 5, "disturbances": {"weak_rotor": {"index": 4, "thrust_scale": 0.5}}})",
       "'disturbances.weak_rotor.index'"},
      {R"({"name": "m", "duration_s": 5, "faults": [{"target": "lidar", "kind": "stuck"}]})",
       "'faults[0].target'"},
      {R"({"name": "m", "duration_s": 5, "faults": [{"target": "imu", "kind": "thrust_loss"}]})",
       "'faults[0].kind'"},
      {R"({"name": "m", "duration_s": 5, "control_period_s": 0.0215})", "'control_period_s'"},
      {R"({"name": "m", "duration_s": 5, "estimator": "magic"})", "'estimator'"},
      {R"({"name": "m", "duration_s": 5, "seed": -3})", "'seed'"},
      {R"({"name": "m", "duration_s": 5, "initial_state": {"position": [0, 0]}})",
       "'initial_state.position'"},
      {R"({"name": "m", "duration_s": 5, "motor": {"min_radps": 500, "max_radps": 400}})",
       "'motor.max_radps'"},
      {R"({"name": "m", "duration_s": 5, "scoring": {"start": 1}})", "'scoring.start'"},
      {R"({"name": "m", "duration_s": 5, "scoring": {"start_s": "late"}})", "'scoring.start_s'"},
      {R"({"name": "m", "duration_s": 5, "scoring": {"start_s": -1}})", "'scoring.start_s'"},
      {R"({"name": "m", "duration_s": 5, "scoring": {"start_s": 5}})", "'scoring.start_s'"},
      {R"({"name": "m", "duration_s": 5, "scoring": {"end_s": 6}})", "'scoring.end_s'"},
      {R"({"name": "m", "duration_s": 5, "scoring": {"start_s": 2, "end_s": 2}})",
       "'scoring.end_s'"},
      {R"({"name": "m", "duration_s": 5, "scoring": {"end_s": 0}})", "'scoring.end_s'"},
      {R"({"name": "m", "duration_s": 5, "scoring": [1, 2]})", "'scoring'"},
  };
  for (const Case& c : cases) {
    const std::string err = error_of(c.json);
    ASSERT_FALSE(err.empty()) << "accepted: " << c.json;
    EXPECT_NE(err.find(c.key), std::string::npos) << err;
    EXPECT_NE(err.find("bad.json"), std::string::npos) << err;
  }
  EXPECT_NE(error_of("{\"name\": ").find("not valid JSON"), std::string::npos);
}

TEST(Scenario, ReferencePathForDrawing) {
  const auto step = nmpcm::sim::reference_path(nmpcm::sim::load_scenario("paper-step"));
  ASSERT_EQ(step.size(), 2u);  // start, target
  EXPECT_EQ(step[0], (std::array<double, 3>{0, 0, 0.15}));
  EXPECT_EQ(step[1], (std::array<double, 3>{5, 5, 5}));
  const Scenario f8 = nmpcm::sim::load_scenario("figure8");
  const auto loop = nmpcm::sim::reference_path(f8, 0.1);
  EXPECT_EQ(loop.size(), 201u);  // 20 s every 0.1 s, both ends
  for (const auto& p : loop) EXPECT_DOUBLE_EQ(p[2], 1.5);
  EXPECT_TRUE(nmpcm::sim::reference_path(nmpcm::sim::load_scenario("attitude-steps")).empty());
}

TEST(Scenario, UnknownNameListsTheKnownOnes) {
  try {
    nmpcm::sim::load_scenario("no-such-scenario");
    FAIL() << "no exception";
  } catch (const ScenarioError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("no-such-scenario"), std::string::npos);
    EXPECT_NE(what.find("paper-step"), std::string::npos);
  }
}

}  // namespace
