// The vector kernels (nmpcm/core/kernels.hpp): every form this host compiles (the dispatching
// kernels::, the SSE forms on x86-64) gives the same bits as the portable reference form its
// kernel names (kernels::ref::), for lengths 0..64, float and double, at every alignment of
// the operands (offsets 0..3 entries) and row strides that are not a multiple of four. The
// Cortex-M7 forms are checked the same way on the emulated target
// (tests/m7/target/test_kernels.cpp).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "nmpcm/core/kernels.hpp"

namespace nmpcm::core {
namespace {

namespace ref = kernels::ref;

constexpr int kMaxLen = 64;
constexpr int kStride = 67;  // rows of a matrix operand: odd, so the rows' alignments differ

template <typename T>
bool same_bits(T a, T b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}

// Values of mixed sign and magnitude (2^-12..2^12), so that summing in another order changes
// the rounded result (see SummationOrderIsVisibleInTheData).
template <typename T>
struct Data {
  std::vector<T> buf;
  explicit Data(uint32_t seed, size_t size = 8 * kStride + 8) : buf(size) {
    std::mt19937 gen(seed);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::uniform_int_distribution<int> e(-12, 12);
    for (T& v : buf) v = static_cast<T>(std::ldexp(u(gen), e(gen)));
  }
  T* at(int off) { return buf.data() + off; }
};

template <typename T>
class KernelsTest : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(KernelsTest, Scalars);

TYPED_TEST(KernelsTest, DotMatchesReferenceBitForBit) {
  using T = TypeParam;
  Data<T> a(1), b(2);
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      const T* x = a.at(off);
      const T* y = b.at((off * 3) % 4);
      const T want = ref::dot(x, y, len);
      EXPECT_TRUE(same_bits(kernels::dot(x, y, len), want)) << "len " << len << " off " << off;
#if NMPCM_KERNELS_SSE
      EXPECT_TRUE(same_bits(kernels::sse::dot(x, y, len), want)) << "len " << len;
#endif
    }
  }
}

TYPED_TEST(KernelsTest, Dot4MatchesReferenceAndFourDots) {
  using T = TypeParam;
  Data<T> a(3), b(4);
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      const T* r[4] = {a.at(off), a.at(off + kStride), a.at(off + 2 * kStride + 1),
                       a.at(off + 3 * kStride + 2)};
      const T* y = b.at(3 - off);
      T want[4], got[4];
      ref::dot4(r[0], r[1], r[2], r[3], y, len, want);
      kernels::dot4(r[0], r[1], r[2], r[3], y, len, got);
      for (int q = 0; q < 4; ++q) {
        EXPECT_TRUE(same_bits(got[q], want[q])) << "len " << len << " row " << q;
        EXPECT_TRUE(same_bits(want[q], ref::dot(r[q], y, len))) << "len " << len;
      }
#if NMPCM_KERNELS_SSE
      if constexpr (std::is_same_v<T, float>) {
        kernels::sse::dot4(r[0], r[1], r[2], r[3], y, len, got);
        for (int q = 0; q < 4; ++q) EXPECT_TRUE(same_bits(got[q], want[q])) << "len " << len;
      }
#endif
    }
  }
}

// want[c][r] from the reference form the dispatching kernel names for T.
template <typename T>
void dot4x4p_reference(const T* a, const T* const b[4], int len, T want[4][4]) {
  if constexpr (kernels::kDot4x4Lanes<T>) {
    ref::dot4x4p_lanes<kStride>(a, b[0], b[1], b[2], b[3], len, want);
  } else {
    ref::dot4x4p<kStride>(a, b[0], b[1], b[2], b[3], len, want);
  }
}

TYPED_TEST(KernelsTest, Dot4x4MatchesItsReferenceBitForBit) {
  using T = TypeParam;
  Data<T> a(5), b(6);
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      const T* x = a.at(off);
      const T* const bc[4] = {b.at(off), b.at(kStride + 3), b.at(2 * kStride + 2 - off / 2),
                              b.at(3 * kStride + 1)};
      T want[4][4], got[4][4];
      dot4x4p_reference(x, bc, len, want);
      kernels::dot4x4p<kStride>(x, bc[0], bc[1], bc[2], bc[3], len, got);
      for (int c = 0; c < 4; ++c) {
        for (int r = 0; r < 4; ++r) {
          EXPECT_TRUE(same_bits(got[c][r], want[c][r])) << "len " << len << " " << c << r;
        }
      }
      // dot4x4: the b_c are rows kStride apart.
      const T* const rows[4] = {b.at(off), b.at(off + kStride), b.at(off + 2 * kStride),
                                b.at(off + 3 * kStride)};
      dot4x4p_reference(x, rows, len, want);
      kernels::dot4x4<kStride>(x, rows[0], len, got);
      EXPECT_EQ(std::memcmp(got, want, sizeof got), 0) << "len " << len;
#if NMPCM_KERNELS_SSE
      if constexpr (std::is_same_v<T, float>) {
        ref::dot4x4p_lanes<kStride>(x, bc[0], bc[1], bc[2], bc[3], len, want);
        kernels::sse::dot4x4p<kStride>(x, bc[0], bc[1], bc[2], bc[3], len, got);
        EXPECT_EQ(std::memcmp(got, want, sizeof got), 0) << "len " << len;
      }
#endif
    }
  }
}

// The data tells summation orders apart: the two reference arithmetics of dot4x4p differ on
// it (so a form with the wrong order would fail the comparisons above).
TYPED_TEST(KernelsTest, SummationOrderIsVisibleInTheData) {
  using T = TypeParam;
  Data<T> a(5), b(6);
  int differ = 0;
  for (int len = 8; len <= kMaxLen; ++len) {
    const T* const bc[4] = {b.at(0), b.at(kStride), b.at(2 * kStride), b.at(3 * kStride)};
    T one[4][4], lanes[4][4];
    ref::dot4x4p<kStride>(a.at(0), bc[0], bc[1], bc[2], bc[3], len, one);
    ref::dot4x4p_lanes<kStride>(a.at(0), bc[0], bc[1], bc[2], bc[3], len, lanes);
    differ += std::memcmp(one, lanes, sizeof one) != 0;
  }
  EXPECT_GT(differ, (kMaxLen - 8) / 2);
}

TYPED_TEST(KernelsTest, CopyAndAxpy4MatchReferenceBitForBit) {
  using T = TypeParam;
  Data<T> a(7), w0(8);
  const T g[4] = {T(0.75), T(-1.5), T(0.1), T(3.0)};
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      std::vector<T> got(kMaxLen + 8, T(-7)), want(kMaxLen + 8, T(-7));
      kernels::copy(got.data() + off, a.at(3 - off), len);
      ref::copy(want.data() + off, a.at(3 - off), len);
      EXPECT_EQ(got, want) << "copy len " << len;  // also: nothing written beyond len
      for (int k = 0; k < kMaxLen + 8; ++k) got[size_t(k)] = want[size_t(k)] = *w0.at(k);
      const T* r0 = a.at(off);
      kernels::axpy4(got.data() + off, r0, r0 + kStride, r0 + 2 * kStride + 3, r0 + 3 * kStride + 1,
                     g, len);
      ref::axpy4(want.data() + off, r0, r0 + kStride, r0 + 2 * kStride + 3, r0 + 3 * kStride + 1, g,
                 len);
      EXPECT_EQ(std::memcmp(got.data(), want.data(), got.size() * sizeof(T)), 0)
          << "axpy4 len " << len;
    }
  }
}

// zero_sum is a flag: 0 for finite entries, NaN when one entry is inf or NaN. The x86 float
// form's overlapping tail may give -0 where the reference gives +0, so the outcome is compared.
TYPED_TEST(KernelsTest, ZeroSumFlagsExactlyTheNonFiniteEntries) {
  using T = TypeParam;
  const T bad[2] = {std::numeric_limits<T>::infinity(), std::numeric_limits<T>::quiet_NaN()};
  Data<T> a(9);
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      T* x = a.at(off);
      EXPECT_EQ(kernels::zero_sum<kMaxLen>(x, len), T(0)) << "len " << len;
      EXPECT_EQ(ref::zero_sum(x, kernels::Zeros<T, kMaxLen>::value, len), T(0));
      for (int k = 0; k < len; ++k) {
        const T keep = x[k];
        x[k] = bad[k % 2];
        EXPECT_TRUE(std::isnan(kernels::zero_sum<kMaxLen>(x, len))) << "len " << len << " " << k;
        EXPECT_TRUE(std::isnan(ref::zero_sum(x, kernels::Zeros<T, kMaxLen>::value, len)));
        x[k] = keep;
      }
    }
  }
}

TYPED_TEST(KernelsTest, Forward4x4MatchesReferenceBitForBit) {
  using T = TypeParam;
  Data<T> h(10), dd(11), out_data(12);
  for (int off = 0; off < 4; ++off) {
    T d[4][4];
    std::memcpy(d, dd.at(off), sizeof d);
    const T inv[4] = {T(1) / T(1.3), T(1) / T(0.7), T(1) / T(2.9), T(1) / T(1.1)};
    const T b10 = *h.at(40), b20 = *h.at(41), b21 = *h.at(42);
    const T b30 = *h.at(43), b31 = *h.at(44), b32 = *h.at(45);
    const T* hc[4] = {h.at(off), h.at(off + kStride), h.at(off + 2 * kStride + 1),
                      h.at(off + 3 * kStride + 2)};
    std::vector<T> got = out_data.buf, want = out_data.buf;
    kernels::forward4x4<kStride>(got.data(), off, hc[0], hc[1], hc[2], hc[3], d, inv, b10, b20, b21,
                                 b30, b31, b32);
    ref::forward4x4<kStride>(want.data() + off, hc[0], hc[1], hc[2], hc[3], d, inv, b10, b20, b21,
                             b30, b31, b32);
    EXPECT_EQ(std::memcmp(got.data(), want.data(), got.size() * sizeof(T)), 0) << "off " << off;
#if NMPCM_KERNELS_SSE
    if constexpr (std::is_same_v<T, float>) {
      got = out_data.buf;
      kernels::sse::forward4x4<kStride>(got.data(), off, hc[0], hc[1], hc[2], hc[3], d, inv, b10,
                                        b20, b21, b30, b31, b32);
      EXPECT_EQ(std::memcmp(got.data(), want.data(), got.size() * sizeof(T)), 0);
    }
#endif
  }
}

// The rotation chain (add_active's Givens rotations on J) against one rotate_columns pass per
// rotation, bit for bit: row counts that are and are not a multiple of four, chains of every
// length, some rotations skipped.
TYPED_TEST(KernelsTest, RotationChainMatchesOneRotationAtATimeBitForBit) {
  using T = TypeParam;
  Data<T> m(13), cs(14);
  for (int n = 1; n <= 7; ++n) {
    for (int lo = 0; lo < 6; ++lo) {
      for (int hi = lo + 1; hi < 12; ++hi) {
        T c[kMaxLen], s[kMaxLen];
        bool on[kMaxLen];
        for (int j = lo + 1; j <= hi; ++j) {
          const T a = *cs.at(2 * j), b = *cs.at(2 * j + 1);
          const T h = std::sqrt(a * a + b * b);
          c[j] = a / h;
          s[j] = b / h;
          on[j] = (j + n) % 5 != 0;
        }
        std::vector<T> got = m.buf, want = m.buf;
        kernels::rotate_columns_chain<kStride>(got.data(), n, lo, hi, c, s, on);
        for (int j = hi; j > lo; --j) {
          if (on[j]) kernels::rotate_columns<kStride>(want.data(), n, j - 1, c[j], s[j]);
        }
        EXPECT_EQ(std::memcmp(got.data(), want.data(), got.size() * sizeof(T)), 0)
            << "n " << n << " lo " << lo << " hi " << hi;
      }
    }
  }
}

// The ascending rotation chain (drop_active's Givens rotations on J) against one
// rotate_columns pass per rotation in ascending order, bit for bit, as above.
TYPED_TEST(KernelsTest, AscendingRotationChainMatchesOneRotationAtATimeBitForBit) {
  using T = TypeParam;
  Data<T> m(15), cs(16);
  for (int n = 1; n <= 7; ++n) {
    for (int lo = 0; lo < 6; ++lo) {
      for (int hi = lo + 1; hi < 12; ++hi) {
        T c[kMaxLen], s[kMaxLen];
        bool on[kMaxLen];
        for (int l = lo; l < hi; ++l) {
          const T a = *cs.at(2 * l), b = *cs.at(2 * l + 1);
          const T h = std::sqrt(a * a + b * b);
          c[l] = a / h;
          s[l] = b / h;
          on[l] = (l + n) % 5 != 0;
        }
        std::vector<T> got = m.buf, want = m.buf;
        kernels::rotate_columns_chain_up<kStride>(got.data(), n, lo, hi, c, s, on);
        for (int l = lo; l < hi; ++l) {
          if (on[l]) kernels::rotate_columns<kStride>(want.data(), n, l, c[l], s[l]);
        }
        EXPECT_EQ(std::memcmp(got.data(), want.data(), got.size() * sizeof(T)), 0)
            << "n " << n << " lo " << lo << " hi " << hi;
      }
    }
  }
}

// dot4_chain (the QP's primal direction) has the arithmetic of the plain loop, one sum per row
// in k order, for every length and alignment.
TYPED_TEST(KernelsTest, Dot4ChainMatchesThePlainLoopBitForBit) {
  using T = TypeParam;
  Data<T> a(17), b(18);
  for (int off = 0; off < 4; ++off) {
    for (int len = 0; len <= kMaxLen; ++len) {
      const T* rows = a.at(off);
      const T* y = b.at(3 - off);
      T got[4];
      kernels::dot4_chain<kStride>(rows, y, len, got);
      for (int r = 0; r < 4; ++r) {
        T want = T(0);
        for (int k = 0; k < len; ++k) want += rows[r * kStride + k] * y[k];
        EXPECT_TRUE(same_bits(got[r], want)) << "len " << len << " off " << off << " row " << r;
      }
    }
  }
}

}  // namespace
}  // namespace nmpcm::core
