// An MCU reset mid-run (docs/reliability.md, "MCU reset mid-run"): the fault
// layer's mcu-reset-at:T reboots the MCU (emulated: a fresh App, the next boot
// counter; pty: nmpcm-mcu-host restarted with --boot-counter + 1); the lockstep
// session detects it (an unarmed answer, a Status with a new boot counter),
// re-handshakes (Hello, Config), records the gap (ticks and simulated time
// without control) in the log and report.json, and continues, or stops cleanly
// with --on-reset stop. The log alone gives the same report (replay --report).
#include <gtest/gtest.h>

#include <fstream>

#include "nmpcm/rig/log_check.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/report.hpp"
#include "nmpcm/rig/session.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;

namespace {

SessionOptions paper_step(const std::string& tag, const std::string& mcu, const std::string& fault,
                          double duration_s = 6.0) {
  SessionOptions o;
  o.scenario = "paper-step";
  o.controller = nmpcm::rig::ControllerChoice::parse("nmpc-pid");
  o.mcu = mcu;
  o.duration_s = duration_s;
  o.seed = 11;
  o.fault = nmpcm::rig::parse_fault_option(fault);
  o.virtual_cycles = true;
  o.command_timeout = std::chrono::milliseconds(1000);
  o.out_dir = scratch_dir(tag);
#ifdef NMPCM_MCU_HOST_EXE
  o.link.firmware_host_exe = NMPCM_MCU_HOST_EXE;
#endif
  return o;
}

nlohmann::json saved_report(const SessionResult& r) {
  std::ifstream f(r.out_dir + "/report.json");
  return nlohmann::json::parse(f);
}

// What every completed run with one reset at t = 2 s must show.
void expect_one_reset_and_continue(const SessionResult& r, const SessionResult& clean) {
  const auto& j = r.report;
  ASSERT_TRUE(j["ok"].get<bool>()) << j.dump(2);
  EXPECT_EQ(j["timing"]["ticks"].get<int>(), 300);  // paper-step 6 s completed
  const auto& m = j["mcu_resets"];
  ASSERT_TRUE(m.is_object()) << j.dump(2);
  EXPECT_EQ(m["policy"], "continue");
  EXPECT_FALSE(m["stopped"].get<bool>());
  ASSERT_EQ(m["count"].get<int>(), 1) << m.dump(2);
  ASSERT_EQ(m["events"].size(), 1u);
  const auto& e = m["events"][0];
  EXPECT_EQ(e["tick"].get<int>(), 100);  // t = 2 s at 50 Hz: the frame the new MCU got first
  EXPECT_EQ(e["new_boot_counter"].get<int>(), e["old_boot_counter"].get<int>() + 1);
  EXPECT_EQ(e["action"], "continue");
  // The gap: the new MCU answered unarmed (safe command) until the re-arming.
  const int gap = e["ticks_without_control"].get<int>();
  EXPECT_GE(gap, 1);
  EXPECT_LE(gap, 3);
  EXPECT_EQ(e["first_controlled_tick"].get<int>() - e["last_controlled_tick"].get<int>() - 1, gap);
  EXPECT_DOUBLE_EQ(e["sim_time_without_control_s"].get<double>(), 0.02 * gap);
  EXPECT_EQ(m["ticks_without_control"].get<int>(), gap);
  // Injected = detected; the counters still reconcile.
  const auto& f = j["faults"];
  EXPECT_EQ(f["injected"]["mcu_resets"].get<int>(), 1);
  EXPECT_EQ(f["injected"]["mcu_resets_unsupported"].get<int>(), 0);
  EXPECT_TRUE(f["reconciled"]["ok"].get<bool>()) << f.dump(2);
  EXPECT_EQ(f["reconciled"]["undetected"].get<int>(), 0);
  const auto& d = f["detected"];
  EXPECT_EQ(d["timeouts"].get<uint64_t>(),
            d["resends"].get<uint64_t>() + d["held_ticks"].get<uint64_t>());
  // The MCU's own counters started again: a Status after the reset is the new boot's
  // (Status is 10 Hz of MCU time; a fast pty run may end before the new MCU sent one).
  if (r.report["mcu"] == "emulated") {
    ASSERT_TRUE(d["mcu_last_status"].is_object());
  }
  if (d["mcu_last_status"].is_object() &&
      d["mcu_last_status"]["utime"].get<int64_t>() > 2'000'000) {
    EXPECT_EQ(d["mcu_last_status"]["boot_counter"].get<int>(), e["new_boot_counter"].get<int>());
  }
  // The log: one NMPCM_MCU_RESET event, a complete log whose frames reconcile.
  const RunLog log = read_log(r.log_path);
  ASSERT_EQ(log.mcu_resets.size(), 1u);
  EXPECT_EQ(log.mcu_resets[0].tick, 100);
  EXPECT_GT(log.mcu_resets[0].rehandshake_wall_s, 0.0);  // recorded (a re-handshake takes time)
  const LogCheckResult c = check_log_file(r.log_path, false);
  EXPECT_TRUE(c.ok) << (c.problems.empty() ? std::string() : c.problems[0]);
  // replay --report: the same figures from the log alone.
  EXPECT_EQ(compute_report(log), saved_report(r));
  // A 20 ms drop of thrust does not spoil the step.
  const double e0 = clean.report["tracking"]["ise"].get<double>(),
               e1 = j["tracking"]["ise"].get<double>();
  std::printf("%s: reset at tick %d, %d ticks without control, ISE %.4f (clean %.4f, %+.2f %%)\n",
              j["mcu"].get<std::string>().c_str(), e["tick"].get<int>(), gap, e1, e0,
              100 * (e1 - e0) / e0);
  EXPECT_NEAR(e1, e0, 0.10 * e0);
}

}  // namespace

TEST(McuReset, EmulatedResetMidRunIsDetectedReHandshakedAndTheGapRecorded) {
  const SessionResult clean = run_session(paper_step("clean", "emulated", ""));
  const SessionResult r = run_session(paper_step("reset", "emulated", "mcu-reset-at:2"));
  expect_one_reset_and_continue(r, clean);
  // The emulated MCU now resets (it used to count as unsupported).
  EXPECT_EQ(r.report["mcu_resets"]["events"][0]["old_boot_counter"].get<int>(), 1);
}

TEST(McuReset, PtyResetMidRunRestartsTheFirmwareAndTheSessionContinues) {
#ifndef NMPCM_MCU_HOST_EXE
  GTEST_SKIP() << "nmpcm-mcu-host not built";
#endif
  const SessionResult clean = run_session(paper_step("clean", "pty", ""));
  const SessionResult r = run_session(paper_step("reset", "pty", "mcu-reset-at:2"));
  expect_one_reset_and_continue(r, clean);
}

TEST(McuReset, ResetUnderLinkFaultsStillReconciles) {
  const SessionResult clean = run_session(paper_step("clean", "emulated", ""));
  const SessionResult r =
      run_session(paper_step("reset", "emulated", "mcu-reset-at:2,drop:0.01,corrupt:0.001"));
  expect_one_reset_and_continue(r, clean);
}

// Over a byte link the MCU's sensor timeout (2 s in lockstep) runs while the rig waits:
// each try of a tick waits at most a share of it, a lost Ping at most 200 ms, so lost
// frames are resent before the failsafe latches (before, one 2 s wait tripped it).
TEST(McuReset, PtyResetUnderLinkFaultsKeepsTheFirmwareOutOfFailsafe) {
#ifndef NMPCM_MCU_HOST_EXE
  GTEST_SKIP() << "nmpcm-mcu-host not built";
#endif
  const SessionResult clean = run_session(paper_step("clean", "pty", ""));
  const SessionResult r =
      run_session(paper_step("reset", "pty", "mcu-reset-at:2,drop:0.01,corrupt:0.001"));
  expect_one_reset_and_continue(r, clean);
  EXPECT_GT(r.report["faults"]["detected"]["timeouts"].get<int>(), 0);
  EXPECT_EQ(r.report["firmware"]["failsafe"].get<int>(), 0) << r.report["firmware"].dump();
  EXPECT_EQ(r.report["firmware"]["sensor_timeouts"].get<int>(), 0);
  EXPECT_EQ(r.manifest["tick_wait_ms"].get<int>(), 400);  // 2000 ms / (K + 2), K = 3
}

TEST(McuReset, StopPolicyEndsTheRunCleanlyAtTheReset) {
  SessionOptions o = paper_step("stop", "emulated", "mcu-reset-at:2");
  o.on_reset = nmpcm::rig::OnReset::kStop;
  const SessionResult r = run_session(o);  // a clean end, not a SessionError
  const auto& j = r.report;
  EXPECT_FALSE(j["ok"].get<bool>());
  EXPECT_NE(j["error"].get<std::string>().find("MCU reset detected at tick 100"), std::string::npos)
      << j["error"];
  EXPECT_NE(j["error"].get<std::string>().find("--on-reset stop"), std::string::npos);
  const auto& m = j["mcu_resets"];
  EXPECT_TRUE(m["stopped"].get<bool>());
  EXPECT_EQ(m["count"].get<int>(), 1);
  EXPECT_EQ(m["events"][0]["action"], "stop");
  EXPECT_EQ(m["events"][0]["first_controlled_tick"].get<int>(), -1);
  EXPECT_EQ(j["timing"]["ticks"].get<int>(), 101);  // the reset tick ran, then the closing truth
  EXPECT_FALSE(j["interrupted"].get<bool>());
  const RunLog log = read_log(r.log_path);
  ASSERT_TRUE(log.has_end);
  EXPECT_EQ(log.end.ok, 0);
  EXPECT_EQ(log.end.error, j["error"].get<std::string>());
  EXPECT_TRUE(check_log_file(r.log_path, false).ok);
  EXPECT_EQ(compute_report(log), saved_report(r));
}

// --mode realtime: the same detection, re-handshake and re-arming between two ticks of
// the wall-clock loop (the physics catches up after it), the gap recorded.
void expect_realtime_reset(const SessionResult& r, const std::string& policy) {
  const auto& j = r.report;
  const auto& m = j["mcu_resets"];
  ASSERT_TRUE(m.is_object()) << j.dump(2);
  EXPECT_EQ(m["policy"], policy);
  ASSERT_EQ(m["count"].get<int>(), 1) << m.dump(2);
  ASSERT_EQ(m["events"].size(), 1u);
  const auto& e = m["events"][0];
  // mcu-reset-at:1 is link time = 1 s of wall time here (emulated: the MCU clock = the
  // host clock; pty: since the link opened, before the handshake), so where in the run it
  // falls depends on the host's speed: inside the run's 100 ticks, after the last armed answer.
  EXPECT_GE(e["tick"].get<int>(), 1);
  EXPECT_LT(e["tick"].get<int>(), 100);
  EXPECT_LT(e["last_controlled_tick"].get<int>(), e["tick"].get<int>());
  const RunLog log = read_log(r.log_path);
  ASSERT_EQ(log.mcu_resets.size(), 1u);
  EXPECT_EQ(log.mcu_resets[0].tick, e["tick"].get<int>());
  EXPECT_GT(log.mcu_resets[0].rehandshake_wall_s, 0.0);  // recorded (a re-handshake takes time)
  const LogCheckResult c = check_log_file(r.log_path, false);
  EXPECT_TRUE(c.ok) << (c.problems.empty() ? std::string() : c.problems[0]);
  EXPECT_EQ(compute_report(log)["mcu_resets"], saved_report(r)["mcu_resets"]);
  EXPECT_EQ(j["faults"]["injected"]["mcu_resets"].get<int>(), 1);
}

SessionOptions realtime_reset(const std::string& tag, const std::string& mcu) {
  SessionOptions o = paper_step(tag, mcu, "mcu-reset-at:1", 2.0);
  o.mode = nmpcm::rig::SessionMode::kRealtime;
  o.controller = nmpcm::rig::ControllerChoice::parse("pid");
  o.virtual_cycles = false;
  o.realtime_priority = false;
  return o;
}

void expect_realtime_continue(const SessionResult& r) {
  const auto& j = r.report;
  ASSERT_TRUE(j["ok"].get<bool>()) << j.dump(2);
  expect_realtime_reset(r, "continue");
  const auto& e = j["mcu_resets"]["events"][0];
  EXPECT_EQ(e["action"], "continue");
  EXPECT_EQ(e["new_boot_counter"].get<int>(), e["old_boot_counter"].get<int>() + 1);
  // Control came back: an armed answer after the re-arming closed the gap. The re-arming
  // runs before the frame of the detecting tick, so that frame's answer (or, with a frame
  // in flight, one of the next two) is armed. How many ticks the gap spans in all follows
  // the wall time from the reset to its detection, i.e. the host's load: not bounded here.
  const int gap = e["ticks_without_control"].get<int>();
  EXPECT_GE(gap, 1);
  EXPECT_GE(e["first_controlled_tick"].get<int>(), e["tick"].get<int>());
  EXPECT_LE(e["first_controlled_tick"].get<int>(), e["tick"].get<int>() + 2);
  EXPECT_EQ(e["first_controlled_tick"].get<int>() - e["last_controlled_tick"].get<int>() - 1, gap);
  const RunLog log = read_log(r.log_path);
  // The re-armed MCU flies after the gap: it answers armed again. Not every answer: in real
  // time a host stall longer than the sensor timeout trips the firmware's failsafe, which
  // answers unarmed until it is re-armed (seen at load 12), so how many is the host's load.
  int after = 0, armed_after = 0;
  for (const auto& cmd : log.commands) {
    if (static_cast<int>(cmd.sensor_seq) <= e["first_controlled_tick"].get<int>()) continue;
    ++after;
    if ((cmd.flags & nmpcm::protocol::kFlagArmed) != 0) ++armed_after;
  }
  EXPECT_GT(armed_after, 0) << "no armed answer after the gap (" << after << " answers)";
  std::printf("%s realtime: reset at tick %d, %d ticks without control, re-handshake %.1f ms\n",
              j["mcu"].get<std::string>().c_str(), e["tick"].get<int>(), gap,
              1e3 * log.mcu_resets[0].rehandshake_wall_s);
}

TEST(McuReset, RealtimeEmulatedResetIsDetectedReArmedAndTheGapRecorded) {
  expect_realtime_continue(run_session(realtime_reset("rt-reset", "emulated")));
}

TEST(McuReset, RealtimePtyResetRestartsTheFirmwareAndTheSessionContinues) {
#ifndef NMPCM_MCU_HOST_EXE
  GTEST_SKIP() << "nmpcm-mcu-host not built";
#endif
  expect_realtime_continue(run_session(realtime_reset("rt-reset-pty", "pty")));
}

TEST(McuReset, RealtimeStopPolicyEndsTheRunAtTheReset) {
  SessionOptions o = realtime_reset("rt-stop", "emulated");
  o.on_reset = nmpcm::rig::OnReset::kStop;
  const SessionResult r = run_session(o);
  const auto& j = r.report;
  EXPECT_FALSE(j["ok"].get<bool>());
  EXPECT_NE(j["error"].get<std::string>().find("MCU reset detected at tick"), std::string::npos)
      << j["error"];
  EXPECT_TRUE(j["mcu_resets"]["stopped"].get<bool>());
  expect_realtime_reset(r, "stop");
  EXPECT_EQ(j["mcu_resets"]["events"][0]["action"], "stop");
  EXPECT_LE(j["timing"]["ticks"].get<int>(), 62);  // ended at the reset, not at 100
  const RunLog log = read_log(r.log_path);
  ASSERT_TRUE(log.has_end);
  EXPECT_EQ(log.end.ok, 0);
}

TEST(McuReset, NoResetNoEvents) {
  const SessionResult r = run_session(paper_step("none", "emulated", "", 1.0));
  EXPECT_EQ(r.report["mcu_resets"]["count"].get<int>(), 0);
  EXPECT_TRUE(r.report["mcu_resets"]["events"].empty());
  EXPECT_TRUE(read_log(r.log_path).mcu_resets.empty());
}

TEST(McuReset, BadOnResetIsASessionError) {
  // --on-reset is parsed once, by the command line, into OnReset.
  try {
    nmpcm::rig::parse_on_reset("reboot");
    FAIL() << "expected a SessionError";
  } catch (const SessionError& e) {
    EXPECT_NE(std::string(e.what()).find("--on-reset 'reboot'"), std::string::npos) << e.what();
  }
}
