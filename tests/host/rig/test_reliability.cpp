// The rig under link faults (docs/reliability.md, "Rig behaviour under faults"):
// paper-step with drop 1 % + corrupt 0.1 % completes, every altered frame is
// detected and counted, the ISE stays within 10 % of the clean run; the lockstep
// timeout policy (resend K, hold L, abort) never deadlocks.
#include <gtest/gtest.h>

#include <cstdio>

#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/session.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;

namespace {

SessionOptions paper_step(const std::string& tag, const std::string& fault,
                          double duration_s = 6.0) {
  SessionOptions o;
  o.scenario = "paper-step";
  o.controller = nmpcm::rig::ControllerChoice::parse("nmpc-pid");
  o.duration_s = duration_s;
  o.seed = 11;
  o.fault = nmpcm::rig::parse_fault_option(fault);
  o.virtual_cycles = true;
  o.out_dir = scratch_dir(tag);
  return o;
}

double ise(const nlohmann::json& report) {
  return report["tracking"]["ise"].get<double>();
}

}  // namespace

TEST(RigFaults, PaperStepUnderDropAndCorruptCompletesAndReconciles) {
  const SessionResult clean = run_session(paper_step("clean", ""));
  const SessionResult faulty = run_session(paper_step("faulty", "drop:0.01,corrupt:0.001"));
  ASSERT_TRUE(faulty.report["ok"].get<bool>());
  EXPECT_EQ(faulty.report["timing"]["ticks"].get<int>(), 300);
  const auto& f = faulty.report["faults"];
  ASSERT_TRUE(f["injected"].is_object()) << f.dump(2);
  EXPECT_EQ(f["spec"].get<std::string>(), "drop:0.01,corrupt:0.001");
  EXPECT_EQ(f["seed"].get<uint64_t>(), 11u);  // the run's seed
  // Faults were injected in both directions (seeded: the same every run).
  const uint64_t dropped = f["injected"]["up"]["dropped"].get<uint64_t>() +
                           f["injected"]["down"]["dropped"].get<uint64_t>();
  EXPECT_GT(dropped, 0u) << f.dump(2);
  // Downlink: nothing undetected; every altered frame dropped by the rig's decoder.
  EXPECT_TRUE(f["reconciled"]["ok"].get<bool>()) << f.dump(2);
  EXPECT_EQ(f["reconciled"]["undetected"].get<uint64_t>(), 0u);
  EXPECT_EQ(f["reconciled"]["down_frames_ok"].get<uint64_t>(),
            f["reconciled"]["down_frames_expected_ok"].get<uint64_t>());
  EXPECT_GE(f["detected"]["rig"]["drops"].get<uint64_t>(),
            f["reconciled"]["down_altered"].get<uint64_t>());
  // Policy accounting: every timeout ended in a resend or a held tick.
  const auto& d = f["detected"];
  EXPECT_EQ(d["timeouts"].get<uint64_t>(),
            d["resends"].get<uint64_t>() + d["held_ticks"].get<uint64_t>());
  EXPECT_GE(d["resends"].get<uint64_t>(),
            f["injected"]["up"]["dropped"].get<uint64_t>() > 0 ? 1u : 0u);
  EXPECT_EQ(faulty.report["link"]["timeouts"].get<uint64_t>(), d["timeouts"].get<uint64_t>());
  // The same session: ISE within 10 % of the clean run.
  const double e0 = ise(clean.report), e1 = ise(faulty.report);
  std::printf("paper-step 6 s: ISE clean %.6f, faulty %.6f (%+.3f %%); injected %s\n", e0, e1,
              100.0 * (e1 - e0) / e0, f["injected"].dump().c_str());
  EXPECT_NEAR(e1, e0, 0.10 * e0);
}

TEST(RigFaults, EveryCorruptedFrameIsDetectedUnderHeavyCorruption) {
  // 5 % of the frames corrupted each way, bursts too: the layer surely alters some.
  const SessionResult r = run_session(paper_step("heavy", "corrupt:0.05,burst:6@0.0005,drop:0.02"));
  ASSERT_TRUE(r.report["ok"].get<bool>());
  const auto& f = r.report["faults"];
  const uint64_t altered_down = f["injected"]["down"]["altered"].get<uint64_t>();
  const uint64_t altered_up = f["injected"]["up"]["altered"].get<uint64_t>();
  ASSERT_GT(altered_down, 5u) << f.dump(2);
  ASSERT_GT(altered_up, 5u) << f.dump(2);
  EXPECT_EQ(f["reconciled"]["undetected"].get<uint64_t>(), 0u) << f.dump(2);
  EXPECT_TRUE(f["reconciled"]["ok"].get<bool>()) << f.dump(2);
  EXPECT_GE(f["detected"]["rig"]["drops"].get<uint64_t>(),
            f["reconciled"]["down_altered"].get<uint64_t>());
  // The report's link counters are the rig decoder's.
  EXPECT_EQ(r.report["link"]["crc_errors"].get<uint64_t>(),
            f["detected"]["rig"]["crc_errors"].get<uint64_t>());
  // Uplink: the MCU's decoder saw the altered frames (its last Status may lag the end).
  ASSERT_TRUE(f["detected"]["mcu_last_status"].is_object());
  EXPECT_GT(f["detected"]["mcu_last_status"]["crc_errors"].get<uint64_t>() +
                f["detected"]["mcu_last_status"]["decode_errors"].get<uint64_t>(),
            0u);
  EXPECT_LE(f["detected"]["mcu_last_status"]["crc_errors"].get<uint64_t>(), altered_up);
  const auto& d = f["detected"];
  EXPECT_EQ(d["timeouts"].get<uint64_t>(),
            d["resends"].get<uint64_t>() + d["held_ticks"].get<uint64_t>());
}

TEST(RigFaults, LostCommandsAreHeldThenTheSessionAborts) {
  // Every command from the MCU lost half the time, no resend: held ticks, no deadlock.
  // Seed 15: without resends a lost answer before the first tick (HelloAck, the trajectory
  // upload's acks, ConfigAck) ends the run at arming; this seed's fault stream lets those
  // through, so what is tested is the tick loop's hold (seed 11 lost the ConfigAck).
  SessionOptions o = paper_step("hold", "down.drop:0.3", 2.0);
  o.seed = 15;
  o.resend_limit = 0;
  o.hold_limit = 1000;
  const SessionResult r = run_session(o);
  const auto& d = r.report["faults"]["detected"];
  EXPECT_GT(d["held_ticks"].get<uint64_t>(), 0u);
  EXPECT_EQ(d["resends"].get<uint64_t>(), 0u);
  EXPECT_EQ(d["timeouts"].get<uint64_t>(), d["held_ticks"].get<uint64_t>());
  EXPECT_GE(d["max_held_streak"].get<uint64_t>(), 1u);

  // Hold limit 0: the first lost command ends the session with a clear error.
  SessionOptions a = paper_step("abort", "down.drop:0.3", 2.0);
  a.seed = 15;
  a.resend_limit = 1;
  a.hold_limit = 0;
  try {
    run_session(a);
    FAIL() << "expected a SessionError";
  } catch (const SessionError& e) {
    EXPECT_NE(std::string(e.what()).find("after 2 tries"), std::string::npos) << e.what();
  }
  const RunLog log = read_log(a.out_dir + "/run.lcm");
  ASSERT_TRUE(log.has_end);
  EXPECT_EQ(log.end.ok, 0);
  EXPECT_GT(log.end.timeouts, 1);
}

TEST(RigFaults, ResendRecoversLostSensorFrames) {
  SessionOptions o = paper_step("resend", "up.drop:0.1", 2.0);
  o.hold_limit = 0;  // every tick must be answered after at most K resends
  const SessionResult r = run_session(o);
  const auto& f = r.report["faults"];
  EXPECT_TRUE(r.report["ok"].get<bool>());
  EXPECT_GT(f["detected"]["resends"].get<uint64_t>(), 0u);
  EXPECT_EQ(f["detected"]["held_ticks"].get<uint64_t>(), 0u);
  EXPECT_EQ(f["detected"]["resends"].get<uint64_t>(),
            f["injected"]["up"]["dropped"].get<uint64_t>());
}

TEST(RigFaults, BadFaultSpecIsASessionError) {
  // --fault is parsed once, by the command line, into a FaultSpec.
  EXPECT_THROW(paper_step("badspec", "drop:lots", 1.0), SessionError);
}
