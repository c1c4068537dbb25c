// Vector kernels of the core: the one place for instruction-set-specific code. Each kernel
// here picks the form this build compiles (kernels/isa.hpp):
//   x86-64 (SSE2)             kernels/sse.hpp  float (dot also double)
//   Cortex-M7 (vldmia asm)    kernels/m7.hpp   float
//   anything else, double     kernels/ref.hpp  (the portable reference forms)
// and gives the same bits as the reference form named in its comment (kernels::ref::...), which
// tests/core/test_kernels.cpp (host) and tests/m7/target/test_kernels.cpp (Cortex-M7) check
// for every compiled form. Rows of a matrix are kStride entries apart (a template argument,
// so the address arithmetic is constant). Header-only, no heap, no state. The condensing's and
// the integrator's fixed-length vectors (Pack<T, n>, Lanes<T>) are in kernels/pack.hpp.
#pragma once

#include <type_traits>

#include "nmpcm/core/kernels/isa.hpp"
#include "nmpcm/core/kernels/m7.hpp"
#include "nmpcm/core/kernels/pack.hpp"
#include "nmpcm/core/kernels/ref.hpp"
#include "nmpcm/core/kernels/sse.hpp"

namespace nmpcm::core::kernels {

// True when dot4x4p() has the lane arithmetic of ref::dot4x4p_lanes (x86-64 float), false when
// it has ref::dot4x4p's (one sum per entry).
template <typename T>
constexpr bool kDot4x4Lanes = NMPCM_KERNELS_SSE&& std::is_same_v<T, float>;

// n zeros in read-only data (not RAM), the second operand of zero_sum().
template <typename T, int n>
struct Zeros {
  static constexpr T value[static_cast<unsigned>(n)] = {};
};

// a'b over len entries. ref::dot.
template <typename T>
inline T dot(const T* a, const T* b, int len) {
#if NMPCM_KERNELS_SSE
  if constexpr (std::is_same_v<T, float> || std::is_same_v<T, double>) {
    return sse::dot(a, b, len);
  }
#endif
#if NMPCM_KERNELS_M7_VLDM
  if constexpr (std::is_same_v<T, float>) return m7::dot(a, b, len);
#endif
  return ref::dot(a, b, len);
}

// out[r] = dot(a_r, b, len) for four rows (b loaded once per chunk). ref::dot4.
template <typename T>
NMPCM_M7_INLINE void dot4(const T* a0, const T* a1, const T* a2, const T* a3, const T* b, int len,
                          T out[4]) {
#if NMPCM_KERNELS_SSE
  if constexpr (std::is_same_v<T, float>) return sse::dot4(a0, a1, a2, a3, b, len, out);
#endif
#if NMPCM_KERNELS_M7_VLDM
  if constexpr (std::is_same_v<T, float>) return m7::dot4(a0, a1, a2, a3, b, len, out);
#endif
  ref::dot4(a0, a1, a2, a3, b, len, out);
}

// out[r] = a_r' b over len entries, one sum per row in k order (a plain loop's arithmetic),
// for the four rows a_r = a + r * kStride. ref::dot4_chain.
template <int kStride, typename T>
NMPCM_M7_INLINE void dot4_chain(const T* a, const T* b, int len, T out[4]) {
#if NMPCM_KERNELS_M7_VLDM
  if constexpr (std::is_same_v<T, float>) return m7::dot4_chain<kStride>(a, b, len, out);
#endif
  out[0] = out[1] = out[2] = out[3] = T(0);
  ref::dot4_chain<kStride>(a, b, len, out);
}

// d[c][r] = a_r' b_c over len entries (0 when len <= 0) for the four rows a_r = a + r * kStride
// and four vectors b_c anywhere. ref::dot4x4p_lanes where kDot4x4Lanes<T>, else ref::dot4x4p.
template <int kStride, typename T>
NMPCM_M7_INLINE void dot4x4p(const T* a, const T* bc0, const T* bc1, const T* bc2, const T* bc3,
                             int len, T d[4][4]) {
#if NMPCM_KERNELS_SSE
  if constexpr (std::is_same_v<T, float>)
    return sse::dot4x4p<kStride>(a, bc0, bc1, bc2, bc3, len, d);
#endif
#if NMPCM_KERNELS_M7_VLDM
  if constexpr (std::is_same_v<T, float>)
    return m7::dot4x4p<kStride>(a, bc0, bc1, bc2, bc3, len, d);
#endif
  ref::dot4x4p<kStride>(a, bc0, bc1, bc2, bc3, len, d);
}

// dot4x4p() with the four rows b_c = b + c * kStride (the Cholesky's 4 x 4 blocks). Not
// inlined on the M7: the Cholesky's two call sites as calls leave it more registers (N = 10:
// about 1 k instructions per RTI less than inline, paper and full-state layouts).
template <int kStride, typename T>
NMPCM_M7_CALL void dot4x4(const T* a, const T* b, int len, T d[4][4]) {
  dot4x4p<kStride>(a, b, b + kStride, b + 2 * kStride, b + 3 * kStride, len, d);
}

// dst[0..len) = src[0..len) (no overlap). ref::copy.
template <typename T>
inline void copy(T* dst, const T* src, int len) {
#if NMPCM_KERNELS_M7_VLDM
  if constexpr (std::is_same_v<T, float>) return m7::copy(dst, src, len);
#endif
  ref::copy(dst, src, len);
}

// w[k] += a x[k] for k < len (one form).
template <typename T>
inline void axpy(T* w, T a, const T* x, int len) {
  for (int k = 0; k < len; ++k) w[k] += a * x[k];
}

// w[k] += g[0] r0[k] + g[1] r1[k] + g[2] r2[k] + g[3] r3[k] for k < len. ref::axpy4.
template <typename T>
inline void axpy4(T* w, const T* r0, const T* r1, const T* r2, const T* r3, const T g[4], int len) {
#if NMPCM_KERNELS_M7_VLDM
  if constexpr (std::is_same_v<T, float>) return m7::axpy4(w, r0, r1, r2, r3, g, len);
#endif
  ref::axpy4(w, r0, r1, r2, r3, g, len);
}

// The sum of a[k] * 0 over len <= kMaxLen entries: 0 when all are finite, NaN otherwise (a
// branch-free finite scan). ref::zero_sum in its outcome (x86 float may give -0 for +0).
template <int kMaxLen, typename T>
inline T zero_sum(const T* a, int len) {
#if NMPCM_KERNELS_SSE
  if constexpr (std::is_same_v<T, float>) return sse::zero_sum(a, Zeros<T, kMaxLen>::value, len);
#endif
#if NMPCM_KERNELS_M7_VLDM
  if constexpr (std::is_same_v<T, float>) return m7::zero_sum(a, Zeros<T, kMaxLen>::value, len);
#endif
  return dot(a, Zeros<T, kMaxLen>::value, len);
}

// Four rows of a 4-column block of a lower-triangular factor by forward substitution (the
// Cholesky's rows below a diagonal block), written to columns col..col+3 of the four rows at
// rows. ref::forward4x4 with out = rows + col.
template <int kStride, typename T>
inline void forward4x4(T* rows, int col, const T* h0, const T* h1, const T* h2, const T* h3,
                       const T d[4][4], const T inv[4], T b10, T b20, T b21, T b30, T b31, T b32) {
#if NMPCM_KERNELS_SSE
  if constexpr (std::is_same_v<T, float>) {
    return sse::forward4x4<kStride>(rows, col, h0, h1, h2, h3, d, inv, b10, b20, b21, b30, b31,
                                    b32);
  }
#endif
  ref::forward4x4<kStride>(rows + col, h0, h1, h2, h3, d, inv, b10, b20, b21, b30, b31, b32);
}

// The last four unknowns i-3..i of an upper-triangular solve, in place in v: c_k[j] is the
// coefficient of unknown i-3+k in equation j (c3 the column of unknown i). neg: the four
// solutions negated, unknown i first (for the axpy4 that subtracts their columns). One form.
template <typename T>
inline void back4(T* v, int i, const T* c3, const T* c2, const T* c1, const T* c0, T neg[4]) {
  const T x3 = v[i] / c3[i];
  const T x2 = (v[i - 1] - c3[i - 1] * x3) / c2[i - 1];
  const T x1 = (v[i - 2] - c3[i - 2] * x3 - c2[i - 2] * x2) / c1[i - 2];
  const T x0 = (v[i - 3] - c3[i - 3] * x3 - c2[i - 3] * x2 - c1[i - 3] * x1) / c0[i - 3];
  v[i] = x3;
  v[i - 1] = x2;
  v[i - 2] = x1;
  v[i - 3] = x0;
  neg[0] = -x3;
  neg[1] = -x2;
  neg[2] = -x1;
  neg[3] = -x0;
}

// The plane rotation (c, s) on columns j and j + 1 of the n rows of m (row stride kStride):
// (m_j, m_j+1) <- (c m_j + s m_j+1, c m_j+1 - s m_j). One form.
template <int kStride, typename T>
inline void rotate_columns(T* m, int n, int j, T c, T s) {
  for (int i = 0; i < n; ++i) {
    T* row = m + i * kStride;
    const T t1 = row[j];
    const T t2 = row[j + 1];
    row[j] = c * t1 + s * t2;
    row[j + 1] = c * t2 - s * t1;
  }
}

// Whether add_active applies its rotations with rotate_columns_chain (the M7: fewer loads and
// stores, -34 k instructions on the full-state step's cold tick) or one rotate_columns pass
// each (x86-64: there the chain's four rows of carries cost more, +81 k on the paper step's
// cold tick under callgrind). Both give the same bits.
inline constexpr bool kRotationChain = NMPCM_KERNELS_M7_VLDM != 0;

namespace detail {

// One rotation of a chain on the entry x carried along it and the next entry t: the entry
// written (out) and the one carried on. Descending (pair t, x): rotate_columns' second column
// out, its first carried; ascending (pair x, t): its first out, its second carried.
template <bool kUp, typename T>
inline void chain_step(T c, T s, T x, T t, T* out, T* carry) {
  if constexpr (kUp) {
    *out = c * x + s * t;
    *carry = c * t - s * x;
  } else {
    *out = c * x - s * t;
    *carry = c * t + s * x;
  }
}

// The chain from column `from` to column `to` (one step towards it per rotation j, rotation j
// on columns j and j + d, d = +1 up or -1 down), on the n rows of m, four rows at a time.
template <int kStride, bool kUp, typename T>
inline void rotation_chain(T* m, int n, int from, int to, const T* c, const T* s, const bool* on) {
  constexpr int d = kUp ? 1 : -1;
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    T* r[4] = {m + i * kStride, m + (i + 1) * kStride, m + (i + 2) * kStride,
               m + (i + 3) * kStride};
    T x[4] = {r[0][from], r[1][from], r[2][from], r[3][from]};
    for (int j = from; j != to; j += d) {
      const T t[4] = {r[0][j + d], r[1][j + d], r[2][j + d], r[3][j + d]};
      if (on[j]) {
        const T cj = c[j], sj = s[j];
        for (int k = 0; k < 4; ++k) chain_step<kUp>(cj, sj, x[k], t[k], &r[k][j], &x[k]);
      } else {
        for (int k = 0; k < 4; ++k) {
          r[k][j] = x[k];
          x[k] = t[k];
        }
      }
    }
    for (int k = 0; k < 4; ++k) r[k][to] = x[k];
  }
  for (; i < n; ++i) {
    T* row = m + i * kStride;
    T x = row[from];
    for (int j = from; j != to; j += d) {
      const T t = row[j + d];
      if (on[j]) {
        chain_step<kUp>(c[j], s[j], x, t, &row[j], &x);
      } else {
        row[j] = x;
        x = t;
      }
    }
    row[to] = x;
  }
}

}  // namespace detail

// The chain of rotations (c[j], s[j]) on columns j - 1 and j for j = hi, hi - 1, ..., lo + 1
// in that order (those with on[j] false skipped), on the n rows of m: the same as
// rotate_columns(m, n, j - 1, c[j], s[j]) for each j in turn, with the same operations on
// every entry, row by row (four rows at a time): each entry is loaded and stored once and
// the entry passed on down the chain stays in a register.
template <int kStride, typename T>
inline void rotate_columns_chain(T* m, int n, int lo, int hi, const T* c, const T* s,
                                 const bool* on) {
  detail::rotation_chain<kStride, false>(m, n, hi, lo, c, s, on);
}

// The chain of rotations (c[l], s[l]) on columns l and l + 1 for l = lo, lo + 1, ..., hi - 1
// in that order (those with on[l] false skipped): the same as rotate_columns(m, n, l, c[l],
// s[l]) for each l in turn (drop_active's rotations on J), as rotate_columns_chain.
template <int kStride, typename T>
inline void rotate_columns_chain_up(T* m, int n, int lo, int hi, const T* c, const T* s,
                                    const bool* on) {
  detail::rotation_chain<kStride, true>(m, n, lo, hi, c, s, on);
}

}  // namespace nmpcm::core::kernels
