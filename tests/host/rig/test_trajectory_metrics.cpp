// Figures for every reference in the rig's report (docs/rig.md, "Metrics"): a
// figure-eight run is scored as a trajectory with a non-zero, plausible RMSE
// that the log's own truth confirms, replay --report reproduces every figure,
// a scenario's scoring window is honoured, attitude references are scored on
// their angles.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "nmpcm/rig/report.hpp"
#include "nmpcm/rig/session.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;

namespace {

nlohmann::json saved_report(const SessionResult& r) {
  std::ifstream f(r.out_dir + "/report.json");
  return nlohmann::json::parse(f);
}

// RMSE of |p - p_ref| over the truth samples with start_s <= t <= end_s, straight from the log.
double rmse_from_log(const RunLog& log, double start_s, double end_s, size_t* count) {
  double sum2 = 0.0;
  size_t n = 0;
  for (const auto& tr : log.truth) {
    const double t = static_cast<double>(tr.utime) * 1e-6;
    if (t < start_s - 1e-9 || t > end_s + 1e-9) continue;
    double e2 = 0.0;
    for (int i = 0; i < 3; ++i)
      e2 += (tr.state[i] - tr.ref_pos_W_m[i]) * (tr.state[i] - tr.ref_pos_W_m[i]);
    sum2 += e2;
    ++n;
  }
  *count = n;
  return std::sqrt(sum2 / static_cast<double>(n));
}

// RMSE of |p(0) - p_ref(t)| over t >= start_s: the error of a vehicle that never moved.
double rmse_standing_still(const RunLog& log, double start_s) {
  const double* p0 = log.truth.front().state;
  double sum2 = 0.0;
  size_t n = 0;
  for (const auto& tr : log.truth) {
    if (static_cast<double>(tr.utime) * 1e-6 < start_s - 1e-9) continue;
    for (int i = 0; i < 3; ++i) sum2 += (p0[i] - tr.ref_pos_W_m[i]) * (p0[i] - tr.ref_pos_W_m[i]);
    ++n;
  }
  return std::sqrt(sum2 / static_cast<double>(n));
}

}  // namespace

TEST(TrajectoryMetrics, Figure8RunHasAPlausibleRmseThatReplayReproduces) {
  SessionOptions o;
  o.scenario = "figure8";  // the shipped scenario, cut to 4 s
  o.duration_s = 4.0;
  o.controller = ControllerChoice::parse("nmpc-pid");
  o.virtual_cycles = true;
  o.out_dir = scratch_dir("figure8");
  const SessionResult r = run_session(o);
  const nlohmann::json& j = r.report;

  ASSERT_TRUE(j["ok"].get<bool>());
  EXPECT_EQ(j["metric_set"], "trajectory");
  // The reference moves from the first tick on: the window starts there and runs to the end.
  EXPECT_EQ(j["scoring"]["start_source"], "first reference change");
  EXPECT_DOUBLE_EQ(j["scoring"]["start_s"].get<double>(), 0.02);
  const double end_s = j["scoring"]["end_s"].get<double>();
  EXPECT_NEAR(end_s, 4.0, 0.021);

  // Non-zero and plausible: the vehicle trails the moving reference (the setpoint
  // controllers of today lag it by about a metre, issue 15), but it follows: it does
  // better than a vehicle that stayed where it started.
  const RunLog log = read_log(r.log_path);
  const double rmse = j["tracking"]["rmse_m"].get<double>();
  EXPECT_GT(rmse, 0.005);
  EXPECT_LT(rmse, 0.9 * rmse_standing_still(log, 0.02));
  EXPECT_LE(rmse, j["tracking"]["max_m"].get<double>());
  EXPECT_LE(j["tracking"]["p95_m"].get<double>(), j["tracking"]["max_m"].get<double>());
  EXPECT_GT(j["tracking"]["axes"]["x"]["rmse_m"].get<double>(), 0.0);
  EXPECT_EQ(j["rmse_m"], j["tracking"]["rmse_m"]);
  EXPECT_EQ(j["max_error_m"], j["tracking"]["max_m"]);
  EXPECT_EQ(j["input_violations"], j["constraints"]["input_violations"]);
  // The step figures do not exist for a moving reference.
  EXPECT_TRUE(j["tracking"]["ise"].is_null());
  EXPECT_TRUE(j["tracking"]["settling_time_s"].is_null());
  EXPECT_TRUE(j["attitude"].is_null());
  // Yaw is held at 0 while the vehicle turns nothing: small, but a real figure.
  EXPECT_LT(j["yaw"]["max_rad"].get<double>(), 0.1);
  // Flying a figure eight costs effort beyond hover.
  EXPECT_GT(j["effort"]["u1"].get<double>(), 0.0);
  EXPECT_GT(j["effort"]["total"].get<double>(), j["effort"]["u1"].get<double>());

  // The same RMSE from the log's truth, without the metric functions.
  size_t n = 0;
  EXPECT_NEAR(rmse_from_log(log, 0.02, end_s, &n), rmse, 1e-12);
  EXPECT_EQ(j["scoring"]["samples"].get<size_t>(), n);

  // replay --report: every figure from the log alone, equal to the run's report.json.
  const nlohmann::json saved = saved_report(r);
  EXPECT_EQ(saved, j);
  const nlohmann::json again = compute_report(log);
  EXPECT_EQ(again, saved) << nlohmann::json::diff(saved, again).dump(2);
#ifdef NMPCM_RIG_EXE
  // The command itself: exit status 0 and its own verdict, written to a fresh folder too.
  const std::string out = scratch_dir("replayed"), txt = out + "/stdout.txt";
  const std::string cmd = std::string(NMPCM_RIG_EXE) + " replay '" + r.out_dir +
                          "' --report --out '" + out + "' > '" + txt + "' 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::stringstream printed;
  printed << std::ifstream(txt).rdbuf();
  EXPECT_NE(printed.str().find("every figure equals"), std::string::npos) << printed.str();
  std::ifstream rf(out + "/report.json");
  EXPECT_EQ(nlohmann::json::parse(rf)["tracking"]["rmse_m"], saved["tracking"]["rmse_m"]);
#endif
}

TEST(TrajectoryMetrics, TheScenariosScoringWindowIsUsed) {
  SessionOptions o;
  o.scenario = "scored-step";
  o.scenario_json = step_scenario(o.scenario, 3.0, 1.0, 0.0, 1.0, 1.0,
                                  R"(, "scoring": {"start_s": 1.0, "end_s": 2.5})");
  o.controller = ControllerChoice::parse("pid");
  o.virtual_cycles = true;
  o.out_dir = scratch_dir("scored");
  const SessionResult r = run_session(o);
  const nlohmann::json& j = r.report;
  EXPECT_EQ(j["metric_set"], "step");
  EXPECT_EQ(j["scoring"]["start_source"], "scenario");
  EXPECT_DOUBLE_EQ(j["scoring"]["start_s"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(j["scoring"]["end_s"].get<double>(), 2.5);
  EXPECT_EQ(j["scoring"]["samples"].get<int>(), 76);  // 1.00, 1.02, ..., 2.50
  size_t n = 0;
  EXPECT_NEAR(rmse_from_log(read_log(r.log_path), 1.0, 2.5, &n), j["rmse_m"].get<double>(), 1e-12);
  // A step keeps its step-response figures beside the window's.
  EXPECT_TRUE(j["tracking"]["ise"].is_number());
  EXPECT_GT(j["tracking"]["ise"].get<double>(), 0.0);
  EXPECT_EQ(compute_report(read_log(r.log_path)), saved_report(r));
}

TEST(TrajectoryMetrics, AttitudeReferencesAreScoredOnTheirAngles) {
  SessionOptions o;
  o.scenario = "attitude-steps";  // roll 0.1 rad from 2 s
  o.duration_s = 3.0;
  o.controller = ControllerChoice::parse("nmpc-pid");
  o.virtual_cycles = true;
  o.out_dir = scratch_dir("attitude");
  const nlohmann::json j = run_session(o).report;
  EXPECT_EQ(j["metric_set"], "attitude");
  ASSERT_TRUE(j["attitude"].is_object());
  // The window opens with the roll step (0.1 rad at 2 s): the largest roll error is the
  // step itself; the vehicle then follows it, so the RMSE is well below the step.
  EXPECT_EQ(j["scoring"]["start_source"], "first reference change");
  EXPECT_DOUBLE_EQ(j["scoring"]["start_s"].get<double>(), 2.0);
  EXPECT_NEAR(j["attitude"]["roll"]["max_rad"].get<double>(), 0.1, 1e-9);
  const double roll_rmse = j["attitude"]["roll"]["rmse_rad"].get<double>();
  EXPECT_GT(roll_rmse, 0.005);
  EXPECT_LT(roll_rmse, 0.07);
  EXPECT_LT(j["attitude"]["roll"]["final_rad"].get<double>(), 0.02);
  EXPECT_EQ(j["attitude"]["yaw"], j["yaw"]);
  // x and y are not referenced in attitude mode.
  EXPECT_TRUE(j["tracking"]["axes"]["x"]["rmse_m"].is_null());
  EXPECT_TRUE(j["tracking"]["axes"]["z"]["rmse_m"].is_number());
}
