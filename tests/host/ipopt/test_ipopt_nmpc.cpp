// The core's Nmpc and IPOPT on the same discretised OCP: solve_to_convergence (double) and
// IpoptNmpc agree on the objective and the first input; the float RTI is close to IPOPT's
// input after a few closed-loop steps.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <vector>

#include "closed_loop_util.hpp"
#include "core_test_util.hpp"
#include "nmpcm/ipopt/ipopt_nmpc.hpp"

namespace nmpcm::ipopt {
namespace {

using core::CostLayout;
using core::test::Rng;
using NmpcD = core::Nmpc<double, 10, 5>;
using NmpcF = core::Nmpc<float, 10, 5>;

// References of one OCP, as the NMPC sees them.
struct Refs {
  std::vector<double> y;   // N x ny
  std::vector<double> yN;  // nyN
};

Refs step_refs(CostLayout layout, int N, const double x[12]) {
  Refs r;
  if (layout == CostLayout::kFullState) {
    // The firmware's full-state references toward the step's target (full_state_reference.hpp).
    double y[16], yN[12];
    core::test::full_state_references(core::QuadModel<double>(), x, y, yN);
    for (int k = 0; k < N; ++k) r.y.insert(r.y.end(), y, y + 16);
    r.yN.assign(yN, yN + 12);
  } else {
    core::CascadedPid<double> pid;
    double y[8], yN[4];
    core::test::paper_references(&pid, x, 0.02, y, yN);
    for (int k = 0; k < N; ++k) r.y.insert(r.y.end(), y, y + 8);
    r.yN.assign(yN, yN + 4);
  }
  return r;
}

template <class C>
void apply_refs(C* c, const Refs& r, int ny, int nyN) {
  using T = typename C::Scalar;
  for (int k = 0; k < c->horizon(); ++k) {
    T y[16];
    for (int j = 0; j < ny; ++j) y[j] = T(r.y[static_cast<size_t>(k * ny + j)]);
    c->set_reference(k, y);
  }
  T yN[12];
  for (int j = 0; j < nyN; ++j) yN[j] = T(r.yN[static_cast<size_t>(j)]);
  c->set_reference(c->horizon(), yN);
}

void random_state(Rng* rng, double x[12]) {
  for (int i = 0; i < 3; ++i) x[i] = rng->uniform(-3, 3);
  x[core::kZ] = rng->uniform(0.5, 6);
  for (int i = 3; i < 6; ++i) x[i] = rng->uniform(-0.3, 0.3);
  for (int i = 6; i < 9; ++i) x[i] = rng->uniform(-1.5, 1.5);
  for (int i = 9; i < 12; ++i) x[i] = rng->uniform(-0.5, 0.5);
}

class IpoptAgreement : public ::testing::TestWithParam<CostLayout> {};

TEST_P(IpoptAgreement, ConvergedNmpcMatchesIpopt) {
  const CostLayout layout = GetParam();
  static NmpcD c;
  ASSERT_TRUE(c.configure(NmpcD::default_settings(layout)));
  const int N = c.horizon();
  const int ny = NmpcD::ny(layout);
  const int nyN = NmpcD::nyN(layout);
  IpoptNmpc ip(IpoptNmpcSettings::from_nmpc(c.settings(), 5));
  Rng rng(42);
  for (int trial = 0; trial < 6; ++trial) {
    double x[12] = {};
    if (trial == 0) {
      for (int i = 0; i < 3; ++i) x[i] = core::test::kStepStart[i];  // the paper step's first OCP
    } else {
      random_state(&rng, x);
    }
    const Refs r = step_refs(layout, N, x);
    apply_refs(&c, r, ny, nyN);
    const double u_h[4] = {c.model().hover_thrust_N(), 0, 0, 0};
    c.reset_trajectory(x, u_h);
    double u_core[4];
    ASSERT_EQ(c.solve_to_convergence(x, 200, 1e-11, u_core), core::SolverStatus::kOptimal) << trial;
    double u_ip[4];
    IpoptNmpcStats st;
    ip.reset();
    ASSERT_TRUE(ip.solve(x, r.y.data(), r.yN.data(), u_ip, &st)) << "IPOPT status " << st.status;
    std::printf(
        "trial %d: J core %.10g ipopt %.10g, SQP it %d, IPOPT it %d, u0 %.6f %.6f %.6f %.6f\n",
        trial, c.objective(), st.objective, c.sqp_iterations(), st.iterations, u_core[0], u_core[1],
        u_core[2], u_core[3]);
    EXPECT_NEAR(c.objective(), st.objective, 1e-6 * std::fabs(st.objective)) << trial;
    // First input: 1e-6 relative to the input range of each channel.
    const double range[4] = {7.5, 0.2, 0.2, 0.2};
    for (int a = 0; a < 4; ++a)
      EXPECT_NEAR(u_core[a], u_ip[a], 1e-6 * range[a]) << "trial " << trial << " input " << a;
  }
}

INSTANTIATE_TEST_SUITE_P(Layouts, IpoptAgreement,
                         ::testing::Values(CostLayout::kFullState, CostLayout::kPaper));

TEST(IpoptNmpcTest, SoftBoundsActiveStillAgree) {
  // A state beyond the soft tilt bound: the slacks are active in both solvers.
  static NmpcD c;
  ASSERT_TRUE(c.configure(NmpcD::default_settings(CostLayout::kFullState)));
  IpoptNmpc ip(IpoptNmpcSettings::from_nmpc(c.settings(), 5));
  double x[12] = {};
  x[core::kZ] = 2;
  x[core::kPhi] = 0.7;
  x[core::kPhiDot] = 0.5;
  const Refs r = step_refs(CostLayout::kFullState, c.horizon(), x);
  apply_refs(&c, r, 16, 12);
  double u_core[4], u_ip[4];
  ASSERT_EQ(c.solve_to_convergence(x, 200, 1e-11, u_core), core::SolverStatus::kOptimal);
  IpoptNmpcStats st;
  ASSERT_TRUE(ip.solve(x, r.y.data(), r.yN.data(), u_ip, &st));
  EXPECT_GT(c.slacks()[1], 1e-3);
  EXPECT_NEAR(c.slacks()[1], ip.slacks()[1], 1e-6);
  EXPECT_NEAR(c.objective(), st.objective, 1e-6 * std::fabs(st.objective));
  for (int a = 0; a < 4; ++a) EXPECT_NEAR(u_core[a], u_ip[a], 1e-6);
}

TEST(IpoptNmpcTest, FloatRtiCloseToIpoptAfterAFewSteps) {
  static NmpcF rti;
  ASSERT_TRUE(rti.configure(NmpcF::default_settings(CostLayout::kFullState)));
  IpoptNmpc ip(IpoptNmpcSettings::from_nmpc(rti.settings(), 5));
  using Plant = core::Rk4<core::QuadModel<double>, 5>;
  const core::QuadModel<double> plant;
  Rng rng(7);
  for (int trial = 0; trial < 3; ++trial) {
    double x[12];
    random_state(&rng, x);
    float xf[12];
    for (int i = 0; i < 12; ++i) xf[i] = float(x[i]);
    const float u_h[4] = {rti.model().hover_thrust_N(), 0, 0, 0};
    rti.reset_trajectory(xf, u_h);
    const Refs r = step_refs(CostLayout::kFullState, rti.horizon(), x);
    apply_refs(&rti, r, 16, 12);
    double u_ip[4];
    float u[4];
    for (int k = 0; k < 8; ++k) {
      for (int i = 0; i < 12; ++i) xf[i] = float(x[i]);
      rti.prepare();
      ASSERT_NE(rti.feedback(xf, u), core::SolverStatus::kNanDetected);
      ASSERT_NE(rti.status(), core::SolverStatus::kInfeasible);
      if (k == 7) break;
      double ud[4] = {u[0], u[1], u[2], u[3]};
      double xn[12];
      Plant::integrate(plant, x, ud, 0.02, xn);
      for (int i = 0; i < 12; ++i) x[i] = xn[i];
    }
    ip.reset();
    ASSERT_TRUE(ip.solve(x, r.y.data(), r.yN.data(), u_ip, nullptr));
    const double range[4] = {7.5, 0.2, 0.2, 0.2};
    for (int a = 0; a < 4; ++a)
      EXPECT_NEAR(double(u[a]), u_ip[a], 0.02 * range[a]) << "trial " << trial << " input " << a;
  }
}

TEST(IpoptNmpcTest, WarmStartedSolvesAndInvalidSettings) {
  static NmpcD c;
  ASSERT_TRUE(c.configure(NmpcD::default_settings(CostLayout::kFullState)));
  IpoptNmpc ip(IpoptNmpcSettings::from_nmpc(c.settings(), 5));
  double x[12] = {};
  x[core::kZ] = 0.15;
  const Refs r = step_refs(CostLayout::kFullState, c.horizon(), x);
  double u[4];
  IpoptNmpcStats cold, warm;
  ASSERT_TRUE(ip.solve(x, r.y.data(), r.yN.data(), u, &cold));
  ASSERT_TRUE(ip.solve(x, r.y.data(), r.yN.data(), u, &warm));
  EXPECT_GT(cold.iterations, 0);
  EXPECT_LE(warm.iterations, cold.iterations + 5);
  auto bad = ip.settings();
  bad.integrator_steps = 0;
  EXPECT_THROW(IpoptNmpc{bad}, std::invalid_argument);
  bad = ip.settings();
  bad.horizon = 0;
  EXPECT_THROW(IpoptNmpc{bad}, std::invalid_argument);
}

// The least ISE of |p - p_ref| any controller can reach on the paper step under the input
// bounds and the soft tilt bound (nominal model, zero-order hold at 0.02 s): one OCP over 5 s
// with only the position weighted, solved by IPOPT. The tuned full-state RTI closed loop
// cannot beat it and should come close (docs/controller.md, "Full-state weights").
TEST(IpoptNmpcTest, MinimumIseOfThePaperStepBoundsTheFullStateNmpc) {
  constexpr int kN = 250;
  constexpr double kTs = 0.02;
  IpoptNmpcSettings is =
      IpoptNmpcSettings::from_nmpc(NmpcD::default_settings(CostLayout::kFullState), 5);
  is.horizon = kN;
  is.ts_s = kTs;
  for (double& w : is.W) w = 1e-9;
  for (double& w : is.WN) w = 0.0;
  for (int i = 0; i < 3; ++i) is.W[i] = is.WN[i] = 1.0;
  is.tol = 1e-8;
  IpoptNmpc ip(is);
  double x0[12] = {};
  for (int i = 0; i < 3; ++i) x0[i] = core::test::kStepStart[i];
  std::vector<double> y(static_cast<size_t>(kN * 16), 0.0);
  for (int k = 0; k < kN; ++k) {
    for (int i = 0; i < 3; ++i) y[static_cast<size_t>(k * 16 + i)] = core::test::kStepTarget[i];
    y[static_cast<size_t>(k * 16 + 12)] = 2.11 * 9.8;
  }
  const double yN[12] = {core::test::kStepTarget[0], core::test::kStepTarget[1],
                         core::test::kStepTarget[2]};
  double u0[4];
  ASSERT_TRUE(ip.solve(x0, y.data(), yN, u0, nullptr));
  auto e2 = [](const double* p) {
    double s = 0;
    for (int i = 0; i < 3; ++i)
      s += (p[i] - core::test::kStepTarget[i]) * (p[i] - core::test::kStepTarget[i]);
    return s;
  };
  double ise_min = 0;  // trapezoid, as the closed loop below
  for (int k = 0; k < kN; ++k)
    ise_min += 0.5 * kTs * (e2(ip.states() + k * 12) + e2(ip.states() + (k + 1) * 12));

  static NmpcF rti;
  ASSERT_TRUE(rti.configure(NmpcF::default_settings(CostLayout::kFullState)));
  const auto r = core::test::run_step(&rti, 20.0);
  ASSERT_EQ(r.failures, 0);
  double e_prev = std::sqrt(e2(x0));
  double ise = 0;
  for (double e : r.err_norm_m) {
    ise += 0.5 * kTs * (e_prev * e_prev + e * e);
    e_prev = e;
  }
  std::printf("paper step ISE: least possible %.2f, full-state RTI N=%d %.2f (ratio %.3f)\n",
              ise_min, rti.horizon(), ise, ise / ise_min);
  EXPECT_GE(ise, ise_min);
  EXPECT_LT(ise, 1.2 * ise_min);
}

}  // namespace
}  // namespace nmpcm::ipopt
