// `nmpcm-rig run` end to end on the emulated MCU: the run folder holds the log,
// report.json (the documented keys), report.md and manifest.json; the summary
// names the figures; export of that log gives the CSV a user plots.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "nmpcm/cli/cli.hpp"
#include "rig_test_util.hpp"

TEST(CliRun, RunWritesTheRunFolderAndPrintsTheSummary) {
  const std::string dir = nmpcm::rig::test::scratch_dir("run");
  const std::string scenario = dir + "/short-step.json";
  std::ofstream(scenario) << nmpcm::rig::test::step_scenario("short-step", 2.0, 0.5, 0, 1);
  std::ostringstream out, err;
  const int s = nmpcm::cli::run_cli(
      {"run", "--scenario", scenario, "--controller", "nmpc-pid", "--mcu", "emulated", "--mode",
       "lockstep", "--seed", "5", "--delay", "measured", "--out", dir + "/out"},
      out, err);
  ASSERT_EQ(s, 0) << err.str();
  for (const char* f : {"run.lcm", "report.json", "report.md", "manifest.json"})
    EXPECT_TRUE(std::filesystem::exists(dir + "/out/" + f)) << f;
  for (const char* word :
       {"ISE", "overshoot", "rise time", "settling time", "solve time p50", "p99", "report:"})
    EXPECT_NE(out.str().find(word), std::string::npos) << word << "\n" << out.str();
  std::ifstream jf(dir + "/out/report.json");
  const nlohmann::json r = nlohmann::json::parse(jf);
  for (const char* k :
       {"scenario", "controller", "mcu", "mode", "seed", "duration_s", "wall_s", "realtime_factor"})
    EXPECT_TRUE(r.contains(k)) << k;
  EXPECT_EQ(r["seed"].get<int>(), 5);
  EXPECT_EQ(r["delay"], "measured");
  EXPECT_EQ(r["scenario"], "short-step");
  for (const char* k :
       {"settling_time_s", "overshoot_pct", "iae", "ise", "itae", "itse", "u_max", "final_error_m"})
    EXPECT_TRUE(r["tracking"].contains(k)) << k;
  for (const char* a : {"x", "y", "z"}) EXPECT_TRUE(r["tracking"]["axes"].contains(a)) << a;
  EXPECT_EQ(r["tracking"]["u_max"].size(), 4u);
  EXPECT_TRUE(r["constraints"].contains("input_violations"));
  for (const char* k : {"p50", "p99", "max"}) EXPECT_TRUE(r["timing"]["solve_us"].contains(k)) << k;
  EXPECT_EQ(r["timing"]["ticks"].get<int>(), 100);
  // Hello, the trajectory upload (Begin, 1 segment: a step at t = 0), Config, 100 SensorFrames
  EXPECT_EQ(r["link"]["frames_sent"].get<int>(), 104);

  std::ifstream mf(dir + "/out/manifest.json");
  const nlohmann::json man = nlohmann::json::parse(mf);
  EXPECT_EQ(man["seed"].get<int>(), 5);
  EXPECT_FALSE(man["firmware"]["build_id"].get<std::string>().empty());
  EXPECT_FALSE(man["scenario_json"].get<std::string>().empty());

  std::ostringstream eo, ee;
  ASSERT_EQ(
      nmpcm::cli::run_cli({"export", dir + "/out/run.lcm", "--csv", "--out", dir + "/csv"}, eo, ee),
      0)
      << ee.str();
  for (const char* ch : {"NMPCM_TRUTH", "NMPCM_SENSOR", "NMPCM_COMMAND", "NMPCM_STATUS",
                         "NMPCM_TIMING", "NMPCM_WIRE_TX", "NMPCM_WIRE_RX", "NMPCM_SESSION_END"})
    EXPECT_TRUE(std::filesystem::exists(dir + "/csv/" + ch + ".csv")) << ch;
  std::ifstream cf(dir + "/csv/NMPCM_COMMAND.csv");
  std::string header;
  std::getline(cf, header);
  EXPECT_EQ(header.rfind(
                "utime,sensor_seq,rotor_radps_0,rotor_radps_1,rotor_radps_2,rotor_radps_3,u_0,", 0),
            0u)
      << header;
  int rows = 0;
  for (std::string l; std::getline(cf, l);) ++rows;
  EXPECT_EQ(rows, 100);
}
