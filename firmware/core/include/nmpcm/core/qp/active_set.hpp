// DenseQp (qp.hpp): the active set: the most violated constraint, adding and dropping a constraint
// (Givens updates of J and R), the pending bounds of the lazy warm start.
#pragma once

#include <cmath>
#include <limits>

#include "nmpcm/core/kernels.hpp"
#include "nmpcm/core/qp.hpp"

namespace nmpcm::core {

// The most violated inactive constraint at z_ (violation scaled by |n|), -1 if none: its id,
// side and slack n'z - b.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
int DenseQp<T, kMaxVars, kMaxCons, kRowStore>::most_violated(int* p_side, T* p_slack) const {
  const int n = n_;
  const int m = m_;
  const T tol = settings_.primal_tol;
  // Most violated constraint, violation scaled by |n|.
  int p = -1;
  T p_viol = T(0);  // most negative scaled slack
  for (int i = 0; i < n; ++i) {
    if (state_[i] != 0) continue;
    const T zi = z_[i];
    const T s_lo = zi - lb_[i];
    const T s_hi = ub_[i] - zi;
    // (s < p_viol first: p_viol <= 0, so a satisfied bound needs no tolerance computed)
    if (s_lo < p_viol && s_lo < -tol * (T(1) + std::fabs(lb_[i]))) {
      p = i, *p_side = 1, p_viol = s_lo, *p_slack = s_lo;
    }
    if (s_hi < p_viol && s_hi < -tol * (T(1) + std::fabs(ub_[i]))) {
      p = i, *p_side = -1, p_viol = s_hi, *p_slack = s_hi;
    }
  }
  for (int j = 0; j < m; ++j) {
    if (state_[n + j] != 0) continue;
    const T v = kernels::dot(rows_ + row_off_[j], z_, row_len_[j]);
    const int e = row_col_[j];
    const T ze = e >= 0 ? z_[e] : T(0);
    const T s_lo = v + row_clo_[j] * ze - lbA_[j];
    const T s_hi = ubA_[j] - v - row_chi_[j] * ze;
    if (s_lo < T(0)) {
      const T an = row_norm(j, 1);
      const T scale = an > T(0) ? T(1) / an : T(1);
      if (s_lo < -tol * (an + std::fabs(lbA_[j])) && s_lo * scale < p_viol) {
        p = n + j, *p_side = 1, p_viol = s_lo * scale, *p_slack = s_lo;
      }
    }
    if (s_hi < T(0)) {
      const T an = row_norm(j, -1);
      const T scale = an > T(0) ? T(1) / an : T(1);
      if (s_hi < -tol * (an + std::fabs(ubA_[j])) && s_hi * scale < p_viol) {
        p = n + j, *p_side = -1, p_viol = s_hi * scale, *p_slack = s_hi;
      }
    }
  }
  return p;
}

// Add the oriented constraint whose d = J'n is in d_. Zeroes d_[q+1..n-1]
// by Givens rotations applied to the columns of J. False if n depends on
// the active normals (nothing changed then).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::add_active(int id, int side, T multiplier) {
  const int n = n_;
  const int q = q_;
  if (q >= n) return false;
  // d_[jl + 1..n-1] = 0 (a bound re-added at its factorisation position: jl = q, no rotation).
  int jl = n - 1;
  while (jl > q && d_[jl] == T(0)) --jl;
  T d1 = T(0);
  for (int j = 0; j < q; ++j) d1 += d_[j] * d_[j];
  T d2 = T(0);
  for (int j = q; j <= jl; ++j) d2 += d_[j] * d_[j];
  const T dall = d1 + d2;
  const T dep = settings_.dependency_tol;
  if (!(d2 > dep * dep * dall)) return false;
  if constexpr (kernels::kRotationChain) {
    // The rotations first (they depend on d only), then all of them on J in one pass.
    T cs[kNv];
    T ss[kNv];
    bool on[kNv];
    for (int j = jl; j > q; --j) {
      const T b = d_[j];
      on[j] = b != T(0);
      if (!on[j]) continue;
      const T a = d_[j - 1];
      T h;
      givens(a, b, &cs[j], &ss[j], &h);
      d_[j - 1] = h;
      d_[j] = T(0);
    }
    if (jl > q) kernels::rotate_columns_chain<kMaxVars>(J_, n, q, jl, cs, ss, on);
  } else {
    for (int j = jl; j > q; --j) {
      const T b = d_[j];
      if (b == T(0)) continue;
      const T a = d_[j - 1];
      T c, s, h;
      givens(a, b, &c, &s, &h);
      d_[j - 1] = h;
      d_[j] = T(0);
      kernels::rotate_columns<kMaxVars>(J_, n, j - 1, c, s);
    }
  }
  kernels::copy(&R(0, q), d_, q + 1);  // R's column q, contiguous (packed by columns)
  act_id_[q] = static_cast<int16_t>(id);
  act_side_[q] = static_cast<int8_t>(side);
  u_[q] = multiplier;
  state_[id] = static_cast<int8_t>(side);
  q_ = q + 1;
  return true;
}

// add_active(id, side, 0) for a bound whose d = side J'e_id is zero beyond column q_ (J as
// form_j() left it, the bound's variable at factorisation position n-1-q_): no rotation, so
// only d's first q_ + 1 entries are read, straight from J's row.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::add_tail_bound(int id, int side) {
  const int q = q_;
  if (q >= n_) return false;
  const T* row = J_ + id * kMaxVars;
  const T d1 = kernels::dot(row, row, q);
  const T d2 = row[q] * row[q];
  const T dep = settings_.dependency_tol;
  if (!(d2 > dep * dep * (d1 + d2))) return false;
  T* const rq = R_ + q * (q + 1) / 2;  // R(0..q, q)
  if (side > 0) {
    kernels::copy(rq, row, q + 1);
  } else {
    for (int i = 0; i <= q; ++i) rq[i] = -row[i];
  }
  act_id_[q] = static_cast<int16_t>(id);
  act_side_[q] = static_cast<int8_t>(side);
  u_[q] = T(0);
  state_[id] = static_cast<int8_t>(side);
  q_ = q + 1;
  return true;
}

// Remove active constraint k: shift R's columns left and restore the
// triangle with Givens rotations on its rows (and the same on J's columns, and with
// rotate_w on w_ = J' g of eqp_gradient()).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::drop_active(int k, bool rotate_w) {
  const int n = n_;
  const int q = q_;
  state_[act_id_[k]] = 0;
  // Shift R's columns left; the subdiagonal entry each shifted column gains (its old
  // diagonal) does not fit the packed column and waits in zs_[l].
  T* const sub = zs_;
  for (int l = k; l < q - 1; ++l) {
    kernels::copy(&R(0, l), &R(0, l + 1), l + 1);  // packed columns: adjacent, no overlap
    sub[l] = R(l + 1, l + 1);
    act_id_[l] = act_id_[l + 1];
    act_side_[l] = act_side_[l + 1];
    u_[l] = u_[l + 1];
  }
  // The rotations on R (and w_) first; on J (M7) all of them in one pass afterwards (they
  // depend on R only), else each as it comes.
  T cs[kNv];
  T ss[kNv];
  bool on[kNv];
  for (int l = k; l < q - 1; ++l) {
    const T a = R(l, l);
    const T b = sub[l];
    on[l] = b != T(0);
    if (!on[l]) continue;
    T c, s, h;
    givens(a, b, &c, &s, &h);
    R(l, l) = h;
    if (rotate_w) {
      const T t1 = w_[l];
      const T t2 = w_[l + 1];
      w_[l] = c * t1 + s * t2;
      w_[l + 1] = c * t2 - s * t1;
    }
    for (int col = l + 1; col < q - 1; ++col) {
      const T t1 = R(l, col);
      const T t2 = R(l + 1, col);
      R(l, col) = c * t1 + s * t2;
      R(l + 1, col) = c * t2 - s * t1;
    }
    if constexpr (kernels::kRotationChain) {
      cs[l] = c;
      ss[l] = s;
    } else {
      kernels::rotate_columns<kMaxVars>(J_, n, l, c, s);
    }
  }
  if constexpr (kernels::kRotationChain) {
    if (k < q - 1) kernels::rotate_columns_chain_up<kMaxVars>(J_, n, k, q - 1, cs, ss, on);
  }
  q_ = q - 1;
}

// Lazy warm start (prepare_factorization, J_ holding L): when every constraint to re-add (the
// previous active set, then the equal bounds) is a bound on a variable decoupled in H (zero
// row and column of H off the diagonal: for the NMPC its slacks), they become the first q_
// entries of act_id_ without J; true then. False (nothing changed) when one is not.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::collect_pending(int prev_q) {
  const int n = n_;
  const int m = m_;
  // Variable v is decoupled when H(k, v) = 0 for k < v (first_[v] == v) and H(v, j) = 0 for
  // j > v (first_[j] > v for all j > v: perm_, free without a permutation, holds the suffix
  // minima of first_).
  int16_t minf = static_cast<int16_t>(n);
  for (int v = n - 1; v >= 0; --v) {
    perm_[v] = minf;
    if (first_[v] < minf) minf = first_[v];
  }
  const auto decoupled = [&](int v) { return first_[v] == v && perm_[v] > v; };
  bool ok = true;
  for (int k = 0; k < prev_q && ok; ++k) {
    const int id = act_id_[k];
    if (id >= n + m) continue;
    if (id >= n) {
      ok = false;
    } else if (std::isfinite(bound_value(id, act_side_[k]))) {
      if (decoupled(id)) {
        state_[id] = act_side_[k];
      } else {
        ok = false;
      }
    }
  }
  for (int v = n - 1; v >= 0 && ok; --v) {
    if (state_[v] != 0 || !is_equality(v) || !std::isfinite(lb_[v])) continue;
    if (decoupled(v)) {
      state_[v] = 2;  // an equal bound to add (marked apart from the previous set)
    } else {
      ok = false;
    }
  }
  for (int v = 0; v < n; ++v) perm_[v] = static_cast<int16_t>(v);
  if (!ok) {
    for (int v = 0; v < n; ++v) state_[v] = 0;
    return false;
  }
  // In place, in the order the eager path adds them (entry k is read before entry q <= k is
  // written). The active set of one solve has distinct ids.
  int q = 0;
  for (int k = 0; k < prev_q; ++k) {
    const int id = act_id_[k];
    const int side = act_side_[k];
    if (id >= n || !std::isfinite(bound_value(id, side))) continue;
    act_id_[q] = static_cast<int16_t>(id);
    act_side_[q] = static_cast<int8_t>(side);
    u_[q] = T(0);
    ++q;
  }
  for (int v = n - 1; v >= 0; --v) {
    if (state_[v] != 2) continue;
    state_[v] = 1;
    act_id_[q] = static_cast<int16_t>(v);
    act_side_[q] = 1;
    u_[q] = T(0);
    ++q;
  }
  q_ = q;
  return true;
}

// The pending set of collect_pending() into the factorisation (J formed by form_j()), in its
// order, as the eager path adds it.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::add_pending() {
  const int pq = q_;
  for (int k = 0; k < pq; ++k) state_[act_id_[k]] = 0;
  q_ = 0;
  for (int k = 0; k < pq; ++k) {
    const int id = act_id_[k];
    const int side = act_side_[k];
    compute_d(id, side);
    add_active(id, side, T(0));
  }
}

// With J_ holding L and the pending bounds (all on decoupled variables): z = -H^-1 g by
// L y = -g, L' z = y, then the bounded entries at their bounds (decoupled: no other entry
// changes), their multipliers u = side (H_vv z_v + g_v). True when that is the solution:
// no inequality multiplier negative, no inactive constraint violated (dual_iterations'
// test). Then z_, u_ and the active set are final.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::solve_pending() {
  const int n = n_;
  const T* hdiag = R_;
  // L y = -g, four rows at a time: their sums over [f, i) from dot4 (L is stored as 0 outside
  // the envelope), then the terms within the four rows.
  int i = 0;
  if constexpr (kMaxVars >= 4) {  // (four rows need n >= 4)
    for (; i + 4 <= n; i += 4) {
      const T* l0 = J_ + i * kMaxVars;
      const T* l1 = l0 + kMaxVars;
      const T* l2 = l1 + kMaxVars;
      const T* l3 = l2 + kMaxVars;
      int f = first_[i];
      for (int r = 1; r < 4; ++r) f = first_[i + r] < f ? first_[i + r] : f;
      T dd[4];
      kernels::dot4(l0 + f, l1 + f, l2 + f, l3 + f, z_ + f, i - f, dd);
      const T y0 = (-g_[i] - dd[0]) / l0[i];
      const T y1 = (-g_[i + 1] - dd[1] - l1[i] * y0) / l1[i + 1];
      const T y2 = (-g_[i + 2] - dd[2] - l2[i] * y0 - l2[i + 1] * y1) / l2[i + 2];
      const T y3 = (-g_[i + 3] - dd[3] - l3[i] * y0 - l3[i + 1] * y1 - l3[i + 2] * y2) / l3[i + 3];
      z_[i] = y0;
      z_[i + 1] = y1;
      z_[i + 2] = y2;
      z_[i + 3] = y3;
    }
  }
  for (; i < n; ++i) {
    const T* li = J_ + i * kMaxVars;
    const int f = first_[i];
    z_[i] = (-g_[i] - kernels::dot(li + f, z_ + f, i - f)) / li[i];
  }
  // L' z = y from the last row up, four rows at a time: the four unknowns, then their
  // columns' terms subtracted from the entries before them in one axpy4 pass.
  i = n - 1;
  if constexpr (kMaxVars >= 4) {
    for (; i >= 3; i -= 4) {
      const T* l3 = J_ + i * kMaxVars;
      const T* l2 = l3 - kMaxVars;
      const T* l1 = l2 - kMaxVars;
      const T* l0 = l1 - kMaxVars;
      T neg[4];
      kernels::back4(z_, i, l3, l2, l1, l0, neg);
      int f = first_[i];
      for (int r = 1; r < 4; ++r) f = first_[i - r] < f ? first_[i - r] : f;
      if (f < i - 3) kernels::axpy4(z_ + f, l3 + f, l2 + f, l1 + f, l0 + f, neg, i - 3 - f);
    }
  }
  for (; i >= 0; --i) {
    const T* li = J_ + i * kMaxVars;
    const T x = z_[i] / li[i];
    z_[i] = x;
    for (int k = first_[i]; k < i; ++k) z_[k] -= li[k] * x;
  }
  for (int k = 0; k < q_; ++k) {
    const int v = act_id_[k];
    const int side = act_side_[k];
    const T zv = side > 0 ? lb_[v] : ub_[v];
    z_[v] = zv;
    u_[k] = (side > 0 ? T(1) : T(-1)) * (hdiag[v] * zv + g_[v]);
    if (!is_equality(v) && u_[k] < T(0)) return false;
  }
  int side = 0;
  T slack = T(0);
  return most_violated(&side, &slack) < 0;
}

}  // namespace nmpcm::core
