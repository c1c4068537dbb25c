// Unit tests of the real-time helpers (host/rig realtime.hpp): the control-rate
// override of a scenario.
#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "nmpcm/rig/realtime.hpp"
#include "nmpcm/sim/scenario.hpp"

using namespace nmpcm::rig;

TEST(ControlRate, SetsThePeriodAndRaisesTheFastSensorsOnly) {
  const std::string src = nmpcm::sim::load_scenario("paper-step").source_json;
  const std::string out = scenario_with_control_rate(src, 1000.0);
  const nmpcm::sim::Scenario sc = nmpcm::sim::parse_scenario(out, "test");
  EXPECT_DOUBLE_EQ(sc.control_period_s, 0.001);
  const nlohmann::json j = nlohmann::json::parse(out);
  EXPECT_DOUBLE_EQ(j["sensors"]["imu"]["rate_hz"].get<double>(), 1000.0);    // was 500
  EXPECT_DOUBLE_EQ(j["sensors"]["truth"]["rate_hz"].get<double>(), 1000.0);  // was 50
  const nlohmann::json in = nlohmann::json::parse(src);
  EXPECT_EQ(j["sensors"]["flow"], in["sensors"]["flow"]);  // physical rates kept
  EXPECT_EQ(j["sensors"]["range"], in["sensors"]["range"]);
  EXPECT_EQ(j["reference"], in["reference"]);

  // A slower rate never lowers a sensor's rate.
  const nlohmann::json slow = nlohmann::json::parse(scenario_with_control_rate(src, 100.0));
  EXPECT_DOUBLE_EQ(slow["control_period_s"].get<double>(), 0.01);
  EXPECT_DOUBLE_EQ(slow["sensors"]["imu"]["rate_hz"].get<double>(), 500.0);
  EXPECT_DOUBLE_EQ(slow["sensors"]["truth"]["rate_hz"].get<double>(), 100.0);
}

TEST(ControlRate, RefusesRatesThatAreNotWholePhysicsSteps) {
  const std::string src = nmpcm::sim::load_scenario("hover").source_json;
  EXPECT_THROW(scenario_with_control_rate(src, 0.0), std::invalid_argument);
  EXPECT_THROW(scenario_with_control_rate(src, 2000.0), std::invalid_argument);  // faster than the physics
  try {
    scenario_with_control_rate(src, 300.0);  // 1000 / 300 steps
    FAIL() << "300 Hz accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("physics rate"), std::string::npos) << e.what();
  }
}
