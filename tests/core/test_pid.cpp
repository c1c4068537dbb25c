// CascadedPid and Mixer: hover, the paper step on the nominal model, saturation and
// anti-windup, NaN handling; mixer inverse round trip and saturation report.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

#include "closed_loop_util.hpp"
#include "core_test_util.hpp"
#include "nmpcm/core/mixer.hpp"
#include "nmpcm/core/pid.hpp"

namespace nmpcm::core {
namespace {

using test::Rng;

template <typename T>
class PidTest : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(PidTest, Scalars);

TYPED_TEST(PidTest, HoversAtTheSetpoint) {
  using T = TypeParam;
  CascadedPid<T> pid;
  T x[12] = {};
  x[kX] = T(1);
  x[kY] = T(2);
  x[kZ] = T(3);
  const T ref[3] = {T(1), T(2), T(3)};
  for (int k = 0; k < 100; ++k) {
    const auto out = pid.update_position(x, ref, T(0), T(0.02));
    EXPECT_NEAR(double(out.u[kU1]), 2.11 * 9.8, 1e-4);
    for (int i = 1; i < 4; ++i) EXPECT_NEAR(double(out.u[i]), 0.0, 1e-7);
    EXPECT_NEAR(double(out.phi_ref_rad), 0.0, 1e-7);
    EXPECT_NEAR(double(out.theta_ref_rad), 0.0, 1e-7);
  }
}

// Cascaded PID alone on the paper's step (the paper's PID: 14.1 s, 25.2 %).
TEST(PidClosedLoop, PaperStepConvergesWithinBounds) {
  using Plant = Rk4<QuadModel<double>, 5>;
  const QuadModel<double> plant;
  CascadedPid<float> pid;
  double x[12] = {};
  x[kZ] = 0.15;
  const float ref[3] = {5, 5, 5};
  double peak[3] = {0, 0, 0.15};
  double last_out = 0;
  float umax[4] = {};
  for (int k = 0; k < 1500; ++k) {
    float xf[12];
    for (int i = 0; i < 12; ++i) xf[i] = float(x[i]);
    const auto out = pid.update_position(xf, ref, 0.0f, 0.02f);
    double u[4];
    for (int i = 0; i < 4; ++i) {
      u[i] = out.u[i];
      umax[i] = std::max(umax[i], std::fabs(out.u[i]));
    }
    EXPECT_GE(out.u[kU1], 17.5f);
    EXPECT_LE(out.u[kU1], 25.0f);
    for (int i = 1; i < 4; ++i) EXPECT_LE(std::fabs(out.u[i]), 0.1f);
    double xn[12];
    Plant::integrate(plant, x, u, 0.02, xn);
    for (int i = 0; i < 12; ++i) x[i] = xn[i];
    double e = 0;
    for (int i = 0; i < 3; ++i) {
      peak[i] = std::max(peak[i], x[i]);
      e += (x[i] - ref[i]) * (x[i] - ref[i]);
    }
    if (std::sqrt(e) > 0.05 * std::sqrt(75.0 + 4.85 * 4.85 - 25.0)) last_out = (k + 1) * 0.02;
  }
  std::printf("PID alone: settling %.2f s, overshoot %.1f/%.1f/%.1f %%\n", last_out,
              100 * (peak[0] - 5) / 5, 100 * (peak[1] - 5) / 5, 100 * (peak[2] - 5) / 4.85);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(x[i], 5.0, 0.02);
  EXPECT_LT(last_out, 20.0);
  for (int i = 0; i < 3; ++i) EXPECT_LT(peak[i] - 5.0, 0.3 * 5.0);
}

TYPED_TEST(PidTest, SaturatedAltitudeLoopDoesNotWindUp) {
  using T = TypeParam;
  CascadedPid<T> pid;
  T x[12] = {};
  const T ref[3] = {T(0), T(0), T(100)};  // far above: U1 saturates at 25 N
  for (int k = 0; k < 500; ++k) {
    const auto out = pid.update_position(x, ref, T(0), T(0.02));
    EXPECT_EQ(out.u[kU1], T(25));
  }
  // Setpoint reached: without wind-up the thrust leaves saturation at once.
  x[kZ] = T(100);
  const auto out = pid.update_position(x, ref, T(0), T(0.02));
  EXPECT_LT(double(out.u[kU1]), 2.11 * 9.8 + 1.0);
}

TYPED_TEST(PidTest, NanStateGivesHoverFallback) {
  using T = TypeParam;
  CascadedPid<T> pid;
  T x[12] = {};
  x[kPhi] = std::numeric_limits<T>::quiet_NaN();
  const T ref[3] = {T(0), T(0), T(1)};
  const auto out = pid.update_position(x, ref, T(0), T(0.02));
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(std::isfinite(out.u[i]));
  EXPECT_NEAR(double(out.u[kU1]), 2.11 * 9.8, 1e-4);
}

TYPED_TEST(PidTest, WrapPi) {
  using T = TypeParam;
  EXPECT_NEAR(double(CascadedPid<T>::wrap_pi(T(3 * 3.14159265358979 / 2))), -3.14159265358979 / 2,
              1e-5);
  EXPECT_NEAR(double(CascadedPid<T>::wrap_pi(T(-7))), -7 + 2 * 3.14159265358979, 1e-5);
}

TYPED_TEST(PidTest, MixerRoundTrip) {
  using T = TypeParam;
  const Mixer<T> mixer;
  Rng rng(3);
  for (int trial = 0; trial < 100; ++trial) {
    const T u[4] = {T(rng.uniform(17.5, 25)), T(rng.uniform(-0.1, 0.1)), T(rng.uniform(-0.1, 0.1)),
                    T(rng.uniform(-0.1, 0.1))};
    T w[4];
    uint8_t mask = 0xff;
    ASSERT_EQ(mixer.mix(u, w, &mask), MixStatus::kOk);
    EXPECT_EQ(mask, 0);
    T back[4];
    mixer.unmix(w, back);
    for (int i = 0; i < 4; ++i)
      EXPECT_NEAR(double(back[i]), double(u[i]),
                  test::tol<T>() * 1e-2 * (1 + std::fabs(double(u[i]))));
  }
  // Hover: four equal rotor speeds sqrt(m g / (4 kt)).
  const T hover[4] = {T(2.11 * 9.8), T(0), T(0), T(0)};
  T w[4];
  ASSERT_EQ(mixer.mix(hover, w), MixStatus::kOk);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(double(w[i]), std::sqrt(2.11 * 9.8 / (4 * 2.5e-4)), 1e-2);
}

TYPED_TEST(PidTest, MixerReportsSaturation) {
  using T = TypeParam;
  const Mixer<T> mixer;
  // A yaw torque no rotor pair can produce with little thrust: some rotors would need w^2 < 0.
  const T u[4] = {T(0.1), T(0), T(0), T(0.1)};
  T w[4];
  uint8_t mask = 0;
  EXPECT_EQ(mixer.mix(u, w, &mask), MixStatus::kSaturated);
  EXPECT_NE(mask, 0);
  for (int i = 0; i < 4; ++i) EXPECT_GE(w[i], T(0));
  // Too much thrust: every rotor at the maximum.
  const T big[4] = {T(1e4), T(0), T(0), T(0)};
  EXPECT_EQ(mixer.mix(big, w, &mask), MixStatus::kSaturated);
  EXPECT_EQ(mask, 0x0f);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(w[i], mixer.rotor_max_radps());
  // What the clipped rotors produce is less than asked.
  T back[4];
  mixer.unmix(w, back);
  EXPECT_LT(back[kU1], big[kU1]);
  const T bad[4] = {std::numeric_limits<T>::quiet_NaN(), T(0), T(0), T(0)};
  EXPECT_EQ(mixer.mix(bad, w), MixStatus::kNonFinite);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(w[i], T(0));
}

}  // namespace
}  // namespace nmpcm::core
