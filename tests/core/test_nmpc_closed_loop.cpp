// Nmpc in closed loop on the nominal model (the paper step, tests/core/closed_loop_util.hpp):
// the full-state and paper layouts in float, one integrator step in float.
#include <gtest/gtest.h>

#include <cstdio>

#include "closed_loop_util.hpp"
#include "nmpc_test_util.hpp"

namespace nmpcm::core {
namespace {

using test::Nmpc10;

// Tuning record of the full-state weights (docs/controller.md): prints the step metrics.
TEST(NmpcClosedLoop, FullStateRtiStepConvergesWithBoundedInputs) {
  static Nmpc10<float> c;
  const auto s = Nmpc10<float>::default_settings(CostLayout::kFullState);
  ASSERT_EQ(s.horizon, 10);
  ASSERT_TRUE(c.configure(s));
  const auto r = test::run_step(&c, 20.0);
  std::printf(
      "full-state RTI float N=10: settling %.2f s, overshoot %.1f/%.1f/%.1f %%, final %.4f m, max "
      "QP it %d\n",
      r.settling_s, r.overshoot_pct[0], r.overshoot_pct[1], r.overshoot_pct[2], r.final_err_m,
      r.max_qp_iterations);
  EXPECT_EQ(r.failures, 0);
  // The paper's NMPCM: 8.6 s, 23.5 %; the rig's goal: <= 5 s, <= 5 %.
  EXPECT_LT(r.final_err_m, 0.01);
  EXPECT_LT(r.settling_s, 5.0);
  for (double o : r.overshoot_pct) EXPECT_LT(o, 5.0);
  EXPECT_LE(r.max_input_violation, 1e-5);
}

TEST(NmpcClosedLoop, PaperLayoutRtiWithPidReferencesConverges) {
  static Nmpc10<float> c;
  ASSERT_TRUE(c.configure(Nmpc10<float>::default_settings(CostLayout::kPaper)));
  const auto r = test::run_step(&c, 25.0);
  std::printf(
      "paper-layout RTI float N=10: settling %.2f s, overshoot %.1f/%.1f/%.1f %%, final %.4f m\n",
      r.settling_s, r.overshoot_pct[0], r.overshoot_pct[1], r.overshoot_pct[2], r.final_err_m);
  EXPECT_EQ(r.failures, 0);
  EXPECT_LT(r.final_err_m, 0.05);
  EXPECT_LT(r.settling_s, 20.0);
  EXPECT_LE(r.max_input_violation, 1e-5);
}

// Regression: one RK4 step per interval in float gave a QP whose Givens rotations underflowed
// (a * a + b * b of entries below 1e-19) and turned into NaN at the 4th tick.
TEST(NmpcClosedLoop, PaperLayoutFloatOneIntegratorStepNeverFails) {
  static Nmpc<float, 10, 1> c;
  ASSERT_TRUE(c.configure(Nmpc<float, 10, 1>::default_settings(CostLayout::kPaper)));
  const auto r = test::run_step(&c, 6.0);
  EXPECT_EQ(r.failures, 0);
  EXPECT_LE(r.max_input_violation, 1e-5);
}
}  // namespace
}  // namespace nmpcm::core
