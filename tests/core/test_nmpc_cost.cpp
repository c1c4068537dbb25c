// Nmpc in closed loop: the RTI's closed-loop cost against the converged NMPC (N = 20, double).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "closed_loop_util.hpp"
#include "nmpc_test_util.hpp"

namespace nmpcm::core {
namespace {

using test::Nmpc20;

TEST(NmpcClosedLoop, RtiCostWithinFewPercentOfConvergedNmpc) {
  static Nmpc20<double> rti;
  static Nmpc20<double> conv;
  const auto s = Nmpc20<double>::default_settings(CostLayout::kFullState);
  ASSERT_TRUE(rti.configure(s));
  ASSERT_TRUE(conv.configure(s));
  const auto a = test::run_step(&rti, 10.0, false);
  const auto b = test::run_step(&conv, 10.0, true);
  std::printf("closed-loop cost RTI %.4f converged %.4f (ratio %.4f)\n", a.cost, b.cost,
              a.cost / b.cost);
  EXPECT_EQ(a.failures, 0);
  EXPECT_EQ(b.failures, 0);
  EXPECT_LT(std::fabs(a.cost / b.cost - 1.0), 0.05);
}
}  // namespace
}  // namespace nmpcm::core
