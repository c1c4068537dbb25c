// The gust-rejection limit (gust_bound.hpp): IPOPT's optimum respects the paper's input
// bounds, its trajectory is the model's (re-simulated with a finer integrator it reaches the
// same deviation), and the limit behaves as physics says: larger gusts, a detection delay and
// an unknown end cost deviation, an unknown end and a tighter deviation cap cost return time;
// a windless trim is level hover.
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

// A small settling problem (a few seconds per bisection): 2 N along +y for 1 s, 50 ms
// periods, 1 s after the end.
GustBoundSettings small_settling() {
  GustBoundSettings s = gust(2.0, 1.0);
  s.ts_s = 0.05;
  return s;
}

TEST(GustBoundTest, UnknownEndSettlesNoSoonerThanKnownAndLaterUnderATighterCap) {
  GustBoundSettings s = small_settling();
  const SettlingBound known = settling_bound(s, 0.05, 0.1);
  s.end_unknown = true;
  const GustBoundResult mm = solve_gust_bound(s);
  ASSERT_TRUE(mm.converged);
  // Caps 1.5x and 1.2x the unknown end's min-max deviation (0.10 m: the peak at the onset).
  s.max_dev_cap_m = 1.5 * mm.max_dev_m;
  const SettlingBound loose = settling_bound(s, 0.05, 0.1, &mm);
  s.max_dev_cap_m = 1.2 * mm.max_dev_m;
  const SettlingBound tight = settling_bound(s, 0.05, 0.1, &mm);
  for (const SettlingBound* b : {&known, &loose, &tight}) {
    ASSERT_EQ(b->outcome, SettlingBound::Outcome::kSettled);
    EXPECT_EQ(b->not_converged, 0);
    EXPECT_GT(b->settling_s, 0.0);  // 5 cm is below the deviation at the gust's end
  }
  EXPECT_GE(loose.settling_s, known.settling_s);
  EXPECT_GE(tight.settling_s, loose.settling_s);
  // The known end's return leaves the min-max: it swings out to 0.18 m after the end, which
  // the tight cap forbids to the gust that ends and to the one that does not alike.
  EXPECT_GT(tight.settling_s, known.settling_s);
  EXPECT_LE(tight.log.back().max_dev_run_m, s.max_dev_cap_m * (1 + 1e-6));
}

TEST(GustBoundTest, CapBelowTheMinMaxDeviationIsInfeasible) {
  GustBoundSettings s = small_settling();
  s.end_unknown = true;
  const GustBoundResult mm = solve_gust_bound(s);
  ASSERT_TRUE(mm.converged);
  s.max_dev_cap_m = 0.8 * mm.max_dev_m;
  const SettlingBound b = settling_bound(s, 0.05, 0.1);
  EXPECT_EQ(b.outcome, SettlingBound::Outcome::kInfeasible);
  bool found = true;
  min_settling_s(s, 0.05, 0.1, &found);
  EXPECT_FALSE(found);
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
