// x86-64 forms of the vector kernels (kernels.hpp), with GCC/clang vectors of 4 floats (or 2
// doubles). Each does the operations of the reference form its kernel names (kernels/ref.hpp)
// in the same order, the four partial sums being the lanes of one vector.
#pragma once

#include <cstring>

#include "nmpcm/core/kernels/isa.hpp"
#include "nmpcm/core/kernels/ref.hpp"

#if NMPCM_KERNELS_SSE
namespace nmpcm::core::kernels::sse {

// ref::dot.
inline float dot(const float* a, const float* b, int len) {
  V4 acc = {0.0f, 0.0f, 0.0f, 0.0f};
  int k = 0;
  for (; k + 4 <= len; k += 4) {
    V4 va, vb;
    std::memcpy(&va, a + k, sizeof va);
    std::memcpy(&vb, b + k, sizeof vb);
    acc += va * vb;
  }
  float s0 = acc[0];
  for (; k < len; ++k) s0 += a[k] * b[k];
  return (s0 + acc[1]) + (acc[2] + acc[3]);
}

// ref::dot.
inline double dot(const double* a, const double* b, int len) {
  V2 acc01 = {0.0, 0.0};
  V2 acc23 = {0.0, 0.0};
  int k = 0;
  for (; k + 4 <= len; k += 4) {
    V2 va, vb, vc, vd;
    std::memcpy(&va, a + k, sizeof va);
    std::memcpy(&vb, b + k, sizeof vb);
    std::memcpy(&vc, a + k + 2, sizeof vc);
    std::memcpy(&vd, b + k + 2, sizeof vd);
    acc01 += va * vb;
    acc23 += vc * vd;
  }
  double s0 = acc01[0];
  for (; k < len; ++k) s0 += a[k] * b[k];
  return (s0 + acc01[1]) + (acc23[0] + acc23[1]);
}

// ref::dot4.
inline void dot4(const float* a0, const float* a1, const float* a2, const float* a3, const float* b,
                 int len, float out[4]) {
  V4 c0 = {0.0f, 0.0f, 0.0f, 0.0f};
  V4 c1 = c0, c2 = c0, c3 = c0;
  int k = 0;
  for (; k + 4 <= len; k += 4) {
    V4 vb, v0, v1, v2, v3;
    std::memcpy(&vb, b + k, sizeof vb);
    std::memcpy(&v0, a0 + k, sizeof v0);
    std::memcpy(&v1, a1 + k, sizeof v1);
    std::memcpy(&v2, a2 + k, sizeof v2);
    std::memcpy(&v3, a3 + k, sizeof v3);
    c0 += v0 * vb;
    c1 += v1 * vb;
    c2 += v2 * vb;
    c3 += v3 * vb;
  }
  float s0 = c0[0], s1 = c1[0], s2 = c2[0], s3 = c3[0];
  for (; k < len; ++k) {
    s0 += a0[k] * b[k];
    s1 += a1[k] * b[k];
    s2 += a2[k] * b[k];
    s3 += a3[k] * b[k];
  }
  out[0] = (s0 + c0[1]) + (c0[2] + c0[3]);
  out[1] = (s1 + c1[1]) + (c1[2] + c1[3]);
  out[2] = (s2 + c2[1]) + (c2[2] + c2[3]);
  out[3] = (s3 + c3[1]) + (c3[2] + c3[3]);
}

// Lane sums of four vectors into one (a 4 x 4 transpose folded into the adds): lane r is
// (p_r[0] + p_r[2]) + (p_r[1] + p_r[3]).
inline V4 hsum4(V4 p0, V4 p1, V4 p2, V4 p3) {
  const V4 u =
      NMPCM_KERNELS_SHUFFLE(p0, p1, 0, 4, 1, 5) + NMPCM_KERNELS_SHUFFLE(p0, p1, 2, 6, 3, 7);
  const V4 w =
      NMPCM_KERNELS_SHUFFLE(p2, p3, 0, 4, 1, 5) + NMPCM_KERNELS_SHUFFLE(p2, p3, 2, 6, 3, 7);
  return NMPCM_KERNELS_SHUFFLE(u, w, 0, 1, 4, 5) + NMPCM_KERNELS_SHUFFLE(u, w, 2, 3, 6, 7);
}

// ref::dot4x4p_lanes: two passes of the four rows against two b_c, each row chunk loaded once
// per pass.
template <int kStride>
inline void dot4x4p(const float* a, const float* bc0, const float* bc1, const float* bc2,
                    const float* bc3, int len, float d[4][4]) {
  const float* a0 = a;
  const float* a1 = a + kStride;
  const float* a2 = a1 + kStride;
  const float* a3 = a2 + kStride;
  for (int c = 0; c < 4; c += 2) {
    const float* b0 = c == 0 ? bc0 : bc2;
    const float* b1 = c == 0 ? bc1 : bc3;
    const V4 zero = {0.0f, 0.0f, 0.0f, 0.0f};
    V4 x0 = zero, x1 = zero, x2 = zero, x3 = zero;  // rows 0..3 against b0
    V4 y0 = zero, y1 = zero, y2 = zero, y3 = zero;  // rows 0..3 against b1
    int k = 0;
    for (; k + 4 <= len; k += 4) {
      V4 vb0, vb1, v;
      std::memcpy(&vb0, b0 + k, sizeof vb0);
      std::memcpy(&vb1, b1 + k, sizeof vb1);
      std::memcpy(&v, a0 + k, sizeof v);
      x0 += v * vb0;
      y0 += v * vb1;
      std::memcpy(&v, a1 + k, sizeof v);
      x1 += v * vb0;
      y1 += v * vb1;
      std::memcpy(&v, a2 + k, sizeof v);
      x2 += v * vb0;
      y2 += v * vb1;
      std::memcpy(&v, a3 + k, sizeof v);
      x3 += v * vb0;
      y3 += v * vb1;
    }
    V4 sx = hsum4(x0, x1, x2, x3);
    V4 sy = hsum4(y0, y1, y2, y3);
    for (; k < len; ++k) {
      const V4 ak = {a0[k], a1[k], a2[k], a3[k]};
      sx += ak * b0[k];
      sy += ak * b1[k];
    }
    std::memcpy(d[c], &sx, sizeof sx);
    std::memcpy(d[c + 1], &sy, sizeof sy);
  }
}

// ref::zero_sum in its outcome (0 when all entries are finite, NaN otherwise; the sign of a
// zero may differ): for len >= 4 the tail is one more 4-float chunk ending at a + len
// (overlapping the last full one) instead of a scalar loop.
inline float zero_sum(const float* a, const float* zeros, int len) {
  if (len >= 4) {
    const V4 zero = {0.0f, 0.0f, 0.0f, 0.0f};
    V4 v;
    std::memcpy(&v, a + len - 4, sizeof v);
    V4 acc = v * zero;
    for (int k = 0; k + 4 <= len; k += 4) {
      std::memcpy(&v, a + k, sizeof v);
      acc += v * zero;
    }
    return (acc[0] + acc[1]) + (acc[2] + acc[3]);
  }
  return dot(a, zeros, len);
}

// ref::forward4x4 with out = rows + col, the four rows as the lanes (the same operations per
// entry), then transposed into the rows. The stores address rows + r * kStride + col, as
// factorize()'s row pointers do: from one pointer rows + col GCC picks other induction
// variables there and spills around its dot4x4 loop (about 6 400 instructions more per
// 84-variable factorisation, 1 300 per RTI of scripts/bench_callgrind.sh 10 5 200 float).
template <int kStride>
inline void forward4x4(float* rows, int col, const float* h0p, const float* h1p, const float* h2p,
                       const float* h3p, const float d[4][4], const float inv[4], float b10,
                       float b20, float b21, float b30, float b31, float b32) {
  V4 h0, h1, h2, h3, e0, e1, e2, e3;
  std::memcpy(&h0, h0p, sizeof h0);
  std::memcpy(&h1, h1p, sizeof h1);
  std::memcpy(&h2, h2p, sizeof h2);
  std::memcpy(&h3, h3p, sizeof h3);
  std::memcpy(&e0, d[0], sizeof e0);
  std::memcpy(&e1, d[1], sizeof e1);
  std::memcpy(&e2, d[2], sizeof e2);
  std::memcpy(&e3, d[3], sizeof e3);
  const V4 x0 = (h0 - e0) * inv[0];
  const V4 x1 = (h1 - e1 - x0 * b10) * inv[1];
  const V4 x2 = (h2 - e2 - x0 * b20 - x1 * b21) * inv[2];
  const V4 x3 = (h3 - e3 - x0 * b30 - x1 * b31 - x2 * b32) * inv[3];
  const V4 t0 = NMPCM_KERNELS_SHUFFLE(x0, x1, 0, 4, 1, 5);
  const V4 t1 = NMPCM_KERNELS_SHUFFLE(x0, x1, 2, 6, 3, 7);
  const V4 t2 = NMPCM_KERNELS_SHUFFLE(x2, x3, 0, 4, 1, 5);
  const V4 t3 = NMPCM_KERNELS_SHUFFLE(x2, x3, 2, 6, 3, 7);
  const V4 r0 = NMPCM_KERNELS_SHUFFLE(t0, t2, 0, 1, 4, 5);
  const V4 r1 = NMPCM_KERNELS_SHUFFLE(t0, t2, 2, 3, 6, 7);
  const V4 r2 = NMPCM_KERNELS_SHUFFLE(t1, t3, 0, 1, 4, 5);
  const V4 r3 = NMPCM_KERNELS_SHUFFLE(t1, t3, 2, 3, 6, 7);
  std::memcpy(rows + 3 * kStride + col, &r3, sizeof r3);
  std::memcpy(rows + 2 * kStride + col, &r2, sizeof r2);
  std::memcpy(rows + kStride + col, &r1, sizeof r1);
  std::memcpy(rows + col, &r0, sizeof r0);
}

}  // namespace nmpcm::core::kernels::sse
#endif
