// Nmpc::solve_to_convergence: the converged point meets the KKT conditions of the OCP.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "nmpc_test_util.hpp"

namespace nmpcm::core {
namespace {

using test::Nmpc10;
using test::set_hover_reference;

using C = Nmpc10<double>;
using Sim = Rk4<QuadModel<double>, 5>;

// The OCP of nmpc.hpp's header in the inputs alone (x_0 fixed, x_{k+1} = phi(x_k, u_k)),
// written out here from the settings and the references: the least-squares cost of the
// full-state layout plus the slacks' l1 + l2 terms at zero slack (the test checks the soft
// bounds are strictly inside, where the exact penalty is zero in a neighbourhood).
double ocp_objective(const C& c, const double x0[12], const double* u, const double y[16],
                     const double yN[12]) {
  const auto& s = c.settings();
  double x[12];
  for (int i = 0; i < 12; ++i) x[i] = x0[i];
  double J = 0;
  for (int k = 0; k < c.horizon(); ++k) {
    for (int j = 0; j < 12; ++j) J += s.W[j] * (x[j] - y[j]) * (x[j] - y[j]);
    for (int j = 0; j < 4; ++j)
      J += s.W[12 + j] * (u[k * 4 + j] - y[12 + j]) * (u[k * 4 + j] - y[12 + j]);
    double xn[12];
    Sim::integrate(c.model(), x, u + k * 4, s.ts_s, xn);
    for (int i = 0; i < 12; ++i) x[i] = xn[i];
  }
  for (int j = 0; j < 12; ++j) J += s.WN[j] * (x[j] - yN[j]) * (x[j] - yN[j]);
  return J;
}

// Central differences of ocp_objective in every input (double: h = 1e-6 keeps both the
// truncation and the rounding error near 1e-8 for J of order 10..100).
void ocp_gradient(const C& c, const double x0[12], const double* u, const double y[16],
                  const double yN[12], double* g) {
  double up[40];
  const int n = c.horizon() * 4;
  for (int i = 0; i < n; ++i) up[i] = u[i];
  for (int i = 0; i < n; ++i) {
    const double h = 1e-6 * std::max(1.0, std::fabs(u[i]));
    up[i] = u[i] + h;
    const double jp = ocp_objective(c, x0, up, y, yN);
    up[i] = u[i] - h;
    const double jm = ocp_objective(c, x0, up, y, yN);
    up[i] = u[i];
    g[i] = (jp - jm) / (2 * h);
  }
}

// KKT residual of the OCP at inputs u with bounds lo <= u <= hi: stationarity of the
// Lagrangian g - mu_lo + mu_hi = 0 with the bound multipliers taken from the gradient on the
// active bounds (mu = 0 elsewhere), their dual feasibility (mu >= 0), complementarity
// mu * (distance to the bound) and primal feasibility (bound violation).
double kkt_residual(const double* g, const double* u, const double lo[4], const double hi[4], int n,
                    int* active) {
  double r = 0;
  *active = 0;
  for (int i = 0; i < n; ++i) {
    const double l = lo[i % 4], h = hi[i % 4];
    const bool at_lo = u[i] - l < 1e-9, at_hi = h - u[i] < 1e-9;
    const double mu_lo = at_lo ? g[i] : 0.0, mu_hi = at_hi ? -g[i] : 0.0;
    *active += (at_lo || at_hi) ? 1 : 0;
    r = std::max(r, std::fabs(g[i] - mu_lo + mu_hi));  // stationarity
    r = std::max({r, -mu_lo, -mu_hi});                 // dual feasibility
    r = std::max({r, std::fabs(mu_lo * (u[i] - l)), std::fabs(mu_hi * (h - u[i]))});
    r = std::max({r, l - u[i], u[i] - h});  // primal feasibility
  }
  return r;
}

// Converged from the hover guess toward a target 1 m away (the soft bounds stay inactive, so
// the OCP is smooth in u around the solution): the KKT residual, from the OCP written out
// independently of the solver's recursions, is at the level of the differences' error, while
// the hover guess's is of order one; and the solver's objective is that OCP's.
TEST(NmpcSqp, SolveToConvergenceMeetsTheKktConditionsOfTheOcp) {
  static C c;
  ASSERT_TRUE(c.configure(C::default_settings(CostLayout::kFullState)));
  const double target[3] = {0.8, -0.6, 0.9};
  set_hover_reference(&c, c.settings(), target);
  double y[16] = {}, yN[12] = {};
  for (int i = 0; i < 3; ++i) y[i] = yN[i] = target[i];
  y[12] = c.model().hover_thrust_N();
  double x[12] = {};
  x[kZ] = 0.15;
  x[kVz] = -0.4;
  x[kPhiDot] = 0.3;
  double lo[4], hi[4];
  c.model().input_bounds(lo, hi);
  const int n = c.horizon() * 4;
  double g[40];
  int active = 0;
  // The hover guess is not a KKT point.
  const double u_h[4] = {c.model().hover_thrust_N(), 0, 0, 0};
  c.reset_trajectory(x, u_h);
  ocp_gradient(c, x, c.inputs(), y, yN, g);
  const double r0 = kkt_residual(g, c.inputs(), lo, hi, n, &active);
  double u[4];
  ASSERT_EQ(c.solve_to_convergence(x, 100, 1e-10, u), SolverStatus::kOptimal);
  EXPECT_LT(c.max_gap(), 1e-9);
  // The soft bounds are strictly inside (z >= 0, |phi|, |theta| <= 0.5) and the slacks zero.
  for (int j = 0; j < c.settings().num_soft; ++j) EXPECT_LT(c.slacks()[j], 1e-12) << j;
  for (int k = 1; k <= c.horizon(); ++k) {
    ASSERT_GT(c.states()[k * 12 + kZ], 1e-3);
    ASSERT_LT(std::fabs(c.states()[k * 12 + kPhi]), 0.5 - 1e-3);
    ASSERT_LT(std::fabs(c.states()[k * 12 + kTheta]), 0.5 - 1e-3);
  }
  ocp_gradient(c, x, c.inputs(), y, yN, g);
  const double r = kkt_residual(g, c.inputs(), lo, hi, n, &active);
  const double J = ocp_objective(c, x, c.inputs(), y, yN);
  std::printf(
      "KKT residual: hover guess %.3e, converged %.3e (%d of %d inputs on a bound), J %.6f\n", r0,
      r, active, n, J);
  EXPECT_GT(r0, 1e-2);
  EXPECT_LT(r, 1e-6);
  EXPECT_NEAR(c.objective(), J, 1e-9 * J);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(u[i], c.inputs()[i]);
}

}  // namespace
}  // namespace nmpcm::core
