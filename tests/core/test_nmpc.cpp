// Nmpc: hover equilibrium, RTI closed loop on the nominal model (paper step), input bounds,
// soft state bounds, NaN handling, prepare/feedback split, warm start and convergence.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

#include "closed_loop_util.hpp"
#include "core_test_util.hpp"
#include "nmpcm/core/nmpc.hpp"

namespace nmpcm::core {
namespace {

using test::Rng;

template <typename T>
using Nmpc10 = Nmpc<T, 10, 5>;
template <typename T>
using Nmpc20 = Nmpc<T, 20, 5>;

template <typename T>
class NmpcTest : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(NmpcTest, Scalars);

template <class C>
void set_hover_reference(C* c, const typename C::Settings& s, const double p[3]) {
  using T = typename C::Scalar;
  T y[C::kMaxNy] = {};
  T yN[C::kMaxNyN] = {};
  const T hover = c->model().hover_thrust_N();
  if (s.layout == CostLayout::kPaper) {
    y[0] = T(p[2]);
    y[4] = hover;
    yN[0] = T(p[2]);
  } else {
    for (int i = 0; i < 3; ++i) y[i] = yN[i] = T(p[i]);
    y[12] = hover;
  }
  c->set_reference_constant(y, yN);
}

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

// Tuning record of the full-state weights (docs/controller.md): prints the step metrics.
TEST(NmpcClosedLoop, FullStateRtiStepConvergesWithBoundedInputs) {
  static Nmpc10<float> c;
  const auto s = Nmpc10<float>::default_settings(CostLayout::kFullState);
  ASSERT_EQ(s.horizon, 10);
  ASSERT_TRUE(c.configure(s));
  const auto r = test::run_step(&c, 20.0);
  std::printf("full-state RTI float N=10: settling %.2f s, overshoot %.1f/%.1f/%.1f %%, final %.4f m, max QP it %d\n",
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
  std::printf("paper-layout RTI float N=10: settling %.2f s, overshoot %.1f/%.1f/%.1f %%, final %.4f m\n",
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

TEST(NmpcClosedLoop, RtiCostWithinFewPercentOfConvergedNmpc) {
  static Nmpc20<double> rti;
  static Nmpc20<double> conv;
  const auto s = Nmpc20<double>::default_settings(CostLayout::kFullState);
  ASSERT_TRUE(rti.configure(s));
  ASSERT_TRUE(conv.configure(s));
  const auto a = test::run_step(&rti, 10.0, false);
  const auto b = test::run_step(&conv, 10.0, true);
  std::printf("closed-loop cost RTI %.4f converged %.4f (ratio %.4f)\n", a.cost, b.cost, a.cost / b.cost);
  EXPECT_EQ(a.failures, 0);
  EXPECT_EQ(b.failures, 0);
  EXPECT_LT(std::fabs(a.cost / b.cost - 1.0), 0.05);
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

TYPED_TEST(NmpcTest, SoftStateBoundsKeepQpFeasibleFromViolatingState) {
  using T = TypeParam;
  static Nmpc10<T> c;
  ASSERT_TRUE(c.configure(Nmpc10<T>::default_settings(CostLayout::kFullState)));
  const double target[3] = {0, 0, 1};
  set_hover_reference(&c, c.settings(), target);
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
  ASSERT_TRUE(c.configure(Nmpc10<T>::default_settings(CostLayout::kFullState)));
  const double target[3] = {0, 0, 1};
  set_hover_reference(&c, c.settings(), target);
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

TYPED_TEST(NmpcTest, PrepareFeedbackSplitEqualsOneShot) {
  using T = TypeParam;
  static Nmpc10<T> a;
  static Nmpc10<T> b;
  const auto s = Nmpc10<T>::default_settings(CostLayout::kFullState);
  ASSERT_TRUE(a.configure(s));
  ASSERT_TRUE(b.configure(s));
  using Plant = Rk4<QuadModel<double>, 5>;
  const QuadModel<double> plant;
  double x[12] = {};
  x[kZ] = 0.15;
  const double target[3] = {5, 5, 5};
  set_hover_reference(&a, s, target);
  set_hover_reference(&b, s, target);
  for (int k = 0; k < 30; ++k) {
    T xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = T(x[i]);
    T ua[4], ub[4];
    a.prepare();
    const SolverStatus sa = a.feedback(xt, ua);
    const SolverStatus sb = b.feedback(xt, ub);  // prepares itself
    ASSERT_EQ(sa, sb);
    for (int i = 0; i < 4; ++i) ASSERT_EQ(ua[i], ub[i]) << "step " << k;
    EXPECT_EQ(a.qp_iterations(), b.qp_iterations());
    double ud[4];
    for (int i = 0; i < 4; ++i) ud[i] = double(ua[i]);
    double xn[12];
    Plant::integrate(plant, x, ud, double(s.ts_s), xn);
    for (int i = 0; i < 12; ++i) x[i] = xn[i];
  }
}

// The quadrotor without the reduced-sensitivity hook (the deleted overload hides it): the
// NMPC then integrates all rows of the sensitivities.
template <typename T>
struct QuadWithoutReducedSens : QuadModel<T> {
  void accel_red() const = delete;
};

// In the paper layout prepare() forms only the sensitivity rows of z, the angles, vz and the
// rates and simulates x, y, vx, vy: the inputs and the trajectory of those 8 states are bit for
// bit those of the NMPC that integrates all rows, and the other states follow the simulation.
TYPED_TEST(NmpcTest, ReducedSensitivitiesGiveTheSameRti) {
  using T = TypeParam;
  using Full = Nmpc<T, 10, 5, QuadWithoutReducedSens<T>>;
  static_assert(!HasReducedSens<QuadWithoutReducedSens<T>>::value, "hook hidden");
  static Nmpc10<T> a;
  static Full b;
  ASSERT_TRUE(a.configure(Nmpc10<T>::default_settings(CostLayout::kPaper)));
  ASSERT_TRUE(b.configure(Full::default_settings(CostLayout::kPaper)));
  using Plant = Rk4<QuadModel<double>, 5>;
  const QuadModel<double> plant;
  CascadedPid<T> pid;
  double x[12] = {};
  x[kZ] = 0.15;
  const bool red[12] = {false, false, true, true, true, true, false, false, true, true, true, true};
  for (int k = 0; k < 60; ++k) {
    T xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = T(x[i]);
    T y[8], yN[4];
    test::paper_references(&pid, xt, T(0.02), y, yN);
    a.set_reference_constant(y, yN);
    b.set_reference_constant(y, yN);
    T ua[4], ub[4];
    a.prepare();
    b.prepare();
    ASSERT_EQ(a.feedback(xt, ua), b.feedback(xt, ub));
    for (int i = 0; i < 4; ++i) ASSERT_EQ(ua[i], ub[i]) << "step " << k;
    EXPECT_EQ(a.qp_iterations(), b.qp_iterations());
    for (int n = 0; n <= 10; ++n) {
      for (int i = 0; i < 12; ++i) {
        if (red[i]) {
          ASSERT_EQ(a.states()[n * 12 + i], b.states()[n * 12 + i]) << k << " " << n << " " << i;
        }
      }
    }
    double ud[4];
    for (int i = 0; i < 4; ++i) ud[i] = double(ua[i]);
    double xn[12];
    Plant::integrate(plant, x, ud, 0.02, xn);
    for (int i = 0; i < 12; ++i) x[i] = xn[i];
  }
  // x, y, vx, vy of the plan: the simulation of the iterate after the last preparation.
  a.prepare();
  const T* xs = a.states();
  for (int n = 0; n < 10; ++n) {
    T xn[12];
    Rk4<QuadModel<T>, 5>::integrate(a.model(), xs + n * 12, a.inputs() + n * 4, T(0.02), xn);
    for (int i = 0; i < 12; ++i) {
      if (!red[i]) {
        EXPECT_EQ(xs[(n + 1) * 12 + i], xn[i]) << n << " " << i;
      }
    }
  }
}

TEST(NmpcTest, SolveToConvergenceReachesKktOfTheOcp) {
  static Nmpc10<double> c;
  ASSERT_TRUE(c.configure(Nmpc10<double>::default_settings(CostLayout::kFullState)));
  const double target[3] = {5, 5, 5};
  set_hover_reference(&c, c.settings(), target);
  double x[12] = {};
  x[kZ] = 0.15;
  double u[4];
  ASSERT_EQ(c.solve_to_convergence(x, 100, 1e-10, u), SolverStatus::kOptimal);
  EXPECT_LT(c.max_gap(), 1e-9);
  const double J = c.objective();
  // The converged point is a fixed point: one more SQP iteration does not move it.
  double u2[4];
  ASSERT_EQ(c.solve_to_convergence(x, 100, 1e-10, u2), SolverStatus::kOptimal);
  // (solve_to_convergence shifts first; undo by comparing objectives from a fresh start.)
  static Nmpc10<double> d;
  ASSERT_TRUE(d.configure(c.settings()));
  set_hover_reference(&d, d.settings(), target);
  double u3[4];
  ASSERT_EQ(d.solve_to_convergence(x, 100, 1e-10, u3), SolverStatus::kOptimal);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(u[i], u3[i], 1e-8);
  EXPECT_NEAR(d.objective(), J, 1e-8 * J);
  // Descent: the converged objective is below the hover guess's.
  static Nmpc10<double> e;
  ASSERT_TRUE(e.configure(c.settings()));
  set_hover_reference(&e, e.settings(), target);
  const double u_h[4] = {2.11 * 9.8, 0, 0, 0};
  e.reset_trajectory(x, u_h);
  double xs[12];
  for (int i = 0; i < 12; ++i) xs[i] = x[i];
  (void)xs;
  EXPECT_LT(J, e.objective());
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

TEST(NmpcTest, WorkspaceIsTheObject) {
  std::printf("sizeof(Nmpc<float,10,5>) = %zu, sizeof(Nmpc<float,20,5>) = %zu, sizeof(Nmpc<double,20,5>) = %zu\n",
              sizeof(Nmpc<float, 10, 5>), sizeof(Nmpc<float, 20, 5>), sizeof(Nmpc<double, 20, 5>));
  EXPECT_EQ(Nmpc20<float>::workspace_bytes(), sizeof(Nmpc20<float>));
  // Fits the Teensy's 512 kB RAM1 with room for the rest of the firmware.
  EXPECT_LT(sizeof(Nmpc20<float>), 200u * 1024u);
}

}  // namespace
}  // namespace nmpcm::core
