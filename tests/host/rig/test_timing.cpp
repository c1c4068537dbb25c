// Unit tests of the real-time helpers (host/rig realtime.hpp, timing.hpp,
// recorder.hpp, latency_report.hpp): the control-rate override of a scenario, the
// wake-up latency histogram and measurement, the recorder's writer thread, the poll
// mode's choice and plan, the attribution of deadline misses.
#include <gtest/gtest.h>

#include <algorithm>

#include <cmath>
#include <fstream>
#include <iterator>
#include <random>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "nmpcm/boards/host/busy_poll.hpp"
#include "nmpcm/rig/latency_report.hpp"
#include "nmpcm/rig/realtime.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/timing.hpp"
#include "nmpcm/sim/scenario.hpp"
#include "rig_test_util.hpp"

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
  EXPECT_THROW(scenario_with_control_rate(src, 2000.0),
               std::invalid_argument);  // faster than the physics
  try {
    scenario_with_control_rate(src, 300.0);  // 1000 / 300 steps
    FAIL() << "300 Hz accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("physics rate"), std::string::npos) << e.what();
  }
}

TEST(Wakeup, HistogramBinsByUpperEdge) {
  const auto edges = wakeup_bin_edges_us();
  const auto counts = wakeup_histogram({0.0, 4.9, 5.0, 5.1, 999.0, 1000.5, 250000.0});
  ASSERT_EQ(counts.size(), edges.size() + 1);
  EXPECT_EQ(counts[0], 3u);  // [0, 5]
  EXPECT_EQ(counts[1], 1u);  // (5, 10]
  EXPECT_EQ(counts[7], 1u);  // (500, 1000]
  EXPECT_EQ(counts[8], 1u);  // (1000, 2000]
  EXPECT_EQ(counts.back(), 1u);
}

TEST(Wakeup, MeasuresOneLatencyPerIntervalAndReportsThem) {
  WakeupOptions o;
  o.interval_us = 2000;
  o.duration_s = 0.1;
  o.rt_priority = false;
  const WakeupResult r = measure_wakeup(o);
  ASSERT_EQ(r.latency_us.size(), 50u);
  // (Each latency is >= 0 by construction: the wait ends with a spin to the target.)
  // Overruns are the wake-ups later than a whole interval.
  EXPECT_EQ(r.overruns, std::count_if(r.latency_us.begin(), r.latency_us.end(), [&](double v) {
              return v > static_cast<double>(o.interval_us);
            }));
  const nlohmann::json j = wakeup_json(o, r);
  EXPECT_EQ(j["samples"].get<size_t>(), 50u);
  EXPECT_LE(j["latency_us"]["p50"].get<double>(), j["latency_us"]["max"].get<double>());
  uint64_t total = 0;
  for (uint64_t c : j["histogram"]["counts"].get<std::vector<uint64_t>>()) total += c;
  EXPECT_EQ(total, 50u);
  EXPECT_NE(wakeup_text(j).find("p99"), std::string::npos);
  // Spinning the last 1.5 ms: still one latency per interval, and the report says so.
  o.spin_us = 1500;
  const WakeupResult s = measure_wakeup(o);
  ASSERT_EQ(s.latency_us.size(), 50u);
  EXPECT_EQ(wakeup_json(o, s)["spin_us"].get<int64_t>(), 1500);
}

namespace {

std::string file_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

void write_manifest(Recorder& r) {
  nmpcm_lcm::manifest_t m{};
  m.json = "{}";
  r.write(kChManifest, 0, m);
}

void write_events(Recorder& r, int n) {
  for (int i = 0; i < n; ++i) {
    nmpcm_lcm::timing_t t{};
    t.utime = i * 1000;
    t.tick = i;
    t.total_us = 0.5 * i;
    r.write(kChTiming, t.utime, t);
    const uint8_t wire[5] = {1, 2, 3, static_cast<uint8_t>(i), 0};
    r.write_wire(kChWireTx, t.utime, wire, sizeof(wire));
  }
}

}  // namespace

TEST(RecorderWriterThread, GivesTheSameLogAsWritingDirectly) {
  const std::string dir = nmpcm::rig::test::scratch_dir("writer-thread");
  {
    Recorder a(dir + "/sync.lcm");
    write_manifest(a);
    write_events(a, 3000);
    a.close();
  }
  Recorder b(dir + "/async.lcm");
  write_manifest(b);
  b.start_writer_thread(64 * 1024);  // small: the ring wraps and fills many times
  EXPECT_TRUE(b.writer_thread_running());
  write_events(b, 3000);
  b.stop_writer_thread();
  EXPECT_FALSE(b.writer_thread_running());
  write_events(b, 10);  // synchronous again after the thread
  b.close();
  Recorder c(dir + "/sync2.lcm");
  write_manifest(c);
  write_events(c, 3000);
  write_events(c, 10);
  c.close();
  EXPECT_EQ(file_bytes(dir + "/async.lcm"), file_bytes(dir + "/sync2.lcm"));
  const RunLog log = read_log(dir + "/async.lcm");
  EXPECT_EQ(log.timing.size(), 3010u);
  EXPECT_EQ(log.timing[2999].tick, 2999);
}

namespace {

// An MCU clock: mcu = offset + rate * host [us].
struct McuClock {
  double offset_us, rate;
  uint64_t at(double host_us) const {
    return static_cast<uint64_t>(std::llround(offset_us + rate * host_us));
  }
};

// Feeds `account` Pings every 20 ms over [t0, t0 + span) with exponential jitter on
// both directions (base 60 us, mean jitter_us), then derives one tick at t0 + span whose
// uplink, queueing, solve and downlink are known; returns its timing_t.
nmpcm_lcm::timing_t split_of_known_tick(LatencyAccount& account, const McuClock& mcu, double t0,
                                        double span, double up, double queue, double solve,
                                        double down, double jitter_us = 150.0) {
  std::mt19937 rng(3);
  std::exponential_distribution<double> jitter(1.0 / jitter_us);
  for (double tx = t0; tx < t0 + span; tx += 20000.0) {
    const double rx_m = tx + 60.0 + jitter(rng);
    const double tx_m = rx_m + 10.0;
    const double rx = tx_m + 60.0 + jitter(rng);
    account.add_pong({static_cast<uint64_t>(std::llround(tx)), mcu.at(rx_m), mcu.at(tx_m),
                      static_cast<uint64_t>(std::llround(rx))});
  }
  const double tx = t0 + span;
  TickTimes x;
  x.host_tx_us = std::llround(tx);
  x.mcu_rx_us = mcu.at(tx + up);
  x.mcu_solve_start_us = mcu.at(tx + up + queue);
  x.mcu_solve_end_us = mcu.at(tx + up + queue + solve);
  x.mcu_tx_us = x.mcu_solve_end_us;
  x.host_rx_us = std::llround(tx + up + queue + solve + down);
  nmpcm_lcm::timing_t t{};
  account.derive(x, &t);
  return t;
}

}  // namespace

// The uplink/downlink split of an MCU whose clock drifts like QEMU's (-70 %): the
// MCU times are mapped to host time with the fitted offset and drift.
TEST(LatencySplit, QemuLikeClockIsMappedWithItsDrift) {
  LatencyAccount account(false);
  account.set_steady_clock(false);
  const McuClock mcu{1.0e6, 0.3};
  // The fit keeps the last kVirtualClockWindow exchanges (0.3 s here): less jitter.
  const auto t = split_of_known_tick(account, mcu, 2.0e6, 3.0e6, 400.0, 30.0, 1500.0, 250.0, 40.0);
  ASSERT_EQ(t.clock_valid, 1);
  EXPECT_NEAR(t.clock_drift_ppm, -700000.0, 200.0);
  EXPECT_NEAR(t.uplink_us, 400.0, 40.0);
  EXPECT_NEAR(t.downlink_us, 250.0, 40.0);
  EXPECT_NEAR(t.total_us, 400.0 + 30.0 + 1500.0 + 250.0, 1.0);
  // Queueing and solve stay in MCU microseconds (0.3 per host microsecond).
  EXPECT_NEAR(t.mcu_solve_us, 0.3 * 1500.0, 2.0);
}

// A crystal 40 ppm fast with a 12 s offset: the split within the fit's error.
TEST(LatencySplit, CrystalClockWithOffsetAndDrift) {
  LatencyAccount account(false);
  const McuClock mcu{-1.2e7, 1.0 + 40e-6};
  const auto t = split_of_known_tick(account, mcu, 3.0e7, 1.2e6, 80.0, 5.0, 300.0, 60.0);
  ASSERT_EQ(t.clock_valid, 1);
  EXPECT_NEAR(t.clock_drift_ppm, 40.0, 20.0);
  EXPECT_NEAR(t.uplink_us, 80.0, 30.0);
  EXPECT_NEAR(t.downlink_us, 60.0, 30.0);
  EXPECT_NEAR(t.uplink_us + t.queue_us + t.mcu_solve_us + t.downlink_us, t.total_us, 1.0);
}

// --poll: what auto chooses from the CPU count, explicit modes kept, names parsed.
TEST(PollMode, AutoIsBusyWithTwoCpusAndSleepWithOne) {
  EXPECT_EQ(resolve_poll_mode(PollMode::kAuto, 2).mode, PollMode::kBusy);
  EXPECT_EQ(resolve_poll_mode(PollMode::kAuto, 8).mode, PollMode::kBusy);
  EXPECT_EQ(resolve_poll_mode(PollMode::kAuto, 1).mode, PollMode::kSleep);
  EXPECT_EQ(resolve_poll_mode(PollMode::kSleep, 8).mode, PollMode::kSleep);
  EXPECT_EQ(resolve_poll_mode(PollMode::kBusy, 1).mode, PollMode::kBusy);
  const nlohmann::json j = resolve_poll_mode(PollMode::kAuto, 1).to_json();
  EXPECT_EQ(j["requested"], "auto");
  EXPECT_EQ(j["mode"], "sleep");
  EXPECT_EQ(j["cpus"], 1);
  EXPECT_EQ(parse_poll_mode("busy"), PollMode::kBusy);
  EXPECT_EQ(parse_poll_mode("sleep"), PollMode::kSleep);
  EXPECT_EQ(parse_poll_mode("auto"), PollMode::kAuto);
  EXPECT_THROW(parse_poll_mode("spin"), SessionError);
}

// nmpcm-mcu-host's busy plan at a 1 ms period, last frame at 10 000 us: the next is due
// at 11 000; spin from 250 us before it to 500 us after it, sleep otherwise.
TEST(PollMode, McuHostSpinsOnlyAroundTheNextFrame) {
  namespace h = nmpcm::boards::host;
  const auto plan = [](uint64_t now, bool armed) {
    return h::busy_poll_plan(now, armed, 10000, 1000, 2000);
  };
  EXPECT_FALSE(plan(10100, true).spin);
  EXPECT_EQ(plan(10100, true).until_us, 10750u);
  EXPECT_TRUE(plan(10750, true).spin);
  EXPECT_EQ(plan(10750, true).until_us, 11500u);
  EXPECT_TRUE(plan(11499, true).spin);
  EXPECT_FALSE(plan(11500, true).spin);  // past the bound: the rig stalled
  EXPECT_EQ(plan(11500, true).until_us, 13500u);
  EXPECT_FALSE(plan(10800, false).spin);  // not armed: sleep mode's loop
  EXPECT_EQ(plan(10800, false).until_us, 12800u);
  // 50 Hz: the lead and the bound are capped (250 us, 1 ms).
  EXPECT_EQ(h::busy_poll_plan(0, true, 0, 20000, 2000).until_us, 19750u);
  EXPECT_EQ(h::busy_poll_plan(19750, true, 0, 20000, 2000).until_us, 21000u);
}

namespace {

// A tick of a 1 ms period: frame sent at k ms, the split given, answered at tx + total.
nmpcm_lcm::timing_t synthetic_tick(int k, double up, double queue, double solve, double down) {
  nmpcm_lcm::timing_t t{};
  t.tick = k;
  t.host_tx_us = 1000LL * k + 100;
  t.clock_valid = 1;
  t.uplink_us = up;
  t.queue_us = queue;
  t.mcu_solve_us = solve;
  t.solve_us = static_cast<int32_t>(solve);
  t.downlink_us = down;
  t.total_us = up + queue + solve + down;
  t.host_rx_us = t.host_tx_us + static_cast<int64_t>(t.total_us);
  t.deadline_miss = t.total_us > 1000.0 ? 1 : 0;
  return t;
}

}  // namespace

// Misses attributed by hand: with a 1 ms period a miss is the MCU's when its solve took
// >= 500 us, else the host's. Run A: 6 misses from a slow link (solve 20 us, uplink
// 900 us), 2 from slow solves (800 us), 1 unanswered: 6 of 8 = 75 % the host's: "host".
// Run B: the reverse (2 host, 6 MCU): "mcu". Run C: 4 and 4: "mixed".
TEST(MissAttribution, HostAndMcuMissesFromSyntheticTicks) {
  const auto run = [](int host_misses, int mcu_misses) {
    RunLog log;
    int k = 0;
    for (int i = 0; i < 20; ++i) log.timing.push_back(synthetic_tick(k++, 60, 0, 20, 60));
    for (int i = 0; i < host_misses; ++i)
      log.timing.push_back(synthetic_tick(k++, 900, 1, 20, 300));
    for (int i = 0; i < mcu_misses; ++i)
      log.timing.push_back(synthetic_tick(k++, 100, 0, 800, 150));
    nmpcm_lcm::timing_t held{};  // held in lockstep: a miss without an answer
    held.tick = k++;
    held.deadline_miss = 1;
    log.timing.push_back(held);
    return log;
  };
  const nlohmann::json man = {{"control_period_s", 0.001}, {"mode", "realtime"}};
  const nlohmann::json a = latency_report(run(6, 2), man);
  EXPECT_EQ(a["deadline_misses"].get<int>(), 9);
  const auto& ca = a["deadline_miss_cause"];
  EXPECT_EQ(ca["host"].get<int>(), 6);
  EXPECT_EQ(ca["mcu"].get<int>(), 2);
  EXPECT_EQ(ca["unanswered"].get<int>(), 1);
  EXPECT_EQ(ca["verdict"], "host");
  EXPECT_DOUBLE_EQ(ca["missed_p50_us"]["uplink"].get<double>(), 900.0);  // 6 of 8 at 900
  EXPECT_DOUBLE_EQ(ca["missed_p50_us"]["solve"].get<double>(), 20.0);
  const std::string line = miss_cause_line(a);
  EXPECT_NE(line.find("6 the host's"), std::string::npos) << line;
  EXPECT_NE(line.find("measure this host, not the MCU"), std::string::npos) << line;

  const nlohmann::json b = latency_report(run(2, 6), man);
  const auto& cb = b["deadline_miss_cause"];
  EXPECT_EQ(cb["host"].get<int>(), 2);
  EXPECT_EQ(cb["mcu"].get<int>(), 6);
  EXPECT_EQ(cb["verdict"], "mcu");
  EXPECT_EQ(latency_report(run(4, 4), man)["deadline_miss_cause"]["verdict"], "mixed");
  const nlohmann::json none = latency_report(run(0, 0), man);
  EXPECT_EQ(none["deadline_miss_cause"]["verdict"], "unanswered");
  // The per-tick rule at its edge: 499 us of solve is the host's, 500 us the MCU's.
  EXPECT_EQ(miss_cause(synthetic_tick(0, 700, 0, 499, 100), 1000.0), MissCause::kHost);
  EXPECT_EQ(miss_cause(synthetic_tick(0, 400, 0, 500, 200), 1000.0), MissCause::kMcu);
  EXPECT_EQ(miss_cause(nmpcm_lcm::timing_t{}, 1000.0), MissCause::kUnanswered);
}
