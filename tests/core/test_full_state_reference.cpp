// The full-state NMPC's guidance law (core/full_state_reference.hpp): the velocity
// reference's return profile near the setpoint, linear beyond it, and the fade that asks a
// drone pushed away from the setpoint for the gentler pushed-away law.
#include <gtest/gtest.h>

#include <cmath>

#include "nmpcm/core/full_state_reference.hpp"

namespace nmpcm::core {
namespace guidance_test {

// The velocity reference for a drone at distance d along +x from the setpoint (0, 0, 1),
// moving with velocity vx along x (negative: toward the setpoint), level. Returns the
// reference's x component and checks that y and z are 0 and that the terminal reference
// is the stage's.
double vx_ref(double d, double vx, const FullStateGuidance<double>& g) {
  const double x[12] = {d, 0, 1, 0, 0, 0, vx, 0, 0, 0, 0, 0};
  const double p_set[3] = {0, 0, 1};
  double y[16], yN[12];
  const double* no_att = nullptr;
  full_state_reference(x, p_set, 0.0, 20.7, g, false, no_att, y, yN);
  EXPECT_EQ(y[kVy], 0.0);
  EXPECT_EQ(y[kVz], 0.0);
  EXPECT_EQ(yN[kVx], y[kVx]);
  return y[kVx];
}

TEST(FullStateGuidance, DroneAtRestGetsTheReturnProfileNearAndTheLinearLawFar) {
  const auto g = full_state_guidance_defaults<double>();
  ASSERT_GT(g.a_return_mps2, 0.0);
  // Linear zone: k_near |e| (1.5 1/s) within 2 a / k_near^2 = 0.31 m.
  EXPECT_NEAR(vx_ref(0.05, 0.0, g), -g.k_near_per_s * 0.05, 1e-12);
  // Braking profile sqrt(2 a |e|) beyond it, above the linear law 0.9 |e|.
  EXPECT_NEAR(vx_ref(0.5, 0.0, g), -std::sqrt(2.0 * g.a_return_mps2 * 0.5), 1e-12);
  EXPECT_LT(vx_ref(0.5, 0.0, g), -g.k_v_per_s * 0.5 - 0.1);
  // Beyond 2 a / k_v^2 (0.86 m) the linear law is the larger, up to v_max.
  EXPECT_NEAR(vx_ref(3.0, 0.0, g), -g.k_v_per_s * 3.0, 1e-12);
  EXPECT_NEAR(vx_ref(10.0, 0.0, g), -g.v_max_mps, 1e-12);
  // At the setpoint: no velocity reference.
  EXPECT_EQ(vx_ref(0.0, 0.0, g), 0.0);
}

TEST(FullStateGuidance, VelocityReferenceIsContinuousAcrossTheZones) {
  const auto g = full_state_guidance_defaults<double>();
  const double zone = 2.0 * g.a_return_mps2 / (g.k_near_per_s * g.k_near_per_s);
  const double cross = 2.0 * g.a_return_mps2 / (g.k_v_per_s * g.k_v_per_s);
  for (const double b : {zone, cross}) {
    EXPECT_NEAR(vx_ref(b * (1 - 1e-6), 0.0, g), vx_ref(b * (1 + 1e-6), 0.0, g), 1e-5) << b;
  }
  // Monotone in the distance: a farther drone is never asked to come back slower.
  double prev = 0.0;
  for (double d = 0.01; d < 5.0; d += 0.01) {
    const double v = -vx_ref(d, 0.0, g);
    EXPECT_GE(v, prev - 1e-12) << d;
    prev = v;
  }
}

TEST(FullStateGuidance, DroneMovingAwayIsAskedForThePushedAwayLawOnly) {
  const auto g = full_state_guidance_defaults<double>();
  ASSERT_LT(g.k_away_per_s, g.k_v_per_s);
  const double d = 0.5;
  const double away = -g.k_away_per_s * d, ret = -std::sqrt(2.0 * g.a_return_mps2 * d);
  // Moving away at v_blend or faster: k_away |e|, less than a drone at rest is asked for.
  EXPECT_NEAR(vx_ref(d, g.v_blend_mps, g), away, 1e-12);
  EXPECT_NEAR(vx_ref(d, 2.0, g), away, 1e-12);
  EXPECT_GT(vx_ref(d, 2.0, g), -g.k_v_per_s * d + 0.1);
  // Half of v_blend away: the linear law half-way to k_away, then half-way to the return
  // profile.
  const double lin_half = -(g.k_v_per_s + 0.5 * (g.k_away_per_s - g.k_v_per_s)) * d;
  EXPECT_NEAR(vx_ref(d, 0.5 * g.v_blend_mps, g), 0.5 * (lin_half + ret), 1e-12);
  // Moving toward the setpoint: the return profile, however fast.
  EXPECT_NEAR(vx_ref(d, -0.1, g), ret, 1e-12);
  EXPECT_NEAR(vx_ref(d, -2.0, g), ret, 1e-12);
  // Far out (beyond the return profile) and moving away: k_away |e| as well.
  EXPECT_NEAR(vx_ref(3.0, 1.0, g), -g.k_away_per_s * 3.0, 1e-12);
}

TEST(FullStateGuidance, PushedAwayGainEqualToKvGivesTheLinearLaw) {
  auto g = full_state_guidance_defaults<double>();
  g.k_away_per_s = g.k_v_per_s;
  for (const double d : {0.5, 3.0}) {
    EXPECT_NEAR(vx_ref(d, 2.0, g), -g.k_v_per_s * d, 1e-12) << d;
  }
}

TEST(FullStateGuidance, WithoutAReturnProfileTheLawIsLinear) {
  auto g = full_state_guidance_defaults<double>();
  g.a_return_mps2 = 0.0;
  for (const double d : {0.05, 0.5, 2.0}) {
    EXPECT_NEAR(vx_ref(d, 0.0, g), -g.k_v_per_s * d, 1e-12) << d;
  }
}

}  // namespace guidance_test
}  // namespace nmpcm::core
