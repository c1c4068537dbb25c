// The EKF on synthetic sensor data from a known smooth trajectory: IMU (specific force,
// body rate with a constant gyro bias), gyro-compensated flow and range, with noise.
// Checks convergence of the observable states (z, velocity, roll, pitch, roll/pitch
// gyro bias), alone and inside the App in EKF mode.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "firmware_test_util.hpp"
#include "nmpcm/app/ekf.hpp"

namespace nmpcm::test {
namespace {

constexpr double kG = 9.8;

// Truth at time t: position, velocity, acceleration (world), Euler angles and rates.
struct Truth {
  double p[3], v[3], a[3], eul[3], eul_dot[3];
};

Truth trajectory(double t) {
  Truth s{};
  const double A = 1.0, w = 0.5, B = 0.3, w2 = 0.7;
  s.p[0] = A * std::sin(w * t);
  s.v[0] = A * w * std::cos(w * t);
  s.a[0] = -A * w * w * std::sin(w * t);
  s.p[1] = 0.5 * A * (1.0 - std::cos(w * t));
  s.v[1] = 0.5 * A * w * std::sin(w * t);
  s.a[1] = 0.5 * A * w * w * std::cos(w * t);
  s.p[2] = 1.5 + B * std::sin(w2 * t);
  s.v[2] = B * w2 * std::cos(w2 * t);
  s.a[2] = -B * w2 * w2 * std::sin(w2 * t);
  const double amp[3] = {0.10, 0.08, 0.20}, fr[3] = {0.9, 1.1, 0.3}, ph[3] = {0.0, 0.3, 0.0};
  for (int i = 0; i < 3; ++i) {
    s.eul[i] = amp[i] * std::sin(fr[i] * t + ph[i]);
    s.eul_dot[i] = amp[i] * fr[i] * std::cos(fr[i] * t + ph[i]);
  }
  return s;
}

// R = Rz(psi) Ry(theta) Rx(phi), body -> world.
void rotation(const double e[3], double R[3][3]) {
  const double cf = std::cos(e[0]), sf = std::sin(e[0]);
  const double ct = std::cos(e[1]), st = std::sin(e[1]);
  const double cp = std::cos(e[2]), sp = std::sin(e[2]);
  R[0][0] = cp * ct;
  R[0][1] = cp * st * sf - sp * cf;
  R[0][2] = cp * st * cf + sp * sf;
  R[1][0] = sp * ct;
  R[1][1] = sp * st * sf + cp * cf;
  R[1][2] = sp * st * cf - cp * sf;
  R[2][0] = -st;
  R[2][1] = ct * sf;
  R[2][2] = ct * cf;
}

const double kGyroBias[3] = {0.01, -0.008, 0.005};  // [rad/s]

// The sensors of the truth at t, with noise from rng.
protocol::SensorFrame sensors(const Truth& s, uint32_t seq, uint64_t t_us, std::mt19937& rng) {
  std::normal_distribution<double> n_acc(0.0, 0.05), n_gyro(0.0, 0.003), n_flow(0.0, 0.02),
      n_range(0.0, 0.01);
  double R[3][3];
  rotation(s.eul, R);
  const double phi = s.eul[0], th = s.eul[1];
  // Body rates from Euler rates (ZYX).
  const double w_B[3] = {
      s.eul_dot[0] - std::sin(th) * s.eul_dot[2],
      std::cos(phi) * s.eul_dot[1] + std::sin(phi) * std::cos(th) * s.eul_dot[2],
      -std::sin(phi) * s.eul_dot[1] + std::cos(phi) * std::cos(th) * s.eul_dot[2]};
  const double f_W[3] = {s.a[0], s.a[1], s.a[2] + kG};
  const double range = s.p[2] / (std::cos(phi) * std::cos(th));
  protocol::SensorFrame f{};
  f.sensor_seq = seq;
  f.sim_time_us = t_us;
  f.valid = protocol::kValidImu | protocol::kValidFlow | protocol::kValidRange;
  for (int i = 0; i < 3; ++i) {
    const double f_B = R[0][i] * f_W[0] + R[1][i] * f_W[1] + R[2][i] * f_W[2];
    f.accel_B_mps2[i] = static_cast<float>(f_B + n_acc(rng));
    f.gyro_B_radps[i] = static_cast<float>(w_B[i] + kGyroBias[i] + n_gyro(rng));
  }
  for (int i = 0; i < 2; ++i) {
    const double v_B = R[0][i] * s.v[0] + R[1][i] * s.v[1] + R[2][i] * s.v[2];
    f.flow_B_radps[i] = static_cast<float>(v_B / range + n_flow(rng));
  }
  f.range_m = static_cast<float>(range + n_range(rng));
  f.ref_pos_W_m[2] = 1.5f;
  return f;
}

// RMS of the estimate errors over the second half of a run.
struct Errors {
  double z = 0, v = 0, att = 0;
  int n = 0;
  void add(const float* x, const Truth& s) {
    z += std::pow(x[2] - s.p[2], 2);
    for (int i = 0; i < 3; ++i) v += std::pow(x[6 + i] - s.v[i], 2) / 3.0;
    for (int i = 0; i < 2; ++i) att += std::pow(x[3 + i] - s.eul[i], 2) / 2.0;
    ++n;
  }
  double rms_z() const { return std::sqrt(z / n); }
  double rms_v() const { return std::sqrt(v / n); }
  double rms_att() const { return std::sqrt(att / n); }
};

TEST(FirmwareEkf, ConvergesOnSyntheticImuFlowRangeFromAKnownTrajectory) {
  std::mt19937 rng(12345);
  app::Ekf<float> ekf;
  const double dt = 0.01;
  const int steps = 3000;  // 30 s at 100 Hz
  Errors late;
  double first_att_err = 0.0;
  for (int k = 0; k < steps; ++k) {
    const double t = dt * k;
    const Truth s = trajectory(t);
    const protocol::SensorFrame f =
        sensors(s, static_cast<uint32_t>(k), static_cast<uint64_t>(t * 1e6), rng);
    if (k == 0) {
      ASSERT_EQ(ekf.init(f.accel_B_mps2, f.range_m, true), app::EkfStatus::kOk);
      float x0[12];
      ekf.state12(x0);
      first_att_err = std::fabs(x0[3] - s.eul[0]) + std::fabs(x0[4] - s.eul[1]);
    } else {
      ASSERT_EQ(ekf.predict(f.accel_B_mps2, f.gyro_B_radps, static_cast<float>(dt)),
                app::EkfStatus::kOk);
    }
    ekf.update_range(f.range_m);
    ekf.update_flow(f.flow_B_radps, f.range_m);
    float x[12];
    ekf.state12(x);
    for (float v : x) ASSERT_TRUE(std::isfinite(v));
    if (t >= 15.0) late.add(x, s);
  }
  std::printf("EKF alone: rms z %.4f m, v %.4f m/s, roll/pitch %.4f rad (initial error %.4f rad)\n",
              late.rms_z(), late.rms_v(), late.rms_att(), first_att_err);
  EXPECT_LT(late.rms_z(), 0.015);
  EXPECT_LT(late.rms_v(), 0.08);
  EXPECT_LT(late.rms_att(), 0.006);
  // The roll/pitch gyro biases are observable and found.
  EXPECT_NEAR(ekf.state()[app::Ekf<float>::kBgx], kGyroBias[0], 0.004);
  EXPECT_NEAR(ekf.state()[app::Ekf<float>::kBgy], kGyroBias[1], 0.004);
  EXPECT_LT(ekf.rejected(), 30u) << "the gate rejects only outliers";
}

TEST(FirmwareEkf, AppInEkfModeEstimatesFromRawSensors) {
  std::mt19937 rng(777);
  MemoryBoard board;
  app::App a(board);
  a.boot();
  protocol::Config c = arm_config(protocol::ControllerKind::kHold, 1, 0);
  c.estimator = static_cast<uint8_t>(protocol::Estimator::kEkf);
  std::vector<uint8_t> b = encode(c);
  a.on_bytes(b.data(), b.size());
  ASSERT_EQ(a.config().estimator, protocol::Estimator::kEkf);
  Errors late;
  const double dt = 0.02;  // the control rate: 50 Hz
  for (int k = 0; k < 1000; ++k) {
    const double t = dt * k;
    const Truth s = trajectory(t);
    board.time_us = static_cast<uint64_t>(t * 1e6);
    b = encode(sensors(s, static_cast<uint32_t>(k), board.time_us, rng));
    a.on_bytes(b.data(), b.size());
    if (t >= 10.0) late.add(a.state_estimate(), s);
  }
  std::printf("EKF in the App at 50 Hz: rms z %.4f m, v %.4f m/s, roll/pitch %.4f rad\n",
              late.rms_z(), late.rms_v(), late.rms_att());
  EXPECT_LT(late.rms_z(), 0.02);
  EXPECT_LT(late.rms_v(), 0.12);
  EXPECT_LT(late.rms_att(), 0.008);
  FrameSink sink;
  sink.feed(board.tx.data(), board.tx.size());
  const auto cmds = sink.take<protocol::MotorCommand>();
  ASSERT_EQ(cmds.size(), 1000u);
  EXPECT_NE(cmds.back().flags & protocol::kFlagEstimatorEkf, 0);
}

TEST(FirmwareEkf, RejectsNonFiniteAndOutOfRangeMeasurements) {
  app::Ekf<float> ekf;
  const float acc[3] = {0.0f, 0.0f, 9.8f};
  const float gyro[3] = {0.0f, 0.0f, 0.0f};
  EXPECT_EQ(ekf.predict(acc, gyro, 0.01f), app::EkfStatus::kNotInitialized);
  ASSERT_EQ(ekf.init(acc, 1.0f, true), app::EkfStatus::kOk);
  const float nan_acc[3] = {std::nanf(""), 0.0f, 9.8f};
  EXPECT_EQ(ekf.predict(nan_acc, gyro, 0.01f), app::EkfStatus::kNonFinite);
  EXPECT_EQ(ekf.predict(acc, gyro, -0.01f), app::EkfStatus::kOutOfRange);
  EXPECT_EQ(ekf.update_range(std::nanf("")), app::EkfStatus::kNonFinite);
  EXPECT_EQ(ekf.update_range(0.0f), app::EkfStatus::kOutOfRange);
  EXPECT_EQ(ekf.update_range(30.0f), app::EkfStatus::kRejected);  // 29 m from the estimate
  EXPECT_NEAR(ekf.state()[app::Ekf<float>::kPz], 1.0f, 1e-3f);
  for (int i = 0; i < 12; ++i) EXPECT_TRUE(std::isfinite(ekf.state()[i]));
}

// Armed in flight (the rig's scenarios that start on their trajectory): the first IMU frame
// comes before the first range sample and the drone already moves. Height and velocity are
// unknown to init(), so the first range and flow readings are taken, not gated out.
TEST(FirmwareEkf, InitInFlightWithoutRangeTakesTheFirstRangeAndFlow) {
  app::Ekf<float> ekf;
  const float acc[3] = {0.0f, 0.0f, 9.8f};
  const float gyro[3] = {0.0f, 0.0f, 0.0f};
  ASSERT_EQ(ekf.init(acc, 0.0f, false), app::EkfStatus::kOk);
  EXPECT_EQ(ekf.state()[app::Ekf<float>::kPz], 0.0f);
  ASSERT_EQ(ekf.predict(acc, gyro, 0.02f), app::EkfStatus::kOk);
  EXPECT_EQ(ekf.update_range(1.5f), app::EkfStatus::kOk);
  EXPECT_NEAR(ekf.state()[app::Ekf<float>::kPz], 1.5f, 0.01f);
  // 3.5 m/s forward, 1.5 m over the ground: 2.33 rad/s of flow.
  const float flow[2] = {3.5f / 1.5f, 0.0f};
  EXPECT_EQ(ekf.update_flow(flow, 1.5f), app::EkfStatus::kOk);
  EXPECT_NEAR(ekf.state()[app::Ekf<float>::kVx], 3.5f, 0.05f);
  EXPECT_NEAR(ekf.state()[app::Ekf<float>::kVy], 0.0f, 0.05f);
  EXPECT_EQ(ekf.rejected(), 0u);
  // With the height known, a reading far from it is still an outlier.
  EXPECT_EQ(ekf.update_range(5.0f), app::EkfStatus::kRejected);
}

// The disturbance states: hover tilted against a constant external force F = m d. At rest
// thrust + F balance the weight, so the accelerometer reads f_B = R^T g e_z while the thrust
// alone gives U1 / m e_z: the filter's measurement R (f_B - U1 / m e_z) is d. Noise 0.35 m/s^2
// (the filter's accelerometer noise) at 50 Hz.
TEST(FirmwareEkfDisturbance, ConvergesToAConstantForceHeldWhenNotObservableBounded) {
  app::Ekf<float> ekf;
  const double m = 2.11;
  const double d[3] = {0.6, -0.4, 0.25};  // [m/s^2]
  const double t[3] = {-d[0], -d[1], kG - d[2]};
  const double tn = std::sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
  const double phi = std::asin(-t[1] / tn), theta = std::atan2(t[0], t[2]);
  const double fB[3] = {-kG * std::sin(theta), kG * std::cos(theta) * std::sin(phi),
                        kG * std::cos(theta) * std::cos(phi)};
  const float f0[3] = {float(fB[0]), float(fB[1]), float(fB[2])};
  ASSERT_EQ(ekf.init(f0, 1.0f, true), app::EkfStatus::kOk);
  const float u1 = float(m * tn);
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0.0, 0.35);
  // 10 s; the estimate's mean over the last 7 s (a single sample carries about 0.08 m/s^2 of
  // noise at the filter's 0.2 s time constant).
  double mean[3] = {};
  for (int k = 0; k < 500; ++k) {
    const float f[3] = {float(fB[0] + n(rng)), float(fB[1] + n(rng)), float(fB[2] + n(rng))};
    EXPECT_EQ(ekf.update_disturbance(f, u1, float(m), 0.02f, true), app::EkfStatus::kOk);
    for (int i = 0; k >= 150 && i < 3; ++i) mean[i] += ekf.disturbance_accel()[i] / 350.0;
  }
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(mean[i], d[i], 0.05) << i;
  // Not observable (on the ground, thrust off): held, whatever the accelerometer reads, and
  // the variance grows to its bound.
  float held[3];
  for (int i = 0; i < 3; ++i) held[i] = ekf.disturbance_accel()[i];
  const float var0 = ekf.disturbance_variance()[0];
  const float ground[3] = {0.0f, 0.0f, float(kG)};
  for (int k = 0; k < 5000; ++k) {
    EXPECT_EQ(ekf.update_disturbance(ground, 0.0f, float(m), 0.02f, false),
              app::EkfStatus::kOutOfRange);
  }
  for (int i = 0; i < 3; ++i) EXPECT_EQ(ekf.disturbance_accel()[i], held[i]);
  EXPECT_GT(ekf.disturbance_variance()[0], var0);
  EXPECT_LE(ekf.disturbance_variance()[0], 25.0f);
  // An accelerometer far beyond any force (50 m/s^2 sideways): the estimate stays bounded.
  const float wild[3] = {50.0f, -50.0f, 60.0f};
  for (int k = 0; k < 500; ++k) (void)ekf.update_disturbance(wild, u1, float(m), 0.02f, true);
  for (int i = 0; i < 3; ++i) EXPECT_LE(std::fabs(ekf.disturbance_accel()[i]), 5.0f);
  // Non-finite inputs change nothing.
  float before[3];
  for (int i = 0; i < 3; ++i) before[i] = ekf.disturbance_accel()[i];
  const float bad[3] = {NAN, 0.0f, 9.8f};
  EXPECT_EQ(ekf.update_disturbance(bad, u1, float(m), 0.02f, true), app::EkfStatus::kNonFinite);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(ekf.disturbance_accel()[i], before[i]);
}

// A hover start whose first frame is one noisy IMU sample (the rig's first frame, 20x the
// shipped noise: 0.15 rad of roll in it), then clean frames: the tilt follows the mean of
// the frames, not the first one, and keeps its prior variance (flow still corrects it).
TEST(FirmwareEkf, TiltIsAlignedOnTheMeanOfTheFirstFramesNotTheFirstAlone) {
  app::Ekf<float> ekf;
  const float first[3] = {0.0f, 1.5f, 9.7f};  // roll atan2(1.5, 9.7) = 0.153 rad
  const float level[3] = {0.0f, 0.0f, 9.8f};
  const float gyro[3] = {0.0f, 0.0f, 0.0f};
  ASSERT_EQ(ekf.init(first, 1.0f, true), app::EkfStatus::kOk);
  EXPECT_NEAR(ekf.state()[app::Ekf<float>::kPhi], 0.153f, 0.002f);
  const float p0 = ekf.covariance()[app::Ekf<float>::kPhi * 13];
  for (int k = 0; k < app::Ekf<float>::kAlignFrames; ++k) {
    ASSERT_EQ(ekf.predict(level, gyro, 0.02f), app::EkfStatus::kOk);
  }
  // The mean of 11 frames: roll atan2(1.5 / 11, 9.79) = 0.0139 rad.
  EXPECT_NEAR(ekf.state()[app::Ekf<float>::kPhi], 0.0139f, 0.002f);
  EXPECT_NEAR(ekf.state()[app::Ekf<float>::kTheta], 0.0f, 1e-4f);
  EXPECT_GE(ekf.covariance()[app::Ekf<float>::kPhi * 13], p0);
  // After the alignment the accelerometer no longer sets the tilt (it is the thrust axis in
  // flight): a tilted reading moves nothing.
  const float tilted[3] = {0.0f, 2.0f, 9.6f};
  ASSERT_EQ(ekf.predict(tilted, gyro, 0.02f), app::EkfStatus::kOk);
  EXPECT_NEAR(ekf.state()[app::Ekf<float>::kPhi], 0.0139f, 0.002f);
}

// The disturbance measurement's noise is estimated from the data: with the accelerometer 5x
// noisier than Noise::accel_mps2 the estimate assumes about that noise (the filter slows
// down) and its own scatter stays at what the default noise gives with the default IMU.
TEST(FirmwareEkfDisturbance, NoisierAccelerometerSlowsTheEstimateInsteadOfShakingIt) {
  const double m = 2.11, sigma_default = 0.35;
  const float f0[3] = {0.0f, 0.0f, float(kG)};
  auto scatter = [&](double sigma, float* assumed) {
    app::Ekf<float> ekf;
    EXPECT_EQ(ekf.init(f0, 1.0f, true), app::EkfStatus::kOk);
    std::mt19937 rng(5);
    std::normal_distribution<double> n(0.0, sigma);
    double sum = 0, sq = 0;
    int count = 0;
    for (int k = 0; k < 1500; ++k) {
      const float f[3] = {float(n(rng)), float(n(rng)), float(kG + n(rng))};
      EXPECT_EQ(ekf.update_disturbance(f, float(m * kG), float(m), 0.02f, true),
                app::EkfStatus::kOk);
      if (k < 500) continue;
      sum += ekf.disturbance_accel()[0];
      sq += ekf.disturbance_accel()[0] * ekf.disturbance_accel()[0];
      ++count;
    }
    *assumed = ekf.disturbance_noise_mps2();
    const double mean = sum / count;
    return std::sqrt(sq / count - mean * mean);
  };
  float assumed_default = 0, assumed_noisy = 0;
  const double s_default = scatter(sigma_default, &assumed_default);
  const double s_noisy = scatter(5 * sigma_default, &assumed_noisy);
  EXPECT_NEAR(assumed_default, sigma_default, 0.05);  // never below the default
  EXPECT_NEAR(assumed_noisy, 5 * sigma_default, 0.25 * sigma_default);
  // A fixed gain would scale the scatter with the noise (5x); estimated, sqrt(5) = 2.2x.
  EXPECT_LT(s_noisy, 3.0 * s_default);
}

}  // namespace
}  // namespace nmpcm::test
