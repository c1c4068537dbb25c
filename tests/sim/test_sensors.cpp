// Sensor models: seeding and determinism, independent streams, noise levels
// against the configured densities, bias random walk, rates, delays, range
// limits, flow, and the fault hooks.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "nmpcm/sim/quad_plant.hpp"
#include "nmpcm/sim/sensors.hpp"

namespace {

using nmpcm::protocol::SensorFrame;
using nmpcm::sim::Fault;
using nmpcm::sim::FaultKind;
using nmpcm::sim::FaultTarget;
using nmpcm::sim::PlantTruth;
using nmpcm::sim::SensorSettings;
using nmpcm::sim::SensorSuite;
namespace protocol = nmpcm::protocol;

// A synthetic truth: level (or rolled by `roll`), at height h, position x = t
// so that a delivered sample tells when it was taken.
PlantTruth truth_at(double t, double h = 1.0, double roll = 0.0) {
  PlantTruth tr;
  tr.t_s = t;
  tr.x[0] = t;
  tr.x[2] = h;
  tr.x[3] = roll;
  const double c = std::cos(roll), s = std::sin(roll);
  const double R[9] = {1, 0, 0, 0, c, -s, 0, s, c};
  std::memcpy(tr.R_WB, R, sizeof(R));
  tr.specific_force_B_mps2[2] = 9.8;
  tr.omega_B_radps[0] = t;  // also a clock, through the gyro
  tr.vel_B_mps[0] = 0.5;
  tr.vel_B_mps[1] = -0.25;
  return tr;
}

SensorSettings noisy() {
  SensorSettings s;
  s.imu.rate_hz = 1000;
  s.imu.accel_noise_density = 0.01;
  s.imu.gyro_noise_density = 0.002;
  s.imu.accel_bias_rw = 0.001;
  s.imu.gyro_bias_rw = 0.0001;
  s.flow.noise_radps = 0.02;
  s.range.noise_m = 0.01;
  s.truth.rate_hz = 100;
  return s;
}

// Frames of a run at 1 kHz, one frame per millisecond.
std::vector<SensorFrame> run_frames(SensorSuite& suite, int n, double h = 1.0) {
  std::vector<SensorFrame> out;
  for (int k = 0; k < n; ++k) {
    const double t = k * 0.001;
    SensorFrame f{};
    suite.sample(t, truth_at(t, h), &f);
    out.push_back(f);
  }
  return out;
}

bool same(const std::vector<SensorFrame>& a, const std::vector<SensorFrame>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i].valid != b[i].valid) return false;
    if (std::memcmp(a[i].accel_B_mps2, b[i].accel_B_mps2, sizeof(a[i].accel_B_mps2)) ||
        std::memcmp(a[i].gyro_B_radps, b[i].gyro_B_radps, sizeof(a[i].gyro_B_radps)) ||
        std::memcmp(a[i].flow_B_radps, b[i].flow_B_radps, sizeof(a[i].flow_B_radps)) ||
        std::memcmp(&a[i].range_m, &b[i].range_m, sizeof(a[i].range_m)) ||
        std::memcmp(a[i].truth_state, b[i].truth_state, sizeof(a[i].truth_state)))
      return false;
  }
  return true;
}

double std_of(const std::vector<double>& v, double* mean_out = nullptr) {
  double m = 0;
  for (double x : v) m += x;
  m /= static_cast<double>(v.size());
  double q = 0;
  for (double x : v) q += (x - m) * (x - m);
  if (mean_out) *mean_out = m;
  return std::sqrt(q / static_cast<double>(v.size() - 1));
}

TEST(Sensors, SameSeedSameSamplesOtherSeedOthers) {
  SensorSuite a(noisy(), 11), b(noisy(), 11), c(noisy(), 12);
  const auto fa = run_frames(a, 2000), fb = run_frames(b, 2000), fc = run_frames(c, 2000);
  EXPECT_TRUE(same(fa, fb));
  EXPECT_FALSE(same(fa, fc));
  // reset() replays the same samples.
  a.reset();
  EXPECT_TRUE(same(fa, run_frames(a, 2000)));
  EXPECT_NE(nmpcm::sim::derive_seed(11, 0), nmpcm::sim::derive_seed(11, 1));
}

TEST(Sensors, StreamsAreIndependent) {
  // Changing the flow's noise or turning the range finder off leaves the IMU untouched.
  SensorSettings s2 = noisy();
  s2.flow.noise_radps = 0.5;
  s2.range.enabled = false;
  SensorSuite a(noisy(), 5), b(s2, 5);
  const auto fa = run_frames(a, 1000), fb = run_frames(b, 1000);
  for (size_t i = 0; i < fa.size(); ++i) {
    ASSERT_EQ(0, std::memcmp(fa[i].accel_B_mps2, fb[i].accel_B_mps2, sizeof(fa[i].accel_B_mps2)));
    ASSERT_EQ(0, std::memcmp(fa[i].gyro_B_radps, fb[i].gyro_B_radps, sizeof(fa[i].gyro_B_radps)));
    ASSERT_EQ(fb[i].valid & protocol::kValidRange, 0);
  }
}

TEST(Sensors, WhiteNoiseStdMatchesTheConfiguredDensity) {
  SensorSettings s = noisy();
  s.imu.accel_bias_rw = 0;
  s.imu.gyro_bias_rw = 0;
  SensorSuite suite(s, 3);
  std::vector<double> ax, gz, fx, rg;
  for (int k = 0; k < 20000; ++k) {
    const double t = k * 0.001;
    PlantTruth tr = truth_at(0.0);
    tr.t_s = t;
    SensorFrame f{};
    suite.sample(t, tr, &f);
    ASSERT_TRUE(f.valid & protocol::kValidImu) << k;
    ax.push_back(f.accel_B_mps2[0]);
    gz.push_back(f.gyro_B_radps[2]);
    if (f.valid & protocol::kValidFlow) fx.push_back(f.flow_B_radps[0]);
    if (f.valid & protocol::kValidRange) rg.push_back(f.range_m);
  }
  double m = 0;
  // per-sample std = density * sqrt(rate)
  EXPECT_NEAR(std_of(ax, &m), 0.01 * std::sqrt(1000.0), 0.03 * 0.01 * std::sqrt(1000.0));
  EXPECT_NEAR(m, 0.0, 0.01);
  EXPECT_NEAR(std_of(gz, &m), 0.002 * std::sqrt(1000.0), 0.03 * 0.002 * std::sqrt(1000.0));
  ASSERT_EQ(fx.size(), 2000u);  // 100 Hz
  EXPECT_NEAR(std_of(fx, &m), 0.02, 0.02 * 0.05);
  EXPECT_NEAR(m, 0.5, 0.003);  // vel_B x / h
  EXPECT_NEAR(std_of(rg, &m), 0.01, 0.01 * 0.05);
  EXPECT_NEAR(m, 1.0, 0.002);
}

TEST(Sensors, BiasRandomWalkGrowsAsRwSqrtT) {
  SensorSettings s;
  s.imu.rate_hz = 200;
  s.imu.gyro_bias_rw = 0.01;  // rad/s^2/sqrt(Hz): std after T is 0.01 sqrt(T)
  s.flow.enabled = s.range.enabled = s.truth.enabled = false;
  const double T = 25;
  std::vector<double> finals;
  for (uint64_t seed = 1; seed <= 200; ++seed) {
    SensorSuite suite(s, seed);
    SensorFrame f{};
    PlantTruth tr = truth_at(0);
    tr.omega_B_radps[0] = 0;
    for (int k = 0; k <= static_cast<int>(T * 200); ++k) suite.sample(k / 200.0, tr, &f);
    for (int a = 0; a < 3; ++a) finals.push_back(f.gyro_B_radps[a]);
  }
  double sq = 0;
  for (double v : finals) sq += v * v;
  const double measured = std::sqrt(sq / static_cast<double>(finals.size()));
  EXPECT_NEAR(measured, 0.01 * std::sqrt(T), 0.01 * std::sqrt(T) * 0.12);
}

TEST(Sensors, RatesAreHonoured) {
  SensorSettings s;
  s.imu.rate_hz = 500;
  s.flow.rate_hz = 100;
  s.range.rate_hz = 40;
  s.truth.rate_hz = 20;
  SensorSuite suite(s, 1);
  int frames_with[4] = {};
  for (int k = 0; k < 1000; ++k) {  // physics at 1 kHz for 1 s
    const double t = k * 0.001;
    suite.observe(truth_at(t));
    if (k % 20 == 0) {  // a 50 Hz frame stream
      SensorFrame f{};
      suite.sample(t, truth_at(t), &f);
      for (int g = 0; g < 4; ++g) frames_with[g] += (f.valid >> g) & 1;
    }
  }
  EXPECT_EQ(suite.stats().imu_samples, 500u);
  EXPECT_EQ(suite.stats().flow_samples, 100u);
  EXPECT_EQ(suite.stats().range_samples, 40u);
  EXPECT_EQ(suite.stats().truth_samples, 20u);
  EXPECT_EQ(frames_with[0], 50);  // IMU faster than the frames: in every frame
  EXPECT_EQ(frames_with[1], 50);
  EXPECT_EQ(frames_with[2], 40);  // 40 Hz into 50 Hz frames: 40 fresh samples
  EXPECT_EQ(frames_with[3], 20);
}

TEST(Sensors, DelaysAreHonoured) {
  SensorSettings s;
  s.imu.rate_hz = 1000;
  s.imu.delay_s = 0.005;
  s.truth.rate_hz = 100;
  s.truth.delay_s = 0.03;
  s.flow.enabled = s.range.enabled = false;
  SensorSuite suite(s, 1);
  int checked_truth = 0;
  for (int k = 0; k < 500; ++k) {
    const double t = k * 0.001;
    SensorFrame f{};
    suite.sample(t, truth_at(t), &f);
    // The IMU sample in the frame was taken exactly 5 ms ago (gyro x carries its time).
    if (k < 5) {
      EXPECT_FALSE(f.valid & protocol::kValidImu) << k;
    } else {
      ASSERT_TRUE(f.valid & protocol::kValidImu) << k;
      EXPECT_NEAR(f.gyro_B_radps[0], t - 0.005, 1e-6) << k;
    }
    if (f.valid & protocol::kValidTruth) {
      // Truth taken at a 10 ms instant, delivered 30 ms later: now.
      EXPECT_NEAR(f.truth_state[0], t - 0.03, 1e-6) << k;
      EXPECT_EQ(k % 10, 0) << k;
      ++checked_truth;
    }
  }
  EXPECT_EQ(checked_truth, 47);  // deliveries at 30, 40, ..., 490 ms
}

Fault make_fault(FaultTarget target, FaultKind kind, double start_s, double duration_s = -1,
                 double value = 0, double probability = 1) {
  Fault f;
  f.target = target;
  f.kind = kind;
  f.start_s = start_s;
  f.duration_s = duration_s;
  f.value = value;
  f.probability = probability;
  return f;
}

TEST(Sensors, FrameCarriesTheMeanOfTheSamplesSinceThePreviousFrame) {
  // A 500 Hz IMU and 100 Hz flow / range in a 50 Hz frame stream: each frame holds the
  // mean of the 10 IMU (2 flow, 2 range) samples delivered since the previous frame.
  SensorSettings s;
  s.imu.rate_hz = 500;
  s.flow.rate_hz = 100;
  s.range.rate_hz = 100;
  s.truth.enabled = false;
  // The IMU drops out for 4 ms (samples at 102 and 104 ms): the frame at 120 ms
  // averages the other 8 of its window.
  SensorSuite suite(s, 1, {make_fault(FaultTarget::kImu, FaultKind::kDropout, 0.101, 0.004)});
  int checked = 0;
  for (int k = 0; k <= 200; ++k) {  // physics at 1 kHz
    const double t = k * 0.001;
    const double h = 1.0 + t;
    if (k % 20 != 0) {
      suite.observe(truth_at(t, h));
      continue;
    }
    SensorFrame f{};
    suite.sample(t, truth_at(t, h), &f);
    if (k == 0) continue;
    ASSERT_TRUE(f.valid & protocol::kValidImu) << k;
    // gyro x = sample time: samples at t - 18, ..., t ms (t - 9 ms on average).
    const double imu_mean = k == 120 ? (0.106 + 0.120) / 2 : t - 0.009;
    EXPECT_NEAR(f.gyro_B_radps[0], imu_mean, 1e-6) << k;
    // range = h at the sample: samples at t - 10 and t ms.
    ASSERT_TRUE(f.valid & protocol::kValidRange) << k;
    EXPECT_NEAR(f.range_m, h - 0.005, 1e-5) << k;
    ASSERT_TRUE(f.valid & protocol::kValidFlow) << k;
    EXPECT_NEAR(f.flow_B_radps[0], 0.5 / (h - 0.005), 1e-3) << k;
    ++checked;
  }
  EXPECT_EQ(checked, 10);
}

// reading_age_s (what the rig sends the EKF in Config) is the age the suite's frames really
// have: the range reads h = 1 + t at its sample instant, so a frame's range tells the mean
// instant of its samples (the truth of the 1 ms physics step that read them). Rates in and
// out of step with the 50 Hz frames and the physics, delays 0-50 ms; frames from 0.1 s on.
TEST(Sensors, ReadingAgeIsTheMeanAgeOfTheFramesReadings) {
  EXPECT_NEAR(nmpcm::sim::reading_age_s(100, 0.01, 0.02), 0.015, 1e-9);
  EXPECT_NEAR(nmpcm::sim::reading_age_s(100, 0.015, 0.02), 0.025, 1e-9);
  EXPECT_NEAR(nmpcm::sim::reading_age_s(50, 0.0, 0.02), 0.0, 1e-9);
  for (double rate_hz : {100.0, 30.0, 250.0}) {
    for (double delay_s : {0.0, 0.01, 0.015, 0.03, 0.05}) {
      SensorSettings s;
      s.range.rate_hz = rate_hz;
      s.range.delay_s = delay_s;
      s.flow.enabled = s.truth.enabled = false;
      SensorSuite suite(s, 1);
      double sum_s = 0;
      int frames = 0;
      for (int k = 0; frames < 150; ++k) {  // physics at 1 kHz, frames every 20 ms
        const double t = k * 0.001;
        if (k % 20 != 0) {
          suite.observe(truth_at(t, 1.0 + t));
          continue;
        }
        SensorFrame f{};
        suite.sample(t, truth_at(t, 1.0 + t), &f);
        if (k < 100) continue;  // past the first deliveries
        if ((f.valid & protocol::kValidRange) == 0) {
          ASSERT_LT(rate_hz, 50) << "a gap after the first delivery at " << t;
          continue;
        }
        sum_s += t - (static_cast<double>(f.range_m) - 1.0);
        ++frames;
      }
      EXPECT_NEAR(sum_s / frames, nmpcm::sim::reading_age_s(rate_hz, delay_s, 0.02, 0.001), 2e-5)
          << rate_hz << " Hz, " << delay_s << " s";
    }
  }
}

TEST(Sensors, NonFiniteSamplesAreLeftOutOfTheMeanUnlessNoFiniteOneIsLeft) {
  // NaN on half the gyro samples from 0.1 s, on every one from 0.3 s; the accel untouched.
  SensorSettings s;
  s.imu.rate_hz = 500;
  s.flow.enabled = s.range.enabled = s.truth.enabled = false;
  SensorSuite suite(s, 4,
                    {make_fault(FaultTarget::kGyro, FaultKind::kNan, 0.1, 0.2, 0, 0.5),
                     make_fault(FaultTarget::kGyro, FaultKind::kNan, 0.3, -1, 0, 1.0)});
  int finite_frames = 0;
  for (int k = 0; k <= 400; ++k) {
    const double t = k * 0.001;
    if (k % 20 != 0) {
      suite.observe(truth_at(t));
      continue;
    }
    SensorFrame f{};
    suite.sample(t, truth_at(t), &f);
    if (k == 0) continue;
    ASSERT_TRUE(f.valid & protocol::kValidImu) << k;
    EXPECT_NEAR(f.accel_B_mps2[2], 9.8, 1e-5) << k;
    if (t > 0.3 + 1e-9) {
      EXPECT_TRUE(std::isnan(f.gyro_B_radps[0])) << k;  // no finite sample left
    } else if (t >= 0.12 && t <= 0.3 + 1e-9) {
      // Some of the window's 10 samples are NaN: the mean of the others, within the window
      // (gyro x = sample time, t - 18 ... t ms).
      ASSERT_TRUE(std::isfinite(f.gyro_B_radps[0])) << k;
      EXPECT_GE(f.gyro_B_radps[0], t - 0.0181) << k;
      EXPECT_LE(f.gyro_B_radps[0], t + 1e-6) << k;
      ++finite_frames;
    }
  }
  EXPECT_EQ(finite_frames, 10);
}

TEST(Sensors, AveragedImuNoiseFallsAsTheSquareRootOfTheSamplesPerFrame) {
  SensorSettings s = noisy();
  s.imu.rate_hz = 500;
  s.imu.accel_bias_rw = 0;
  s.imu.gyro_bias_rw = 0;
  s.flow.enabled = s.range.enabled = s.truth.enabled = false;
  SensorSuite suite(s, 5);
  std::vector<double> ax, gy;
  PlantTruth tr = truth_at(0.0);
  for (int k = 0; k < 400000; ++k) {  // 400 s of physics at 1 kHz, frames at 50 Hz
    tr.t_s = k * 0.001;
    if (k % 20 != 0) {
      suite.observe(tr);
      continue;
    }
    SensorFrame f{};
    suite.sample(tr.t_s, tr, &f);
    if (k == 0) continue;
    ASSERT_TRUE(f.valid & protocol::kValidImu) << k;
    ax.push_back(f.accel_B_mps2[0]);
    gy.push_back(f.gyro_B_radps[1]);
  }
  // Per sample density * sqrt(500); the mean of 10: / sqrt(10).
  const double sa = 0.01 * std::sqrt(500.0) / std::sqrt(10.0);
  const double sg = 0.002 * std::sqrt(500.0) / std::sqrt(10.0);
  EXPECT_NEAR(std_of(ax), sa, 0.03 * sa);
  EXPECT_NEAR(std_of(gy), sg, 0.03 * sg);
}

TEST(Sensors, RangeLimitsTiltAndFlow) {
  SensorSettings s;
  s.range.max_m = 2.5;
  s.range.max_tilt_rad = 0.5;
  s.flow.max_range_m = 2.5;
  SensorSuite suite(s, 1);
  double t = 0;
  auto frame = [&](double h, double roll) {
    SensorFrame f{};
    suite.sample(t, truth_at(t, h, roll), &f);
    t += 0.01;
    return f;
  };
  SensorFrame f = frame(1.0, 0.0);
  ASSERT_TRUE(f.valid & protocol::kValidRange);
  EXPECT_NEAR(f.range_m, 1.0, 1e-6);
  ASSERT_TRUE(f.valid & protocol::kValidFlow);
  EXPECT_NEAR(f.flow_B_radps[0], 0.5, 1e-6);  // vel_B / range
  EXPECT_NEAR(f.flow_B_radps[1], -0.25, 1e-6);
  f = frame(1.0, 0.3);  // the beam slants: range = h / cos(tilt)
  ASSERT_TRUE(f.valid & protocol::kValidRange);
  EXPECT_NEAR(f.range_m, 1.0 / std::cos(0.3), 1e-6);
  f = frame(1.0, 0.7);  // beyond max_tilt
  EXPECT_FALSE(f.valid & protocol::kValidRange);
  f = frame(3.0, 0.0);  // beyond max_m
  EXPECT_FALSE(f.valid & protocol::kValidRange);
  EXPECT_FALSE(f.valid & protocol::kValidFlow);
  f = frame(0.01, 0.0);  // below min_m
  EXPECT_FALSE(f.valid & protocol::kValidRange);
  EXPECT_GE(suite.stats().range_invalid, 3u);
  f = frame(2.0, 0.0);
  EXPECT_TRUE(f.valid & protocol::kValidRange);
}

TEST(Sensors, FaultHooks) {
  SensorSettings s;
  s.imu.rate_hz = 1000;
  s.truth.rate_hz = 1000;
  const std::vector<Fault> faults = {
      make_fault(FaultTarget::kRange, FaultKind::kStuck, 0.1, 0.1),
      make_fault(FaultTarget::kFlow, FaultKind::kDropout, 0.1, 0.05),
      make_fault(FaultTarget::kGyro, FaultKind::kBiasStep, 0.2, -1, 0.25),
      make_fault(FaultTarget::kTruth, FaultKind::kNan, 0.3, 0.1, 0, 0.5),
      make_fault(FaultTarget::kAccel, FaultKind::kInf, 0.45),
  };
  SensorSuite suite(s, 9, faults);
  float range_at_fault = -1;
  int nan_frames = 0, truth_frames = 0;
  for (int k = 0; k < 500; ++k) {
    const double t = k * 0.001;
    const double h = 1.0 + t;  // climbing: a stuck range finder stops following
    SensorFrame f{};
    suite.sample(t, truth_at(t, h), &f);
    // The last range sample before 0.1 s (taken at 90 ms).
    if (t < 0.1 && (f.valid & protocol::kValidRange)) range_at_fault = f.range_m;
    if (t >= 0.1 && t < 0.2 && (f.valid & protocol::kValidRange)) {
      EXPECT_FLOAT_EQ(f.range_m, range_at_fault) << k;
    }
    if (t >= 0.21 && (f.valid & protocol::kValidRange)) {
      EXPECT_NEAR(f.range_m, h, 1e-5) << k;
    }
    if (t >= 0.1 && t < 0.15) {
      EXPECT_FALSE(f.valid & protocol::kValidFlow) << k;
    }
    if (t >= 0.16 && t < 0.3 && k % 10 == 0) {
      EXPECT_TRUE(f.valid & protocol::kValidFlow) << k;
    }
    ASSERT_TRUE(f.valid & protocol::kValidImu);
    EXPECT_NEAR(f.gyro_B_radps[0], t + (t >= 0.2 ? 0.25 : 0.0), 1e-5) << k;
    if (t < 0.45) {
      EXPECT_NEAR(f.accel_B_mps2[2], 9.8, 1e-5) << k;  // gyro fault only
    } else {
      EXPECT_TRUE(std::isinf(f.accel_B_mps2[0]) && f.accel_B_mps2[2] > 0) << k;
      EXPECT_FALSE(std::isinf(f.gyro_B_radps[0])) << k;  // the accel half only
    }
    if (t >= 0.3 && t < 0.4) {
      ++truth_frames;
      if (std::isnan(f.truth_state[0])) ++nan_frames;
    } else if (f.valid & protocol::kValidTruth) {
      EXPECT_FALSE(std::isnan(f.truth_state[0])) << k;
    }
  }
  EXPECT_EQ(truth_frames, 100);
  EXPECT_GT(nan_frames, 30);  // about half of 100
  EXPECT_LT(nan_frames, 70);
  EXPECT_NEAR(range_at_fault, 1.09, 1e-6);
  EXPECT_GT(suite.stats().faulted_samples, 0u);
}

TEST(Sensors, ImuOnTheRealPlantReadsGravityAtHover) {
  nmpcm::sim::QuadPlant plant;
  const double x0[12] = {0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  plant.reset(x0, true);
  SensorSettings s;
  SensorSuite suite(s, 1);
  PlantTruth tr;
  SensorFrame f{};
  for (int k = 0; k < 100; ++k) {
    plant.step();
    plant.truth(&tr);
    suite.observe(tr);
  }
  suite.sample(plant.time_s(), tr, &f);
  ASSERT_TRUE(f.valid & protocol::kValidImu);
  EXPECT_NEAR(f.accel_B_mps2[2], 9.8, 1e-5);
  EXPECT_NEAR(f.accel_B_mps2[0], 0, 1e-6);
  EXPECT_NEAR(f.gyro_B_radps[1], 0, 1e-6);
  ASSERT_TRUE(f.valid & protocol::kValidRange);
  EXPECT_NEAR(f.range_m, 1.0, 1e-4);
}

}  // namespace
