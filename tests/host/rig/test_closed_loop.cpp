// Closed-loop sessions on the in-process emulated MCU (the firmware's host board,
// every byte through the real protocol codec): hover stays put, a step reaches
// its target with NMPC-PID, the PID alone flies too, a lockstep run is
// bit-for-bit repeatable for a seed, the delay policy reaches the plant, and the EKF
// flies a fast figure eight and holds a hover with a noisier IMU; the full-state NMPC
// leaves its torque bounds on slow motors and a heavier drone.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <string>

#include "nmpcm/rig/host_controller.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/session.hpp"
#include "nmpcm/sim/scenario.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;

namespace {

SessionOptions options(const std::string& name, const std::string& scenario_json,
                       const std::string& controller) {
  SessionOptions o;
  o.scenario = name;
  o.scenario_json = scenario_json;
  o.controller = nmpcm::rig::ControllerChoice::parse(controller);
  o.mcu = "emulated";
  o.out_dir = scratch_dir(name + "-" + controller);
  return o;
}

double dist3(const double a[3], const double b[3]) {
  double s = 0;
  for (int i = 0; i < 3; ++i) s += (a[i] - b[i]) * (a[i] - b[i]);
  return std::sqrt(s);
}

// Largest distance of the truth from p over the log.
double max_deviation(const RunLog& log, const double p[3]) {
  double m = 0;
  for (const auto& t : log.truth) m = std::max(m, dist3(t.state, p));
  return m;
}

}  // namespace

TEST(ClosedLoop, HoverStaysPutWithNMPCPID) {
  const SessionOptions o = options("hover", hover_scenario(3.0), "nmpc-pid");
  const SessionResult r = run_session(o);
  const RunLog log = read_log(r.log_path);
  const double p[3] = {0, 0, 1};
  EXPECT_LT(max_deviation(log, p), 0.05);
  EXPECT_EQ(log.truth.size(), 151u);  // 3 s at 50 Hz, plus the closing truth
  EXPECT_EQ(r.report["constraints"]["input_violations"].get<int>(), 0);
  EXPECT_EQ(r.report["link"]["timeouts"].get<int>(), 0);
  EXPECT_EQ(r.report["link"]["crc_errors"].get<int>(), 0);
  EXPECT_TRUE(r.report["ok"].get<bool>());
  // Every tick was answered armed, by the NMPC.
  for (const auto& t : log.timing) ASSERT_EQ(t.armed, 1) << "tick " << t.tick;
}

// The paper's step (sim/scenarios/paper-step.json, 20 s of simulation, well
// under a second of wall time in lockstep).
SessionOptions paper_step(const std::string& controller) {
  SessionOptions o;
  o.scenario = "paper-step";
  o.controller = nmpcm::rig::ControllerChoice::parse(controller);
  o.out_dir = scratch_dir("paper-step-" + controller);
  return o;
}

TEST(ClosedLoop, PaperStepReachesTheTargetWithNMPCPID) {
  const SessionResult r = run_session(paper_step("nmpc-pid"));
  const auto& tr = r.report["tracking"];
  EXPECT_NEAR(tr["step_size_m"].get<double>(), std::sqrt(25.0 + 25.0 + 4.85 * 4.85), 1e-9);
  EXPECT_LT(tr["final_error_m"].get<double>(), 0.1) << r.report.dump(2);
  ASSERT_TRUE(tr["settled"].get<bool>()) << r.report.dump(2);
  EXPECT_LT(tr["settling_time_s"].get<double>(), 10.0);
  EXPECT_LT(tr["overshoot_pct"].get<double>(), 10.0);
  EXPECT_EQ(r.report["constraints"]["input_violations"].get<int>(), 0);
  EXPECT_GT(r.report["timing"]["solve_us"]["p50"].get<double>(), 0.0);
  EXPECT_GT(r.report["timing"]["qp_iterations"]["max"].get<double>(), 0.0);
  EXPECT_EQ(r.report["timing"]["ticks"].get<int>(), 1000);
}

TEST(ClosedLoop, PaperStepWithTheCascadedPidAlone) {
  const SessionResult r = run_session(paper_step("pid"));
  const auto& tr = r.report["tracking"];
  EXPECT_LT(tr["final_error_m"].get<double>(), 0.2) << r.report.dump(2);
  EXPECT_TRUE(tr["settled"].get<bool>());
  // The PID runs no QP.
  EXPECT_EQ(r.report["timing"]["qp_iterations"]["max"].get<double>(), 0.0);
}

// yaw-steps-pi: 0 -> 3.0 rad (1 s) -> -3.0 rad (11 s) -> 3.0 rad (16 s) at (0, 0, 1) m. The
// short way between 3.0 and -3.0 crosses +-pi (0.28 rad), the long way crosses 0 (6 rad):
// every controller's yaw (the plant's, in [-pi, pi]) stays near +-pi after 11 s and ends on
// the reference (on the circle). The first step, 3 rad, overshoots by at most 5 % (the PID's
// yaw braking profile, the NMPC-PID tracking it, the full-state NMPC's yaw lead bounded by
// its rate guidance over the horizon: 15 %, 35 % and 12 % without them).
TEST(ClosedLoop, YawStepsAcrossPiTakeTheShortWayEveryController) {
  for (const char* c : {"pid", "nmpc-pid", "nmpc-full"}) {
    SessionOptions o;
    o.scenario = "yaw-steps-pi";
    o.controller = nmpcm::rig::ControllerChoice::parse(c);
    o.out_dir = scratch_dir(std::string("yaw-steps-pi-") + c);
    const SessionResult r = run_session(o);
    const RunLog log = read_log(r.log_path);
    ASSERT_FALSE(log.truth.empty());
    double nearest_zero = 10;
    double yaw = log.truth.front().state[5], peak = yaw;  // unwrapped, over the first step
    for (const auto& t : log.truth) {
      if (t.utime > 11500000) nearest_zero = std::min(nearest_zero, std::fabs(t.state[5]));
      yaw += std::remainder(t.state[5] - yaw, 2 * M_PI);
      if (t.utime < 11000000) peak = std::max(peak, yaw);
    }
    EXPECT_GT(peak, 2.9) << c << ": the first step not reached";
    EXPECT_LT(peak, 3.0 * 1.05) << c << ": overshoot";
    const auto& last = log.truth.back();
    const double err = std::remainder(last.state[5] - last.ref_yaw_rad, 2 * M_PI);
    EXPECT_GT(nearest_zero, 2.5) << c << ": turned through 0, the long way";
    EXPECT_LT(std::fabs(err), 0.05) << c;
    EXPECT_EQ(r.report["constraints"]["input_violations"].get<int>(), 0) << c;
  }
}

// --pid-gains paper reaches the MCU (Config.pid_gains): the paper's own PID on the paper
// step settles late, as in the paper's Table II (14.1 s), where the tuned set settles in
// about 5.3 s. (Its overshoot is in z alone; the rig's overshoot is the error norm's.)
TEST(ClosedLoop, PaperStepWithThePapersPidGains) {
  SessionOptions o = paper_step("pid");
  o.pid_gains = "paper";
  o.duration_s = 25;
  o.out_dir = scratch_dir("paper-step-pid-paper-gains");
  const SessionResult r = run_session(o);
  const auto& tr = r.report["tracking"];
  ASSERT_TRUE(tr["settled"].get<bool>()) << r.report.dump(2);
  EXPECT_GT(tr["settling_time_s"].get<double>(), 10.0);
  EXPECT_LT(tr["settling_time_s"].get<double>(), 20.0);
  EXPECT_EQ(r.report["constraints"]["input_violations"].get<int>(), 0);
}

TEST(ClosedLoop, LockstepRunIsBitForBitRepeatableForASeed) {
  SessionOptions a = options("rep-a", hover_scenario(2.0), "nmpc-pid");
  SessionOptions b = options("rep-b", hover_scenario(2.0), "nmpc-pid");
  SessionOptions c = options("rep-c", hover_scenario(2.0), "nmpc-pid");
  a.virtual_cycles = b.virtual_cycles = c.virtual_cycles = true;
  a.seed = b.seed = 11;
  c.seed = 12;
  const RunLog la = read_log(run_session(a).log_path);
  const RunLog lb = read_log(run_session(b).log_path);
  const RunLog lc = read_log(run_session(c).log_path);
  ASSERT_EQ(la.events, lb.events);
  ASSERT_EQ(la.truth.size(), lb.truth.size());
  // Every event equal, apart from the host wall-clock fields.
  auto zero_wall = [](RunLog l) {
    for (auto& t : l.timing) t.round_trip_wall_ns = t.host_solve_wall_ns = 0;
    l.end.wall_s = 0;
    return l;
  };
  const RunLog za = zero_wall(la), zb = zero_wall(lb);
  for (size_t k = 0; k < za.truth.size(); ++k) {
    ASSERT_EQ(std::memcmp(za.truth[k].state, zb.truth[k].state, sizeof(za.truth[k].state)), 0)
        << "tick " << k;
  }
  ASSERT_EQ(za.sensors.size(), zb.sensors.size());
  for (size_t k = 0; k < za.sensors.size(); ++k) {
    ASSERT_EQ(
        std::memcmp(za.sensors[k].accel_B_mps2, zb.sensors[k].accel_B_mps2, sizeof(float) * 3), 0);
  }
  ASSERT_EQ(za.commands.size(), zb.commands.size());
  for (size_t k = 0; k < za.commands.size(); ++k) {
    ASSERT_EQ(
        std::memcmp(za.commands[k].rotor_radps, zb.commands[k].rotor_radps, sizeof(float) * 4), 0);
    ASSERT_EQ(za.commands[k].solve_us, zb.commands[k].solve_us);
  }
  // The raw bytes of both directions are identical too.
  ASSERT_EQ(za.wire_tx.size(), zb.wire_tx.size());
  ASSERT_EQ(za.wire_rx.size(), zb.wire_rx.size());
  for (size_t k = 0; k < za.wire_tx.size(); ++k)
    ASSERT_EQ(za.wire_tx[k].data, zb.wire_tx[k].data) << k;
  for (size_t k = 0; k < za.wire_rx.size(); ++k)
    ASSERT_EQ(za.wire_rx[k].data, zb.wire_rx[k].data) << k;
  // Another seed gives other sensor noise.
  bool differs = false;
  for (size_t k = 0; k < lc.sensors.size() && k < la.sensors.size(); ++k)
    differs = differs || std::memcmp(lc.sensors[k].accel_B_mps2, la.sensors[k].accel_B_mps2,
                                     sizeof(float) * 3) != 0;
  EXPECT_TRUE(differs);
}

TEST(ClosedLoop, FixedDelayIsAppliedToThePlant) {
  SessionOptions o = options("delay", step_scenario("test-step", 1.0, 1, 0, 1), "nmpc-pid");
  o.delay = nmpcm::rig::DelayPolicy::parse("fixed:4500");
  const SessionResult r = run_session(o);
  const RunLog log = read_log(r.log_path);
  ASSERT_FALSE(log.commands.empty());
  for (const auto& c : log.commands) {
    // 4.5 ms rounds up to the next 1 ms physics step.
    ASSERT_EQ(c.apply_utime - c.utime, 5000) << "tick " << c.sensor_seq;
  }
  for (const auto& t : log.timing) ASSERT_EQ(t.delay_us, 4500);
}

TEST(ClosedLoop, IpoptBaselineAppliesItsRealSolveTimeAsTheDelay) {
  if (!have_ipopt_controller()) GTEST_SKIP() << "this build has no host/ipopt";
  SessionOptions o = options("ipopt", step_scenario("test-step", 0.4, 0.5, 0, 1.2), "nmpc-ipopt");
  o.delay = nmpcm::rig::DelayPolicy::parse("measured");
  const SessionResult r = run_session(o);
  const RunLog log = read_log(r.log_path);
  ASSERT_EQ(log.timing.size(), 20u);
  ASSERT_EQ(log.commands.size(), 20u);
  for (size_t k = 0; k < log.timing.size(); ++k) {
    const auto& t = log.timing[k];
    EXPECT_GT(t.host_solve_wall_ns, 0);
    EXPECT_GT(t.qp_iterations, 0);  // IPOPT iterations
    EXPECT_EQ(t.delay_us, t.solve_us);
    // Rounded up to whole 1 ms physics steps.
    EXPECT_EQ(log.commands[k].apply_utime - log.commands[k].utime,
              (t.delay_us + 999) / 1000 * 1000);
    // The plant got the host's command, not the MCU's (which holds).
    EXPECT_GT(t.u[0], 17.5 - 1e-6);
  }
  EXPECT_FALSE(r.manifest["host_controller"].is_null());
  // It asks for more than hover thrust to climb to the target (what the plant then
  // does depends on the measured delay, i.e. on how loaded this host is).
  EXPECT_GT(log.timing.front().u[0], 2.11 * 9.8);
}

// figure8-fast-ekf: the 3.1-3.7 m/s figure eight on the EKF (IMU, flow, range as shipped), the
// session started on the trajectory, moving, before the first range sample. The full-state
// NMPC's position RMSE over the run stays within 15 cm (issue 16's figure; 2.3 cm measured at
// seed 12); every frame was estimated (no tick held for want of an estimate: the NMPC ran).
TEST(ClosedLoop, FastFigureEightOnTheEkfWithTheFullStateNmpcWithin15Cm) {
  SessionOptions o;
  o.scenario = "figure8-fast-ekf";
  o.controller = nmpcm::rig::ControllerChoice::parse("nmpc-full");
  o.out_dir = scratch_dir("figure8-fast-ekf-nmpc-full");
  const SessionResult r = run_session(o);
  ASSERT_TRUE(r.report["ok"].get<bool>()) << r.report.dump(2);
  const RunLog log = read_log(r.log_path);
  ASSERT_FALSE(log.commands.empty());
  for (const auto& c : log.commands)
    ASSERT_NE(c.flags & nmpcm::protocol::kFlagEstimatorEkf, 0) << "tick " << c.sensor_seq;
  const auto& tr = r.report["tracking"];
  EXPECT_LT(tr["rmse_m"].get<double>(), 0.15) << r.report.dump(2);
  EXPECT_LT(tr["max_m"].get<double>(), 0.3);
  EXPECT_EQ(r.report["constraints"]["input_violations"].get<int>(), 0);
}

// figure8-fast-ekf with the flow and range 50 ms late: the rig sends their ages (55 ms) in
// Config, and the full-state NMPC on the EKF tracks within 8 cm RMS (4.5 cm measured); with
// --ekf-delays firmware (none sent: the fixed 15 ms) it is more than twice as far off (18 cm).
TEST(ClosedLoop, FastFigureEightWithFiftyMillisecondSensorsNeedsTheDelaysSent) {
  std::ifstream in(nmpcm::sim::scenario_dir() + "/figure8-fast-ekf.json");
  nlohmann::json s = nlohmann::json::parse(in);
  s["sensors"]["flow"]["delay_s"] = 0.05;
  s["sensors"]["range"]["delay_s"] = 0.05;
  double rmse_m[2] = {0, 0};
  int i = 0;
  for (const char* mode : {"sensors", "firmware"}) {
    SessionOptions o = options(std::string("figure8-fast-ekf-50ms-") + mode, s.dump(), "nmpc-full");
    o.ekf_delays = mode;
    const SessionResult r = run_session(o);
    ASSERT_TRUE(r.report["ok"].get<bool>()) << r.report.dump(2);
    EXPECT_EQ(r.manifest["ekf_delays_sent"].get<bool>(), i == 0);
    if (i == 0) {
      EXPECT_NEAR(r.manifest["ekf_flow_delay_s"].get<double>(), 0.055, 1e-6);
      EXPECT_NEAR(r.manifest["ekf_range_delay_s"].get<double>(), 0.055, 1e-6);
    }
    rmse_m[i++] = r.report["tracking"]["rmse_m"].get<double>();
  }
  EXPECT_LT(rmse_m[0], 0.08);
  EXPECT_GT(rmse_m[1], 2.0 * rmse_m[0]);
}

// sim/scenarios/hover.json on the EKF with the IMU's noise densities imu_noise_x times the
// shipped ones (the ekf-sensors campaign's levels), the session's position RMSE [m].
double ekf_hover_rmse(const std::string& controller, double imu_noise_x) {
  std::ifstream in(nmpcm::sim::scenario_dir() + "/hover.json");
  nlohmann::json s = nlohmann::json::parse(in);
  s["estimator"] = "ekf";
  s["sensors"]["imu"]["accel_noise_density"] = 0.004 * imu_noise_x;
  s["sensors"]["imu"]["gyro_noise_density"] = 0.0005 * imu_noise_x;
  SessionOptions o = options("hover-ekf-" + std::to_string(static_cast<int>(imu_noise_x)) + "x",
                             s.dump(), controller);
  const SessionResult r = run_session(o);
  EXPECT_TRUE(r.report["ok"].get<bool>()) << r.report.dump(2);
  EXPECT_EQ(r.report["constraints"]["input_violations"].get<int>(), 0);
  return r.report["rmse_m"].get<double>();
}

// Hover on the EKF with a noisier IMU: no drift. Before frames carried the mean of their IMU
// samples and the EKF aligned its tilt on the first frames, the PID's hover RMSE was 45 cm at
// 5x and 2.7 m at 20x, the full-state NMPC's 7.5 cm and 1.6 m (docs/firmware.md).
TEST(ClosedLoop, EkfHoverAtFiveAndTwentyTimesTheImuNoiseDoesNotDrift) {
  EXPECT_LT(ekf_hover_rmse("pid", 5), 0.10);
  EXPECT_LT(ekf_hover_rmse("pid", 20), 0.40);
  EXPECT_LT(ekf_hover_rmse("nmpc-full", 5), 0.03);
  EXPECT_LT(ekf_hover_rmse("nmpc-full", 20), 0.10);
}

// Issue 16's gust along the axes: sim/scenarios/gust-in-wind.json's 6 N gust for 1 s at 8 s
// turned to 0 and 180 deg (along and against its 1 N wind along +x) and at 90 deg without the
// wind, nmpc-full on the truth estimator. Back within 5 cm within 3 s of the gust's end (the
// last tick over 5 cm, less the end): 3.40-3.54 s while a drone pushed away was asked to come
// back at 0.9 |e| (the tilt that takes, left at the gust's end, swung it 0.9 m past the
// setpoint); the pushed-away law k_away |e| (full_state_reference.hpp) gives 2.8-2.9 s. The
// largest deviation stays below 1.25 m (1.17-1.18 m; the limit any controller can reach with
// the gust's end unknown is about 1 m: docs/results.md, "The physical limit").
TEST(ClosedLoop, SixNewtonGustAlongTheAxesFullStateBackWithinFiveCmInThreeSeconds) {
  struct Case {
    double deg, wind_N;
  };
  for (const Case c : {Case{0, 1}, Case{180, 1}, Case{90, 0}}) {
    std::ifstream in(nmpcm::sim::scenario_dir() + "/gust-in-wind.json");
    nlohmann::json s = nlohmann::json::parse(in);
    auto& g = s["disturbances"]["gusts"][0];
    const double t0 = g["t_s"].get<double>(), t1 = t0 + g["duration_s"].get<double>();
    const double a = c.deg * M_PI / 180.0;
    g["force_N"] = {6.0 * std::cos(a), 6.0 * std::sin(a), 0.0};
    s["disturbances"]["wind_N"] = {c.wind_N, 0.0, 0.0};
    const std::string name = "gust-" + std::to_string(static_cast<int>(c.deg)) + "-wind" +
                             std::to_string(static_cast<int>(c.wind_N));
    const SessionResult r = run_session(options(name, s.dump(), "nmpc-full"));
    ASSERT_TRUE(r.report["ok"].get<bool>()) << r.report.dump(2);
    const RunLog log = read_log(r.log_path);
    ASSERT_FALSE(log.truth.empty());
    double max_err = 0, last_out = t1;
    for (const auto& t : log.truth) {
      const double ts = static_cast<double>(t.utime) * 1e-6;
      if (ts < t0) continue;
      const double e = dist3(t.state, t.ref_pos_W_m);
      max_err = std::max(max_err, e);
      if (e > 0.05) last_out = ts;
    }
    std::printf("%s: max error %.3f m, back within 5 cm %.2f s after the gust's end\n",
                name.c_str(), max_err, last_out - t1);
    EXPECT_LT(max_err, 1.25) << name;
    EXPECT_LE(last_out - t1, 3.0) << name;
    EXPECT_LT(last_out, log.truth.back().utime * 1e-6 - 1.0) << name << ": not back by the end";
  }
}

// The envelope campaign's fast figure eight (sim/campaigns/envelope/f8-3x1-7s.json) on motors
// 2.4 times slower than the rig's default (48 ms; the paper's model has no lag at all) and a
// drone of 1.24 times the model's inertia, no wind: the envelope-random campaign's failing
// corner (docs/controller.md, "Motor lag"). Without the App's lag compensation and inertia
// margin the full-state NMPC swung its roll and pitch torques from bound to bound (1564 of
// the 2000 roll/pitch commands at a bound, RMSE 0.20 m); with them 83 and 4 mm.
TEST(ClosedLoop, FullStateNmpcOnSlowMotorsAndAHeavierDroneLeavesTheTorqueBounds) {
  std::ifstream in(nmpcm::sim::scenario_dir() + "/../campaigns/envelope/f8-3x1-7s.json");
  ASSERT_TRUE(in.good());
  nlohmann::json s = nlohmann::json::parse(in);
  s["motor"]["time_constant_s"] = 0.048;
  s["disturbances"]["inertia_scale"] = 1.24;
  SessionOptions o = options("f8-3x1-slow-motors", s.dump(), "nmpc-full");
  const SessionResult r = run_session(o);
  ASSERT_TRUE(r.report["ok"].get<bool>()) << r.report.dump(2);
  const auto& bound = r.report["input_bound_ticks"];
  const int at_bound = bound["u2"].get<int>() + bound["u3"].get<int>();
  std::printf("roll/pitch torques at a bound: %d ticks; RMSE %.4f m\n", at_bound,
              r.report["rmse_m"].get<double>());
  EXPECT_LT(at_bound, 400);
  EXPECT_LT(r.report["rmse_m"].get<double>(), 0.05);
  EXPECT_EQ(r.report["constraints"]["input_violations"].get<int>(), 0);
}
