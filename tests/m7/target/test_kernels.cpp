// The vector kernels on the Cortex-M7 (nmpcm/core/kernels.hpp): the vldmia / inline-asm forms
// (kernels::m7::) and the dispatching kernels:: give the same bits as the portable reference
// forms (kernels::ref::), compiled here with the same flags, for lengths 0..64 at every
// alignment of the operands (offsets 0..3 floats) and an odd row stride; double (portable
// there) through the dispatching kernels as well. The host test is tests/core/test_kernels.cpp.
#include <cmath>
#include <cstdint>
#include <cstring>

#include "nmpcm/core/kernels.hpp"
#include "target_test.hpp"

#if !NMPCM_KERNELS_M7_VLDM
#error "the Cortex-M7 image must compile the vldmia kernels (NMPCM_KERNELS_M7_VLDM)"
#endif

namespace {

namespace kernels = nmpcm::core::kernels;
namespace ref = nmpcm::core::kernels::ref;

constexpr int kMaxLen = 64;
constexpr int kStride = 67;  // odd: the rows' alignments differ
constexpr int kBuf = 4 * kStride + 8;

struct Lcg {
  uint32_t s;
  // Mixed signs and magnitudes (2^-8..2^7), so another summation order rounds differently.
  double next() {
    s = s * 1664525u + 1013904223u;
    const double u = static_cast<double>(s >> 8) / 8388608.0 - 1.0;
    return std::ldexp(u, static_cast<int>(s & 15u) - 8);
  }
};

template <typename T>
void fill(T* x, int n, uint32_t seed) {
  Lcg r{seed};
  for (int i = 0; i < n; ++i) x[i] = static_cast<T>(r.next());
}

template <typename T>
bool same(const T* a, const T* b, int n) {
  return std::memcmp(a, b, sizeof(T) * static_cast<unsigned>(n)) == 0;
}

float g_a[kBuf], g_b[kBuf], g_w[2][kMaxLen + 8];
double g_da[kBuf], g_db[kBuf];

// Mismatches of f(x, y, len) against ref::dot over every length and offset.
template <typename T, typename F>
int dot_mismatches(const T* a, const T* b, F f) {
  int bad = 0;
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      const T got = f(a + off, b + (off * 3) % 4, len);
      const T want = ref::dot(a + off, b + (off * 3) % 4, len);
      bad += !same(&got, &want, 1);
    }
  }
  return bad;
}

}  // namespace

NMPCM_TEST(Kernels, DotFormsMatchReferenceBitForBit) {
  fill(g_a, kBuf, 11u);
  fill(g_b, kBuf, 12u);
  fill(g_da, kBuf, 13u);
  fill(g_db, kBuf, 14u);
  NMPCM_EXPECT_EQ(dot_mismatches(g_a, g_b,
                                 [](const float* x, const float* y, int n) {
                                   return kernels::m7::dot(x, y, n);
                                 }),
                  0);
  NMPCM_EXPECT_EQ(
      dot_mismatches(g_a, g_b,
                     [](const float* x, const float* y, int n) { return kernels::dot(x, y, n); }),
      0);
  NMPCM_EXPECT_EQ(
      dot_mismatches(g_da, g_db,
                     [](const double* x, const double* y, int n) { return kernels::dot(x, y, n); }),
      0);
}

NMPCM_TEST(Kernels, Dot4FormsMatchReferenceBitForBit) {
  fill(g_a, kBuf, 21u);
  fill(g_b, kBuf, 22u);
  int bad = 0;
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      const float* r0 = g_a + off;
      const float* r1 = r0 + kStride;
      const float* r2 = r1 + kStride + 1;
      const float* r3 = r2 + kStride + 1;
      const float* y = g_b + 3 - off;
      float want[4], got[4], disp[4];
      ref::dot4(r0, r1, r2, r3, y, len, want);
      kernels::m7::dot4(r0, r1, r2, r3, y, len, got);
      kernels::dot4(r0, r1, r2, r3, y, len, disp);
      bad += !same(got, want, 4) + !same(disp, want, 4);
    }
  }
  NMPCM_EXPECT_EQ(bad, 0);
}

// dot4_chain: the asm and dispatching forms against ref::dot4_chain and against the plain
// loop (one sum per row in k order, the QP's primal direction before the kernel).
NMPCM_TEST(Kernels, Dot4ChainFormsMatchThePlainLoopBitForBit) {
  fill(g_a, kBuf, 25u);
  fill(g_b, kBuf, 26u);
  int bad = 0;
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      const float* rows = g_a + off;
      const float* y = g_b + 3 - off;
      float want[4] = {}, got[4], disp[4], loop[4];
      ref::dot4_chain<kStride>(rows, y, len, want);
      kernels::m7::dot4_chain<kStride>(rows, y, len, got);
      kernels::dot4_chain<kStride>(rows, y, len, disp);
      for (int r = 0; r < 4; ++r) {
        float s = 0.0f;
        for (int k = 0; k < len; ++k) s += rows[r * kStride + k] * y[k];
        loop[r] = s;
      }
      bad += !same(got, want, 4) + !same(disp, want, 4) + !same(loop, want, 4);
    }
  }
  NMPCM_EXPECT_EQ(bad, 0);
}

NMPCM_TEST(Kernels, Dot4x4FormsMatchReferenceBitForBit) {
  fill(g_a, kBuf, 31u);
  fill(g_b, kBuf, 32u);
  int bad = 0;
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      const float* a = g_a + off;
      const float* b0 = g_b + off;
      const float* b1 = g_b + kStride + 3;
      const float* b2 = g_b + 2 * kStride + 2 - off / 2;
      const float* b3 = g_b + 3 * kStride + 1;
      float want[4][4], got[4][4], disp[4][4];
      ref::dot4x4p<kStride>(a, b0, b1, b2, b3, len, want);
      kernels::m7::dot4x4p<kStride>(a, b0, b1, b2, b3, len, got);
      kernels::dot4x4p<kStride>(a, b0, b1, b2, b3, len, disp);
      bad += !same(&got[0][0], &want[0][0], 16) + !same(&disp[0][0], &want[0][0], 16);
    }
  }
  NMPCM_EXPECT_EQ(bad, 0);
}

// The data tells summation orders apart: the lane arithmetic of x86 float differs from the
// M7's one sum per entry on it, so a form summing in another order would fail above.
NMPCM_TEST(Kernels, SummationOrderIsVisibleInTheData) {
  fill(g_a, kBuf, 31u);
  fill(g_b, kBuf, 32u);
  int differ = 0;
  for (int len = 8; len <= kMaxLen; ++len) {
    float one[4][4], lanes[4][4];
    const float* b = g_b;
    ref::dot4x4p<kStride>(g_a, b, b + kStride, b + 2 * kStride, b + 3 * kStride, len, one);
    ref::dot4x4p_lanes<kStride>(g_a, b, b + kStride, b + 2 * kStride, b + 3 * kStride, len, lanes);
    differ += !same(&one[0][0], &lanes[0][0], 16);
  }
  NMPCM_EXPECT_TRUE(differ > (kMaxLen - 8) / 2);
}

NMPCM_TEST(Kernels, CopyAndAxpy4FormsMatchReferenceBitForBit) {
  fill(g_a, kBuf, 41u);
  const float g[4] = {0.75f, -1.5f, 0.1f, 3.0f};
  int bad = 0;
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      for (int form = 0; form < 2; ++form) {  // m7::, then the dispatching kernels::
        fill(g_w[0], kMaxLen + 8, 42u);
        fill(g_w[1], kMaxLen + 8, 42u);
        if (form == 0) {
          kernels::m7::copy(g_w[0] + off, g_a + 3 - off, len);
        } else {
          kernels::copy(g_w[0] + off, g_a + 3 - off, len);
        }
        ref::copy(g_w[1] + off, g_a + 3 - off, len);
        bad += !same(g_w[0], g_w[1], kMaxLen + 8);  // also: nothing written beyond len
        const float* r0 = g_a + off;
        const float* r1 = r0 + kStride;
        const float* r2 = r1 + kStride + 3;
        const float* r3 = r2 + kStride + 1;
        if (form == 0) {
          kernels::m7::axpy4(g_w[0] + off, r0, r1, r2, r3, g, len);
        } else {
          kernels::axpy4(g_w[0] + off, r0, r1, r2, r3, g, len);
        }
        ref::axpy4(g_w[1] + off, r0, r1, r2, r3, g, len);
        bad += !same(g_w[0], g_w[1], kMaxLen + 8);
      }
    }
  }
  NMPCM_EXPECT_EQ(bad, 0);
}

// zero_sum (dot with zeros on the M7): 0 for finite entries, NaN with one inf or NaN entry.
NMPCM_TEST(Kernels, ZeroSumFlagsExactlyTheNonFiniteEntries) {
  fill(g_a, kBuf, 51u);
  int bad = 0;
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      float* x = g_a + off;
      bad += !(kernels::zero_sum<kMaxLen>(x, len) == 0.0f);
      for (int k = 0; k < len; ++k) {
        const float keep = x[k];
        x[k] = (k % 2) != 0 ? NAN : INFINITY;
        bad += !std::isnan(kernels::zero_sum<kMaxLen>(x, len));
        x[k] = keep;
      }
    }
  }
  NMPCM_EXPECT_EQ(bad, 0);
}
