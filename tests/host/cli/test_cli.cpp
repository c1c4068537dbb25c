// nmpcm-rig's command line without sessions: --help on every subcommand, clear
// usage errors with exit status 2, list-scenarios, export of a log to CSV.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "nmpcm/cli/cli.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "rig_test_util.hpp"

using nmpcm::cli::run_cli;

namespace {

struct Result {
  int status;
  std::string out, err;
};

Result cli(const std::vector<std::string>& args) {
  std::ostringstream out, err;
  const int s = run_cli(args, out, err);
  return {s, out.str(), err.str()};
}

}  // namespace

TEST(Cli, HelpOnEverySubcommand) {
  const Result top = cli({"--help"});
  EXPECT_EQ(top.status, 0);
  for (const char* sub : {"run", "list-scenarios", "export", "replay", "compare"})
    EXPECT_NE(top.out.find(sub), std::string::npos) << sub;
  const Result run = cli({"run", "--help"});
  EXPECT_EQ(run.status, 0);
  for (const char* opt :
       {"--scenario", "--controller", "--mcu", "--mode", "--seed", "--delay", "--out", "--quiet"})
    EXPECT_NE(run.out.find(opt), std::string::npos) << opt;
  EXPECT_EQ(cli({"list-scenarios", "--help"}).status, 0);
  const Result rp = cli({"replay", "--help"});
  EXPECT_EQ(rp.status, 0);
  for (const char* opt : {"--report", "--redrive", "--rerun", "--tolerance", "--mcu"})
    EXPECT_NE(rp.out.find(opt), std::string::npos) << opt;
  const Result cmp = cli({"compare", "--help"});
  EXPECT_EQ(cmp.status, 0);
  EXPECT_NE(cmp.out.find("--controllers"), std::string::npos);
  const Result exp = cli({"export", "--help"});
  EXPECT_EQ(exp.status, 0);
  EXPECT_NE(exp.out.find("--csv"), std::string::npos);
}

TEST(Cli, UsageErrorsAreExitStatus2WithTheReason) {
  Result r = cli({});
  EXPECT_EQ(r.status, 2);
  r = cli({"run", "--controller", "lqr"});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("lqr"), std::string::npos) << r.err;
  r = cli({"run", "--seed", "minus-one"});
  EXPECT_EQ(r.status, 2);
  r = cli({"fly"});
  EXPECT_EQ(r.status, 2);
  r = cli({"export"});  // the log is required
  EXPECT_EQ(r.status, 2);
}

TEST(Cli, RunErrorsAreExitStatus1WithAMessage) {
  const std::string dir = nmpcm::rig::test::scratch_dir("out");
  const Result r = cli({"run", "--scenario", "no-such-scenario", "--out", dir, "--quiet"});
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("no-such-scenario"), std::string::npos) << r.err;
  const Result d = cli({"run", "--delay", "soon", "--out", dir, "--quiet"});
  EXPECT_EQ(d.status, 1);
  EXPECT_NE(d.err.find("--delay"), std::string::npos) << d.err;
}

TEST(Cli, ListScenariosNamesTheDataFiles) {
  const std::string dir = nmpcm::rig::test::scratch_dir("scenarios");
  std::ofstream(dir + "/alpha.json") << nmpcm::rig::test::step_scenario("alpha", 2.5, 1, 0, 1);
  std::ofstream(dir + "/broken.json") << "{\"name\": 1}";
  setenv("NMPCM_SCENARIO_DIR", dir.c_str(), 1);
  const Result r = cli({"list-scenarios"});
  unsetenv("NMPCM_SCENARIO_DIR");
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("alpha"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("2.5 s"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("broken"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("invalid"), std::string::npos) << r.out;
}

TEST(Cli, ExportWritesOneCsvPerChannel) {
  const std::string dir = nmpcm::rig::test::scratch_dir("log");
  {
    nmpcm::rig::Recorder rec(dir + "/run.lcm");
    nmpcm_lcm::manifest_t m{};
    m.scenario = "x";
    m.json = "{}";
    rec.write(nmpcm::rig::kChManifest, 0, m);
    for (int k = 0; k < 5; ++k) {
      nmpcm_lcm::timing_t t{};
      t.utime = k * 20000;
      t.tick = k;
      t.solve_us = 10 * k;
      rec.write(nmpcm::rig::kChTiming, t.utime, t);
    }
    rec.close();
  }
  // The folder form of the argument finds run.lcm; default output folder <log folder>/csv.
  const Result r = cli({"export", dir, "--csv"});
  ASSERT_EQ(r.status, 0) << r.err;
  std::ifstream f(dir + "/csv/NMPCM_TIMING.csv");
  std::string header, row;
  std::getline(f, header);
  EXPECT_EQ(header,
            "utime,tick,round_trip_wall_ns,host_solve_wall_ns,delay_us,solve_us,qp_iterations,"
            "armed,u_0,u_1,u_2,u_3,"
            "rotor_cmd_radps_0,rotor_cmd_radps_1,rotor_cmd_radps_2,rotor_cmd_radps_3,host_tx_us,"
            "host_rx_us,"
            "mcu_rx_us,mcu_solve_start_us,mcu_solve_end_us,mcu_tx_us,clock_valid,clock_offset_us,"
            "clock_drift_ppm,"
            "uplink_us,queue_us,mcu_solve_us,downlink_us,total_us,ping_rtt_us,deadline_miss");
  int rows = 0;
  while (std::getline(f, row)) ++rows;
  EXPECT_EQ(rows, 5);
  const Result bad = cli({"export", dir + "/nothing.lcm"});
  EXPECT_EQ(bad.status, 1);
  EXPECT_NE(bad.err.find("nothing.lcm"), std::string::npos);
}
