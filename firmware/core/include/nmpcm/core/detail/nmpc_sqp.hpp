// The NMPC's full SQP (solve_to_convergence): step norm, l1-merit line search, multiplier bound,
// violation and objective of a trajectory.
// Definitions of Nmpc (nmpc.hpp, the interface); included at its end.
#pragma once

#include "nmpcm/core/nmpc.hpp"

namespace nmpcm::core {

// Full SQP from the current trajectory (x_0 fixed to x0) until the step and the shooting gaps
// are below tolerance, with a backtracking line search on an l1 merit function. u0 as in
// feedback(). Leaves the solution in states()/inputs(); a following prepare() shifts it.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline SolverStatus Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::solve_to_convergence(
    const T x0[dim(kNx)], int max_sqp_iterations, T tolerance, T u0[dim(kNu)]) {
  for (int i = 0; i < kNx; ++i) {
    if (!std::isfinite(x0[i])) {
      fallback_input(u0);
      status_ = SolverStatus::kNanDetected;
      return status_;
    }
  }
  if (pending_shift_) shift();
  for (int i = 0; i < kNx; ++i) xs_[i] = x0[i];
  sqp_iterations_ = 0;
  merit_mu_ = T(0);
  status_ = SolverStatus::kMaxIterations;
  const T dx0[dim(kNx)] = {};
  int total_qp = 0;
  for (int it = 0; it < max_sqp_iterations; ++it) {
    linearize_and_condense(false);  // all rows: the line search's merit reads every gap
    const SolverStatus qs = solve_qp(dx0);
    total_qp += qp_iterations_;
    ++sqp_iterations_;
    if (qs == SolverStatus::kInfeasible || qs == SolverStatus::kNanDetected) {
      status_ = qs;
      break;
    }
    compute_step(dx0);
    const T step = step_norm();
    const T alpha = line_search();
    expand(dx0, alpha);
    if (step * alpha <= tolerance && max_gap() <= tolerance && qs == SolverStatus::kOptimal) {
      status_ = SolverStatus::kOptimal;
      break;
    }
  }
  qp_iterations_ = total_qp;
  prepared_ = false;
  pending_shift_ = true;
  if (status_ == SolverStatus::kInfeasible || status_ == SolverStatus::kNanDetected) {
    fallback_input(u0);
  } else {
    for (int i = 0; i < kNu; ++i) u0[i] = clip(us_[i], ulo_[i], uhi_[i]);
  }
  return status_;
}

template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline T Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::step_norm() const {
  const T* z = qp_.solution();
  T m = T(0);
  for (int i = 0; i < (N_ + 1) * kNx; ++i) m = std::fabs(dx_[i]) > m ? std::fabs(dx_[i]) : m;
  for (int i = 0; i < N_ * kNu; ++i) m = std::fabs(z[i]) > m ? std::fabs(z[i]) : m;
  for (int j = 0; j < ns_; ++j) {
    const T d = std::fabs(z[N_ * kNu + j] - slack_[j]);
    m = d > m ? d : m;
  }
  return m;
}

// l1 merit phi = objective + mu * (shooting gaps + soft-row violations), Armijo
// backtracking along the SQP step. mu stays above the largest multiplier estimate, so the
// step is a descent direction of phi: D phi = grad f'd - mu |c|_1 < 0.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline T Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::line_search() {
  step_ready_ = true;
  const T* z = qp_.solution();
  // Directional derivative of the objective along the step.
  T dfd = T(0);
  T gx[dim(kNx)];
  T gu[dim(kNu)];
  for (int n = 0; n < N_; ++n) {
    stage_gradient(n, gx, gu);
    for (int i = 0; i < kNx; ++i) dfd += gx[i] * dx_[n * kNx + i];
    for (int a = 0; a < kNu; ++a) dfd += gu[a] * z[n * kNu + a];
  }
  terminal_gradient(gx);
  for (int i = 0; i < kNx; ++i) dfd += gx[i] * dx_[N_ * kNx + i];
  for (int j = 0; j < ns_; ++j) {
    dfd += (settings_.slack_l1 + T(2) * settings_.slack_l2 * slack_[j]) *
           (z[N_ * kNu + j] - slack_[j]);
  }
  const T lam = multiplier_bound();
  if (T(2) * lam + T(1) > merit_mu_) merit_mu_ = T(2) * lam + T(1);
  const T mu = merit_mu_;
  const T viol0 = violation(xs_, us_, slack_);
  const T m0 = objective_of(xs_, us_, slack_) + mu * viol0;
  T D = dfd - mu * viol0;
  if (D > T(0)) D = T(0);
  T alpha = T(1);
  for (int it = 0; it < 30; ++it) {
    T* const xt = trial_x();
    T* const ut = trial_u();
    T* const st = trial_s();
    for (int i = 0; i < (N_ + 1) * kNx; ++i) xt[i] = xs_[i] + alpha * dx_[i];
    for (int i = 0; i < N_ * kNu; ++i) ut[i] = us_[i] + alpha * z[i];
    for (int j = 0; j < ns_; ++j) st[j] = slack_[j] + alpha * (z[N_ * kNu + j] - slack_[j]);
    const T m1 = objective_of(xt, ut, st) + mu * violation(xt, ut, st);
    if (m1 <= m0 + T(1e-4) * alpha * D + T(16) * eps() * (T(1) + std::fabs(m0))) return alpha;
    alpha *= T(0.5);
  }
  return alpha;
}

// Bound on the dynamics multipliers of the QP solution: the adjoint recursion of the
// stationarity conditions, lam_N = QhN dx_N + gN, lam_k = Qh dx_k + g_k + A_k' lam_{k+1},
// plus the soft rows' multipliers.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline T Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::multiplier_bound() const {
  T gx[dim(kNx)];
  T gu[dim(kNu)];
  T lam[dim(kNx)];
  T lam2[dim(kNx)];
  T ysum = T(0);
  const T* yc = qp_.constraint_multipliers();
  for (int i = 0; i < ncons_; ++i) ysum += std::fabs(yc[i]);
  terminal_gradient(gx);
  T m = T(0);
  for (int i = 0; i < kNx; ++i) {
    lam[i] = QhN_[i] * dx_[N_ * kNx + i] + gx[i];
    m = std::fabs(lam[i]) > m ? std::fabs(lam[i]) : m;
  }
  for (int k = N_ - 1; k >= 1; --k) {
    stage_gradient(k, gx, gu);
    const T* AB = AB_ + k * kNx * kNw;
    for (int c = 0; c < kNx; ++c) lam2[c] = Qh_[c] * dx_[k * kNx + c] + gx[c];
    for (int r = 0; r < kNx; ++r) {
      const T* arow = AB + r * kNw;
      for (int c = 0; c < kNx; ++c) lam2[c] += arow[c] * lam[r];
    }
    for (int c = 0; c < kNx; ++c) {
      lam[c] = lam2[c];
      m = std::fabs(lam[c]) > m ? std::fabs(lam[c]) : m;
    }
  }
  return m + ysum;
}

// l1 norm of the shooting gaps and soft-row violations of a trajectory.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline T Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::violation(const T* xs, const T* us,
                                                                  const T* sl) const {
  T viol = T(0);
  for (int k = 0; k < N_; ++k) {
    T xn[dim(kNx)];
    Integrator::integrate(model_, xs + k * kNx, us + k * kNu, settings_.ts_s, xn);
    for (int i = 0; i < kNx; ++i) viol += std::fabs(xn[i] - xs[(k + 1) * kNx + i]);
  }
  for (int k = 1; k <= N_; ++k) {
    for (int r = 0; r < nrows_; ++r) {
      const T v = row_sign_[r] * xs[k * kNx + row_state_[r]] - sl[row_slack_[r]] - row_bound_[r];
      if (v > T(0)) viol += v;
    }
  }
  return viol;
}

template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline T Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::objective_of(const T* xs, const T* us,
                                                                     const T* sl) const {
  T J = T(0);
  for (int k = 0; k < N_; ++k) {
    const T* y = yref_ + k * kMaxNy;
    for (int j = 0; j < ny_; ++j) {
      const int s = ysel_[j];
      const T v = s < kNx ? xs[k * kNx + s] : us[k * kNu + s - kNx];
      const T d = s == kAngle ? wrap_residual(v - y[j]) : v - y[j];
      J += settings_.W[j] * d * d;
    }
  }
  for (int j = 0; j < nyN_; ++j) {
    const T d0 = xs[N_ * kNx + yNsel_[j]] - yN_[j];
    const T d = yNsel_[j] == kAngle ? wrap_residual(d0) : d0;
    J += settings_.WN[j] * d * d;
  }
  for (int j = 0; j < ns_; ++j)
    J += settings_.slack_l1 * sl[j] + settings_.slack_l2 * sl[j] * sl[j];
  return J;
}

}  // namespace nmpcm::core
