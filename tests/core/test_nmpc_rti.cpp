// Nmpc, one real-time iteration at a time: hover equilibrium, input bounds, soft state
// bounds, NaN handling, what prepare() reads, settings validation, the memory budget.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

#include "nmpc_test_util.hpp"

namespace nmpcm::core {
namespace {

using test::Nmpc10;
using test::Nmpc20;
using test::NmpcTest;
using test::Rng;
using test::set_hover_reference;

TYPED_TEST_SUITE(NmpcTest, test::Scalars);

TYPED_TEST(NmpcTest, HoverIsAnEquilibrium) {
  using T = TypeParam;
  for (CostLayout layout : {CostLayout::kPaper, CostLayout::kFullState}) {
    static Nmpc10<T> c;
    const auto s = Nmpc10<T>::default_settings(layout);
    ASSERT_TRUE(c.configure(s));
    const double p[3] = {1.0, -2.0, 3.0};
    T x[12] = {};
    for (int i = 0; i < 3; ++i) x[i] = T(p[i]);
    const T u_h[4] = {c.model().hover_thrust_N(), T(0), T(0), T(0)};
    c.reset_trajectory(x, u_h);
    set_hover_reference(&c, s, p);
    for (int k = 0; k < 5; ++k) {
      c.prepare();
      T u[4];
      ASSERT_EQ(c.feedback(x, u), SolverStatus::kOptimal);
      EXPECT_NEAR(double(u[0]), 2.11 * 9.8, 1e-4 * 20.678);
      for (int i = 1; i < 4; ++i) EXPECT_NEAR(double(u[i]), 0.0, 1e-5);
    }
    EXPECT_LT(double(c.max_gap()), 1e-4);
  }
}

TYPED_TEST(NmpcTest, InputBoundsHoldFromRandomStates) {
  using T = TypeParam;
  static Nmpc10<T> c;
  ASSERT_TRUE(c.configure(Nmpc10<T>::default_settings(CostLayout::kFullState)));
  T lo[4], hi[4];
  c.model().input_bounds(lo, hi);
  Rng rng(5);
  const double target[3] = {0, 0, 2};
  set_hover_reference(&c, c.settings(), target);
  for (int trial = 0; trial < 30; ++trial) {
    T x[12];
    for (int i = 0; i < 3; ++i) x[i] = T(rng.uniform(-5, 5));
    for (int i = 3; i < 6; ++i) x[i] = T(rng.uniform(-0.4, 0.4));
    for (int i = 6; i < 12; ++i) x[i] = T(rng.uniform(-2, 2));
    x[kZ] = T(rng.uniform(0.5, 6));
    T u[4];
    c.prepare();
    const SolverStatus st = c.feedback(x, u);
    EXPECT_TRUE(st == SolverStatus::kOptimal || st == SolverStatus::kMaxIterations);
    for (int i = 0; i < 4; ++i) {
      EXPECT_GE(u[i], lo[i]);
      EXPECT_LE(u[i], hi[i]);
    }
    for (int j = 0; j < c.horizon() * 4; ++j) {
      EXPECT_GE(double(c.inputs()[j]), double(lo[j % 4]) - 1e-5);
      EXPECT_LE(double(c.inputs()[j]), double(hi[j % 4]) + 1e-5);
    }
  }
}

// c configured with the full-state defaults, its references hover at target.
template <class C>
bool configure_full_state_hover(C* c, const double target[3]) {
  if (!c->configure(C::default_settings(CostLayout::kFullState))) return false;
  set_hover_reference(c, c->settings(), target);
  return true;
}

TYPED_TEST(NmpcTest, SoftStateBoundsKeepQpFeasibleFromViolatingState) {
  using T = TypeParam;
  static Nmpc10<T> c;
  const double target[3] = {0, 0, 1};
  ASSERT_TRUE(configure_full_state_hover(&c, target));
  // Below the ground, tilted beyond the 0.5 rad soft limits and rotating further out.
  T x[12] = {};
  x[kZ] = T(-0.3);
  x[kPhi] = T(0.9);
  x[kTheta] = T(-0.8);
  x[kPhiDot] = T(1.0);
  x[kVz] = T(-1.0);
  const T u_h[4] = {c.model().hover_thrust_N(), T(0), T(0), T(0)};
  c.reset_trajectory(x, u_h);
  T u[4];
  c.prepare();
  const SolverStatus st = c.feedback(x, u);
  EXPECT_TRUE(st == SolverStatus::kOptimal || st == SolverStatus::kMaxIterations) << int(st);
  // Every soft bound is violated somewhere over the horizon: its slack takes it.
  for (int j = 0; j < 3; ++j) EXPECT_GT(double(c.slacks()[j]), 1e-3) << j;
  // The controller fights the roll rate.
  EXPECT_LT(double(u[kU2]), 0.0);
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(std::isfinite(u[i]));
  // The same problem with no soft bounds is also solved (nothing else constrains states).
  auto s = c.settings();
  s.num_soft = 0;
  ASSERT_TRUE(c.configure(s));
  c.reset_trajectory(x, u_h);
  set_hover_reference(&c, c.settings(), target);
  c.prepare();
  EXPECT_NE(c.feedback(x, u), SolverStatus::kInfeasible);
}

TYPED_TEST(NmpcTest, NanStateGivesStatusAndFiniteFallback) {
  using T = TypeParam;
  static Nmpc10<T> c;
  const double target[3] = {0, 0, 1};
  ASSERT_TRUE(configure_full_state_hover(&c, target));
  T x[12] = {};
  x[kZ] = T(1);
  T u[4];
  c.prepare();
  ASSERT_EQ(c.feedback(x, u), SolverStatus::kOptimal);
  T lo[4], hi[4];
  c.model().input_bounds(lo, hi);
  for (int bad = 0; bad < 12; bad += 5) {
    T xb[12];
    for (int i = 0; i < 12; ++i) xb[i] = x[i];
    xb[bad] = bad % 2 ? std::numeric_limits<T>::infinity() : std::numeric_limits<T>::quiet_NaN();
    c.prepare();
    EXPECT_EQ(c.feedback(xb, u), SolverStatus::kNanDetected);
    EXPECT_EQ(c.status(), SolverStatus::kNanDetected);
    for (int i = 0; i < 4; ++i) {
      EXPECT_TRUE(std::isfinite(u[i]));
      EXPECT_GE(u[i], lo[i]);
      EXPECT_LE(u[i], hi[i]);
    }
    EXPECT_NEAR(double(u[0]), 2.11 * 9.8, 0.5);  // the previous plan: hover
    T uc[4];
    EXPECT_EQ(c.solve_to_convergence(xb, 10, T(1e-4), uc), SolverStatus::kNanDetected);
    for (int i = 0; i < 4; ++i) EXPECT_TRUE(std::isfinite(uc[i]));
  }
  // A NaN in the references reaches the QP data: detected there, fallback finite.
  T y[16] = {};
  T yN[12] = {};
  y[0] = std::numeric_limits<T>::quiet_NaN();
  c.set_reference_constant(y, yN);
  c.prepare();
  EXPECT_EQ(c.feedback(x, u), SolverStatus::kNanDetected);
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(std::isfinite(u[i]));
  // And the controller recovers when the data is good again.
  set_hover_reference(&c, c.settings(), target);
  c.prepare();
  EXPECT_EQ(c.feedback(x, u), SolverStatus::kOptimal);
}

// The split's promise: prepare() reads neither the references nor x0 (it works on the
// shifted plan alone), so a prepare() done under other references, with the references
// set only before feedback(), gives the same step bit for bit. Fails if any part of the
// references' work (the gradient, the soft-row bounds) moves into prepare().
TYPED_TEST(NmpcTest, PrepareDoesNotReadTheReferences) {
  using T = TypeParam;
  for (CostLayout layout : {CostLayout::kPaper, CostLayout::kFullState}) {
    static Nmpc10<T> a;
    static Nmpc10<T> b;
    const auto s = Nmpc10<T>::default_settings(layout);
    ASSERT_TRUE(a.configure(s));
    ASSERT_TRUE(b.configure(s));
    using Plant = Rk4<QuadModel<double>, 5>;
    const QuadModel<double> plant;
    double x[12] = {};
    x[kZ] = 0.15;
    const double target[3] = {5, 5, 5};
    const double elsewhere[3] = {-3, 2, 0.5};
    for (int k = 0; k < 30; ++k) {
      T xt[12];
      for (int i = 0; i < 12; ++i) xt[i] = T(x[i]);
      T ua[4], ub[4];
      set_hover_reference(&a, s, target);
      a.prepare();
      const SolverStatus sa = a.feedback(xt, ua);
      set_hover_reference(&b, s, elsewhere);
      b.prepare();
      set_hover_reference(&b, s, target);
      const SolverStatus sb = b.feedback(xt, ub);
      ASSERT_EQ(sa, sb) << "step " << k;
      for (int i = 0; i < 4; ++i) ASSERT_EQ(ua[i], ub[i]) << "step " << k << " u" << i;
      EXPECT_EQ(a.qp_iterations(), b.qp_iterations());
      for (int i = 0; i < 11 * 12; ++i) ASSERT_EQ(a.states()[i], b.states()[i]) << "step " << k;
      double ud[4];
      for (int i = 0; i < 4; ++i) ud[i] = double(ua[i]);
      double xn[12];
      Plant::integrate(plant, x, ud, double(s.ts_s), xn);
      for (int i = 0; i < 12; ++i) x[i] = xn[i];
    }
    // The references do reach the step: the same tick under the other references differs.
    T xt[12] = {};
    xt[kZ] = T(0.15);
    T ua[4], ub[4];
    const T u_h[4] = {a.model().hover_thrust_N(), T(0), T(0), T(0)};
    a.reset_trajectory(xt, u_h);
    b.reset_trajectory(xt, u_h);
    set_hover_reference(&a, s, target);
    set_hover_reference(&b, s, elsewhere);
    a.prepare();
    b.prepare();
    a.feedback(xt, ua);
    b.feedback(xt, ub);
    bool any = false;
    for (int i = 0; i < 4; ++i) any = any || ua[i] != ub[i];
    EXPECT_TRUE(any) << "the references do not change the step";
  }
}

TEST(NmpcTest, ConfigureRejectsInvalidSettings) {
  static Nmpc10<float> c;
  auto s = Nmpc10<float>::default_settings(CostLayout::kPaper);
  s.horizon = 11;
  EXPECT_FALSE(c.configure(s));
  s = Nmpc10<float>::default_settings(CostLayout::kPaper);
  s.ts_s = 0;
  EXPECT_FALSE(c.configure(s));
  s = Nmpc10<float>::default_settings(CostLayout::kPaper);
  s.use_custom_weights = true;
  s.W[2] = -1;
  EXPECT_FALSE(c.configure(s));
  s = Nmpc10<float>::default_settings(CostLayout::kPaper);
  s.soft[0].state = 12;
  EXPECT_FALSE(c.configure(s));
  EXPECT_TRUE(c.configure(Nmpc10<float>::default_settings(CostLayout::kPaper)));
}

// All the solver's memory is the object (no heap, test_core_strict), and the largest image's
// controller (N = 20, float) fits the Teensy 4.1's 512 kB RAM1 with room for the firmware.
TEST(NmpcTest, WorkspaceFitsTheTeensyRam) {
  std::printf(
      "sizeof(Nmpc<float,10,5>) = %zu, sizeof(Nmpc<float,20,5>) = %zu, sizeof(Nmpc<double,20,5>) = "
      "%zu\n",
      sizeof(Nmpc<float, 10, 5>), sizeof(Nmpc<float, 20, 5>), sizeof(Nmpc<double, 20, 5>));
  EXPECT_LT(Nmpc20<float>::workspace_bytes(), 200u * 1024u);
}

}  // namespace
}  // namespace nmpcm::core
