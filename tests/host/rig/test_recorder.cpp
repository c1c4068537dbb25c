// The recording: events written with Recorder come back from read_log equal,
// the report computed from a log matches the metric functions on the same
// samples, the CSV export has one row per event with the documented columns,
// and Debian's lcm-logplayer reads our logs.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

#include "nmpcm/metrics/metrics.hpp"
#include "nmpcm/protocol/codec.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/report.hpp"
#include "nmpcm/rig/wire_records.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;

namespace {

// A synthetic run: x approaches 2 m as 2 (1 - exp(-t / 0.5)), 5 s at 50 Hz,
// with solve times 100 + k us and one input-bound violation at tick 10.
struct SyntheticRun {
  static constexpr int kTicks = 250;
  std::string path;
  // latched_status: one Status at the end reporting a sensor-timeout failsafe latched
  // 50 ms after the last valid frame (MCU times 4.000 s and 4.050 s).
  explicit SyntheticRun(const std::string& dir, bool latched_status = false)
      : path(dir + "/run.lcm") {
    Recorder rec(path);
    nmpcm_lcm::manifest_t m{};
    m.log_format = kLogFormat;
    m.source_version = "test";
    m.firmware_build_id = "fw-test";
    m.schema_hash = nmpcm::protocol::kSchemaHash;
    m.mcu_schema_hash = nmpcm::protocol::kSchemaHash;
    m.protocol_version = nmpcm::protocol::kProtocolVersion;
    m.scenario = "synthetic";
    m.controller = "pid";
    m.mcu = "emulated";
    m.mode = "lockstep";
    m.seed = 3;
    m.json = R"({"delay": "fixed:100", "control_period_s": 0.0002})";
    rec.write(kChManifest, 0, m);
    for (int k = 0; k <= kTicks; ++k) {
      const int64_t t_us = int64_t{k} * 20000;
      const double t = static_cast<double>(t_us) * 1e-6;
      nmpcm_lcm::truth_t tr{};
      tr.utime = t_us;
      tr.tick = k;
      tr.state[0] = 2.0 * (1.0 - std::exp(-t / 0.5));
      tr.state[2] = 1.0;
      tr.ref_pos_W_m[0] = 2.0;
      tr.ref_pos_W_m[2] = 1.0;
      rec.write(kChTruth, t_us, tr);
      if (k == kTicks) break;
      nmpcm_lcm::timing_t tm{};
      tm.utime = t_us;
      tm.tick = k;
      tm.solve_us = 100 + k;
      tm.qp_iterations = k % 4;
      tm.armed = 1;
      tm.u[0] = k == 10 ? 26.0 : 20.68;
      tm.u[1] = 0.01 * std::sin(t);
      rec.write(kChTiming, t_us, tm);
      nmpcm_lcm::motor_command_t mc{};
      mc.utime = t_us;
      mc.sensor_seq = k;
      mc.u[0] = static_cast<float>(tm.u[0]);
      rec.write(kChCommand, t_us, mc);
      const uint8_t bytes[3] = {1, 2, 0};
      rec.write_wire(kChWireTx, t_us, bytes, 3);
    }
    if (latched_status) {
      nmpcm_lcm::status_t st{};
      st.utime = int64_t{kTicks} * 20000;
      st.uptime_us = 4'100'000;
      st.boot_counter = 1;
      st.failsafe = 1;
      st.sensor_timeouts = 1;
      st.last_sensor_us = 4'000'000;
      st.failsafe_us = 4'050'000;
      rec.write(kChStatus, st.utime, st);
    }
    nmpcm_lcm::session_end_t e{};
    e.utime = int64_t{kTicks} * 20000;
    e.ticks = kTicks;
    e.duration_s = 5.0;
    e.wall_s = 0.25;
    e.frames_sent = kTicks + 2;
    e.frames_received = kTicks + 2;
    e.ok = 1;
    rec.write(kChSessionEnd, e.utime, e);
    rec.close();
  }
};

std::vector<std::string> lines_of(const std::string& path) {
  std::ifstream f(path);
  std::vector<std::string> out;
  for (std::string l; std::getline(f, l);) out.push_back(l);
  return out;
}

}  // namespace

TEST(Recorder, EventsComeBackInOrder) {
  SyntheticRun run(scratch_dir("log"));
  const RunLog log = read_log(run.path);
  ASSERT_TRUE(log.has_manifest);
  EXPECT_EQ(log.manifest.scenario, "synthetic");
  EXPECT_EQ(log.truth.size(), size_t{SyntheticRun::kTicks + 1});
  EXPECT_EQ(log.timing.size(), size_t{SyntheticRun::kTicks});
  EXPECT_EQ(log.commands.size(), size_t{SyntheticRun::kTicks});
  ASSERT_EQ(log.wire_tx.size(), size_t{SyntheticRun::kTicks});
  EXPECT_EQ(log.wire_tx[7].data, (std::vector<uint8_t>{1, 2, 0}));
  for (size_t k = 0; k < log.truth.size(); ++k)
    ASSERT_EQ(log.truth[k].tick, static_cast<int32_t>(k));
  EXPECT_EQ(log.events, 1 + (SyntheticRun::kTicks + 1) + 3 * SyntheticRun::kTicks + 1);
  EXPECT_TRUE(log.has_end);
  EXPECT_EQ(check_log_compatible(log), "");
}

TEST(Report, FirmwareFailsafeLatencyFromTheLastStatus) {
  SyntheticRun latched(scratch_dir("log-failsafe"), true);
  const RunLog log = read_log(latched.path);
  ASSERT_EQ(log.status.size(), 1u);
  EXPECT_EQ(log.status[0].last_sensor_us, 4'000'000);  // the new status_t fields round-trip
  EXPECT_EQ(log.status[0].failsafe_us, 4'050'000);
  const nlohmann::json r = compute_report(log);
  EXPECT_DOUBLE_EQ(r["firmware"]["failsafe_latency_ms"].get<double>(), 50.0);
  EXPECT_EQ(r["firmware"]["failsafe"].get<int>(), 1);
  // No failsafe latched: no latency reported.
  RunLog clear = log;
  clear.status[0].failsafe = 0;
  clear.status[0].failsafe_us = 0;
  EXPECT_FALSE(compute_report(clear)["firmware"].contains("failsafe_latency_ms"));
}

TEST(Recorder, MissingOrForeignLogsAreRefusedWithTheirName) {
  const std::string dir = scratch_dir("log");
  try {
    read_log(dir + "/nope.lcm");
    FAIL();
  } catch (const LogError& e) {
    EXPECT_NE(std::string(e.what()).find("nope.lcm"), std::string::npos);
  }
  SyntheticRun run(dir);
  RunLog log = read_log(run.path);
  log.manifest.schema_hash = 0x12345678;
  const std::string why = check_log_compatible(log);
  EXPECT_NE(why.find("0x12345678"), std::string::npos) << why;
}

TEST(Report, MatchesTheMetricFunctionsOnTheSameSamples) {
  SyntheticRun run(scratch_dir("log"));
  const nlohmann::json r = compute_report(read_log(run.path));
  // The same samples straight through the metric definitions.
  std::vector<nmpcm::metrics::TrackSample> s;
  for (int k = 0; k <= SyntheticRun::kTicks; ++k) {
    nmpcm::metrics::TrackSample x;
    x.t_s = k * 0.02;
    x.pos_W_m[0] = 2.0 * (1.0 - std::exp(-x.t_s / 0.5));
    x.pos_W_m[2] = 1.0;
    x.ref_pos_W_m[0] = 2.0;
    x.ref_pos_W_m[2] = 1.0;
    x.u[0] = k == 10 ? 26.0 : 20.68;
    x.u[1] = 0.01 * std::sin(x.t_s);
    x.armed = k < SyntheticRun::kTicks;
    s.push_back(x);
  }
  const auto tr = nmpcm::metrics::compute_tracking(s);
  EXPECT_DOUBLE_EQ(r["tracking"]["ise"].get<double>(), tr.norm.ise);
  EXPECT_DOUBLE_EQ(r["tracking"]["itae"].get<double>(), tr.norm.itae);
  EXPECT_DOUBLE_EQ(r["tracking"]["settling_time_s"].get<double>(), tr.norm.settling_time_s);
  EXPECT_DOUBLE_EQ(r["tracking"]["axes"]["x"]["iae"].get<double>(), tr.axes[0].iae);
  // Closed form for the settling time of 2 (1 - exp(-t/0.5)): 0.5 ln 20, within the sampling.
  EXPECT_NEAR(r["tracking"]["settling_time_s"].get<double>(), 0.5 * std::log(20.0), 0.01);
  EXPECT_DOUBLE_EQ(r["tracking"]["u_max"][0].get<double>(), 26.0);
  EXPECT_EQ(r["constraints"]["input_violations"].get<int>(), 1);
  // Solve times 100 .. 349 us: nearest-rank p50 = 224, p99 = 347, max 349.
  EXPECT_EQ(r["timing"]["solve_us"]["p50"].get<double>(), 224);
  EXPECT_EQ(r["timing"]["solve_us"]["p99"].get<double>(), 347);
  EXPECT_EQ(r["timing"]["solve_us"]["max"].get<double>(), 349);
  EXPECT_EQ(r["timing"]["qp_iterations"]["max"].get<double>(), 3);
  // Period 200 us: the solves of 201 .. 349 us miss it.
  EXPECT_EQ(r["timing"]["deadline_misses"].get<int>(), 149);
  EXPECT_EQ(r["timing"]["ticks"].get<int>(), SyntheticRun::kTicks);
  EXPECT_DOUBLE_EQ(r["realtime_factor"].get<double>(), 20.0);
  EXPECT_EQ(r["delay"], "fixed:100");
  for (const char* k : {"scenario", "controller", "mcu", "mode", "seed", "duration_s", "wall_s",
                        "realtime_factor", "tracking", "constraints", "timing", "link"})
    EXPECT_TRUE(r.contains(k)) << k;
  for (const char* k : {"frames_sent", "frames_received", "crc_errors", "dropped", "timeouts"})
    EXPECT_TRUE(r["link"].contains(k)) << k;
  const std::string md = report_markdown(r);
  EXPECT_NE(md.find("| norm |"), std::string::npos);
  EXPECT_NE(md.find("synthetic"), std::string::npos);
}

TEST(Export, OneCsvPerChannelWithHeaderAndOneRowPerEvent) {
  const std::string dir = scratch_dir("log");
  SyntheticRun run(dir);
  const auto files = export_csv(read_log(run.path), dir + "/csv");
  ASSERT_FALSE(files.empty());
  const auto truth = lines_of(dir + "/csv/NMPCM_TRUTH.csv");
  ASSERT_EQ(truth.size(), size_t{SyntheticRun::kTicks + 2});  // header + rows
  EXPECT_EQ(truth[0].rfind("utime,tick,x,y,z,phi,theta,psi,vx,vy,vz,", 0), 0u) << truth[0];
  // Every row has as many cells as the header; the values round-trip exactly.
  const auto count = [](const std::string& l) { return std::count(l.begin(), l.end(), ',') + 1; };
  for (const auto& l : truth) ASSERT_EQ(count(l), count(truth[0]));
  std::stringstream row(truth[26]);
  std::string cell;
  std::getline(row, cell, ',');
  EXPECT_EQ(cell, "500000");
  std::getline(row, cell, ',');
  std::getline(row, cell, ',');
  EXPECT_EQ(std::stod(cell), 2.0 * (1.0 - std::exp(-(500000 * 1e-6) / 0.5)));
  const auto timing = lines_of(dir + "/csv/NMPCM_TIMING.csv");
  EXPECT_EQ(timing.size(), size_t{SyntheticRun::kTicks + 1});
  EXPECT_NE(timing[0].find("solve_us"), std::string::npos);
  const auto wire = lines_of(dir + "/csv/NMPCM_WIRE_TX.csv");
  ASSERT_GT(wire.size(), 1u);
  EXPECT_EQ(wire[1], "0,3,\"010200\"");
  std::ifstream man(dir + "/csv/NMPCM_MANIFEST.json");
  EXPECT_TRUE(man.good());
  // The wire records' columns are messages.def's fields in its order (the log's
  // utime first): Status's last two came with log format 3.
  const auto status = lines_of(dir + "/csv/NMPCM_STATUS.csv");
  ASSERT_GE(status.size(), 1u);
  EXPECT_EQ(
      status[0],
      "utime,uptime_us,boot_counter,armed,failsafe,controller,frames_ok,crc_errors,decode_errors,"
      "loop_overruns,solver_failures,sensor_timeouts,stack_free_bytes,last_sensor_us,failsafe_us");
  const auto command = lines_of(dir + "/csv/NMPCM_COMMAND.csv");
  ASSERT_GE(command.size(), 1u);
  EXPECT_EQ(
      command[0],
      "utime,sensor_seq,rotor_radps_0,rotor_radps_1,rotor_radps_2,rotor_radps_3,u_0,u_1,u_2,u_3,t_"
      "rx_us,"
      "t_solve_start_us,t_solve_end_us,t_tx_us,solve_cycles,solve_us,qp_iterations,solver_status,"
      "controller,flags,apply_utime");
}

#ifdef NMPCM_LCM_LOGPLAYER
TEST(Recorder, LcmLogplayerReadsOurLogs) {
  // lcm-logplayer republishes every event; a file:// URL turns them into a new log.
  const std::string dir = scratch_dir("log");
  SyntheticRun run(dir);
  const std::string copy = dir + "/copy.lcm";
  const std::string cmd = std::string(NMPCM_LCM_LOGPLAYER) + " -s 1000 -l 'file://" + copy +
                          "?mode=w' " + run.path + " >/dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const RunLog a = read_log(run.path), b = read_log(copy);
  EXPECT_EQ(b.events, a.events);
  ASSERT_EQ(b.truth.size(), a.truth.size());
  EXPECT_EQ(b.truth.back().state[0], a.truth.back().state[0]);
  EXPECT_EQ(b.manifest.json, a.manifest.json);
}
#endif

// The records of wire messages are generated from messages.def (wire_lcm_gen.cpp):
// their LCM fingerprints are those of log format 3's hand-written types, so the logs
// written before still decode.
TEST(Recorder, WireRecordsKeepTheFingerprintsOfLogFormat3) {
  EXPECT_EQ(static_cast<uint64_t>(nmpcm_lcm::sensor_frame_t::getHash()), 0xcaf7294ad54929a1ull);
  EXPECT_EQ(static_cast<uint64_t>(nmpcm_lcm::motor_command_t::getHash()), 0x528b5078fdf983b2ull);
  EXPECT_EQ(static_cast<uint64_t>(nmpcm_lcm::status_t::getHash()), 0xf0a6483eaf845a14ull);
}

// Every field of a wire message survives its record and back, bit for bit, at the
// extremes of its type (the records widen unsigned fields to signed LCM types).
TEST(Recorder, WireRecordsHoldEveryFieldOfTheirMessage) {
  nmpcm::protocol::SensorFrame sf{};
  sf.sensor_seq = 0xffffffffu;
  sf.sim_time_us = 0x7fffffffffffffffull;
  sf.valid = 0xff;
  for (int i = 0; i < 12; ++i) sf.truth_state[i] = 0.5f + static_cast<float>(i);
  sf.accel_B_mps2[2] = -9.81f;
  sf.range_m = 3.25f;
  sf.ref_mode = 1;
  sf.ref_att_rad[1] = -0.125f;
  nmpcm_lcm::sensor_frame_t rec{};
  nmpcm::rig::to_record(sf, &rec);
  EXPECT_EQ(rec.sensor_seq, 0xffffffffll);
  EXPECT_EQ(rec.valid, 255);
  nmpcm::protocol::SensorFrame back{};
  nmpcm::rig::from_record(rec, &back);
  uint8_t a[nmpcm::protocol::kMaxFrameBytes], b[nmpcm::protocol::kMaxFrameBytes];
  const size_t na = nmpcm::protocol::encode_frame(sf, 1, a, sizeof(a));
  const size_t nb = nmpcm::protocol::encode_frame(back, 1, b, sizeof(b));
  ASSERT_EQ(na, nb);
  EXPECT_EQ(std::memcmp(a, b, na), 0);

  nmpcm::protocol::MotorCommand mc{};
  mc.flags = 0xffff;
  mc.qp_iterations = 0xffff;
  mc.solve_cycles = 0xfffffffeu;
  mc.t_tx_us = 123456789012ull;
  mc.u[3] = -0.0625f;
  nmpcm_lcm::motor_command_t cr{};
  nmpcm::rig::to_record(mc, &cr);
  EXPECT_EQ(cr.flags, 0xffff);
  EXPECT_EQ(cr.qp_iterations, 0xffff);
  EXPECT_EQ(cr.solve_cycles, 0xfffffffell);
  EXPECT_EQ(cr.t_tx_us, 123456789012ll);
  EXPECT_EQ(cr.u[3], -0.0625f);

  nmpcm::protocol::Status st{};
  st.boot_counter = 0xffffffffu;
  st.failsafe_us = 42;
  nmpcm_lcm::status_t sr{};
  nmpcm::rig::to_record(st, &sr);
  EXPECT_EQ(sr.boot_counter, 0xffffffffll);
  EXPECT_EQ(sr.failsafe_us, 42);
}
