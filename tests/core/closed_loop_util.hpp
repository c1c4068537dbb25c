// Closed loop of the core's controllers on the nominal model (the core's own RK4 as the
// plant, double precision): the paper's step (0, 0, 0.15) -> (5, 5, 5) m.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "nmpcm/core/full_state_reference.hpp"
#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/nmpc.hpp"
#include "nmpcm/core/pid.hpp"
#include "nmpcm/core/quad_model.hpp"

namespace nmpcm::core::test {

inline constexpr double kStepTarget[3] = {5.0, 5.0, 5.0};
inline constexpr double kStepStart[3] = {0.0, 0.0, 0.15};

// What a closed-loop run produced.
struct LoopResult {
  std::vector<double> t_s;
  std::vector<double> err_norm_m;  // |p - p_ref|
  double overshoot_pct[3] = {};    // per axis, % of the step
  double settling_s = 0;           // 5 % band of the step norm, of the error norm
  double final_err_m = 0;
  double max_input_violation = 0;  // largest bound violation of any planned input
  double cost = 0;                 // closed-loop sum of the stage cost (full-state weights)
  int failures = 0;                // steps whose status was infeasible / NaN
  int max_qp_iterations = 0;
  double max_abs_u[4] = {};
};

// Paper-layout references from the PID: y = [z phi theta psi U1..U4], yN = [z phi theta psi].
template <typename T>
void paper_references(CascadedPid<T>* pid, const T x[12], T ts, T y[8], T yN[4]) {
  const T target[3] = {T(kStepTarget[0]), T(kStepTarget[1]), T(kStepTarget[2])};
  const auto out = pid->update_position(x, target, T(0), ts);
  y[0] = target[2];
  y[1] = out.phi_ref_rad;
  y[2] = out.theta_ref_rad;
  y[3] = T(0);
  for (int i = 0; i < 4; ++i) y[4 + i] = out.u[i];
  for (int i = 0; i < 4; ++i) yN[i] = y[i];
}

// Full-state references: the firmware's guidance law toward the target
// (full_state_reference.hpp, default parameters).
template <typename T>
void full_state_references(const QuadModel<T>& m, const T x[12], T y[16], T yN[12]) {
  const T target[3] = {T(kStepTarget[0]), T(kStepTarget[1]), T(kStepTarget[2])};
  full_state_reference(x, target, T(0), m.hover_thrust_N(), full_state_guidance_defaults<T>(),
                       false, static_cast<const T*>(nullptr), y, yN);
}

// Runs duration_s of closed loop. converged = true uses solve_to_convergence each step.
template <class Controller>
LoopResult run_step(Controller* nmpc, double duration_s, bool converged = false) {
  using T = typename Controller::Scalar;
  using Plant = Rk4<QuadModel<double>, 5>;
  const QuadModel<double> plant;
  const auto& s = nmpc->settings();
  const double ts = double(s.ts_s);
  CascadedPid<T> pid;
  double x[12] = {};
  for (int i = 0; i < 3; ++i) x[i] = kStepStart[i];
  T lo[4], hi[4];
  nmpc->model().input_bounds(lo, hi);
  {
    T xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = T(x[i]);
    T u0[4] = {nmpc->model().hover_thrust_N(), T(0), T(0), T(0)};
    nmpc->reset_trajectory(xt, u0);
  }
  LoopResult r;
  double step_norm = 0;
  for (int i = 0; i < 3; ++i)
    step_norm += (kStepTarget[i] - kStepStart[i]) * (kStepTarget[i] - kStepStart[i]);
  step_norm = std::sqrt(step_norm);
  double peak[3];
  for (int i = 0; i < 3; ++i) peak[i] = x[i];
  const int steps = int(std::lround(duration_s / ts));
  double last_outside = 0;
  // Fixed cost weights for comparing runs: the full-state defaults.
  T Wc[16], WNc[12];
  Controller::default_weights(CostLayout::kFullState, Wc, WNc);
  for (int k = 0; k < steps; ++k) {
    T xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = T(x[i]);
    if (s.layout == CostLayout::kPaper) {
      T y[8], yN[4];
      paper_references(&pid, xt, s.ts_s, y, yN);
      nmpc->set_reference_constant(y, yN);
    } else {
      T y[16], yN[12];
      full_state_references(nmpc->model(), xt, y, yN);
      nmpc->set_reference_constant(y, yN);
    }
    T u[4];
    SolverStatus st;
    if (converged) {
      st = nmpc->solve_to_convergence(xt, 50, T(sizeof(T) <= 4 ? 1e-4 : 1e-9), u);
    } else {
      nmpc->prepare();
      st = nmpc->feedback(xt, u);
    }
    if (st == SolverStatus::kInfeasible || st == SolverStatus::kNanDetected) ++r.failures;
    r.max_qp_iterations = std::max(r.max_qp_iterations, nmpc->qp_iterations());
    for (int j = 0; j < nmpc->horizon(); ++j) {
      for (int i = 0; i < 4; ++i) {
        const double v = double(nmpc->inputs()[j * 4 + i]);
        r.max_input_violation =
            std::max({r.max_input_violation, double(lo[i]) - v, v - double(hi[i])});
      }
    }
    double ud[4];
    for (int i = 0; i < 4; ++i) {
      ud[i] = double(u[i]);
      r.max_input_violation =
          std::max({r.max_input_violation, double(lo[i]) - ud[i], ud[i] - double(hi[i])});
      r.max_abs_u[i] = std::max(r.max_abs_u[i], std::fabs(ud[i]));
    }
    // Stage cost of the closed loop.
    const double hover = double(nmpc->model().hover_thrust_N());
    for (int i = 0; i < 12; ++i) {
      const double ref = i < 3 ? kStepTarget[i] : 0.0;
      r.cost += ts * double(Wc[i]) * (x[i] - ref) * (x[i] - ref);
    }
    for (int i = 0; i < 4; ++i) {
      const double ref = i == 0 ? hover : 0.0;
      r.cost += ts * double(Wc[12 + i]) * (ud[i] - ref) * (ud[i] - ref);
    }
    double xn[12];
    Plant::integrate(plant, x, ud, ts, xn);
    std::copy(xn, xn + 12, x);
    const double t = (k + 1) * ts;
    double e = 0;
    for (int i = 0; i < 3; ++i) {
      e += (x[i] - kStepTarget[i]) * (x[i] - kStepTarget[i]);
      const double dir = kStepTarget[i] > kStepStart[i] ? 1.0 : -1.0;
      if (dir * x[i] > dir * peak[i]) peak[i] = x[i];
    }
    e = std::sqrt(e);
    r.t_s.push_back(t);
    r.err_norm_m.push_back(e);
    if (e > 0.05 * step_norm) last_outside = t;
  }
  r.settling_s = last_outside;
  r.final_err_m = r.err_norm_m.empty() ? 0 : r.err_norm_m.back();
  for (int i = 0; i < 3; ++i) {
    const double d = kStepTarget[i] - kStepStart[i];
    r.overshoot_pct[i] = std::max(0.0, 100.0 * (peak[i] - kStepTarget[i]) / d);
  }
  return r;
}

}  // namespace nmpcm::core::test
