// Portable reference forms of the vector kernels (kernels.hpp): plain loops in C++ that fix
// each kernel's arithmetic (which products are summed in which order). Every instruction-set
// form in kernels/sse.hpp and kernels/m7.hpp gives the same bits as the reference form its
// kernel names (tests/core/test_kernels.cpp on the host, tests/m7/target/test_kernels.cpp on
// the Cortex-M7). The detail:: helpers are the loops from entry k on with given partial sums,
// shared by the reference forms (k = 0, zero sums) and the M7 forms (after their asm blocks).
#pragma once

namespace nmpcm::core::kernels::ref {

namespace detail {

// dot's tail entries k..len-1 (added to s0) and its final sum.
template <typename T>
inline T dot_tail(const T* a, const T* b, int len, int k, T s0, T s1, T s2, T s3) {
  for (; k < len; ++k) s0 += a[k] * b[k];
  return (s0 + s1) + (s2 + s3);
}

template <typename T>
inline T dot_from(const T* a, const T* b, int len, int k, T s0, T s1, T s2, T s3) {
  for (; k + 4 <= len; k += 4) {
    s0 += a[k] * b[k];
    s1 += a[k + 1] * b[k + 1];
    s2 += a[k + 2] * b[k + 2];
    s3 += a[k + 3] * b[k + 3];
  }
  return dot_tail(a, b, len, k, s0, s1, s2, s3);
}

// dot4's tail entries k..len-1 and its final sums; s<r>[0..3]: the partial sums of row r.
template <typename T>
inline void dot4_tail(const T* a0, const T* a1, const T* a2, const T* a3, const T* b, int len,
                      int k, T s0[4], T s1[4], T s2[4], T s3[4], T out[4]) {
  for (; k < len; ++k) {
    const T bk = b[k];
    s0[0] += a0[k] * bk;
    s1[0] += a1[k] * bk;
    s2[0] += a2[k] * bk;
    s3[0] += a3[k] * bk;
  }
  out[0] = (s0[0] + s0[1]) + (s0[2] + s0[3]);
  out[1] = (s1[0] + s1[1]) + (s1[2] + s1[3]);
  out[2] = (s2[0] + s2[1]) + (s2[2] + s2[3]);
  out[3] = (s3[0] + s3[1]) + (s3[2] + s3[3]);
}

template <typename T>
inline void dot4_from(const T* a0, const T* a1, const T* a2, const T* a3, const T* b, int len,
                      int k, T s0[4], T s1[4], T s2[4], T s3[4], T out[4]) {
  for (; k + 4 <= len; k += 4) {
    const T b0 = b[k], b1 = b[k + 1], b2 = b[k + 2], b3 = b[k + 3];
    s0[0] += a0[k] * b0;
    s0[1] += a0[k + 1] * b1;
    s0[2] += a0[k + 2] * b2;
    s0[3] += a0[k + 3] * b3;
    s1[0] += a1[k] * b0;
    s1[1] += a1[k + 1] * b1;
    s1[2] += a1[k + 2] * b2;
    s1[3] += a1[k + 3] * b3;
    s2[0] += a2[k] * b0;
    s2[1] += a2[k + 1] * b1;
    s2[2] += a2[k + 2] * b2;
    s2[3] += a2[k + 3] * b3;
    s3[0] += a3[k] * b0;
    s3[1] += a3[k + 1] * b1;
    s3[2] += a3[k + 2] * b2;
    s3[3] += a3[k + 3] * b3;
  }
  dot4_tail(a0, a1, a2, a3, b, len, k, s0, s1, s2, s3, out);
}

// One pass of dot4x4p: rows a0..a3 against b0 (sums x) and b1 (sums y), one chain per entry.
template <typename T>
inline void dot4x2_from(const T* a0, const T* a1, const T* a2, const T* a3, const T* b0,
                        const T* b1, int len, int k, T x0, T x1, T x2, T x3, T y0, T y1, T y2, T y3,
                        T dx[4], T dy[4]) {
  for (; k < len; ++k) {
    const T u = b0[k], v = b1[k];
    x0 += a0[k] * u;
    y0 += a0[k] * v;
    x1 += a1[k] * u;
    y1 += a1[k] * v;
    x2 += a2[k] * u;
    y2 += a2[k] * v;
    x3 += a3[k] * u;
    y3 += a3[k] * v;
  }
  dx[0] = x0, dx[1] = x1, dx[2] = x2, dx[3] = x3;
  dy[0] = y0, dy[1] = y1, dy[2] = y2, dy[3] = y3;
}

}  // namespace detail

// a'b over len entries: four partial sums s_q over the entries k = q (mod 4) of the full
// 4-chunks, the tail added to s_0, result (s_0 + s_1) + (s_2 + s_3).
template <typename T>
inline T dot(const T* a, const T* b, int len) {
  return detail::dot_from(a, b, len, 0, T(0), T(0), T(0), T(0));
}

// out[r] = dot(a_r, b, len) for four rows, each with dot()'s arithmetic.
template <typename T>
inline void dot4(const T* a0, const T* a1, const T* a2, const T* a3, const T* b, int len,
                 T out[4]) {
  T s0[4] = {}, s1[4] = {}, s2[4] = {}, s3[4] = {};
  detail::dot4_from(a0, a1, a2, a3, b, len, 0, s0, s1, s2, s3, out);
}

// out[r] = a_r' b over len entries for the four rows a_r = a + r * kStride: one sum per row, in
// k order from 0 (the arithmetic of the plain loop s += a_r[k] * b[k]), continued from entry k
// with the partial sums out[0..3].
template <int kStride, typename T>
inline void dot4_chain(const T* a, const T* b, int len, T out[4], int k = 0) {
  T s0 = out[0], s1 = out[1], s2 = out[2], s3 = out[3];
  for (; k < len; ++k) {
    const T bk = b[k];
    s0 += a[k] * bk;
    s1 += a[kStride + k] * bk;
    s2 += a[2 * kStride + k] * bk;
    s3 += a[3 * kStride + k] * bk;
  }
  out[0] = s0;
  out[1] = s1;
  out[2] = s2;
  out[3] = s3;
}

// d[c][r] = a_r' b_c over len entries (0 when len <= 0), a_r = a + r * kStride: one sum per
// entry, in k order.
template <int kStride, typename T>
inline void dot4x4p(const T* a, const T* bc0, const T* bc1, const T* bc2, const T* bc3, int len,
                    T d[4][4]) {
  const T* a1 = a + kStride;
  const T* a2 = a1 + kStride;
  const T* a3 = a2 + kStride;
  const T z = T(0);
  detail::dot4x2_from(a, a1, a2, a3, bc0, bc1, len, 0, z, z, z, z, z, z, z, z, d[0], d[1]);
  detail::dot4x2_from(a, a1, a2, a3, bc2, bc3, len, 0, z, z, z, z, z, z, z, z, d[2], d[3]);
}

// dot4x4p's entries with the x86 float arithmetic (kernels/sse.hpp): four lane sums l_q over
// the entries k = q (mod 4) of the full 4-chunks, summed as (l_0 + l_2) + (l_1 + l_3), then
// the tail entries added in k order.
template <int kStride, typename T>
inline void dot4x4p_lanes(const T* a, const T* bc0, const T* bc1, const T* bc2, const T* bc3,
                          int len, T d[4][4]) {
  const T* const b[4] = {bc0, bc1, bc2, bc3};
  for (int c = 0; c < 4; ++c) {
    for (int r = 0; r < 4; ++r) {
      const T* ar = a + r * kStride;
      T l[4] = {T(0), T(0), T(0), T(0)};
      int k = 0;
      for (; k + 4 <= len; k += 4) {
        for (int q = 0; q < 4; ++q) l[q] += ar[k + q] * b[c][k + q];
      }
      T s = (l[0] + l[2]) + (l[1] + l[3]);
      for (; k < len; ++k) s += ar[k] * b[c][k];
      d[c][r] = s;
    }
  }
}

// dst[0..len) = src[0..len) (no overlap).
template <typename T>
inline void copy(T* dst, const T* src, int len) {
  for (int k = 0; k < len; ++k) dst[k] = src[k];
}

// w[k] += g[0] r0[k] + g[1] r1[k] + g[2] r2[k] + g[3] r3[k] for k < len, accumulated in that
// order (one chain per entry).
template <typename T>
inline void axpy4(T* w, const T* r0, const T* r1, const T* r2, const T* r3, const T g[4], int len,
                  int k = 0) {
  const T g0 = g[0], g1 = g[1], g2 = g[2], g3 = g[3];  // (w may alias g for the compiler)
  for (; k < len; ++k) {
    T a = w[k];
    a += g0 * r0[k];
    a += g1 * r1[k];
    a += g2 * r2[k];
    a += g3 * r3[k];
    w[k] = a;
  }
}

// The sum of a[k] * 0 over len entries (zeros: len or more zeros): 0 when all are finite, NaN
// otherwise; dot()'s arithmetic.
template <typename T>
inline T zero_sum(const T* a, const T* zeros, int len) {
  return dot(a, zeros, len);
}

// Four rows of a 4-column block of a lower-triangular factor by forward substitution, the
// rows as r = 0..3 and the columns c = 0..3:
//   x_c(r) = (h_c[r] - d[c][r] - sum_{q < c} x_q(r) b(c, q)) * inv[c],
// b<c><q> = b(c, q), written to out[r * kStride + c].
template <int kStride, typename T>
inline void forward4x4(T* out, const T* h0, const T* h1, const T* h2, const T* h3, const T d[4][4],
                       const T inv[4], T b10, T b20, T b21, T b30, T b31, T b32) {
  for (int r = 0; r < 4; ++r) {
    T* lr = out + r * kStride;
    const T x0 = (h0[r] - d[0][r]) * inv[0];
    const T x1 = (h1[r] - d[1][r] - x0 * b10) * inv[1];
    const T x2 = (h2[r] - d[2][r] - x0 * b20 - x1 * b21) * inv[2];
    const T x3 = (h3[r] - d[3][r] - x0 * b30 - x1 * b31 - x2 * b32) * inv[3];
    lr[0] = x0;
    lr[1] = x1;
    lr[2] = x2;
    lr[3] = x3;
  }
}

}  // namespace nmpcm::core::kernels::ref
