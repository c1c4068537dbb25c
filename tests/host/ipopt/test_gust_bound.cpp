// The gust-rejection limit (gust_bound.hpp): IPOPT's optimum respects the paper's input
// bounds, its trajectory is the model's (re-simulated with a finer integrator it reaches the
// same deviation), and the limit behaves as physics says: larger gusts, a detection delay and
// an unknown end cost deviation; a windless trim is level hover.
#include <gtest/gtest.h>

#include <cmath>

#include "nmpcm/ipopt/gust_bound.hpp"

namespace nmpcm::ipopt {
namespace {

GustBoundSettings gust(double force_N, double after_s = 1.0) {
  GustBoundSettings s;
  s.gust_N[0] = 0;
  s.gust_N[1] = force_N;
  s.after_s = after_s;
  return s;
}

TEST(GustBoundTest, OptimumRespectsBoundsAndIsTheModelsTrajectory) {
  const GustBoundSettings s = gust(6.0);
  const GustBoundResult r = solve_gust_bound(s);
  ASSERT_TRUE(r.converged) << "status " << r.status;
  const double tm = s.model.torque_max_Nm;
  for (int k = 0; k < r.intervals; ++k) {
    const double* u = &r.inputs[static_cast<size_t>(k * 4)];
    EXPECT_GE(u[0], s.model.u1_min_N);
    EXPECT_LE(u[0], s.model.u1_max_N);
    for (int a = 1; a < 4; ++a) EXPECT_LE(std::fabs(u[a]), tm) << "k " << k << " a " << a;
  }
  // The optimum is bang-bang in the roll torque at the gust's onset (the bound that limits).
  EXPECT_NEAR(std::fabs(r.inputs[1]), tm, 1e-6);
  // The inputs, applied to the model integrated 8x finer, give the optimiser's deviation.
  const double sim = simulate_max_dev(s, r, 16);
  EXPECT_NEAR(sim, r.max_dev_m, 0.005);
  // Something the gust does push: the 6 N gust moves it by more than half a metre whatever
  // the controller (1 s at 2.84 m/s^2 unopposed would be 1.42 m).
  EXPECT_GT(r.max_dev_m, 0.5);
  EXPECT_LT(r.max_dev_m, 1.42);
}

TEST(GustBoundTest, LimitGrowsWithTheGustAndWithTheDelay) {
  double prev = 0;
  for (double f : {2.0, 4.0, 6.0}) {
    const GustBoundResult r = solve_gust_bound(gust(f));
    ASSERT_TRUE(r.converged) << f << " N";
    EXPECT_GT(r.max_dev_m, prev + 0.05) << f << " N";
    prev = r.max_dev_m;
  }
  GustBoundSettings d = gust(6.0);
  d.delay_periods = 1;
  const GustBoundResult late = solve_gust_bound(d);
  ASSERT_TRUE(late.converged);
  EXPECT_GT(late.max_dev_m, prev + 0.01);
  // The held inputs are the trim (hover thrust, no torque).
  EXPECT_NEAR(late.inputs[0], late.trim[0], 1e-12);
  EXPECT_EQ(late.inputs[1], 0.0);
}

TEST(GustBoundTest, UnknownEndCostsDeviation) {
  // 6 N: the peak comes after the gust's end, where knowing the end pays (for 2 N the peak is
  // at the onset and both are the same).
  GustBoundSettings s = gust(6.0, 1.0);
  const GustBoundResult known = solve_gust_bound(s);
  s.end_unknown = true;
  const GustBoundResult unknown = solve_gust_bound(s);
  ASSERT_TRUE(known.converged && unknown.converged);
  EXPECT_GT(unknown.max_dev_m, known.max_dev_m + 0.01);
  // The first branch's trajectory is the model's and within the max over both branches.
  EXPECT_LE(simulate_max_dev(s, unknown, 16), unknown.max_dev_m + 0.005);
}

TEST(GustBoundTest, TrimCancelsTheWind) {
  double x0[12], u[4];
  const double none[3] = {0, 0, 0};
  ASSERT_TRUE(gust_trim(core::QuadModel<double>::default_params(), none, x0, u));
  EXPECT_NEAR(u[0], 2.11 * 9.8, 1e-9);
  EXPECT_NEAR(x0[core::kPhi], 0.0, 1e-12);
  const double wind[3] = {1, 0, 0};
  ASSERT_TRUE(gust_trim(core::QuadModel<double>::default_params(), wind, x0, u));
  // Leaning into +x wind: the thrust's x component is -1 N (pitch down the wind, |theta| =
  // atan(1 / (m g))).
  EXPECT_NEAR(std::fabs(x0[core::kTheta]), std::atan(1.0 / (2.11 * 9.8)), 1e-9);
  EXPECT_NEAR(u[0], std::hypot(1.0, 2.11 * 9.8), 1e-9);
  const double storm[3] = {0, 30, 0};  // more than U1 max can lean against
  EXPECT_FALSE(gust_trim(core::QuadModel<double>::default_params(), storm, x0, u));
}

}  // namespace
}  // namespace nmpcm::ipopt
