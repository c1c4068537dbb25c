// Closed loop through EmulatedMcu: the App's bytes in and out through the real codec,
// its rotor commands unmixed into U and applied to the paper's model (core QuadModel,
// double, RK4). No MuJoCo here (sim/ and the rig do that); this checks the App's whole
// tick (estimate -> reference -> controller -> mixer) flies, per controller and with the
// EKF on raw sensors.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "firmware_test_util.hpp"
#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/mixer.hpp"
#include "nmpcm/core/quad_model.hpp"

namespace nmpcm::test {
namespace {

using protocol::ControllerKind;
using Plant = core::QuadModel<double>;
using PlantRk4 = core::Rk4<Plant, 8>;

struct Flight {
  double x[12] = {};
  double max_tilt = 0.0;
  double min_z = 1e9;
  int failsafe_ticks = 0;
  int fallback_ticks = 0;
  int nonfinite = 0;
  int saturated_ticks = 0;    // commands flagged kFlagSaturated
  double max_err_late_m = 0;  // largest |p - ref| over the second half of the flight
  double max_err_m = 0;       // largest |p - ref| over the flight (from the Gust's start)
  int saturated_after = 0;    // flagged commands after the gust's end + 3 s (Gust)
};

// A gust: an extra external acceleration [m/s^2, world] on [t0_s, t1_s).
struct Gust {
  double t0_s = 0;
  double t1_s = 0;
  double accel_W[3] = {};
};

// Sensors of the plant state x under input u (specific force, body rates, flow, range).
// dist_W (3, optional): the external acceleration [m/s^2, world] the plant is pushed by.
protocol::SensorFrame raw_sensors(const double x[12], const double u[4], const Plant& plant,
                                  const double* dist_W = nullptr) {
  protocol::SensorFrame f{};
  const double phi = x[core::kPhi], th = x[core::kTheta], psi = x[core::kPsi];
  // Thrust along body z (and the external force, below) is the specific force of this model.
  f.accel_B_mps2[2] = static_cast<float>(u[core::kU1] / plant.params().mass_kg);
  const double pd = x[core::kPhiDot], td = x[core::kThetaDot], sd = x[core::kPsiDot];
  f.gyro_B_radps[0] = static_cast<float>(pd - std::sin(th) * sd);
  f.gyro_B_radps[1] = static_cast<float>(std::cos(phi) * td + std::sin(phi) * std::cos(th) * sd);
  f.gyro_B_radps[2] = static_cast<float>(-std::sin(phi) * td + std::cos(phi) * std::cos(th) * sd);
  const double cf = std::cos(phi), sf = std::sin(phi), ct = std::cos(th), st = std::sin(th);
  const double cp = std::cos(psi), sp = std::sin(psi);
  const double R[3][3] = {{cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf},
                          {sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf},
                          {-st, ct * sf, ct * cf}};
  if (dist_W != nullptr) {  // R^T d
    for (int i = 0; i < 3; ++i) {
      f.accel_B_mps2[i] +=
          static_cast<float>(R[0][i] * dist_W[0] + R[1][i] * dist_W[1] + R[2][i] * dist_W[2]);
    }
  }
  const double range = x[core::kZ] / (cf * ct);
  for (int i = 0; i < 2; ++i) {
    const double v_B = R[0][i] * x[core::kVx] + R[1][i] * x[core::kVy] + R[2][i] * x[core::kVz];
    f.flow_B_radps[i] = static_cast<float>(v_B / range);
  }
  f.range_m = static_cast<float>(range);
  f.valid = protocol::kValidImu | protocol::kValidFlow | protocol::kValidRange;
  return f;
}

// Flies `seconds` from x0 towards ref with the given controller and estimator.
// The tick period is the configured ts_s (the RTI shifts by one interval per tick).
Flight fly(ControllerKind kind, protocol::Estimator est, const double x0[12], const float ref[3],
           double seconds, float ts_s = app::kDefaultTsS, int horizon = 0,
           const double* dist_W = nullptr, const Gust* gust = nullptr) {
  const uint64_t kTickUs = static_cast<uint64_t>(std::lround(ts_s * 1e6));
  McuLink link(boards::host::CycleSource::kVirtual);
  protocol::Config c = arm_config(kind);
  c.estimator = static_cast<uint8_t>(est);
  c.ts_s = ts_s;
  c.horizon = static_cast<uint8_t>(horizon);
  c.sensor_timeout_ms = static_cast<uint16_t>(std::lround(ts_s * 1e3 * 2.5));
  link.send(c);
  Plant plant;
  if (dist_W != nullptr) plant.set_disturbance_accel(dist_W);
  double base_W[3] = {};
  if (dist_W != nullptr)
    for (int i = 0; i < 3; ++i) base_W[i] = dist_W[i];
  double now_W[3] = {base_W[0], base_W[1], base_W[2]};
  const core::Mixer<double> mixer;
  Flight out;
  for (int i = 0; i < 12; ++i) out.x[i] = x0[i];
  double u[4] = {plant.hover_thrust_N(), 0.0, 0.0, 0.0};
  const int ticks = static_cast<int>(seconds * 1e6 / static_cast<double>(kTickUs));
  for (int k = 0; k < ticks; ++k) {
    const uint64_t t = kTickUs * static_cast<uint64_t>(k);
    link.mcu.set_time_us(t);
    if (gust != nullptr) {
      const double ts = static_cast<double>(t) * 1e-6;
      const bool on = ts >= gust->t0_s && ts < gust->t1_s;
      for (int i = 0; i < 3; ++i) now_W[i] = base_W[i] + (on ? gust->accel_W[i] : 0.0);
      plant.set_disturbance_accel(now_W);
    }
    protocol::SensorFrame f =
        raw_sensors(out.x, u, plant, dist_W != nullptr || gust != nullptr ? now_W : nullptr);
    f.sensor_seq = static_cast<uint32_t>(k);
    f.sim_time_us = t;
    f.valid |= protocol::kValidTruth;
    for (int i = 0; i < 12; ++i) f.truth_state[i] = static_cast<float>(out.x[i]);
    f.ref_mode = static_cast<uint8_t>(protocol::RefMode::kPosition);
    for (int i = 0; i < 3; ++i) f.ref_pos_W_m[i] = ref[i];
    link.send(f);
    const auto cmds = link.take<protocol::MotorCommand>();
    EXPECT_EQ(cmds.size(), 1u);
    if (cmds.size() != 1u) break;
    const protocol::MotorCommand& m = cmds[0];
    EXPECT_EQ(m.sensor_seq, f.sensor_seq);
    if ((m.flags & protocol::kFlagFailsafe) != 0) ++out.failsafe_ticks;
    if ((m.flags & protocol::kFlagFallback) != 0) ++out.fallback_ticks;
    if ((m.flags & protocol::kFlagSaturated) != 0) ++out.saturated_ticks;
    if ((m.flags & protocol::kFlagSaturated) != 0 && gust != nullptr &&
        static_cast<double>(t) * 1e-6 >= gust->t1_s + 3.0)
      ++out.saturated_after;

    double w[4];
    for (int i = 0; i < 4; ++i) {
      if (!std::isfinite(m.rotor_radps[i])) ++out.nonfinite;
      w[i] = m.rotor_radps[i];
    }
    mixer.unmix(w, u);
    double xn[12];
    PlantRk4::integrate(plant, out.x, u, static_cast<double>(kTickUs) * 1e-6, xn);
    for (int i = 0; i < 12; ++i) out.x[i] = xn[i];
    if (out.x[core::kZ] < 0.0) {  // the ground
      out.x[core::kZ] = 0.0;
      if (out.x[core::kVz] < 0.0) out.x[core::kVz] = 0.0;
    }
    out.min_z = std::min(out.min_z, out.x[core::kZ]);
    double e2 = 0.0;
    for (int i = 0; i < 3; ++i) e2 += (out.x[i] - ref[i]) * (out.x[i] - ref[i]);
    if (gust == nullptr || static_cast<double>(t) * 1e-6 >= gust->t0_s)
      out.max_err_m = std::max(out.max_err_m, std::sqrt(e2));
    if (2 * k >= ticks) out.max_err_late_m = std::max(out.max_err_late_m, std::sqrt(e2));
    out.max_tilt = std::max(out.max_tilt,
                            std::max(std::fabs(out.x[core::kPhi]), std::fabs(out.x[core::kTheta])));
  }
  return out;
}

std::string kind_name(const ::testing::TestParamInfo<ControllerKind>& i) {
  static const char* const kNames[] = {"Pid", "NmpcPid", "NmpcFull", "Hold"};
  return kNames[static_cast<int>(i.param)];
}

class ClosedLoopStep : public ::testing::TestWithParam<ControllerKind> {};

TEST_P(ClosedLoopStep, PaperStepWithGroundTruthReachesTheSetpoint) {
  // The paper's step: (0, 0, 0.15) -> (5, 5, 5) m.
  const double x0[12] = {0.0, 0.0, 0.15};
  const float ref[3] = {5.0f, 5.0f, 5.0f};
  // Every controller at the firmware's default horizon (N = 10, the full-state weights' too).
  const int horizon = 0;
  const Flight f =
      fly(GetParam(), protocol::Estimator::kTruth, x0, ref, 25.0, app::kDefaultTsS, horizon);
  std::printf("%s: final (%.3f, %.3f, %.3f) m, max tilt %.3f rad, fallback ticks %d\n",
              kind_name({GetParam(), 0}).c_str(), f.x[0], f.x[1], f.x[2], f.max_tilt,
              f.fallback_ticks);
  EXPECT_EQ(f.failsafe_ticks, 0);
  EXPECT_EQ(f.nonfinite, 0);
  // An early tick of the NMPC-PID falls back to the PID: the core's QP reports NaN on the
  // solve after a warm start while the PID's references sit on the input bounds (reported
  // to the core). The App restarts the NMPC and keeps flying; more than 1 % of the ticks
  // would be a regression.
  EXPECT_LE(f.fallback_ticks, 25 * 50 / 100);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(f.x[i], ref[i], 0.15) << "axis " << i;
  for (int i = 6; i < 12; ++i) EXPECT_NEAR(f.x[i], 0.0, 0.05) << "rate " << i;
  EXPECT_LT(f.max_tilt, 0.6);  // the soft bounds: 0.5 rad (paper layout), 0.3 rad (full state)
}

class ClosedLoopWind : public ::testing::TestWithParam<ControllerKind> {};

TEST_P(ClosedLoopWind, OneNewtonWindLeavesTwoCentimetresOnTruthTenOnTheEkf) {
  // 1 N along (+x, +y) / sqrt(2) on the 2.11 kg plant: without the disturbance estimate the
  // PID (no horizontal integrator) sat 1.5 m off. Hover at (0, 0, 1) m for 20 s; the error
  // over the last 10 s: <= 2 cm on the truth estimator (the figure); on the EKF,
  // whose disturbance states read the accelerometer's excess over the thrust and whose x/y
  // only integrate velocity, <= 10 cm (pid and nmpc-pid: 5.8 and 5.6 cm, nmpc-full 0.1 cm).
  const double d = 1.0 / 2.11 / std::sqrt(2.0);
  const double dist[3] = {d, d, 0.0};
  const double x0[12] = {0.0, 0.0, 1.0};
  const float ref[3] = {0.0f, 0.0f, 1.0f};
  for (const protocol::Estimator est : {protocol::Estimator::kTruth, protocol::Estimator::kEkf}) {
    const Flight f = fly(GetParam(), est, x0, ref, 20.0, app::kDefaultTsS, 0, dist);
    std::printf("%s %s: error over 10-20 s <= %.4f m, saturated ticks %d\n",
                kind_name({GetParam(), 0}).c_str(),
                est == protocol::Estimator::kEkf ? "EKF" : "truth", f.max_err_late_m,
                f.saturated_ticks);
    EXPECT_EQ(f.failsafe_ticks, 0);
    EXPECT_EQ(f.nonfinite, 0);
    EXPECT_LE(f.max_err_late_m, est == protocol::Estimator::kEkf ? 0.10 : 0.02);
  }
}

INSTANTIATE_TEST_SUITE_P(Controllers, ClosedLoopWind,
                         ::testing::Values(ControllerKind::kPid, ControllerKind::kNmpcPid,
                                           ControllerKind::kNmpcFull),
                         kind_name);

class ClosedLoopGust : public ::testing::TestWithParam<ControllerKind> {};

TEST_P(ClosedLoopGust, SixNewtonsInAnyDirectionRecoversAndUnsaturates) {
  // Issue 16's gust: 6 N for 1 s at 4 s (the wind's transient over), from 0, 45, 90 and
  // 180 deg, with and without a 1 N wind along +x, holding (0, 0, 1) m on the truth
  // estimator. Never divergent: the largest error from the gust on stays below 2 m (the
  // 1 s gust alone pushes an untilted 2.11 kg drone 1.42 m; the limit any controller can
  // reach is about 1 m: docs/results.md, "Wind and gusts"); 9 s after the gust's end the
  // drone is back within 5 cm and from 3 s after it no command is saturated (no wind-up);
  // while the gust lasts, the bounds are hit and flagged.
  const double x0[12] = {0.0, 0.0, 1.0};
  const float ref[3] = {0.0f, 0.0f, 1.0f};
  const double m = 2.11;
  for (const double wind_N : {0.0, 1.0}) {
    for (const double deg : {0.0, 45.0, 90.0, 180.0}) {
      Gust g;
      g.t0_s = 4.0;
      g.t1_s = 5.0;
      g.accel_W[0] = 6.0 / m * std::cos(deg * M_PI / 180.0);
      g.accel_W[1] = 6.0 / m * std::sin(deg * M_PI / 180.0);
      const double wind[3] = {wind_N / m, 0.0, 0.0};
      const Flight f = fly(GetParam(), protocol::Estimator::kTruth, x0, ref, 14.0, app::kDefaultTsS,
                           0, wind, &g);
      std::printf(
          "%s gust %3.0f deg wind %.0f N: max error %.3f m, final %.4f m, "
          "saturated %d (after end + 3 s: %d)\n",
          kind_name({GetParam(), 0}).c_str(), deg, wind_N, f.max_err_m,
          std::hypot(f.x[0], f.x[1], f.x[2] - 1.0), f.saturated_ticks, f.saturated_after);
      EXPECT_EQ(f.failsafe_ticks, 0);
      EXPECT_EQ(f.nonfinite, 0);
      EXPECT_LT(f.max_err_m, 2.0) << deg << " deg, wind " << wind_N;
      EXPECT_LT(std::hypot(f.x[0], f.x[1], f.x[2] - 1.0), 0.05) << deg << " deg, wind " << wind_N;
      EXPECT_GT(f.saturated_ticks, 0);
      EXPECT_EQ(f.saturated_after, 0);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Controllers, ClosedLoopGust,
                         ::testing::Values(ControllerKind::kPid, ControllerKind::kNmpcPid,
                                           ControllerKind::kNmpcFull),
                         kind_name);

TEST(ClosedLoopSaturation, FlaggedAtTheBoundsNotInAHover) {
  // The paper step drives U1 and the torques to their bounds (and the PID's tilt to its clamp):
  // those commands carry kFlagSaturated; holding a hover never does.
  const double x0[12] = {0.0, 0.0, 0.15};
  const float step[3] = {5.0f, 5.0f, 5.0f};
  const double h0[12] = {0.0, 0.0, 1.0};
  const float hover[3] = {0.0f, 0.0f, 1.0f};
  for (const ControllerKind k :
       {ControllerKind::kPid, ControllerKind::kNmpcPid, ControllerKind::kNmpcFull}) {
    EXPECT_GT(fly(k, protocol::Estimator::kTruth, x0, step, 6.0).saturated_ticks, 5)
        << kind_name({k, 0});
    EXPECT_EQ(fly(k, protocol::Estimator::kTruth, h0, hover, 3.0).saturated_ticks, 0)
        << kind_name({k, 0});
  }
}

INSTANTIATE_TEST_SUITE_P(Controllers, ClosedLoopStep,
                         ::testing::Values(ControllerKind::kPid, ControllerKind::kNmpcPid,
                                           ControllerKind::kNmpcFull),
                         kind_name);

TEST(ClosedLoopEkf, PidOnRawSensorsClimbsAndHoldsAltitude) {
  // x/y and yaw are not observable from IMU + flow + range (they drift), so the check
  // is on what is: altitude, attitude, velocity.
  const double x0[12] = {0.0, 0.0, 0.5};
  const float ref[3] = {0.0f, 0.0f, 2.0f};
  const Flight f = fly(ControllerKind::kPid, protocol::Estimator::kEkf, x0, ref, 15.0);
  std::printf("PID + EKF: final z %.3f m, v (%.3f, %.3f, %.3f) m/s, max tilt %.3f rad\n", f.x[2],
              f.x[6], f.x[7], f.x[8], f.max_tilt);
  EXPECT_EQ(f.failsafe_ticks, 0);
  EXPECT_EQ(f.nonfinite, 0);
  EXPECT_NEAR(f.x[core::kZ], 2.0, 0.1);
  for (int i = 6; i < 9; ++i) EXPECT_NEAR(f.x[i], 0.0, 0.1);
  EXPECT_LT(f.max_tilt, 0.2);
}

}  // namespace
}  // namespace nmpcm::test
