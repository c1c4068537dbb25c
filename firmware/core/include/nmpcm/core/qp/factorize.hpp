// DenseQp (qp.hpp): finite checks, the Cholesky factorisation, J = L^-T, the warm-start
// permutation.
#pragma once

#include <cmath>
#include <limits>

#include "nmpcm/core/kernels.hpp"
#include "nmpcm/core/qp.hpp"

namespace nmpcm::core {

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::matrices_finite() const {
  // x * 0 is 0 for a finite x and NaN for inf or NaN, so the sum is 0 exactly when every
  // entry of H (upper triangle) and of the rows is finite (a branch-free scan): zero_sum()
  // over contiguous runs (SSE lanes on x86, dot() with zeros in vldmia chunks on the M7).
  bool nan_bound = false;
  for (int i = 0; i < n_; ++i) nan_bound |= (lb_[i] != lb_[i]) | (ub_[i] != ub_[i]);
  if (nan_bound) return false;
  T bad = T(0);
  if (factor_ == Factor::kInputH) {  // else J_ holds the factorisation of an unchanged H
    for (int i = 0; i < n_; ++i) bad += kernels::zero_sum<kMaxVars>(J_ + i * kMaxVars + i, n_ - i);
  }
  for (int j = 0; j < m_; ++j) {
    bad += kernels::zero_sum<kMaxVars>(rows_ + row_off_[j], row_len_[j]);
    bad += row_clo_[j] * T(0) + row_chi_[j] * T(0);
  }
  return bad == T(0);
}

// NaN (not inf: infinite bounds are allowed) in the vectors.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::vectors_finite() const {
  for (int i = 0; i < n_; ++i) {
    if (!std::isfinite(g_[i]) || std::isnan(lb_[i]) || std::isnan(ub_[i])) return false;
  }
  for (int j = 0; j < m_; ++j) {
    if (std::isnan(lbA_[j]) || std::isnan(ubA_[j])) return false;
  }
  return true;
}

// Cholesky H + shift I = L L' in place: H is read from the upper triangle of J_ (and
// diag(H) kept in R_, free until the active set is built), L written to the lower triangle, so a
// failed attempt leaves H intact for a retry with a shift. (form_j() then makes J = L^-T, which
// overwrites H.) Returns false if a pivot is below singular_tol * max diag (H singular).
//
// L lower triangular, row-major so the inner products run along rows. H(i, j), i > j, is
// H(j, i) of the upper triangle: row j of J_, contiguous in i. Outside the envelope L is
// written as 0, so a sum over k may start below a row's first_ (the extra terms are 0).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::factorize(T shift) {
  const int n = n_;
  const T* hdiag = R_;
  T max_diag = T(0);
  for (int i = 0; i < n; ++i) {
    const T h = hdiag[i];
    if (h > max_diag) max_diag = h;
  }
  const T pivot_min = settings_.singular_tol * (max_diag > T(1) ? max_diag : T(1));
  // Envelope: first_[i] = first k <= i with H(k, i) != 0. L keeps it (L(i, k) = 0 for
  // k < first_[i]), so the dot products below start there: the NMPC's slacks, decoupled in
  // H (first_ = i), cost nothing in either triangle.
  for (int i = 0; i < n; ++i) {
    int k = 0;
    while (k < i && J_[k * kMaxVars + i] == T(0)) ++k;
    first_[i] = static_cast<int16_t>(k);
  }
  // Four columns j0..j0+3 at a time (left-looking, blocked): their 4 x 4 diagonal block, then
  // each group of four rows below, take the sums over the columns before j0 from dot4x4 (over
  // a multiple of four entries for the NMPC's dense inputs: no tail, no per-row reductions),
  // then the terms within the block by forward substitution with the diagonal block
  // (forward4x4). (One function: split into steps, GCC allocates its registers worse, about
  // 200 instructions more per RTI on the M7.)
  int j0 = 0;
  for (; j0 + 4 <= n; j0 += 4) {
    T* p0 = J_ + j0 * kMaxVars;  // pivot rows j0..j0+3
    T* p1 = p0 + kMaxVars;
    T* p2 = p1 + kMaxVars;
    T* p3 = p2 + kMaxVars;
    int fp = first_[j0];
    for (int c = 1; c < 4; ++c) fp = first_[j0 + c] < fp ? first_[j0 + c] : fp;
    T d[4][4];
    kernels::dot4x4<kMaxVars>(p0 + fp, p0 + fp, j0 - fp, d);
    T inv[4];
    for (int c = 0; c < 4; ++c) {
      T* lc = p0 + c * kMaxVars;
      T s = hdiag[j0 + c] + shift - d[c][c];
      for (int q = 0; q < c; ++q) s -= lc[j0 + q] * lc[j0 + q];
      if (!(s > pivot_min)) return false;
      const T l = std::sqrt(s);
      inv[c] = T(1) / l;
      lc[j0 + c] = l;
      for (int r = c + 1; r < 4; ++r) {
        T* lr = p0 + r * kMaxVars;
        T x = lc[j0 + r] - d[c][r];
        for (int q = 0; q < c; ++q) x -= lr[j0 + q] * lc[j0 + q];
        lr[j0 + c] = x * inv[c];
      }
    }
    // The diagonal block's entries below its diagonal: L(j0 + c, j0 + q), q < c.
    const T b10 = p1[j0], b20 = p2[j0], b21 = p2[j0 + 1];
    const T b30 = p3[j0], b31 = p3[j0 + 1], b32 = p3[j0 + 2];
    int i = j0 + 4;
    for (; i + 4 <= n; i += 4) {
      T* a0 = J_ + i * kMaxVars;
      int fa = first_[i];
      for (int r = 1; r < 4; ++r) fa = first_[i + r] < fa ? first_[i + r] : fa;
      if (fa >= j0 + 4) {  // the four rows start after this block (the NMPC's slacks)
        for (int r = 0; r < 4; ++r) {
          T* lr = a0 + r * kMaxVars;
          lr[j0] = lr[j0 + 1] = lr[j0 + 2] = lr[j0 + 3] = T(0);
        }
        continue;
      }
      const int f = fa > fp ? fa : fp;  // below f all four rows or all pivot rows are 0
      kernels::dot4x4<kMaxVars>(a0 + f, p0 + f, j0 - f, d);
      kernels::forward4x4<kMaxVars>(a0, j0, p0 + i, p1 + i, p2 + i, p3 + i, d, inv, b10, b20, b21,
                                    b30, b31, b32);
    }
    for (; i < n; ++i) {  // fewer than four rows left: one at a time
      T* li = J_ + i * kMaxVars;
      const int fi = first_[i];
      if (fi >= j0 + 4) {
        T* const lz = li + j0;  // from one pointer GCC stores the four as one SSE vector
        lz[0] = lz[1] = lz[2] = lz[3] = T(0);
        continue;
      }
      for (int c = 0; c < 4; ++c) {
        const int j = j0 + c;
        if (j < fi) {
          li[j] = T(0);
          continue;
        }
        const T* lj = p0 + c * kMaxVars;
        const int f = fi > first_[j] ? fi : first_[j];
        li[j] = (lj[i] - kernels::dot(li + f, lj + f, j - f)) * inv[c];
      }
    }
  }
  // The last n % 4 columns one at a time (rows four at a time where they share the range).
  for (int j = j0; j < n; ++j) {
    T* lj = J_ + j * kMaxVars;
    const int fj = first_[j];
    const T s = hdiag[j] + shift - kernels::dot(lj + fj, lj + fj, j - fj);
    if (!(s > pivot_min)) return false;
    const T ljj = std::sqrt(s);
    const T inv = T(1) / ljj;
    lj[j] = ljj;
    for (int i = j + 1; i < n; ++i) {
      T* li = J_ + i * kMaxVars;
      const int fi = first_[i];
      if (j < fi) {
        li[j] = T(0);
        continue;
      }
      if (fi <= fj && i + 3 < n && first_[i + 1] <= fj && first_[i + 2] <= fj &&
          first_[i + 3] <= fj) {
        // Four rows over the same range [fj, j) (the dense input block): lj read once.
        T* l1 = li + kMaxVars;
        T* l2 = l1 + kMaxVars;
        T* l3 = l2 + kMaxVars;
        T d[4];
        kernels::dot4(li + fj, l1 + fj, l2 + fj, l3 + fj, lj + fj, j - fj, d);
        li[j] = (lj[i] - d[0]) * inv;
        l1[j] = (lj[i + 1] - d[1]) * inv;
        l2[j] = (lj[i + 2] - d[2]) * inv;
        l3[j] = (lj[i + 3] - d[3]) * inv;
        i += 3;
        continue;
      }
      const int f = fi > fj ? fi : fj;
      li[j] = (lj[i] - kernels::dot(li + f, lj + f, j - f)) * inv;
    }
  }
  return true;
}

// J = L^-T from the Cholesky factor in J_'s lower triangle (factorize()), with J's columns in
// reverse order: J(v, c) = Linv(n-1-c, v), nonzero for c <= n-1-v (any column order gives
// J'HJ = I). Then J'e_v, the d of a bound on z_v, is zero beyond column n-1-v: bounds added
// from the last variable down (the NMPC's slacks, always at their bound 0, then late inputs)
// need few or no rotations. H is gone from here on.
//
// Column v of Linv solves L x = e_v by forward substitution, x_i = (delta_iv - L(i, v..i-1)
// x(v..i-1)) / L(i,i); it is row v of J (reversed). Four columns v0..v0+3 at a time, in the
// scratch vectors w_, zs_, r_, d_: each row of L is read once for the four (dot4) and the
// rows v0..v0+3 of L, which no later column needs, then take rows v0..v0+3 of J.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::form_j() {
  const int n = n_;
  T* const x[4] = {w_, zs_, r_, d_};
  for (int v0 = 0; v0 < n; v0 += 4) {
    const int b = n - v0 < 4 ? n - v0 : 4;  // columns in this block
    // The block's own rows: x_c(i) = 0 for i < v0 + c.
    for (int r = 0; r < b; ++r) {
      const int i = v0 + r;
      const T* li = J_ + i * kMaxVars;
      for (int c = 0; c < 4; ++c) {
        T s = c == r ? T(1) : T(0);
        for (int k = v0 + c; k < i; ++k) s -= li[k] * x[c][k];
        x[c][i] = c <= r ? s / li[i] : T(0);
      }
    }
    int i = v0 + b;
    // Four rows i..i+3 at a time: the sums over [f, i) for the 4 x 4 (row, column) pairs from
    // dot4x4p, then the terms within the four rows by forward substitution.
    // (Only with four rows below a full block: kMaxVars >= 8.)
    if constexpr (kMaxVars >= 8) {
      for (; i + 4 <= n; i += 4) {
        const T* l0 = J_ + i * kMaxVars;
        int f = first_[i];
        for (int r = 1; r < 4; ++r) f = first_[i + r] < f ? first_[i + r] : f;
        f = f > v0 ? f : v0;  // L(i + r, k) = 0 for k < f
        T dd[4][4];           // dd[c][r]: L(i + r, f..i-1) x_c(f..i-1)
        kernels::dot4x4p<kMaxVars>(l0 + f, x[0] + f, x[1] + f, x[2] + f, x[3] + f, i - f, dd);
        const T* l1 = l0 + kMaxVars;
        const T* l2 = l1 + kMaxVars;
        const T* l3 = l2 + kMaxVars;
        const T a00 = l0[i], a11 = l1[i + 1], a22 = l2[i + 2], a33 = l3[i + 3];
        const T a10 = l1[i], a20 = l2[i], a21 = l2[i + 1];
        const T a30 = l3[i], a31 = l3[i + 1], a32 = l3[i + 2];
        for (int c = 0; c < 4; ++c) {
          T* xc = x[c] + i;
          const T y0 = -dd[c][0] / a00;
          const T y1 = -(dd[c][1] + a10 * y0) / a11;
          const T y2 = -(dd[c][2] + a20 * y0 + a21 * y1) / a22;
          const T y3 = -(dd[c][3] + a30 * y0 + a31 * y1 + a32 * y2) / a33;
          xc[0] = y0;
          xc[1] = y1;
          xc[2] = y2;
          xc[3] = y3;
        }
      }
    }
    for (; i < n; ++i) {
      const T* li = J_ + i * kMaxVars;
      const int f = first_[i] > v0 ? first_[i] : v0;  // L(i, k) = 0 for k < first_[i]
      if (f >= i) {  // nothing of the block's columns reaches row i (the NMPC's slacks)
        x[0][i] = x[1][i] = x[2][i] = x[3][i] = T(0);
        continue;
      }
      T dd[4];
      kernels::dot4(x[0] + f, x[1] + f, x[2] + f, x[3] + f, li + f, i - f, dd);
      const T lii = li[i];
      x[0][i] = -dd[0] / lii;
      x[1][i] = -dd[1] / lii;
      x[2][i] = -dd[2] / lii;
      x[3][i] = -dd[3] / lii;
    }
    for (int c = 0; c < b; ++c) {
      const int v = v0 + c;
      T* row = J_ + v * kMaxVars;
      // row[col] = x_c(n-1-col) for col < n - v, reversed from the top of x_c: four entries
      // per pass, loads before stores (no aliasing between x_c and J), then the zeros.
      const T* src = x[c] + (n - 1);
      const int len = n - v;
      int col = 0;
      for (; col + 4 <= len; col += 4) {
        const T e0 = src[-col], e1 = src[-col - 1], e2 = src[-col - 2], e3 = src[-col - 3];
        row[col] = e0;
        row[col + 1] = e1;
        row[col + 2] = e2;
        row[col + 3] = e3;
      }
      for (; col < len; ++col) row[col] = src[-col];
      for (; col < n; ++col) row[col] = T(0);
    }
  }
  factor_ = Factor::kJ;
}

// Warm-start bounds for free: with J(v, c) = Linv(n-1-c, v), the bound on the variable at
// factorisation position p has d = J'e_v zero beyond column n-1-p, so if the k-th bound to be
// re-added sits at position n-1-k it needs no rotation at all. When the natural order would
// need many rotations (active bounds on early variables: the NMPC's first inputs), H is
// permuted symmetrically into that order here (the bounds in re-add order from the end, the
// other variables in natural order before them) and J's rows are permuted back after the
// factorisation (unpermute_rows). The warm-start set is already sorted (bounds first).
// Returns whether it permuted.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::permute_for_bounds(int prev_q) {
  const int n = n_;
  // The bounds in re-add order (state_ marks them; cleared again below).
  int nb = 0;
  long rotations = 0;  // rotations the natural order would need
  for (int k = 0; k < prev_q && act_id_[k] < n; ++k) {
    const int v = act_id_[k];
    if (state_[v] != 0 || !std::isfinite(bound_value(v, act_side_[k]))) continue;
    state_[v] = 1;
    const int r = (n - 1 - v) - nb;
    if (r > 0) rotations += r;
    perm_[n - 1 - nb] = static_cast<int16_t>(v);
    ++nb;
  }
  for (int v = n - 1; v >= 0; --v) {
    if (state_[v] != 0 || !is_equality(v) || !std::isfinite(lb_[v])) continue;
    state_[v] = 1;
    const int r = (n - 1 - v) - nb;
    if (r > 0) rotations += r;
    perm_[n - 1 - nb] = static_cast<int16_t>(v);
    ++nb;
  }
  // A rotation costs ~n multiply-adds on J (~12 instructions per row on the M7); the
  // permutation and moving J's rows back ~20 k instructions at n = 43 (measured on the M7):
  // about as much as n / 2 rotations.
  const bool worth = rotations > static_cast<long>(n / 2);
  if (worth) {
    int p = 0;
    for (int v = 0; v < n; ++v) {
      if (state_[v] == 0) perm_[p++] = static_cast<int16_t>(v);
    }
  }
  for (int v = 0; v < n; ++v) state_[v] = 0;
  if (!worth) return false;
  // The upper triangle of M(i, j) = H(perm_[i], perm_[j]), all factorize() reads: H's upper
  // triangle (diagonal included) packed by rows into R_ (free until the active set is built),
  // first_[v] (free until factorize()) = where row v starts in it minus v, so H(a, b), a <= b,
  // is R_[first_[a] + b]; then each entry of M gathered from there.
  {
    int off = 0;
    for (int v = 0; v < n; ++v) {
      first_[v] = static_cast<int16_t>(off - v);
      kernels::copy(R_ + off, J_ + v * kMaxVars + v, n - v);
      off += n - v;
    }
  }
  // perm_ is a few ascending runs (the free variables, the bounds in re-add order, the equal
  // bounds). Row i (variable a) takes, in its own run (j >= i), b > a: row a of H's upper
  // triangle; in each later run first the b < a (column a), then the b > a (row a): where the
  // run crosses a (sp_[r]) only moves forward from one row of a run to the next, so every
  // entry is moved without a comparison.
  int16_t rs[kNv + 1];  // run r: positions [rs[r], rs[r + 1])
  int16_t sp[kNv];      // run r: its first position whose variable is above the row's
  int nr = 0;
  for (int j = 0; j < n; ++j) {
    if (j == 0 || perm_[j] < perm_[j - 1]) rs[nr++] = static_cast<int16_t>(j);
  }
  rs[nr] = static_cast<int16_t>(n);
  int16_t col[kNv];  // col[j] + a: where H(perm_[j], a) is in R_ (for perm_[j] < a)
  for (int j = 0; j < n; ++j) col[j] = first_[perm_[j]];
  for (int r0 = 0; r0 < nr; ++r0) {
    for (int r = r0 + 1; r < nr; ++r) sp[r] = rs[r];
    const int end0 = rs[r0 + 1];
    for (int i = rs[r0]; i < end0; ++i) {
      T* mi = J_ + i * kMaxVars;
      const int a = perm_[i];
      const T* pa = R_ + first_[a];
      for (int j = i; j < end0; ++j) mi[j] = pa[perm_[j]];
      for (int r = r0 + 1; r < nr; ++r) {
        const int end = rs[r + 1];
        int split = sp[r];
        while (split < end && perm_[split] < a) ++split;
        sp[r] = static_cast<int16_t>(split);
        for (int j = rs[r]; j < split; ++j) mi[j] = R_[col[j] + a];
        for (int j = split; j < end; ++j) mi[j] = pa[perm_[j]];
      }
    }
  }
  return true;
}

// J's rows back to the variables' order: the row at position i belongs to variable perm_[i].
// "Pull" along the cycles (each row copied once, w_ holding a cycle's first row) with the
// inverse permutation in first_ (the envelope is not needed once J is formed).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::unpermute_rows() {
  const int n = n_;
  int16_t* const pos = first_;  // pos[v]: the position holding variable v's row
  for (int i = 0; i < n; ++i) pos[perm_[i]] = static_cast<int16_t>(i);
  for (int v0 = 0; v0 < n; ++v0) {
    if (state_[v0] != 0 || pos[v0] == v0) continue;
    kernels::copy(w_, J_ + v0 * kMaxVars, n);
    int v = v0;
    for (;;) {
      state_[v] = 1;
      const int src = pos[v];
      T* const rv = J_ + v * kMaxVars;
      // The row at position p is zero from column n - p on (form_j), and so is row v until it
      // is overwritten here: only the first n - min(p, v) entries need moving.
      const int len = n - (src < v ? src : v);
      if (src == v0) {
        kernels::copy(rv, w_, len);
        break;
      }
      kernels::copy(rv, J_ + src * kMaxVars, len);
      v = src;
    }
  }
  for (int v = 0; v < n; ++v) state_[v] = 0;
}

}  // namespace nmpcm::core
