// Replay of recorded runs on the emulated MCU: --report gives the run's own
// report.json from the log alone, --redrive of an unchanged firmware matches
// every command and flags the first tick of a changed one, --rerun reproduces a
// lockstep log event for event, logs of another schema are refused.
#include <gtest/gtest.h>

#include <csignal>
#include <fstream>

#include "nmpcm/protocol/codec.hpp"
#include "nmpcm/rig/interrupt.hpp"
#include "nmpcm/rig/replay.hpp"
#include "nmpcm/rig/report.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;

namespace {

SessionResult record(const std::string& name, const std::string& controller, uint64_t seed) {
  SessionOptions o;
  o.scenario = name;
  o.scenario_json = step_scenario(name, 2.0, 1.0, 0.5, 1.3, 0.15,
                                  R"(, "sensors": {"imu": {"accel_noise_density": 0.002}})");
  o.controller = nmpcm::rig::ControllerChoice::parse(controller);
  o.seed = seed;
  o.virtual_cycles = true;
  o.out_dir = scratch_dir(name);
  return run_session(o);
}

}  // namespace

TEST(Replay, ReportFromTheLogEqualsTheRunsReport) {
  const SessionResult r = record("rec", "nmpc-pid", 4);
  std::ifstream f(r.out_dir + "/report.json");
  nlohmann::json saved = nlohmann::json::parse(f);
  // Everything, the reliability keys too (log format 2: NMPCM_RELIABILITY).
  ASSERT_TRUE(saved.contains("faults"));
  ASSERT_TRUE(saved.contains("interrupted"));
  ASSERT_TRUE(saved.contains("mcu_resets"));
  EXPECT_EQ(compute_report(read_log(r.log_path)), saved);
}

TEST(Replay, FaultsAndInterruptedAreRecomputedFromTheLog) {
  // A run under link faults and an MCU reset.
  SessionOptions o;
  o.scenario = "rec-faults";
  o.scenario_json = step_scenario(o.scenario, 1.0, 1.0, 0.5, 1.3);
  o.seed = 5;
  o.virtual_cycles = true;
  o.fault = nmpcm::rig::parse_fault_option(
      "drop:0.02,corrupt:0.01,dup:0.01,burst:4@0.001,mcu-reset-at:0.5");
  o.out_dir = scratch_dir("faults");
  request_interrupt(0);
  const SessionResult r = run_session(o);
  std::ifstream f(r.out_dir + "/report.json");
  const nlohmann::json saved = nlohmann::json::parse(f);
  const nlohmann::json again = compute_report(read_log(r.log_path));
  EXPECT_EQ(again, saved) << nlohmann::json::diff(saved, again).dump(2);
  const auto& inj = saved["faults"]["injected"];
  ASSERT_TRUE(inj.is_object());
  EXPECT_GT(inj["up"]["dropped"].get<int>() + inj["down"]["dropped"].get<int>(), 0);
  EXPECT_EQ(saved["mcu_resets"]["count"].get<int>(), 1);
  EXPECT_EQ(again["faults"]["reconciled"], saved["faults"]["reconciled"]);

  // Interrupted (SIGTERM pending: the run ends at its first tick): the flag comes from the log too.
  SessionOptions b = o;
  b.out_dir = scratch_dir("interrupted");
  request_interrupt(SIGTERM);
  const SessionResult ri = run_session(b);
  request_interrupt(0);
  std::ifstream fi(ri.out_dir + "/report.json");
  const nlohmann::json saved_i = nlohmann::json::parse(fi);
  EXPECT_TRUE(saved_i["interrupted"].get<bool>());
  EXPECT_EQ(compute_report(read_log(ri.log_path)), saved_i);
  const RunLog li = read_log(ri.log_path);
  ASSERT_TRUE(li.has_reliability);
  EXPECT_EQ(li.reliability.interrupt_signal, SIGTERM);
}

TEST(Replay, RedriveOfTheSameFirmwareMatchesEveryCommand) {
  const SessionResult r = record("rec", "nmpc-pid", 4);
  const RunLog log = read_log(r.log_path);
  RedriveOptions o;
  const RedriveResult d = redrive(log, o);
  EXPECT_EQ(d.ticks, 100);
  EXPECT_TRUE(d.pass) << redrive_text(d, o.tolerance);
  for (const auto& c : d.channels) EXPECT_EQ(c.max_abs, 0.0) << c.name;
  EXPECT_NE(redrive_text(d, o.tolerance).find("PASS"), std::string::npos);
}

TEST(Replay, RedriveFlagsTheFirstTickOverTheTolerance) {
  const SessionResult r = record("rec", "pid", 4);
  RunLog log = read_log(r.log_path);
  // As if the recorded firmware had commanded rotor 2 1 rad/s faster from tick 30 on.
  for (auto& c : log.commands)
    if (c.sensor_seq >= 30) c.rotor_radps[2] += 1.0f;
  RedriveOptions o;
  o.tolerance = 0.5;
  const RedriveResult d = redrive(log, o);
  EXPECT_FALSE(d.pass);
  EXPECT_EQ(d.first_exceed, 30);
  EXPECT_EQ(d.channels[2].first_exceed, 30);
  EXPECT_NEAR(d.channels[2].max_abs, 1.0, 1e-3);
  EXPECT_NEAR(d.channels[2].rms, std::sqrt(70.0 / 100.0), 1e-3);
  EXPECT_EQ(d.channels[0].first_exceed, -1);
  EXPECT_NE(redrive_text(d, o.tolerance).find("FAIL: first difference over 0.5 at tick 30"),
            std::string::npos);
}

TEST(Replay, RerunReproducesALockstepLogEventForEvent) {
  const SessionResult a = record("rec", "nmpc-pid", 9);
  SessionOptions o = options_from_manifest(a.manifest);
  o.out_dir = scratch_dir("rerun");
  const SessionResult b = run_session(o);
  EXPECT_EQ(compare_logs(a.log_path, b.log_path), "");
  // Another seed is another run, and compare_logs says where they part.
  const SessionResult c = record("other", "nmpc-pid", 10);
  EXPECT_NE(compare_logs(a.log_path, c.log_path), "");
}

TEST(Replay, LogsOfAnotherSchemaAreRefusedNamingBothVersions) {
  const SessionResult r = record("rec", "pid", 4);
  RunLog log = read_log(r.log_path);
  log.manifest.schema_hash = 0x0badf00d;
  try {
    redrive(log, RedriveOptions{});
    FAIL() << "accepted";
  } catch (const SessionError& e) {
    const std::string what = e.what();
    char ours[16];
    std::snprintf(ours, sizeof(ours), "0x%08x",
                  static_cast<unsigned>(nmpcm::protocol::kSchemaHash));
    EXPECT_NE(what.find("0x0badf00d"), std::string::npos) << what;
    EXPECT_NE(what.find(ours), std::string::npos) << what;
  }
}
