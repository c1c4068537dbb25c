// DenseQp (qp.hpp): the equality-constrained subproblem, the dual iterations,
// prepare_factorization() and solve().
#pragma once

#include <cmath>
#include <limits>

#include "nmpcm/core/kernels.hpp"
#include "nmpcm/core/qp.hpp"

namespace nmpcm::core {

// Minimiser of the equality-constrained problem on the active set and its multipliers,
//   z = J1 R^-T b - J2 J2' gw,  R u = R^-T b + J1' gw,
// in three parts: w_ = J' gw (eqp_gradient; drop_active(k, true) keeps it), v = R^-T b
// and u (eqp_multipliers, O(q^2)), z (eqp_primal).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::eqp_gradient(const T* gw) {
  const int n = n_;
  // w_ = J' gw, four rows of J per pass over w_
  for (int j = 0; j < n; ++j) w_[j] = T(0);
  int i0 = 0;
  for (; i0 + 4 <= n; i0 += 4) {
    const T* g4 = gw + i0;
    if (g4[0] == T(0) && g4[1] == T(0) && g4[2] == T(0) && g4[3] == T(0)) continue;
    const T* r0 = J_ + i0 * kMaxVars;
    kernels::axpy4(w_, r0, r0 + kMaxVars, r0 + 2 * kMaxVars, r0 + 3 * kMaxVars, g4, n);
  }
  for (; i0 < n; ++i0) {
    const T gi = gw[i0];
    if (gi == T(0)) continue;
    const T* row = J_ + i0 * kMaxVars;
    for (int j = 0; j < n; ++j) w_[j] += gi * row[j];
  }
}

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::eqp_multipliers() {
  const int q = q_;
  // v = R^-T b (forward substitution; R's columns are contiguous) into r_, four columns at a
  // time: their sums over the entries before them from dot4, then the terms among the four.
  int i = 0;
  if constexpr (kMaxVars >= 4) {
    for (; i + 4 <= q; i += 4) {
      const T* c0 = R_ + i * (i + 1) / 2;  // R(0..i, i)
      const T* c1 = c0 + i + 1;
      const T* c2 = c1 + i + 2;
      const T* c3 = c2 + i + 3;
      T dd[4];
      kernels::dot4(c0, c1, c2, c3, r_, i, dd);
      const T v0 = (bound_value(act_id_[i], act_side_[i]) - dd[0]) / c0[i];
      const T v1 = (bound_value(act_id_[i + 1], act_side_[i + 1]) - dd[1] - c1[i] * v0) / c1[i + 1];
      const T v2 =
          (bound_value(act_id_[i + 2], act_side_[i + 2]) - dd[2] - c2[i] * v0 - c2[i + 1] * v1) /
          c2[i + 2];
      const T v3 = (bound_value(act_id_[i + 3], act_side_[i + 3]) - dd[3] - c3[i] * v0 -
                    c3[i + 1] * v1 - c3[i + 2] * v2) /
                   c3[i + 3];
      r_[i] = v0;
      r_[i + 1] = v1;
      r_[i + 2] = v2;
      r_[i + 3] = v3;
    }
  }
  for (; i < q; ++i) {
    const T s = bound_value(act_id_[i], act_side_[i]) - kernels::dot(R_ + i * (i + 1) / 2, r_, i);
    r_[i] = s / R(i, i);
  }
  // u = R^-1 (v + J1' gw) from the last entry up, by columns: four unknowns, then their
  // columns' terms subtracted from the entries before them in one axpy4 pass.
  for (int k = 0; k < q; ++k) u_[k] = r_[k] + w_[k];
  i = q - 1;
  if constexpr (kMaxVars >= 4) {
    for (; i >= 3; i -= 4) {
      const T* c3 = R_ + i * (i + 1) / 2;  // R(0..i, i)
      const T* c2 = c3 - i;
      const T* c1 = c2 - (i - 1);
      const T* c0 = c1 - (i - 2);
      T neg[4];
      kernels::back4(u_, i, c3, c2, c1, c0, neg);
      if (i > 3) kernels::axpy4(u_, c3, c2, c1, c0, neg, i - 3);
    }
  }
  const int top = i;  // columns above top are subtracted already
  for (; i >= 0; --i) {
    T s = u_[i];
    for (int k = i + 1; k <= top; ++k) s -= R(i, k) * u_[k];
    u_[i] = s / R(i, i);
  }
}

// Make the start dual feasible: drop the most negative inequality multiplier
// and re-solve until none is negative. False when the iteration limit hits.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::drop_negative_multipliers(const T* gw,
                                                                          int max_iterations) {
  // J' gw once: a drop rotates it with J's columns, so each re-solve is O(q^2) (z only at
  // the end).
  eqp_gradient(gw);
  for (;;) {
    eqp_multipliers();
    int worst = -1;
    T worst_u = T(0);
    for (int k = 0; k < q_; ++k) {
      if (is_equality(act_id_[k])) continue;
      if (u_[k] < worst_u) {
        worst_u = u_[k];
        worst = k;
      }
    }
    if (worst < 0 || iterations_ >= max_iterations) {
      eqp_primal();
      return worst < 0;
    }
    drop_active(worst, true);
    ++iterations_;
  }
}

// z = J y, y = [v; -J2' gw] (v in r_ from eqp_multipliers(), y in zs_), four rows at a time.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::eqp_primal() {
  const int n = n_;
  const int q = q_;
  T* const y = zs_;
  kernels::copy(y, r_, q);
  for (int j = q; j < n; ++j) y[j] = -w_[j];
  int iz = 0;
  for (; iz + 4 <= n; iz += 4) {
    const T* row = J_ + iz * kMaxVars;
    kernels::dot4(row, row + kMaxVars, row + 2 * kMaxVars, row + 3 * kMaxVars, y, n, z_ + iz);
  }
  for (; iz < n; ++iz) z_[iz] = kernels::dot(J_ + iz * kMaxVars, y, n);
}

// Goldfarb-Idnani iterations from a dual-feasible start (z_, u_ solve the
// equality problem of the active set).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
QpStatus DenseQp<T, kMaxVars, kMaxCons, kRowStore>::dual_iterations(int max_iterations) {
  const int n = n_;
  const T inf = std::numeric_limits<T>::infinity();
  const T dep2 = settings_.dependency_tol * settings_.dependency_tol;
  for (;;) {
    int p_side = 0;
    T p_slack = T(0);
    const int p = most_violated(&p_side, &p_slack);
    if (p < 0) return QpStatus::kOptimal;

    T u_p = T(0);  // multiplier of the entering constraint
    T s_p = p_slack;
    for (;;) {
      if (iterations_ >= max_iterations) return QpStatus::kMaxIterations;
      compute_d(p, p_side);
      const int q = q_;
      // Primal direction zs = J2 d2 and its curvature d2'd2 = zs'n_p.
      T d2 = T(0);
      T dall = T(0);
      for (int j = 0; j < q; ++j) dall += d_[j] * d_[j];
      for (int j = q; j < n; ++j) {
        const T dj2 = d_[j] * d_[j];
        dall += dj2;
        d2 += dj2;
      }
      const bool primal_step = d2 > dep2 * dall;
      if (primal_step) {
        int i = 0;
        for (; i + 4 <= n; i += 4) {
          kernels::dot4_chain<kMaxVars>(J_ + i * kMaxVars + q, d_ + q, n - q, zs_ + i);
        }
        for (; i < n; ++i) {
          const T* row = J_ + i * kMaxVars;
          T s = T(0);
          for (int j = q; j < n; ++j) s += row[j] * d_[j];
          zs_[i] = s;
        }
      }
      // Dual direction r = R^-1 d1.
      for (int i = q - 1; i >= 0; --i) {
        T s = d_[i];
        for (int k = i + 1; k < q; ++k) s -= R(i, k) * r_[k];
        r_[i] = s / R(i, i);
      }
      // Partial step: largest t keeping the inequality multipliers >= 0.
      T t1 = inf;
      int l = -1;
      for (int k = 0; k < q; ++k) {
        if (r_[k] > T(0) && !is_equality(act_id_[k])) {
          const T t = u_[k] / r_[k];
          if (t < t1) {
            t1 = t;
            l = k;
          }
        }
      }
      // Full step: makes the entering constraint active.
      const T t2 = primal_step ? -s_p / d2 : inf;
      const T t = t1 < t2 ? t1 : t2;
      if (t == inf) return QpStatus::kInfeasible;
      if (std::isnan(t)) return QpStatus::kNanDetected;
      if (primal_step) {
        for (int i = 0; i < n; ++i) z_[i] += t * zs_[i];
        s_p += t * d2;
      }
      for (int k = 0; k < q; ++k) u_[k] -= t * r_[k];
      u_p += t;
      ++iterations_;
      if (primal_step && t2 <= t1) {
        if (!add_active(p, p_side, u_p)) return QpStatus::kInfeasible;  // cannot happen: d2 checked
        break;
      }
      drop_active(l);
    }
  }
}

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::write_outputs(const T* z) {
  for (int i = 0; i < n_; ++i) {
    sol_[i] = z[i];
    ybound_[i] = T(0);
  }
  for (int j = 0; j < m_; ++j) ycons_[j] = T(0);
  for (int k = 0; k < q_; ++k) {
    const int id = act_id_[k];
    const T y = act_side_[k] > 0 ? u_[k] : -u_[k];
    if (id < n_) {
      ybound_[id] = y;
      // An active bound holds exactly (the factorised solve leaves rounding error), so
      // a caller's hard bounds (the NMPC's input bounds) are never exceeded by an ulp.
      sol_[id] = act_side_[k] > 0 ? lb_[id] : ub_[id];
    } else {
      ycons_[id - n_] = y;
    }
  }
}

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
QpStatus DenseQp<T, kMaxVars, kMaxCons, kRowStore>::prepare_factorization(bool warm_start) {
  const int n = n_;
  const int m = m_;
  // The previous active set is the warm start (a preparation not yet consumed by a solve
  // holds it re-added); it stays in act_id_/act_side_ and is re-added in place below.
  const bool warm = warm_start && stage_ != Stage::kCold;
  const int prev_q = warm ? q_ : 0;
  q_ = 0;
  stage_ = warm ? Stage::kPreparedWarm : Stage::kPrepared;
  for (int i = 0; i < n + m; ++i) state_[i] = 0;
  if (!matrices_finite()) return prepare_status_ = QpStatus::kNanDetected;
  if (factor_ == Factor::kFailed) return prepare_status_ = QpStatus::kNanDetected;
  sort_warm_start(prev_q);
  // Factorise (unless H is unchanged since the last factorisation: any J with J'HJ = I is a
  // valid start, so the rotated J of the last solve is reused).
  bool permuted = false;  // J's rows were permuted back: first_[v] is v's position
  bool fresh_j = false;   // J as form_j() left it (no rotation yet)
  if (factor_ == Factor::kInputH && !factorize_input(prev_q, &permuted, &fresh_j)) {
    return prepare_status_ = QpStatus::kNanDetected;
  }
  // J = L^-T only when needed: not while every constraint to re-add is a bound on a variable
  // decoupled in H (the NMPC's slacks at their bound 0: its usual tick), see solve_pending().
  if (factor_ == Factor::kCholesky) {
    if (!regularized_ && collect_pending(prev_q)) return prepare_status_ = QpStatus::kOptimal;
    form_j();
    fresh_j = true;
  }
  readd_active_set(prev_q, permuted, fresh_j);
  return prepare_status_ = QpStatus::kOptimal;
}

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::sort_warm_start(int prev_q) {
  const int n = n_;
  // Warm-start order: bounds first, from the last variable down (cheap with the
  // factorisation's column order), then the rows in their previous order (insertion sort:
  // stable, q is small).
  for (int k = 1; k < prev_q; ++k) {
    const int16_t id = act_id_[k];
    const int8_t side = act_side_[k];
    const int key = id < n ? n - id : n + 1;  // bounds: larger id first; rows after
    int l = k - 1;
    while (l >= 0 && (act_id_[l] < n ? n - act_id_[l] : n + 1) > key) {
      act_id_[l + 1] = act_id_[l];
      act_side_[l + 1] = act_side_[l];
      --l;
    }
    act_id_[l + 1] = id;
    act_side_[l + 1] = side;
  }
}

// H (in J_) into L with the warm-start permutation (permute_for_bounds; then J is formed and
// its rows permuted back: *permuted, *fresh_j); a singular H gets the proximal term eps I.
// False when H + eps I does not factorise either.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::factorize_input(int prev_q, bool* permuted,
                                                                bool* fresh_j) {
  const int n = n_;
  *permuted = permute_for_bounds(prev_q);
  T* hdiag = R_;  // diag(H), for a retry with a shift
  for (int i = 0; i < n; ++i) hdiag[i] = J_[i * kMaxVars + i];
  prox_eps_ = T(0);
  regularized_ = false;
  if (!factorize(T(0))) {
    T max_diag = T(1);
    for (int i = 0; i < n; ++i) {
      const T h = hdiag[i];
      if (h > max_diag) max_diag = h;
    }
    prox_eps_ = settings_.prox_eps_rel * max_diag;
    regularized_ = true;
    if (!factorize(prox_eps_)) {
      // H indefinite or not symmetric. A permuted H is not the caller's any more: a solve
      // without a new H reports the same.
      if (*permuted) factor_ = Factor::kFailed;
      return false;
    }
  }
  factor_ = Factor::kCholesky;
  if (*permuted) {
    form_j();
    unpermute_rows();
    *fresh_j = true;
  }
  return true;
}

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::readd_active_set(int prev_q, bool permuted,
                                                                 bool fresh_j) {
  const int n = n_;
  const int m = m_;
  // The previous active set, in place (entry k is read before add_active() writes entry
  // q_ <= k), then the equal simple bounds not in it (never dropped). The general rows'
  // bounds are not known yet: solve() drops a re-added row whose side is now infinite.
  // Bounds first, from the last variable down (cheap with the factorisation's column order),
  // then the rows in their previous order (insertion sort: stable, q is small).
  // While every add so far was a bound at factorisation position n-1-q_ (the order
  // permute_for_bounds() set up; without a permutation the last variables, the NMPC's
  // slacks) J has not been rotated and the next such bound needs no rotation either.
  bool tail = fresh_j;
  const auto at_tail = [&](int id) {
    if (!tail || id >= n) return tail = false;
    return tail = (permuted ? first_[id] : id) == n - 1 - q_;
  };
  for (int k = 0; k < prev_q; ++k) {
    const int id = act_id_[k];
    const int side = act_side_[k];
    if (id >= n + m || state_[id] != 0) continue;
    if (id < n && !std::isfinite(bound_value(id, side))) continue;
    if (at_tail(id)) {
      add_tail_bound(id, side);
      continue;
    }
    compute_d(id, side);
    add_active(id, side, T(0));
  }
  for (int id = n - 1; id >= 0; --id) {
    if (state_[id] != 0 || !is_equality(id) || !std::isfinite(lb_[id])) continue;
    if (at_tail(id)) {
      add_tail_bound(id, 1);
      continue;
    }
    compute_d(id, 1);
    add_active(id, 1, T(0));  // a dependent one is checked as a violated bound later
  }
}

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
QpStatus DenseQp<T, kMaxVars, kMaxCons, kRowStore>::solve(int max_iterations, bool warm_start) {
  iterations_ = 0;
  if (stage_ != Stage::kPrepared && stage_ != Stage::kPreparedWarm) {
    prepare_factorization(warm_start);
  }
  const bool warm = stage_ == Stage::kPreparedWarm;
  stage_ = Stage::kCold;
  QpStatus status = check_data();
  if (status != QpStatus::kOptimal) {
    q_ = 0;
    return status;
  }
  if (complete_active_set()) {
    // z_, u_ and the active set are final.
  } else if (!regularized_) {
    if (!drop_negative_multipliers(g_, max_iterations)) {
      status = QpStatus::kMaxIterations;
    } else {
      status = dual_iterations(max_iterations);
    }
  } else {
    status = proximal_iterations(max_iterations, warm);
  }
  return publish(status);
}

// The preparation's status, then the data only solve() sees: NaN in the vectors, crossed
// bounds.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
QpStatus DenseQp<T, kMaxVars, kMaxCons, kRowStore>::check_data() const {
  if (prepare_status_ != QpStatus::kOptimal) return prepare_status_;
  if (!vectors_finite()) return QpStatus::kNanDetected;
  for (int i = 0; i < n_; ++i) {
    if (lb_[i] > ub_[i]) return QpStatus::kInfeasible;
  }
  for (int j = 0; j < m_; ++j) {
    if (lbA_[j] > ubA_[j]) return QpStatus::kInfeasible;
  }
  return QpStatus::kOptimal;
}

// The start of the iterations from the prepared active set: with J_ holding L, the lazy
// solution (solve_pending) or J and the pending set; then the rows whose side has no bound now
// leave and the equal general rows join. True when the lazy solution is final.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::complete_active_set() {
  const int n = n_;
  const int m = m_;
  bool solved = false;
  if (factor_ == Factor::kCholesky) {
    // Without J: the solution on the active set of bounds on decoupled variables by two
    // triangular solves; J is formed and the set added only when that is not the solution.
    bool simple = true;
    for (int k = 0; k < q_; ++k) {
      if (!std::isfinite(bound_value(act_id_[k], act_side_[k]))) simple = false;
    }
    for (int id = n; id < n + m && simple; ++id) {
      if (state_[id] == 0 && is_equality(id) && std::isfinite(bound_value(id, 1))) simple = false;
    }
    solved = simple && solve_pending();
    if (!solved) {
      form_j();
      add_pending();
    }
  }
  // Re-added rows whose side has no bound now leave; equal general rows join.
  for (int k = q_ - 1; k >= 0 && !solved; --k) {
    if (!std::isfinite(bound_value(act_id_[k], act_side_[k]))) drop_active(k);
  }
  for (int id = n; id < n + m && !solved; ++id) {
    if (state_[id] != 0 || !is_equality(id) || !std::isfinite(bound_value(id, 1))) continue;
    compute_d(id, 1);
    add_active(id, 1, T(0));  // a dependent equality is checked as a violated row later
  }
  return solved;
}

// Proximal point: min 0.5 z'(H + eps I)z + (g - eps z_k)'z, z_k -> solution (H singular).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
QpStatus DenseQp<T, kMaxVars, kMaxCons, kRowStore>::proximal_iterations(int max_iterations,
                                                                        bool warm) {
  const int n = n_;
  QpStatus status = QpStatus::kOptimal;
  // The centre z_k lives in ybound_ (an output written only at the end).
  T* const zprev_ = ybound_;
  T gmax = T(0);
  for (int i = 0; i < n; ++i) {
    zprev_[i] = warm ? sol_[i] : T(0);
    const T a = std::fabs(g_[i]);
    if (a > gmax) gmax = a;
  }
  const T stat_tol = settings_.primal_tol * (T(1) + gmax);
  int outer = 0;
  for (;;) {
    // The effective linear term lives in d_: only drop_negative_multipliers() reads it,
    // and compute_d() overwrites d_ only in the iterations after it.
    for (int i = 0; i < n; ++i) d_[i] = g_[i] - prox_eps_ * zprev_[i];
    if (!drop_negative_multipliers(d_, max_iterations)) {
      status = QpStatus::kMaxIterations;
      break;
    }
    status = dual_iterations(max_iterations);
    if (status != QpStatus::kOptimal) break;
    T dz = T(0);
    for (int i = 0; i < n; ++i) {
      const T a = std::fabs(z_[i] - zprev_[i]);
      if (a > dz) dz = a;
      zprev_[i] = z_[i];
    }
    if (prox_eps_ * dz <= stat_tol) break;
    ++outer;
    if (outer >= settings_.max_prox_outer || iterations_ >= max_iterations) {
      status = QpStatus::kMaxIterations;
      break;
    }
    ++iterations_;
  }
  return status;
}

// The outcome into the outputs: never NaN; on kInfeasible / kNanDetected the previous
// solution stays, on kMaxIterations the iterate is clipped to the bounds.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
QpStatus DenseQp<T, kMaxVars, kMaxCons, kRowStore>::publish(QpStatus status) {
  const int n = n_;
  const int m = m_;
  // Never hand out NaN: check the iterate before publishing it.
  if (status != QpStatus::kInfeasible && status != QpStatus::kNanDetected) {
    for (int i = 0; i < n; ++i) {
      if (!std::isfinite(z_[i])) status = QpStatus::kNanDetected;
    }
    for (int k = 0; k < q_; ++k) {
      if (!std::isfinite(u_[k])) status = QpStatus::kNanDetected;
    }
  }
  if (status == QpStatus::kInfeasible || status == QpStatus::kNanDetected) {
    // solution() keeps the previous solution; no multipliers (ybound_ may have held the
    // proximal centre).
    q_ = 0;
    for (int i = 0; i < n; ++i) ybound_[i] = T(0);
    for (int j = 0; j < m; ++j) ycons_[j] = T(0);
    return status;
  }
  if (status == QpStatus::kMaxIterations) {
    // The iterate meets its active constraints only; keep it inside the bounds.
    for (int i = 0; i < n; ++i) {
      if (z_[i] < lb_[i]) z_[i] = lb_[i];
      if (z_[i] > ub_[i]) z_[i] = ub_[i];
    }
  }
  write_outputs(z_);
  stage_ = Stage::kSolved;
  return status;
}

}  // namespace nmpcm::core
