// IpoptNmpc: the NMPC's optimal control problem solved to convergence by IPOPT, in double,
// on the host. It is the reference the firmware's Nmpc is checked against (tests/host/ipopt)
// and the rig's host-side baseline controller (--controller nmpc-ipopt).
//
// The OCP is the SAME discretised problem as nmpcm::core::Nmpc (nmpc.hpp):
//   min  sum_{k<N} ||h(x_k,u_k) - y_k||^2_W + ||hN(x_N) - yN||^2_WN + sum_j (l1 s_j + l2 s_j^2)
//   s.t. x_0 = x0,  x_{k+1} = phi(x_k, u_k)  (the core's RK4 with integrator_steps steps over
//   ts_s),
//        u_lo <= u_k <= u_hi,  s >= 0,
//        lower_j - s_j <= x_k[state_j] <= upper_j + s_j,  k = 1..N   (one slack per soft bound)
// with the core's layouts (h, hN: Nmpc::output_index), weights and bounds (from_nmpc), and
// the objectives of both compared by tests/host/ipopt. IPOPT sees every x_k, u_k and s_j as a
// variable (multiple shooting, sparse), the dynamics Jacobian from the core's forward
// sensitivities, and the exact Hessian of the Lagrangian: the cost part analytically, the
// dynamics part by central differences of the sensitivities (the solution does not depend on
// it, only the convergence rate).
//
// Host only: heap, exceptions (std::invalid_argument from the constructor on bad settings).
#pragma once

#include <memory>

#include "nmpcm/core/nmpc.hpp"

namespace nmpcm::ipopt {

// Everything that defines the OCP, plus IPOPT's options. Build it from the core's
// settings with from_nmpc() so both solve the same problem.
struct IpoptNmpcSettings {
  static constexpr int kNx = 12;
  static constexpr int kNu = 4;
  static constexpr int kMaxNy = kNx + kNu;
  static constexpr int kMaxSoft = 4;
  struct SoftBound {
    int state = 0;
    double lower = -1e30;  // |bound| >= 1e30: that side is absent (as core::Nmpc::kNoBound)
    double upper = 1e30;
  };

  int horizon = 10;          // N
  double ts_s = 0.02;        // shooting interval [s]
  int integrator_steps = 5;  // RK4 steps per interval, 1..9
  core::CostLayout layout = core::CostLayout::kFullState;
  core::QuadModel<double>::Params model = core::QuadModel<double>::default_params();
  double W[kMaxNy] = {};  // stage weights (diagonal), first ny(layout) used
  double WN[kNx] = {};    // terminal weights (diagonal), first nyN(layout) used
  int num_soft = 0;
  SoftBound soft[kMaxSoft] = {};
  double slack_l1 = 1000;  // exact-penalty weight
  double slack_l2 = 10;    // quadratic slack weight
  // IPOPT.
  double tol = 1e-10;        // IPOPT "tol" (scaled KKT error)
  int max_iterations = 500;  // IPOPT "max_iter"
  int print_level = 0;       // IPOPT "print_level" (0 silent, 5 IPOPT's default)
  bool warm_start = true;    // start from the previous solution shifted by one interval

  // The problem core::Nmpc solves with settings s (pass nmpc.settings(): weights resolved)
  // and kIntegratorSteps = integrator_steps.
  template <class NmpcSettings>
  static IpoptNmpcSettings from_nmpc(const NmpcSettings& s, int integrator_steps) {
    IpoptNmpcSettings o;
    o.horizon = s.horizon;
    o.ts_s = static_cast<double>(s.ts_s);
    o.integrator_steps = integrator_steps;
    o.layout = s.layout;
    o.model.mass_kg = static_cast<double>(s.model.mass_kg);
    o.model.gravity_mps2 = static_cast<double>(s.model.gravity_mps2);
    o.model.ixx_kgm2 = static_cast<double>(s.model.ixx_kgm2);
    o.model.iyy_kgm2 = static_cast<double>(s.model.iyy_kgm2);
    o.model.izz_kgm2 = static_cast<double>(s.model.izz_kgm2);
    o.model.u1_min_N = static_cast<double>(s.model.u1_min_N);
    o.model.u1_max_N = static_cast<double>(s.model.u1_max_N);
    o.model.torque_max_Nm = static_cast<double>(s.model.torque_max_Nm);
    for (int i = 0; i < kMaxNy; ++i) o.W[i] = static_cast<double>(s.W[i]);
    for (int i = 0; i < kNx; ++i) o.WN[i] = static_cast<double>(s.WN[i]);
    o.num_soft = s.num_soft;
    for (int j = 0; j < s.num_soft && j < kMaxSoft; ++j) {
      o.soft[j].state = s.soft[j].state;
      o.soft[j].lower = static_cast<double>(s.soft[j].lower);
      o.soft[j].upper = static_cast<double>(s.soft[j].upper);
    }
    o.slack_l1 = static_cast<double>(s.slack_l1);
    o.slack_l2 = static_cast<double>(s.slack_l2);
    return o;
  }
};

// What one solve did.
struct IpoptNmpcStats {
  int status = 0;            // Ipopt::ApplicationReturnStatus (0 Solve_Succeeded, 1 acceptable)
  int iterations = 0;        // IPOPT iterations
  double objective = 0;      // OCP objective at the solution
  double solve_time_us = 0;  // wall time of the solve
  bool converged = false;    // status is Solve_Succeeded or Solved_To_Acceptable_Level
};

class IpoptNmpc {
 public:
  // Throws std::invalid_argument if the settings are invalid (horizon < 1, ts_s <= 0,
  // integrator_steps outside 1..9, negative weights, bad soft-bound state index).
  explicit IpoptNmpc(const IpoptNmpcSettings& settings);
  ~IpoptNmpc();
  IpoptNmpc(const IpoptNmpc&) = delete;
  IpoptNmpc& operator=(const IpoptNmpc&) = delete;

  // Solves the OCP from x0 (12) with stage references yref (N x ny(layout), row-major) and
  // terminal reference yN (nyN(layout)). u0 (4) gets the first input; on failure
  // (returns false) u0 is the best iterate's first input clipped to the bounds, or hover.
  // stats may be null.
  bool solve(const double x0[12], const double* yref, const double* yN, double u0[4],
             IpoptNmpcStats* stats = nullptr);

  // The last solution: (N+1) x 12 states, N x 4 inputs, num_soft slacks (row-major).
  const double* states() const;
  const double* inputs() const;
  const double* slacks() const;
  // Forget the previous solution (the next solve starts from hover at x0).
  void reset();
  const IpoptNmpcSettings& settings() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace nmpcm::ipopt
