// Sessions over real byte links (the firmware's host board on a pseudo-terminal):
// lockstep survives a slow host, and the latency accounting.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

#include "nmpcm/link/transport.hpp"
#include "nmpcm/protocol/messages.hpp"
#include "nmpcm/rig/emulated_transport.hpp"
#include "nmpcm/rig/kworker_boost.hpp"
#include "nmpcm/rig/latency_report.hpp"
#include "nmpcm/rig/realtime.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/session.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;
namespace proto = nmpcm::protocol;

namespace {

nmpcm::link::LinkOptions pty_options() {
  nmpcm::link::LinkOptions l;
  l.firmware_host_exe = NMPCM_MCU_HOST_EXE;
  return l;
}

// A host that stalls: sleeps `stall` before every `every`-th write (a slow
// physics step or a descheduled rig), then passes the bytes on.
class StallingTransport final : public nmpcm::link::Transport {
 public:
  StallingTransport(std::unique_ptr<nmpcm::link::Transport> inner, int every,
                    std::chrono::milliseconds stall)
      : inner_(std::move(inner)), every_(every), stall_(stall) {}
  void write(const uint8_t* d, size_t n) override {
    if (++writes_ % every_ == 0) std::this_thread::sleep_for(stall_);
    inner_->write(d, n);
  }
  size_t read(uint8_t* out, size_t cap, std::chrono::microseconds t) override {
    return inner_->read(out, cap, t);
  }
  std::string describe() const override { return "stalling " + inner_->describe(); }

 private:
  std::unique_ptr<nmpcm::link::Transport> inner_;
  int every_;
  std::chrono::milliseconds stall_;
  int writes_ = 0;
};

}  // namespace

TEST(RealLinks, SensorTimeoutPolicy) {
  EXPECT_EQ(session_sensor_timeout_ms("lockstep", false), kLockstepSensorTimeoutMs);
  EXPECT_EQ(session_sensor_timeout_ms("lockstep", true), 0);
  EXPECT_EQ(session_sensor_timeout_ms("realtime", false), 0);
}

// The MCU's clock is a wall clock: a host stalling 120 ms (more than the firmware's
// 50 ms default sensor timeout) between frames must not trip the failsafe in lockstep.
TEST(RealLinks, LockstepHoverOnPtyOutlivesASlowHost) {
  SessionOptions o;
  o.scenario = "test-hover";
  o.scenario_json = hover_scenario(2.0);
  o.controller = nmpcm::rig::ControllerChoice::parse("nmpc-pid");
  o.mcu = "pty";
  o.out_dir = scratch_dir("pty-hover");
  o.transport_factory = [] {
    return std::make_unique<StallingTransport>(nmpcm::link::open_transport("pty", pty_options()),
                                               30, std::chrono::milliseconds(120));
  };
  const SessionResult r = run_session(o);
  EXPECT_EQ(r.manifest.at("sensor_timeout_ms").get<int>(), kLockstepSensorTimeoutMs);
  const RunLog log = read_log(r.log_path);
  ASSERT_EQ(log.commands.size(), 100u);
  for (const auto& c : log.commands) {
    ASSERT_EQ(c.flags & proto::kFlagFailsafe, 0) << "failsafe at sensor_seq " << c.sensor_seq;
    ASSERT_NE(c.flags & proto::kFlagArmed, 0) << "disarmed at sensor_seq " << c.sensor_seq;
  }
  for (const auto& s : log.status) EXPECT_EQ(s.failsafe, 0);
  // It hovered: still near (0, 0, 1) at the end.
  const auto& last = log.truth.back();
  EXPECT_NEAR(last.state[2], 1.0, 0.1);
}

namespace {

// Holds every byte the MCU sends for a fixed time before the rig sees it (an MCU
// or a downlink `delay` slower than it should be).
class DelayedTransport final : public nmpcm::link::Transport {
 public:
  using Clock = std::chrono::steady_clock;
  DelayedTransport(std::unique_ptr<nmpcm::link::Transport> inner, std::chrono::microseconds delay)
      : inner_(std::move(inner)), delay_(delay) {}
  void write(const uint8_t* d, size_t n) override { inner_->write(d, n); }
  size_t read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) override {
    const auto end = Clock::now() + timeout;
    for (;;) {
      uint8_t buf[4096];
      const size_t n = inner_->read(buf, sizeof(buf), std::chrono::microseconds(0));
      for (size_t i = 0; i < n; ++i) q_.push_back({Clock::now() + delay_, buf[i]});
      size_t got = 0;
      while (got < cap && !q_.empty() && q_.front().first <= Clock::now()) {
        out[got++] = q_.front().second;
        q_.erase(q_.begin());
      }
      if (got > 0 || Clock::now() >= end) return got;
      std::this_thread::sleep_for(std::chrono::microseconds(100));
    }
  }
  std::string describe() const override { return "delayed " + inner_->describe(); }
  void set_mcu_time_us(uint64_t t) override { inner_->set_mcu_time_us(t); }
  bool has_virtual_clock() const override { return inner_->has_virtual_clock(); }

 private:
  std::unique_ptr<nmpcm::link::Transport> inner_;
  std::chrono::microseconds delay_;
  std::vector<std::pair<Clock::time_point, uint8_t>> q_;
};

// The recorded link split is the clock estimate's own (raw_link_split: the MCU times
// mapped by the tick's recorded offset and drift) on every tick where that put both
// link delays at >= 0; on the others (the estimate's error exceeded a link delay)
// the account clamps and the report counts them: report.json timing.clock.clamped
// is that count, raw_min_us the most negative raw delays.
void expect_split_is_the_estimates(const RunLog& log, const nlohmann::json& report) {
  size_t n = 0, clamped = 0;
  double up_min = 1e300, down_min = 1e300;
  for (const auto& t : log.timing) {
    if (!t.clock_valid) continue;
    ++n;
    const nmpcm::rig::RawLinkSplit raw = nmpcm::rig::raw_link_split(t);
    up_min = std::min(up_min, raw.uplink_us);
    down_min = std::min(down_min, raw.downlink_us);
    if (raw.clamped()) {
      ++clamped;
      EXPECT_TRUE(t.uplink_us == 0.0 || t.downlink_us == 0.0)
          << "tick " << t.tick << " clamped without a 0";
      continue;
    }
    EXPECT_NEAR(t.uplink_us, raw.uplink_us, 0.01) << "tick " << t.tick;
    EXPECT_NEAR(t.downlink_us, raw.downlink_us, 0.01) << "tick " << t.tick;
  }
  ASSERT_GT(n, 0u);
  // How many ticks the estimate leaves outside their own round trip, and by how much,
  // depends on the host's load (none idle, 20 of 50 at load 11, all 50 and -830 us seen
  // at load 12 with a largest recorded round trip of 240 us): not asserted.
  const auto& c = report.at("timing").at("clock");
  ASSERT_TRUE(c.is_object());
  EXPECT_EQ(c["ticks"].get<size_t>(), n);
  EXPECT_EQ(c["clamped"].get<size_t>(), clamped);
  EXPECT_NEAR(c["raw_min_us"]["uplink"].get<double>(), up_min, 1e-6);
  EXPECT_NEAR(c["raw_min_us"]["downlink"].get<double>(), down_min, 1e-6);
  EXPECT_EQ(clamped > 0, std::min(up_min, down_min) < 0);
  EXPECT_LT(std::fabs(c["drift_ppm"].get<double>()), 1000.0);  // the same host clock
  EXPECT_GE(c["samples"].get<int>(), 1);
}

SessionOptions realtime_options(const std::string& mcu, const std::string& dir) {
  SessionOptions o;
  o.scenario = "test-hover";
  o.scenario_json = hover_scenario(2.0);
  o.controller = nmpcm::rig::ControllerChoice::parse("nmpc-pid");
  o.mcu = mcu;
  o.mode = nmpcm::rig::SessionMode::kRealtime;
  o.link = pty_options();
  o.out_dir = scratch_dir(dir);
  o.wakeup_sample_s = 0;  // the sample is Realtime.BusyPollOnPty...'s
  return o;
}

// The timing section of a realtime report: present, consistent, physically sane.
void expect_sane_timing(const SessionResult& r, bool pings) {
  const auto& tm = r.report.at("timing");
  for (const char* k : {"uplink", "queue", "solve", "downlink", "total"}) {
    ASSERT_TRUE(tm["latency_us"][k]["p50"].is_number()) << k;
    EXPECT_GE(tm["latency_us"][k]["p50"].get<double>(), 0.0) << k;
  }
  EXPECT_GE(tm["latency_us"]["total"]["p50"].get<double>(),
            tm["latency_us"]["solve"]["p50"].get<double>());
  EXPECT_GE(tm["latency_us"]["total"]["max"].get<double>(),
            tm["latency_us"]["solve"]["max"].get<double>());
  ASSERT_TRUE(tm["period_jitter_us"]["p50"].is_number());
  EXPECT_GE(tm["period_jitter_us"]["p50"].get<double>(), 0.0);
  EXPECT_TRUE(tm["rt"]["sched_fifo"].is_boolean());
  EXPECT_TRUE(tm["rt"]["mlock"].is_boolean());
  EXPECT_TRUE(tm["deadline_misses"].is_number_integer());
  if (pings) {
    ASSERT_TRUE(tm["rtt_us"]["p50"].is_number());
    EXPECT_GT(tm["rtt_us"]["p50"].get<double>(), 0.0);
  }
  // Every frame answered or counted missing; the physics kept the wall clock.
  const auto& rt = r.report.at("realtime");
  EXPECT_EQ(rt["frames"].get<int>(), 100);
  EXPECT_EQ(rt["commands"].get<int>() + rt["missing"].get<int>(), rt["frames"].get<int>());
  EXPECT_GE(rt["commands"].get<int>(), 90);
  const RunLog log = read_log(r.log_path);
  // (The link split's claims are expect_split_is_the_estimates'; a clamped split is >= 0 by
  // construction.)
  for (const auto& t : log.timing) {
    EXPECT_GE(t.total_us, t.mcu_solve_us) << "tick " << t.tick;
    EXPECT_GE(t.queue_us, 0.0);  // MCU time: solve start after receive
  }
  // Hovered under real time: near (0, 0, 1) at the end; unless the host stalled
  // past the firmware's 50 ms sensor timeout (this VM has such stalls), which the
  // firmware then rightly answers with its failsafe: the jitter must show that stall.
  bool failsafe = false;
  for (const auto& c : log.commands) failsafe = failsafe || (c.flags & proto::kFlagFailsafe) != 0;
  if (failsafe) {
    // The firmware latches after 49 ms (50 ms less the host board's 1 ms service bound)
    // between two frames as it received them. That gap is at most one frame interval
    // (20 ms + jitter: a stalled host) plus the later frame's delay before the MCU took it
    // (at most its total latency: a stalled MCU answers late), so the two must add up.
    const double stall = tm["period_jitter_us"]["max"].get<double>() +
                         tm["latency_us"]["total"]["max"].get<double>();
    EXPECT_GE(stall, 49000.0 - 20000.0 - 1000.0) << "failsafe without a stall";
  } else {
    EXPECT_NEAR(log.truth.back().state[2], 1.0, 0.15);
  }
  EXPECT_GE(r.report["wall_s"].get<double>(), 1.9);  // paced by the wall clock, not faster
}

}  // namespace

TEST(Realtime, HoverOnPtyReportsTiming) {
  const SessionResult r = run_session(realtime_options("pty", "rt-pty"));
  EXPECT_EQ(r.manifest.at("sensor_timeout_ms").get<int>(), 0);  // realtime keeps the 50 ms default
  expect_sane_timing(r, true);
  expect_split_is_the_estimates(read_log(r.log_path), r.report);
}

TEST(Realtime, HoverOnEmulatedReportsTiming) {
  const SessionResult r = run_session(realtime_options("emulated", "rt-emu"));
  expect_sane_timing(r, false);
}

// A 30 ms downlink (more than the 20 ms control period): every command is late.
TEST(Realtime, SlowAnswersAreCountedAsDeadlineMisses) {
  SessionOptions o = realtime_options("emulated", "rt-slow");
  o.transport_factory = [] {
    return std::make_unique<DelayedTransport>(make_in_process_mcu(1),
                                              std::chrono::milliseconds(30));
  };
  const SessionResult r = run_session(o);
  const auto& tm = r.report.at("timing");
  EXPECT_GE(tm["deadline_misses"].get<int>(), 90);
  EXPECT_GE(tm["latency_us"]["total"]["p50"].get<double>(), 30000.0);
  EXPECT_GE(tm["latency_us"]["downlink"]["p50"].get<double>(), 29000.0);
  // The delay is the downlink's, not the uplink's (no wall-time bound: a loaded host adds to both).
  EXPECT_LT(tm["latency_us"]["uplink"]["p50"].get<double>(),
            tm["latency_us"]["downlink"]["p50"].get<double>());
  EXPECT_EQ(r.report["realtime"]["late"].get<int>(), tm["deadline_misses"].get<int>());
}

// --poll busy over the pty (the rig spins while an answer is awaited, nmpcm-mcu-host
// around each due frame, one SCHED_IDLE keeper per CPU): every frame answered or
// counted missing, the mode and the wake-up sample in report.json. Counts only: how
// many answers are late depends on the machine's load.
TEST(Realtime, BusyPollOnPtyAnswersTheFramesAndReportsTheMode) {
  SessionOptions o = realtime_options("pty", "rt-pty-busy");
  o.scenario_json = hover_scenario(1.0);
  o.poll = PollMode::kBusy;
  o.wakeup_sample_s = 0.1;
  const SessionResult r = run_session(o);
  const auto& rt = r.report.at("realtime");
  EXPECT_EQ(rt["frames"].get<int>(), 50);
  EXPECT_EQ(rt["commands"].get<int>() + rt["missing"].get<int>(), 50);
  EXPECT_GT(rt["commands"].get<int>(), 0);
  EXPECT_GT(rt["busy_polls"].get<int>(), 0);
  EXPECT_GE(rt["idle_keepers"].get<int>(), 1);
  const auto& trt = r.report.at("timing").at("rt");
  EXPECT_EQ(trt["poll"]["mode"], "busy");
  EXPECT_EQ(trt["poll"]["requested"], "busy");
  EXPECT_EQ(trt["wakeup"]["samples"].get<int>(), 100);  // 0.1 s at 1 ms
  EXPECT_TRUE(trt["wakeup"]["latency_us"]["p99"].is_number());
  const auto& cause = r.report["timing"]["deadline_miss_cause"];
  EXPECT_EQ(cause["host"].get<int>() + cause["mcu"].get<int>() + cause["unanswered"].get<int>(),
            r.report["timing"]["deadline_misses"].get<int>());
  // Sleep mode: no busy polls, no keepers; the same frames.
  SessionOptions s = realtime_options("pty", "rt-pty-sleep");
  s.scenario_json = hover_scenario(1.0);
  s.poll = PollMode::kSleep;
  const SessionResult q = run_session(s);
  EXPECT_EQ(q.report["realtime"]["busy_polls"].get<int>(), 0);
  EXPECT_EQ(q.report["realtime"]["idle_keepers"].get<int>(), 0);
  EXPECT_EQ(q.report["timing"]["rt"]["poll"]["mode"], "sleep");
  EXPECT_TRUE(q.report["timing"]["rt"]["wakeup"].is_null());
  EXPECT_EQ(q.report["realtime"]["frames"].get<int>(), 50);
}

// --boost-kworkers on over the pty: the unbound workers were raised (or found raised by
// another run) at the rig's priority, every one this run raised accounted for at the end (restored,
// exited, or changed by another program), and the decision in the manifest. Needs CAP_SYS_NICE
// (skips without).
TEST(Realtime, BoostedKworkersOnPtyAreReportedAndRestored) {
  if (!has_cap_sys_nice())
    GTEST_SKIP() << "no CAP_SYS_NICE: the kernel workers cannot be raised (run as root)";
  SessionOptions o = realtime_options("pty", "rt-pty-boost");
  o.scenario_json = hover_scenario(1.0);
  o.boost_kworkers = BoostMode::kOn;
  const SessionResult r = run_session(o);
  EXPECT_EQ(r.report["realtime"]["frames"].get<int>(), 50);
  const auto& kb = r.report.at("realtime").at("kworker_boost");
  ASSERT_TRUE(kb.is_object()) << r.report["realtime"].dump();
  EXPECT_EQ(kb["priority"].get<int>(), kworker_boost_priority());
  // An unbound pool always keeps an idle worker: this run raised it, or found it already
  // raised (not SCHED_OTHER: skipped) by another real-time run, e.g. a test ctest runs beside.
  EXPECT_GE(kb["boosted"].get<int>() + kb["skipped"].get<int>(), 1) << kb.dump();
  EXPECT_EQ(kb["refused"].get<int>(), 0);
  EXPECT_EQ(kb["restore_failed"].get<int>(), 0);
  EXPECT_EQ(kb["restored"].get<int>() + kb["gone"].get<int>() + kb["changed"].get<int>(),
            kb["boosted"].get<int>());
  EXPECT_GE(kb["scans"].get<int>(), 2);  // 1 s of rescans every 250 ms after the first
  ASSERT_EQ(kb["threads"].size(), kb["boosted"].get<size_t>());
  for (const auto& t : kb["threads"])
    EXPECT_EQ(t["comm"].get<std::string>().rfind("kworker/u", 0), 0u) << t.dump();
  const auto& dec = r.manifest.at("rt").at("kworker_boost");
  EXPECT_EQ(dec["requested"], "on");
  EXPECT_EQ(dec["on"], true);
  EXPECT_NE(latency_markdown(r.report).find("the pty's kernel workers: raised (on: as asked)"),
            std::string::npos)
      << latency_markdown(r.report);
  const SessionOptions again = options_from_manifest(r.manifest);  // replay --rerun
  EXPECT_EQ(again.boost_kworkers, BoostMode::kOn);
  EXPECT_EQ(again.kworker_priority, 0);
  // Off: nothing raised, the report says null.
  SessionOptions s = realtime_options("pty", "rt-pty-noboost");
  s.scenario_json = hover_scenario(0.5);
  s.boost_kworkers = BoostMode::kOff;
  const SessionResult q = run_session(s);
  EXPECT_TRUE(q.report["realtime"]["kworker_boost"].is_null());
  EXPECT_EQ(q.manifest["rt"]["kworker_boost"]["on"], false);
}

// Lockstep over the pty: Ping/Pong give an offset, the split is the estimate's.
TEST(RealLinks, LockstepOnPtyAccountsLatency) {
  SessionOptions o;
  o.scenario = "test-hover";
  o.scenario_json = hover_scenario(1.0);
  o.controller = nmpcm::rig::ControllerChoice::parse("nmpc-pid");
  o.mcu = "pty";
  o.link = pty_options();
  o.out_dir = scratch_dir("pty-latency");
  const SessionResult r = run_session(o);
  const auto& tm = r.report.at("timing");
  EXPECT_GE(tm["rtt_us"]["n"].get<int>(), 9);     // one Ping every 5 ticks
  EXPECT_TRUE(tm["period_jitter_us"].is_null());  // nothing is paced in lockstep
  const RunLog log = read_log(r.log_path);
  ASSERT_EQ(log.timing.size(), 50u);
  for (const auto& t : log.timing) {
    ASSERT_EQ(t.clock_valid, 1);
    EXPECT_GE(t.total_us, t.mcu_solve_us);
    EXPECT_GE(t.host_rx_us, t.host_tx_us);
  }
  expect_split_is_the_estimates(log, r.report);
}

// Real time at 1 kHz over the pty (--control-rate 1000): paced, counted, and the
// split the clock estimate's on every tick it did not clamp.
TEST(Realtime, OneKilohertzOnPtySplitsAsEstimated) {
  SessionOptions o = realtime_options("pty", "rt-pty-1khz");
  o.scenario_json = scenario_with_control_rate(hover_scenario(1.0), 1000.0);
  const SessionResult r = run_session(o);
  EXPECT_DOUBLE_EQ(r.manifest.at("control_period_s").get<double>(), 0.001);
  const auto& rt = r.report.at("realtime");
  EXPECT_EQ(rt["frames"].get<int>(), 1000);
  EXPECT_EQ(rt["commands"].get<int>() + rt["missing"].get<int>(), rt["frames"].get<int>());
  EXPECT_GE(rt["pings"].get<int>(), 10);  // one every 20 ms, between frames
  EXPECT_GE(rt["pongs"].get<int>(), 5);
  EXPECT_TRUE(r.report["timing"]["rt"]["machine"].is_object());
  EXPECT_EQ(r.report["timing"]["rt"]["spin_us"].get<int>(), 150);
  expect_split_is_the_estimates(read_log(r.log_path), r.report);
}

// The report's latency figures from synthetic ticks: percentiles, deadline misses
// (late command or long solve), jitter only in realtime, histograms add up.
TEST(LatencyReport, FiguresFromTimingEvents) {
  RunLog log;
  for (int k = 0; k < 100; ++k) {
    nmpcm_lcm::timing_t t{};
    t.tick = k;
    t.solve_us = k == 50 ? 25000 : 100;                   // one solve longer than the 20 ms period
    t.host_tx_us = 20000LL * k + (k % 2 == 0 ? 0 : 300);  // frames alternately 300 us late
    t.total_us = k < 10 ? 30000.0 : 1000.0;               // the first 10 answers late
    t.host_rx_us = t.host_tx_us + static_cast<int64_t>(t.total_us);
    t.clock_valid = 1;
    t.uplink_us = 200;
    t.downlink_us = 300;
    t.queue_us = 5;
    t.mcu_solve_us = 100;
    t.ping_rtt_us = k % 5 == 0 ? 450.0 : 0.0;
    t.deadline_miss = t.total_us > 20000 ? 1 : 0;
    log.timing.push_back(t);
  }
  nlohmann::json man = {{"control_period_s", 0.02},
                        {"mode", "realtime"},
                        {"rt", {{"sched_fifo", true}, {"mlock", false}}}};
  const nlohmann::json j = latency_report(log, man);
  EXPECT_EQ(j["deadline_misses"].get<int>(), 11);
  EXPECT_EQ(j["latency_us"]["total"]["p50"].get<double>(), 1000.0);
  EXPECT_EQ(j["latency_us"]["total"]["max"].get<double>(), 30000.0);
  EXPECT_EQ(j["latency_us"]["uplink"]["p99"].get<double>(), 200.0);
  EXPECT_EQ(j["rtt_us"]["n"].get<int>(), 20);
  EXPECT_EQ(j["period_jitter_us"]["max"].get<double>(), 300.0);
  EXPECT_EQ(j["rt"]["sched_fifo"].get<bool>(), true);
  int sum = 0;
  for (int c : j["latency_histograms"]["total"]["counts"]) sum += c;
  EXPECT_EQ(sum, 100);
  man["mode"] = "lockstep";
  EXPECT_TRUE(latency_report(log, man)["period_jitter_us"].is_null());
  const std::string md = latency_markdown(nlohmann::json{{"timing", j}});
  EXPECT_NE(md.find("Histogram of total latency"), std::string::npos);
  EXPECT_NE(md.find("SCHED_FIFO: yes, mlockall: no"), std::string::npos);
}

// The same lockstep session over the in-process MCU and over the pty gives the same
// tracking for a seed: the same bytes reach the same App, so the plant's trajectory is
// identical tick for tick (only clocks and solve times differ between the links).
TEST(RealLinks, LockstepTrackingIsIdenticalOverEmulatedAndPty) {
  auto run = [](const std::string& mcu) {
    SessionOptions o;
    o.scenario = "test-step";
    o.scenario_json = step_scenario("test-step", 2.0, 1.0, 0.5, 1.5);
    o.controller = nmpcm::rig::ControllerChoice::parse("nmpc-pid");
    o.mcu = mcu;
    o.seed = 11;
    if (mcu == "pty") o.link = pty_options();
    o.out_dir = scratch_dir(mcu);
    return run_session(o);
  };
  const SessionResult a = run("emulated");
  const SessionResult b = run("pty");
  const RunLog la = read_log(a.log_path);
  const RunLog lb = read_log(b.log_path);
  ASSERT_GE(la.truth.size(), 100u);  // 2 s at 50 Hz (and the final sample)
  ASSERT_EQ(la.truth.size(), lb.truth.size());
  for (size_t k = 0; k < la.truth.size(); ++k) {
    for (int i = 0; i < 12; ++i) {
      ASSERT_EQ(la.truth[k].state[i], lb.truth[k].state[i]) << "tick " << k << " state " << i;
    }
  }
  // The step was really flown (not a trivially identical hover).
  EXPECT_GT(la.truth.back().state[0], 0.2);  // 0.32 m of the 1 m step after 2 s
  EXPECT_EQ(a.report["tracking"]["ise"], b.report["tracking"]["ise"]);
}
