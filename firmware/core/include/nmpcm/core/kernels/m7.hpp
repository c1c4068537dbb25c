// Cortex-M7 forms of the vector kernels (kernels.hpp), float only: the reference forms'
// multiply-add chains (kernels/ref.hpp; vfma, as GCC contracts the portable loops there) with
// each 4- or 8-float chunk loaded by one vldmia (GCC emits one vldr per float). The chunks run
// in inline asm, the rest in the reference form's own loops, continued from the asm's sums.
// These are the kernels with unrolled asm, longer than the core's other functions.
#pragma once

#include "nmpcm/core/kernels/isa.hpp"
#include "nmpcm/core/kernels/ref.hpp"

#if NMPCM_KERNELS_M7_VLDM
namespace nmpcm::core::kernels::m7 {

// ref::dot, one vldmia per 4-float chunk of a and of b (the same vfma chains).
inline float dot(const float* a, const float* b, int len) {
  float s0 = 0.0f, s1 = 0.0f, s2 = 0.0f, s3 = 0.0f;
  int k = 0;
  int blocks = len >> 2;
  if (blocks > 0) {
    float acc[4];
    const float* pa = a;
    const float* pb = b;
    const int zero = 0;
    __asm__ volatile(
        "vmov s8, s9, %[z], %[z]\n\t"
        "vmov s10, s11, %[z], %[z]\n\t"
        "1:\n\t"
        "vldmia %[pa]!, {s0-s3}\n\t"
        "vldmia %[pb]!, {s4-s7}\n\t"
        "vfma.f32 s8, s0, s4\n\t"
        "vfma.f32 s9, s1, s5\n\t"
        "vfma.f32 s10, s2, s6\n\t"
        "vfma.f32 s11, s3, s7\n\t"
        "subs %[n], %[n], #1\n\t"
        "bne 1b\n\t"
        "vstmia %[acc], {s8-s11}\n\t"
        : [pa] "+r"(pa), [pb] "+r"(pb), [n] "+r"(blocks)
        : [acc] "r"(acc), [z] "r"(zero)
        : "cc", "memory", "s0", "s1", "s2", "s3", "s4", "s5", "s6", "s7", "s8", "s9", "s10", "s11");
    s0 = acc[0], s1 = acc[1], s2 = acc[2], s3 = acc[3];
    k = (len >> 2) << 2;
  }
  return ref::detail::dot_tail(a, b, len, k, s0, s1, s2, s3);  // the asm did the chunks
}

// ref::dot4: each 4-float chunk of b and of the rows comes in with one vldmia, 23
// instructions per chunk instead of ~43.
__attribute__((always_inline)) inline void dot4(const float* a0, const float* a1, const float* a2,
                                                const float* a3, const float* b, int len,
                                                float out[4]) {
  float s0[4] = {}, s1[4] = {}, s2[4] = {}, s3[4] = {};  // partial sums of row 0..3
  int k = 0;
  int blocks = len >> 2;
  if (blocks > 0) {
    float acc[16];
    const float* pb = b;
    const float* p0 = a0;
    const float* p1 = a1;
    const float* p2 = a2;
    const float* p3 = a3;
    const int zero = 0;
    __asm__ volatile(
        "vmov s16, s17, %[z], %[z]\n\t"
        "vmov s18, s19, %[z], %[z]\n\t"
        "vmov s20, s21, %[z], %[z]\n\t"
        "vmov s22, s23, %[z], %[z]\n\t"
        "vmov s24, s25, %[z], %[z]\n\t"
        "vmov s26, s27, %[z], %[z]\n\t"
        "vmov s28, s29, %[z], %[z]\n\t"
        "vmov s30, s31, %[z], %[z]\n\t"
        "1:\n\t"
        "vldmia %[pb]!, {s0-s3}\n\t"
        "vldmia %[p0]!, {s4-s7}\n\t"
        "vldmia %[p1]!, {s8-s11}\n\t"
        "vfma.f32 s16, s4, s0\n\t"
        "vfma.f32 s17, s5, s1\n\t"
        "vfma.f32 s18, s6, s2\n\t"
        "vfma.f32 s19, s7, s3\n\t"
        "vldmia %[p2]!, {s12-s15}\n\t"
        "vfma.f32 s20, s8, s0\n\t"
        "vfma.f32 s21, s9, s1\n\t"
        "vfma.f32 s22, s10, s2\n\t"
        "vfma.f32 s23, s11, s3\n\t"
        "vldmia %[p3]!, {s4-s7}\n\t"
        "vfma.f32 s24, s12, s0\n\t"
        "vfma.f32 s25, s13, s1\n\t"
        "vfma.f32 s26, s14, s2\n\t"
        "vfma.f32 s27, s15, s3\n\t"
        "vfma.f32 s28, s4, s0\n\t"
        "vfma.f32 s29, s5, s1\n\t"
        "vfma.f32 s30, s6, s2\n\t"
        "vfma.f32 s31, s7, s3\n\t"
        "subs %[n], %[n], #1\n\t"
        "bne 1b\n\t"
        "vstmia %[acc], {s16-s31}\n\t"
        :
        [pb] "+r"(pb), [p0] "+r"(p0), [p1] "+r"(p1), [p2] "+r"(p2), [p3] "+r"(p3), [n] "+r"(blocks)
        : [acc] "r"(acc), [z] "r"(zero)
        : "cc", "memory", "s0", "s1", "s2", "s3", "s4", "s5", "s6", "s7", "s8", "s9", "s10", "s11",
          "s12", "s13", "s14", "s15", "s16", "s17", "s18", "s19", "s20", "s21", "s22", "s23", "s24",
          "s25", "s26", "s27", "s28", "s29", "s30", "s31");
    for (int q = 0; q < 4; ++q) {
      s0[q] = acc[q];
      s1[q] = acc[4 + q];
      s2[q] = acc[8 + q];
      s3[q] = acc[12 + q];
    }
    k = (len >> 2) << 2;
  }
  ref::detail::dot4_tail(a0, a1, a2, a3, b, len, k, s0, s1, s2, s3, out);  // the asm did the chunks
}

// ref::dot4_chain (out zeroed first): per 4-float chunk one vldmia of b and of each row and
// the four products of each row on its own chain, 21 instructions per 16 multiply-adds.
template <int kStride>
__attribute__((always_inline)) inline void dot4_chain(const float* a, const float* b, int len,
                                                      float out[4]) {
  out[0] = out[1] = out[2] = out[3] = 0.0f;
  int blocks = len >> 2;
  if (blocks > 0) {
    const float* pb = b;
    const float* p0 = a;
    const float* p1 = a + kStride;
    const float* p2 = a + 2 * kStride;
    const float* p3 = a + 3 * kStride;
    const int zero = 0;
    __asm__ volatile(
        "vmov s16, s17, %[z], %[z]\n\t"
        "vmov s18, s19, %[z], %[z]\n\t"
        "1:\n\t"
        "vldmia %[pb]!, {s0-s3}\n\t"
        "vldmia %[p0]!, {s4-s7}\n\t"
        "vldmia %[p1]!, {s8-s11}\n\t"
        "vfma.f32 s16, s4, s0\n\t"
        "vfma.f32 s16, s5, s1\n\t"
        "vfma.f32 s16, s6, s2\n\t"
        "vfma.f32 s16, s7, s3\n\t"
        "vldmia %[p2]!, {s12-s15}\n\t"
        "vfma.f32 s17, s8, s0\n\t"
        "vfma.f32 s17, s9, s1\n\t"
        "vfma.f32 s17, s10, s2\n\t"
        "vfma.f32 s17, s11, s3\n\t"
        "vldmia %[p3]!, {s4-s7}\n\t"
        "vfma.f32 s18, s12, s0\n\t"
        "vfma.f32 s18, s13, s1\n\t"
        "vfma.f32 s18, s14, s2\n\t"
        "vfma.f32 s18, s15, s3\n\t"
        "vfma.f32 s19, s4, s0\n\t"
        "vfma.f32 s19, s5, s1\n\t"
        "vfma.f32 s19, s6, s2\n\t"
        "vfma.f32 s19, s7, s3\n\t"
        "subs %[n], %[n], #1\n\t"
        "bne 1b\n\t"
        "vstmia %[out], {s16-s19}\n\t"
        :
        [pb] "+r"(pb), [p0] "+r"(p0), [p1] "+r"(p1), [p2] "+r"(p2), [p3] "+r"(p3), [n] "+r"(blocks)
        : [out] "r"(out), [z] "r"(zero)
        : "cc", "memory", "s0", "s1", "s2", "s3", "s4", "s5", "s6", "s7", "s8", "s9", "s10", "s11",
          "s12", "s13", "s14", "s15", "s16", "s17", "s18", "s19");
  }
  ref::dot4_chain<kStride>(a, b, len, out, (len >> 2) << 2);  // the asm did the chunks
}

// ref::dot4x4p. Per pass an odd 4-float chunk, then 8-float chunks: per chunk one vldmia for
// each of b0, b1 and the four rows and 2 vfma per row and float (one chain per entry, in k
// order as the reference: the same sums as with 4-float chunks, fewer loads and branches).
template <int kStride>
__attribute__((always_inline)) inline void dot4x4p(const float* a, const float* bc0,
                                                   const float* bc1, const float* bc2,
                                                   const float* bc3, int len, float d[4][4]) {
  const float* a0 = a;
  const float* a1 = a + kStride;
  const float* a2 = a1 + kStride;
  const float* a3 = a2 + kStride;
  for (int c = 0; c < 4; c += 2) {
    const float* b0 = c == 0 ? bc0 : bc2;
    const float* b1 = c == 0 ? bc1 : bc3;
    float x0 = 0.0f, x1 = 0.0f, x2 = 0.0f, x3 = 0.0f;
    float y0 = 0.0f, y1 = 0.0f, y2 = 0.0f, y3 = 0.0f;
    int k = 0;
    int blocks = len >> 2;
    if (blocks > 0) {
      float* acc = d[c];  // d[c][0..3] then d[c + 1][0..3]
      const float* pb0 = b0;
      const float* pb1 = b1;
      const float* p0 = a0;
      const float* p1 = a1;
      const float* p2 = a2;
      const float* p3 = a3;
      int nb = blocks;
      const int zero = 0;
      __asm__ volatile(
          "vmov s24, s25, %[z], %[z]\n\t"
          "vmov s26, s27, %[z], %[z]\n\t"
          "vmov s28, s29, %[z], %[z]\n\t"
          "vmov s30, s31, %[z], %[z]\n\t"
          "lsrs %[n], %[n], #1\n\t"  // n = 8-float chunks, C = one 4-float chunk first
          "bcc 2f\n\t"
          "vldmia %[pb0]!, {s0-s3}\n\t"
          "vldmia %[pb1]!, {s8-s11}\n\t"
          "vldmia %[p0]!, {s16-s19}\n\t"
          "vfma.f32 s24, s16, s0\n\t"
          "vfma.f32 s28, s16, s8\n\t"
          "vfma.f32 s24, s17, s1\n\t"
          "vfma.f32 s28, s17, s9\n\t"
          "vfma.f32 s24, s18, s2\n\t"
          "vfma.f32 s28, s18, s10\n\t"
          "vfma.f32 s24, s19, s3\n\t"
          "vfma.f32 s28, s19, s11\n\t"
          "vldmia %[p1]!, {s16-s19}\n\t"
          "vfma.f32 s25, s16, s0\n\t"
          "vfma.f32 s29, s16, s8\n\t"
          "vfma.f32 s25, s17, s1\n\t"
          "vfma.f32 s29, s17, s9\n\t"
          "vfma.f32 s25, s18, s2\n\t"
          "vfma.f32 s29, s18, s10\n\t"
          "vfma.f32 s25, s19, s3\n\t"
          "vfma.f32 s29, s19, s11\n\t"
          "vldmia %[p2]!, {s16-s19}\n\t"
          "vfma.f32 s26, s16, s0\n\t"
          "vfma.f32 s30, s16, s8\n\t"
          "vfma.f32 s26, s17, s1\n\t"
          "vfma.f32 s30, s17, s9\n\t"
          "vfma.f32 s26, s18, s2\n\t"
          "vfma.f32 s30, s18, s10\n\t"
          "vfma.f32 s26, s19, s3\n\t"
          "vfma.f32 s30, s19, s11\n\t"
          "vldmia %[p3]!, {s16-s19}\n\t"
          "vfma.f32 s27, s16, s0\n\t"
          "vfma.f32 s31, s16, s8\n\t"
          "vfma.f32 s27, s17, s1\n\t"
          "vfma.f32 s31, s17, s9\n\t"
          "vfma.f32 s27, s18, s2\n\t"
          "vfma.f32 s31, s18, s10\n\t"
          "vfma.f32 s27, s19, s3\n\t"
          "vfma.f32 s31, s19, s11\n\t"
          "2:\n\t"
          "cmp %[n], #0\n\t"
          "beq 3f\n\t"
          "1:\n\t"
          "vldmia %[pb0]!, {s0-s7}\n\t"
          "vldmia %[pb1]!, {s8-s15}\n\t"
          "vldmia %[p0]!, {s16-s23}\n\t"
          "vfma.f32 s24, s16, s0\n\t"
          "vfma.f32 s28, s16, s8\n\t"
          "vfma.f32 s24, s17, s1\n\t"
          "vfma.f32 s28, s17, s9\n\t"
          "vfma.f32 s24, s18, s2\n\t"
          "vfma.f32 s28, s18, s10\n\t"
          "vfma.f32 s24, s19, s3\n\t"
          "vfma.f32 s28, s19, s11\n\t"
          "vfma.f32 s24, s20, s4\n\t"
          "vfma.f32 s28, s20, s12\n\t"
          "vfma.f32 s24, s21, s5\n\t"
          "vfma.f32 s28, s21, s13\n\t"
          "vfma.f32 s24, s22, s6\n\t"
          "vfma.f32 s28, s22, s14\n\t"
          "vfma.f32 s24, s23, s7\n\t"
          "vfma.f32 s28, s23, s15\n\t"
          "vldmia %[p1]!, {s16-s23}\n\t"
          "vfma.f32 s25, s16, s0\n\t"
          "vfma.f32 s29, s16, s8\n\t"
          "vfma.f32 s25, s17, s1\n\t"
          "vfma.f32 s29, s17, s9\n\t"
          "vfma.f32 s25, s18, s2\n\t"
          "vfma.f32 s29, s18, s10\n\t"
          "vfma.f32 s25, s19, s3\n\t"
          "vfma.f32 s29, s19, s11\n\t"
          "vfma.f32 s25, s20, s4\n\t"
          "vfma.f32 s29, s20, s12\n\t"
          "vfma.f32 s25, s21, s5\n\t"
          "vfma.f32 s29, s21, s13\n\t"
          "vfma.f32 s25, s22, s6\n\t"
          "vfma.f32 s29, s22, s14\n\t"
          "vfma.f32 s25, s23, s7\n\t"
          "vfma.f32 s29, s23, s15\n\t"
          "vldmia %[p2]!, {s16-s23}\n\t"
          "vfma.f32 s26, s16, s0\n\t"
          "vfma.f32 s30, s16, s8\n\t"
          "vfma.f32 s26, s17, s1\n\t"
          "vfma.f32 s30, s17, s9\n\t"
          "vfma.f32 s26, s18, s2\n\t"
          "vfma.f32 s30, s18, s10\n\t"
          "vfma.f32 s26, s19, s3\n\t"
          "vfma.f32 s30, s19, s11\n\t"
          "vfma.f32 s26, s20, s4\n\t"
          "vfma.f32 s30, s20, s12\n\t"
          "vfma.f32 s26, s21, s5\n\t"
          "vfma.f32 s30, s21, s13\n\t"
          "vfma.f32 s26, s22, s6\n\t"
          "vfma.f32 s30, s22, s14\n\t"
          "vfma.f32 s26, s23, s7\n\t"
          "vfma.f32 s30, s23, s15\n\t"
          "vldmia %[p3]!, {s16-s23}\n\t"
          "vfma.f32 s27, s16, s0\n\t"
          "vfma.f32 s31, s16, s8\n\t"
          "vfma.f32 s27, s17, s1\n\t"
          "vfma.f32 s31, s17, s9\n\t"
          "vfma.f32 s27, s18, s2\n\t"
          "vfma.f32 s31, s18, s10\n\t"
          "vfma.f32 s27, s19, s3\n\t"
          "vfma.f32 s31, s19, s11\n\t"
          "vfma.f32 s27, s20, s4\n\t"
          "vfma.f32 s31, s20, s12\n\t"
          "vfma.f32 s27, s21, s5\n\t"
          "vfma.f32 s31, s21, s13\n\t"
          "vfma.f32 s27, s22, s6\n\t"
          "vfma.f32 s31, s22, s14\n\t"
          "vfma.f32 s27, s23, s7\n\t"
          "vfma.f32 s31, s23, s15\n\t"
          "subs %[n], %[n], #1\n\t"
          "bne 1b\n\t"
          "3:\n\t"
          "vstmia %[acc], {s24-s31}\n\t"
          : [pb0] "+r"(pb0), [pb1] "+r"(pb1), [p0] "+r"(p0), [p1] "+r"(p1), [p2] "+r"(p2),
            [p3] "+r"(p3), [n] "+r"(nb)
          : [acc] "r"(acc), [z] "r"(zero)
          : "cc", "memory", "s0", "s1", "s2", "s3", "s4", "s5", "s6", "s7", "s8", "s9", "s10",
            "s11", "s12", "s13", "s14", "s15", "s16", "s17", "s18", "s19", "s20", "s21", "s22",
            "s23", "s24", "s25", "s26", "s27", "s28", "s29", "s30", "s31");
      k = (len >> 2) << 2;
      if (k == len) continue;
      x0 = acc[0], x1 = acc[1], x2 = acc[2], x3 = acc[3];
      y0 = acc[4], y1 = acc[5], y2 = acc[6], y3 = acc[7];
    }
    for (; k < len; ++k) {  // ref::detail::dot4x2_from's loop (here: fewer instructions)
      const float u = b0[k], v = b1[k];
      x0 += a0[k] * u;
      y0 += a0[k] * v;
      x1 += a1[k] * u;
      y1 += a1[k] * v;
      x2 += a2[k] * u;
      y2 += a2[k] * v;
      x3 += a3[k] * u;
      y3 += a3[k] * v;
    }
    d[c][0] = x0, d[c][1] = x1, d[c][2] = x2, d[c][3] = x3;
    d[c + 1][0] = y0, d[c + 1][1] = y1, d[c + 1][2] = y2, d[c + 1][3] = y3;
  }
}

// ref::copy, 8 floats per vldmia/vstmia pair (GCC copies one float per vldr/vstr pair).
inline void copy(float* dst, const float* src, int len) {
  int k = 0;
  int blocks = len >> 3;
  if (blocks > 0) {
    float* pd = dst;
    const float* ps = src;
    __asm__ volatile(
        "1:\n\t"
        "vldmia %[ps]!, {s0-s7}\n\t"
        "vstmia %[pd]!, {s0-s7}\n\t"
        "subs %[n], %[n], #1\n\t"
        "bne 1b\n\t"
        : [pd] "+r"(pd), [ps] "+r"(ps), [n] "+r"(blocks)
        :
        : "cc", "memory", "s0", "s1", "s2", "s3", "s4", "s5", "s6", "s7");
    k = (len >> 3) << 3;
  }
  for (; k < len; ++k) dst[k] = src[k];
}

// ref::axpy4: 4-float chunks with one vldmia per row and one vldmia/vstmia of w, 24
// instructions per 16 multiply-adds.
inline void axpy4(float* w, const float* r0, const float* r1, const float* r2, const float* r3,
                  const float g[4], int len) {
  int k = 0;
  int blocks = len >> 2;
  if (blocks > 0) {
    float* pw = w;
    const float* p0 = r0;
    const float* p1 = r1;
    const float* p2 = r2;
    const float* p3 = r3;
    __asm__ volatile(
        "vldmia %[g], {s24-s27}\n\t"
        "1:\n\t"
        "vldmia %[pw], {s4-s7}\n\t"
        "vldmia %[p0]!, {s8-s11}\n\t"
        "vldmia %[p1]!, {s12-s15}\n\t"
        "vfma.f32 s4, s8, s24\n\t"
        "vfma.f32 s5, s9, s24\n\t"
        "vfma.f32 s6, s10, s24\n\t"
        "vfma.f32 s7, s11, s24\n\t"
        "vldmia %[p2]!, {s16-s19}\n\t"
        "vfma.f32 s4, s12, s25\n\t"
        "vfma.f32 s5, s13, s25\n\t"
        "vfma.f32 s6, s14, s25\n\t"
        "vfma.f32 s7, s15, s25\n\t"
        "vldmia %[p3]!, {s8-s11}\n\t"
        "vfma.f32 s4, s16, s26\n\t"
        "vfma.f32 s5, s17, s26\n\t"
        "vfma.f32 s6, s18, s26\n\t"
        "vfma.f32 s7, s19, s26\n\t"
        "vfma.f32 s4, s8, s27\n\t"
        "vfma.f32 s5, s9, s27\n\t"
        "vfma.f32 s6, s10, s27\n\t"
        "vfma.f32 s7, s11, s27\n\t"
        "vstmia %[pw]!, {s4-s7}\n\t"
        "subs %[n], %[n], #1\n\t"
        "bne 1b\n\t"
        :
        [pw] "+r"(pw), [p0] "+r"(p0), [p1] "+r"(p1), [p2] "+r"(p2), [p3] "+r"(p3), [n] "+r"(blocks)
        : [g] "r"(g)
        : "cc", "memory", "s4", "s5", "s6", "s7", "s8", "s9", "s10", "s11", "s12", "s13", "s14",
          "s15", "s16", "s17", "s18", "s19", "s24", "s25", "s26", "s27");
    k = (len >> 2) << 2;
  }
  ref::axpy4(w, r0, r1, r2, r3, g, len, k);
}

// acc + the sum of p[k] * 0 over blocks chunks of 8 floats, one vldmia each.
inline float zero_sum8(const float* p, int blocks, float acc) {
  const float zr = 0.0f;
  __asm__ volatile(
      "1:\n\t"
      "vldmia %[p]!, {s0-s7}\n\t"
      "vfma.f32 %[acc], s0, %[zr]\n\t"
      "vfma.f32 %[acc], s1, %[zr]\n\t"
      "vfma.f32 %[acc], s2, %[zr]\n\t"
      "vfma.f32 %[acc], s3, %[zr]\n\t"
      "vfma.f32 %[acc], s4, %[zr]\n\t"
      "vfma.f32 %[acc], s5, %[zr]\n\t"
      "vfma.f32 %[acc], s6, %[zr]\n\t"
      "vfma.f32 %[acc], s7, %[zr]\n\t"
      "subs %[n], %[n], #1\n\t"
      "bne 1b\n\t"
      : [p] "+r"(p), [n] "+r"(blocks), [acc] "+t"(acc)
      : [zr] "t"(zr)
      : "cc", "memory", "s0", "s1", "s2", "s3", "s4", "s5", "s6", "s7");
  return acc;
}

// ref::zero_sum in its outcome (0 when all entries are finite, NaN otherwise; the sign of a
// zero may differ): 8 floats per vldmia, each times zero into one sum; for len >= 8 a tail
// is one more 8-float chunk ending at a + len (overlapping the last full one), shorter runs
// go to dot() with the zeros.
inline float zero_sum(const float* a, const float* zeros, int len) {
  if (len < 8) return dot(a, zeros, len);
  const float acc = zero_sum8(a, len >> 3, 0.0f);
  return (len & 7) != 0 ? zero_sum8(a + len - 8, 1, acc) : acc;
}

}  // namespace nmpcm::core::kernels::m7
#endif
