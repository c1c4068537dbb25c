// The EKF on the rig's own sensor models (sim::SensorSuite with the shipped figure8-fast
// settings: 500 Hz IMU, 100 Hz flow and range 10 ms late, noise and bias walk) along an
// exact fast figure eight (10 m x 3 m, 10 s a lap, 3.1 m/s along x, 3.7 m/s at the
// crossing, tilted up to 0.25 rad), fed at the 50 Hz control rate the way App::estimate()
// feeds it. The flight starts on the trajectory, in motion and before the first range
// sample has arrived: the filter must find its height and velocity from the first
// measurements and then keep x/y, which only the flow's velocity gives, within a bound.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "nmpcm/app/ekf.hpp"
#include "nmpcm/protocol/messages.hpp"
#include "nmpcm/sim/quad_plant.hpp"
#include "nmpcm/sim/scenario.hpp"
#include "nmpcm/sim/sensors.hpp"

namespace nmpcm::test {
namespace {

constexpr double kG = 9.8;  // the plant's gravity (sim/models/quadrotor.xml)
constexpr double kPi = 3.14159265358979323846;

// The figure eight of sim/scenarios/figure8-fast.json: p = c + (A sin wt, B sin 2wt, 0).
struct Kin {
  double p[3], v[3], a[3];
};
// hover: A = B = 0, a hold at (0, 0, 1.5).
bool g_hover = false;
Kin figure_eight(double t) {
  const double A = g_hover ? 0.0 : 5.0, B = g_hover ? 0.0 : 1.5, w = 2.0 * kPi / 10.0;
  Kin k{};
  k.p[0] = A * std::sin(w * t);
  k.v[0] = A * w * std::cos(w * t);
  k.a[0] = -A * w * w * std::sin(w * t);
  k.p[1] = B * std::sin(2.0 * w * t);
  k.v[1] = 2.0 * B * w * std::cos(2.0 * w * t);
  k.a[1] = -4.0 * B * w * w * std::sin(2.0 * w * t);
  k.p[2] = 1.5;
  return k;
}

// Body -> world rotation of a quadrotor flying a (yaw 0): body z along a + g e_z.
void attitude(const Kin& k, double R[3][3]) {
  double z[3] = {k.a[0], k.a[1], k.a[2] + kG};
  const double nz = std::sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]);
  for (double& c : z) c /= nz;
  // y_B = z_B x (1, 0, 0) normalised, x_B = y_B x z_B.
  double y[3] = {0.0, z[2], -z[1]};
  const double ny = std::sqrt(y[1] * y[1] + y[2] * y[2]);
  for (double& c : y) c /= ny;
  const double x[3] = {y[1] * z[2] - y[2] * z[1], y[2] * z[0] - y[0] * z[2],
                       y[0] * z[1] - y[1] * z[0]};
  for (int i = 0; i < 3; ++i) {
    R[i][0] = x[i];
    R[i][1] = y[i];
    R[i][2] = z[i];
  }
}

// The plant's truth at t (what QuadPlant would report flying the trajectory exactly).
sim::PlantTruth truth_at(double t) {
  const Kin k = figure_eight(t);
  double R[3][3], Rp[3][3], Rm[3][3];
  attitude(k, R);
  const double h = 1e-4;
  attitude(figure_eight(t + h), Rp);
  attitude(figure_eight(t - h), Rm);
  sim::PlantTruth tr;
  tr.t_s = t;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) tr.R_WB[3 * i + j] = R[i][j];
  // [w]x = R^T dR/dt.
  double W[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double acc = 0.0;
      for (int m = 0; m < 3; ++m) acc += R[m][i] * (Rp[m][j] - Rm[m][j]) / (2.0 * h);
      W[i][j] = acc;
    }
  tr.omega_B_radps[0] = W[2][1];
  tr.omega_B_radps[1] = W[0][2];
  tr.omega_B_radps[2] = W[1][0];
  const double f_W[3] = {k.a[0], k.a[1], k.a[2] + kG};
  for (int i = 0; i < 3; ++i) {
    tr.vel_B_mps[i] = R[0][i] * k.v[0] + R[1][i] * k.v[1] + R[2][i] * k.v[2];
    tr.specific_force_B_mps2[i] = R[0][i] * f_W[0] + R[1][i] * f_W[1] + R[2][i] * f_W[2];
    tr.accel_W_mps2[i] = k.a[i];
    tr.x[i] = k.p[i];
    tr.x[6 + i] = k.v[i];
  }
  tr.x[3] = std::atan2(R[2][1], R[2][2]);
  tr.x[4] = -std::asin(R[2][0]);
  tr.x[5] = std::atan2(R[1][0], R[0][0]);
  return tr;
}

struct FlightErrors {
  double pos_rms = 0, pos_max = 0, vel_rms = 0, z_max = 0, yaw_max = 0, tilt_max = 0;
  uint32_t rejected = 0;
};

// What the EKF is told about the flow and range delays.
enum class EkfDelays {
  kDefault,       // Ekf::default_noise(): flow 15 ms, range 0 (the shipped sensors' flow)
  kSent,          // the rig's Config: each reading's age in its frame (sim::reading_age_s)
  kSentFlowOnly,  // the flow's age, the range compared with the current prediction
};

// Two laps; errors from 1 s on (the first second finds height and velocity). imu_noise_x
// scales the IMU's noise densities; delay_s (>= 0) replaces the flow and range delays.
FlightErrors fly_figure_eight(uint64_t seed, double imu_noise_x = 1, double delay_s = -1,
                              EkfDelays told = EkfDelays::kDefault) {
  const sim::Scenario sc = sim::load_scenario("figure8-fast");
  sim::SensorSettings ss = sc.sensors;
  ss.imu.accel_noise_density *= imu_noise_x;
  ss.imu.gyro_noise_density *= imu_noise_x;
  if (delay_s >= 0) ss.flow.delay_s = ss.range.delay_s = delay_s;
  sim::SensorSuite sensors(ss, seed);
  app::Ekf<float> ekf;
  if (told != EkfDelays::kDefault) {
    app::Ekf<float>::Noise n = app::Ekf<float>::default_noise();
    n.flow_delay_s = static_cast<float>(sim::reading_age_s(ss.flow.rate_hz, ss.flow.delay_s, 0.02));
    n.range_delay_s =
        told == EkfDelays::kSent
            ? static_cast<float>(sim::reading_age_s(ss.range.rate_hz, ss.range.delay_s, 0.02))
            : 0.0f;
    ekf.set_noise(n);
  }
  FlightErrors e;
  double sum_p = 0, sum_v = 0;
  int n = 0;
  const int physics_per_tick = 20;  // 1 kHz physics, 50 Hz frames
  bool have_last = false;
  double last_t = 0;
  for (int step = 0; step <= 20000; ++step) {
    const double t = 1e-3 * step;
    const sim::PlantTruth tr = truth_at(t);
    if (step % physics_per_tick != 0) {
      sensors.observe(tr);
      continue;
    }
    protocol::SensorFrame f{};
    sensors.sample(t, tr, &f);
    if ((f.valid & protocol::kValidImu) == 0) continue;
    const bool range_ok = (f.valid & protocol::kValidRange) != 0;
    if (!ekf.initialized()) {
      if (ss.range.delay_s > 0) {
        EXPECT_FALSE(range_ok) << "the first frame should come before the first range sample";
      }
      EXPECT_EQ(ekf.init(f.accel_B_mps2, f.range_m, range_ok), app::EkfStatus::kOk);
    } else {
      ekf.predict(f.accel_B_mps2, f.gyro_B_radps, static_cast<float>(t - last_t));
    }
    if (range_ok) ekf.update_range(f.range_m);
    if (range_ok && (f.valid & protocol::kValidFlow) != 0)
      ekf.update_flow(f.flow_B_radps, f.range_m);
    have_last = true;
    last_t = t;
    float x[12];
    ekf.state12(x);
    e.tilt_max = std::fmax(e.tilt_max, std::acos(tr.R_WB[8]));
    if (t < 1.0) continue;
    double ep = 0, ev = 0;
    for (int i = 0; i < 3; ++i) {
      ep += std::pow(x[i] - tr.x[i], 2);
      ev += std::pow(x[6 + i] - tr.x[6 + i], 2);
    }
    sum_p += ep;
    sum_v += ev;
    ++n;
    e.pos_max = std::fmax(e.pos_max, std::sqrt(ep));
    e.z_max = std::fmax(e.z_max, std::fabs(x[2] - tr.x[2]));
    e.yaw_max = std::fmax(e.yaw_max, std::fabs(x[5] - tr.x[5]));
  }
  EXPECT_TRUE(have_last);
  e.pos_rms = std::sqrt(sum_p / n);
  e.vel_rms = std::sqrt(sum_v / n);
  e.rejected = ekf.rejected();
  return e;
}

TEST(FirmwareEkfFlight, FastFigureEightOnTheRigsSensorsKeepsPositionWithinABound) {
  for (uint64_t seed : {1u, 12u}) {
    const FlightErrors e = fly_figure_eight(seed);
    std::printf(
        "seed %llu: position rms %.4f max %.4f m (z max %.4f), velocity rms %.4f m/s, yaw max "
        "%.4f rad, tilt up to %.3f rad, %u rejected\n",
        static_cast<unsigned long long>(seed), e.pos_rms, e.pos_max, e.z_max, e.vel_rms, e.yaw_max,
        e.tilt_max, e.rejected);
    EXPECT_GT(e.tilt_max, 0.2) << "the flight is tilted (flow under tilt)";
    EXPECT_LT(e.z_max, 0.03) << "height found from the first range sample";
    EXPECT_LT(e.vel_rms, 0.04);
    EXPECT_LT(e.pos_rms, 0.03);
    EXPECT_LT(e.pos_max, 0.06);
    EXPECT_LT(e.yaw_max, 0.02) << "yaw follows the gyro; flow noise does not move it";
    EXPECT_LT(e.rejected, 5u) << "the gate rejects only outliers";
  }
}

// Flow and range 0-50 ms late (the rig's frames add 5 ms of averaging): the EKF compares the
// flow with its prediction 15 ms back (Noise::flow_delay_s), so the shipped 10 ms is tracked
// closely and the others degrade without divergence. Compared with the current state
// instead, 10 ms gave 7.6 cm RMS, 50 ms 26 cm (docs/firmware.md, "Estimator").
TEST(FirmwareEkfFlight, FlowDelaySweep) {
  for (double delay_s : {0.0, 0.01, 0.03, 0.05}) {
    for (uint64_t seed : {1u, 12u}) {
      const FlightErrors e = fly_figure_eight(seed, 1.0, delay_s);
      std::printf("delay %2.0f ms seed %2llu: position rms %.4f max %.4f m\n", 1e3 * delay_s,
                  static_cast<unsigned long long>(seed), e.pos_rms, e.pos_max);
      EXPECT_LT(e.pos_rms, delay_s == 0.01 ? 0.02 : 0.25) << delay_s;
      EXPECT_LT(e.z_max, 0.03) << delay_s;
    }
  }
}

// Flow and range 0, 10, 30 and 50 ms late: told each reading's age (what the rig's Config
// sends: 5, 15, 35, 55 ms), the EKF keeps the figure eight's position within 3 cm RMS; with the
// fixed 15 ms of Ekf::default_noise() it is worse at 0 ms and 5x or more so at 30 and 50 ms
// (at 10 ms the flow's age is 15 ms: the same up to the range's compensation). Hovering, the
// delays barely matter (no velocity to be late), and the sent ones are no worse.
TEST(FirmwareEkfFlight, SentSensorDelaysBeatTheFixedFifteenMilliseconds) {
  for (bool hover : {false, true}) {
    g_hover = hover;
    for (double delay_s : {0.0, 0.01, 0.03, 0.05}) {
      for (uint64_t seed : {1u, 12u}) {
        const FlightErrors fixed = fly_figure_eight(seed, 1.0, delay_s, EkfDelays::kDefault);
        const FlightErrors sent = fly_figure_eight(seed, 1.0, delay_s, EkfDelays::kSent);
        const FlightErrors flow_only =
            fly_figure_eight(seed, 1.0, delay_s, EkfDelays::kSentFlowOnly);
        std::printf(
            "%s, delay %2.0f ms, seed %2llu: position rms fixed 15 ms %.4f, sent %.4f, sent "
            "flow only %.4f m (max %.4f, %.4f, %.4f)\n",
            hover ? "hover" : "figure eight", 1e3 * delay_s, static_cast<unsigned long long>(seed),
            fixed.pos_rms, sent.pos_rms, flow_only.pos_rms, fixed.pos_max, sent.pos_max,
            flow_only.pos_max);
        EXPECT_LT(sent.pos_rms, hover ? 0.02 : 0.03) << delay_s;
        EXPECT_LT(sent.z_max, 0.03) << delay_s;
        if (hover || delay_s == 0.01) {  // 10 ms: the flow's age is the fixed 15 ms
          EXPECT_LT(sent.pos_rms, fixed.pos_rms + 0.002) << delay_s;
        } else {
          EXPECT_LT(sent.pos_rms, (delay_s == 0.0 ? 0.8 : 0.2) * fixed.pos_rms) << delay_s;
        }
      }
    }
  }
  g_hover = false;
}

// Hover (the same sensors, the figure eight's amplitudes 0) with the IMU 5x and 20x noisier
// than shipped (the ekf-sensors campaign's levels): the estimate holds within a few cm.
TEST(FirmwareEkfFlight, HoverAtFiveAndTwentyTimesTheImuNoiseHoldsTheEstimate) {
  g_hover = true;
  for (double noise_x : {5.0, 20.0}) {
    for (uint64_t seed : {1u, 12u}) {
      const FlightErrors e = fly_figure_eight(seed, noise_x);
      std::printf("hover, IMU noise %2.0fx, seed %2llu: position rms %.4f max %.4f m\n", noise_x,
                  static_cast<unsigned long long>(seed), e.pos_rms, e.pos_max);
      EXPECT_LT(e.pos_rms, 0.05) << noise_x;
      EXPECT_LT(e.pos_max, 0.1) << noise_x;
    }
  }
  g_hover = false;
}

}  // namespace
}  // namespace nmpcm::test
