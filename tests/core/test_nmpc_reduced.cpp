// Nmpc on the reduced sensitivity rows: the RTI equals the one on all rows, bit for bit.
#include <gtest/gtest.h>

#include "closed_loop_util.hpp"
#include "nmpc_test_util.hpp"

namespace nmpcm::core {
namespace {

using test::Nmpc10;
using test::NmpcTest;

TYPED_TEST_SUITE(NmpcTest, test::Scalars);

// The quadrotor without the reduced-sensitivity hook (the deleted overload hides it): the
// NMPC then integrates all rows of the sensitivities.
template <typename T>
struct QuadWithoutReducedSens : QuadModel<T> {
  void accel_red() const = delete;
};

// Runs a and b side by side over 60 ticks of the paper step (the plant: the nominal model in
// double, driven by a's input), each tick's references from refs(xt, y, yN) for both: the same
// status, inputs and QP iterations every tick, then check(k) on their trajectories. Returns the
// plant's final z.
template <class A, class B, class Refs, class Check>
double run_side_by_side(A* a, B* b, Refs refs, Check check) {
  using T = typename A::Scalar;
  using Plant = Rk4<QuadModel<double>, 5>;
  const QuadModel<double> plant;
  double x[12] = {};
  x[kZ] = 0.15;
  for (int k = 0; k < 60; ++k) {
    T xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = T(x[i]);
    T y[16] = {}, yN[12] = {};
    refs(xt, y, yN);
    a->set_reference_constant(y, yN);
    b->set_reference_constant(y, yN);
    T ua[4], ub[4];
    a->prepare();
    b->prepare();
    EXPECT_EQ(a->feedback(xt, ua), b->feedback(xt, ub));
    for (int i = 0; i < 4; ++i) EXPECT_EQ(ua[i], ub[i]) << "step " << k;
    EXPECT_EQ(a->qp_iterations(), b->qp_iterations());
    check(k);
    double ud[4];
    for (int i = 0; i < 4; ++i) ud[i] = double(ua[i]);
    double xn[12];
    Plant::integrate(plant, x, ud, 0.02, xn);
    for (int i = 0; i < 12; ++i) x[i] = xn[i];
  }
  return x[kZ];
}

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
  CascadedPid<T> pid;
  const bool red[12] = {false, false, true, true, true, true, false, false, true, true, true, true};
  run_side_by_side(
      &a, &b, [&](const T* xt, T* y, T* yN) { test::paper_references(&pid, xt, T(0.02), y, yN); },
      [&](int k) {
        for (int n = 0; n <= 10; ++n) {
          for (int i = 0; i < 12; ++i) {
            if (red[i]) {
              EXPECT_EQ(a.states()[n * 12 + i], b.states()[n * 12 + i])
                  << k << " " << n << " " << i;
            }
          }
        }
      });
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

// The quadrotor without the all-rows hook: the full-state layout then integrates the
// sensitivities with the 12-row integrate_sens() and condenses with the general twins.
template <typename T>
struct QuadWithoutAllRows : QuadModel<T> {
  void all_rows() const = delete;
};

// In the full-state layout prepare() forms the sensitivities column by column and condenses
// and propagates over the all-rows patterns; the inputs, QP iterations and the whole
// trajectory are bit for bit those of the general path (the same sums; where the fast path
// adds a structurally nonzero entry that is zero at run time it adds an exact zero), over the
// paper step's transient.
TYPED_TEST(NmpcTest, AllRowsFastPathsGiveTheSameFullStateRti) {
  using T = TypeParam;
  using General = Nmpc<T, 10, 5, QuadWithoutAllRows<T>>;
  static_assert(!HasAllRowsSens<QuadWithoutAllRows<T>>::value, "hook hidden");
  static Nmpc10<T> a;
  static General b;
  ASSERT_TRUE(a.configure(Nmpc10<T>::default_settings(CostLayout::kFullState)));
  ASSERT_TRUE(b.configure(General::default_settings(CostLayout::kFullState)));
  const double z = run_side_by_side(
      &a, &b, [&](const T* xt, T* y, T* yN) { test::full_state_references(a.model(), xt, y, yN); },
      [&](int k) {
        for (int i = 0; i < 11 * 12; ++i) EXPECT_EQ(a.states()[i], b.states()[i]) << k << " " << i;
      });
  EXPECT_GT(z, 0.5);  // the step is under way: the transient was compared
}
}  // namespace
}  // namespace nmpcm::core
