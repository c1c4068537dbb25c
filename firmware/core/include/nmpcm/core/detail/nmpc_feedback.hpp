// The NMPC's feedback phase: free response to x0, gradient (adjoint), soft-row bounds, the QP,
// the state step and its expansion; the shift and the fallback input.
// Definitions of Nmpc (nmpc.hpp, the interface); included at its end.
#pragma once

#include "nmpcm/core/nmpc.hpp"

namespace nmpcm::core {

// Gradient, constraint bounds and the QP for the initial-state step dx0.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline SolverStatus Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::solve_qp(const T dx0[dim(kNx)]) {
  if (nrel_ == kSmallNr) return solve_qp_on<kSmallNr>(dx0);
  return solve_qp_on<kNx>(dx0);
}

// The recursions run over the relevant states R only: the rows R of A_k are zero outside
// the columns R, the cost and the soft rows read only R, so the adjoint is zero outside R
// (dropping those terms drops exact zeros: the same sums in the same order). Entries of
// e outside R are not formed. The phases are forced inline (one function to the compiler).
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
template <int nr>
inline SolverStatus Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::solve_qp_on(
    const T dx0[dim(kNx)]) {
  int rel[dim(nr)];
  for (int i = 0; i < nr; ++i) rel[i] = rel_[i];
  free_response<nr>(dx0, rel);
  input_gradient<nr>(rel);
  soft_row_bounds();
  return run_qp();
}

// e_k: state deviation with zero input step, e_0 = dx0, e_{k+1} = A_k e_k + gap_k. It lives
// in dx_ (the state step, which compute_step() writes only after the QP).
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
template <int nr>
__attribute__((always_inline)) inline void
Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::free_response(const T dx0[dim(kNx)],
                                                             const int* rel) {
  T* const e_ = dx_;
  for (int i = 0; i < kNx; ++i) e_[i] = dx0[i];
  for (int k = 0; k < N_; ++k) {
    const T* AB = AB_ + k * kNx * kNw;
    const T* ek = e_ + k * kNx;
    T* en = e_ + (k + 1) * kNx;
    if constexpr (kReducedPossible && nr == kSmallNr) {
      if (ab_reduced_) {
        Rows::propagate_reduced(AB, gap_ + k * kNx, ek, en);
        continue;
      }
    }
    if constexpr (kAllRowsPossible && nr == kNx) {
      AllRows::propagate_reduced(AB, gap_ + k * kNx, ek, en);
      continue;
    }
    Rows::template propagate_general<nr>(AB, rel, gap_ + k * kNx, ek, en);
  }
}

// Backward adjoint: lam_N = QhN e_N + gN, lam_k = Qh e_k + g_k + A_k' lam_{k+1};
// gradient of the input step g_n = gu_n + B_n' lam_{n+1}, and the slacks' l1 weights.
// lam (and lam2) hold the adjoint on R, index i for state rel[i].
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
template <int nr>
__attribute__((always_inline)) inline void
Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::input_gradient(const int* rel) {
  const T* const e_ = dx_;
  T* g = qp_.g();
  T lam[dim(nr)];
  T lam2[dim(nr)];
  {
    T gx[dim(kNx)];
    terminal_gradient(gx);
    for (int i = 0; i < nr; ++i) lam[i] = QhN_[rel[i]] * e_[N_ * kNx + rel[i]] + gx[rel[i]];
  }
  for (int n = N_ - 1; n >= 0; --n) {
    const T* AB = AB_ + n * kNx * kNw;
    T gu[dim(kNu)];
    T gx[dim(kNx)];
    stage_gradient(n, gx, gu);
    for (int a = 0; a < kNu; ++a) {
      T acc = gu[a];
      for (int i = 0; i < nr; ++i) acc += AB[rel[i] * kNw + kNx + a] * lam[i];
      g[n * kNu + a] = acc;
    }
    if (n == 0) break;
    for (int j = 0; j < nr; ++j) lam2[j] = Qh_[rel[j]] * e_[n * kNx + rel[j]] + gx[rel[j]];
    bool done = false;
    if constexpr (kReducedPossible && nr == kSmallNr) {
      if (ab_reduced_) {
        Rows::adjoint_reduced(AB, lam, lam2);
        done = true;
      }
    }
    if constexpr (kAllRowsPossible && nr == kNx) {
      AllRows::adjoint_reduced(AB, lam, lam2);
      done = true;
    }
    if (!done) Rows::template adjoint_general<nr>(AB, rel, lam, lam2);
    for (int j = 0; j < nr; ++j) lam[j] = lam2[j];
  }
  const int s0 = N_ * kNu;
  for (int j = 0; j < ns_; ++j) g[s0 + j] = settings_.slack_l1;
}

// Soft rows: lower - s <= (xbar + e + Gamma du)[state] <= upper + s, as bounds on Gamma du
// (+ s on the lower side, - s on the upper side).
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
__attribute__((always_inline)) inline void
Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::soft_row_bounds() {
  const T* const e_ = dx_;
  T* lbA = qp_.lbA();
  T* ubA = qp_.ubA();
  for (int k = 1; k <= N_; ++k) {
    for (int j = 0; j < ns_; ++j) {
      const SoftBound& sb = settings_.soft[j];
      const T x = xs_[k * kNx + sb.state] + e_[k * kNx + sb.state];
      const int ri = qp_row(k, j);
      lbA[ri] = sb.lower > -kNoBound ? sb.lower - x : -kQpInfinity;
      ubA[ri] = sb.upper < kNoBound ? sb.upper - x : kQpInfinity;
    }
  }
}

// The QP from the warm start, its status as the NMPC's (a non-finite solution is kNanDetected;
// a failure clears the warm start).
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
__attribute__((always_inline)) inline SolverStatus
Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::run_qp() {
  const QpStatus qs = qp_.solve(settings_.max_qp_iterations, warm_);
  qp_iterations_ = qp_.iterations();
  warm_ = true;
  const T* z = qp_.solution();
  for (int i = 0; i < nvars_; ++i) {
    if (!std::isfinite(z[i])) {
      warm_ = false;
      return SolverStatus::kNanDetected;
    }
  }
  switch (qs) {
    case QpStatus::kOptimal:
      return SolverStatus::kOptimal;
    case QpStatus::kMaxIterations:
      return SolverStatus::kMaxIterations;
    case QpStatus::kInfeasible:
      warm_ = false;
      return SolverStatus::kInfeasible;
    case QpStatus::kNanDetected:
    default:
      warm_ = false;
      return SolverStatus::kNanDetected;
  }
}

// gx (kNx), gu (kNu): gradient of stage n's cost at the current trajectory.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline void Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::stage_gradient(int n, T gx[dim(kNx)],
                                                                          T gu[dim(kNu)]) const {
  for (int i = 0; i < kNx; ++i) gx[i] = T(0);
  for (int i = 0; i < kNu; ++i) gu[i] = T(0);
  const T* y = yref_ + n * kMaxNy;
  const T* x = xs_ + n * kNx;
  const T* u = us_ + n * kNu;
  for (int j = 0; j < ny_; ++j) {
    const int s = ysel_[j];
    const T w2 = T(2) * settings_.W[j];
    if (s == kAngle)  // on the circle (AngleState, model.hpp)
      gx[s] += w2 * wrap_residual(x[s] - y[j]);
    else if (s < kNx)
      gx[s] += w2 * (x[s] - y[j]);
    else
      gu[s - kNx] += w2 * (u[s - kNx] - y[j]);
  }
}

template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline void Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::terminal_gradient(T gx[dim(kNx)]) const {
  for (int i = 0; i < kNx; ++i) gx[i] = T(0);
  const T* x = xs_ + N_ * kNx;
  for (int j = 0; j < nyN_; ++j) {
    const int s = yNsel_[j];
    const T d = x[s] - yN_[j];
    gx[s] += T(2) * settings_.WN[j] * (s == kAngle ? wrap_residual(d) : d);
  }
}

// Full-step state trajectory dx_ of the QP solution (dx_0 = dx0).
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline void Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::compute_step(const T dx0[dim(kNx)]) {
  const T* z = qp_.solution();
  for (int i = 0; i < kNx; ++i) dx_[i] = dx0[i];
  if constexpr (kReducedPossible) {
    if (ab_reduced_) {
      // Rows R from their rows of [A_k B_k] (zero outside the columns R); the other states
      // keep their simulated trajectory (no step after the first node).
      int rel[dim(kSmallNr)];
      for (int i = 0; i < kSmallNr; ++i) rel[i] = rel_[i];
      for (int k = 0; k < N_; ++k) {
        const T* AB = AB_ + k * kNx * kNw;
        const T* du = z + k * kNu;
        T* dn = dx_ + (k + 1) * kNx;
        for (int i = 0; i < kNx; ++i) dn[i] = T(0);
        for (int i = 0; i < kSmallNr; ++i) {
          const int r = rel[i];
          T acc = gap_[k * kNx + r];
          for (int j = 0; j < kSmallNr; ++j) acc += AB[r * kNw + rel[j]] * dx_[k * kNx + rel[j]];
          for (int a = 0; a < kNu; ++a) acc += AB[r * kNw + kNx + a] * du[a];
          dn[r] = acc;
        }
      }
      return;
    }
  }
  int all[dim(kNx)];
  for (int i = 0; i < kNx; ++i) all[i] = i;
  for (int k = 0; k < N_; ++k) {
    const T* AB = AB_ + k * kNx * kNw;
    const T* du = z + k * kNu;
    if constexpr (kAllRowsPossible) {
      AllRows::step_reduced(AB, gap_ + k * kNx, dx_ + k * kNx, du, dx_ + (k + 1) * kNx);
    } else {
      Rows::template step_general<kNx>(AB, all, gap_ + k * kNx, dx_ + k * kNx, du,
                                       dx_ + (k + 1) * kNx);
    }
  }
}

// Apply alpha * step (alpha = 1: feedback). For feedback the step is computed here.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline void Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::expand(const T dx0[dim(kNx)], T alpha) {
  if (alpha == T(1) && !step_ready_) compute_step(dx0);
  step_ready_ = false;
  const T* z = qp_.solution();
  for (int i = 0; i < (N_ + 1) * kNx; ++i) xs_[i] += alpha * dx_[i];
  for (int i = 0; i < N_ * kNu; ++i) us_[i] += alpha * z[i];
  for (int j = 0; j < ns_; ++j) slack_[j] += alpha * (z[N_ * kNu + j] - slack_[j]);
}

// Previous solution one interval ahead; the last input and state are repeated.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline void Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::shift() {
  for (int k = 0; k < N_; ++k)
    for (int i = 0; i < kNx; ++i) xs_[k * kNx + i] = xs_[(k + 1) * kNx + i];
  for (int k = 0; k + 1 < N_; ++k)
    for (int i = 0; i < kNu; ++i) us_[k * kNu + i] = us_[(k + 1) * kNu + i];
  pending_shift_ = false;
}

template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline void Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::fallback_input(T u0[dim(kNu)]) {
  // us_[0] is the previous plan's input for this interval (prepare() shifted it).
  for (int i = 0; i < kNu; ++i) {
    const T v = us_[i];
    u0[i] = std::isfinite(v) ? clip(v, ulo_[i], uhi_[i]) : clip(T(0), ulo_[i], uhi_[i]);
  }
  if (!std::isfinite(us_[0])) u0[kU1] = clip(model_.hover_thrust_N(), ulo_[0], uhi_[0]);
}

}  // namespace nmpcm::core
