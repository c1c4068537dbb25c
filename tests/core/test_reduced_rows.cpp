// The fast paths of detail/reduced_rows.hpp against their reference twins, bit for bit:
// random [A B] with the model's structural pattern on the row set (Pattern; every other
// entry random), random L, G, gaps, adjoints and steps, float and double, on both row sets
// (the quadrotor's reduced rows, the paper layout's, and all its rows, the full-state layout's). A
// fast path that reordered a sum, dropped a term that is not a structural zero, or read outside R
// fails here.
#include <gtest/gtest.h>

#include <cstring>

#include "core_test_util.hpp"
#include "nmpcm/core/detail/reduced_rows.hpp"
#include "nmpcm/core/quad_model.hpp"

namespace nmpcm::core {
namespace {

// A scalar and a row set.
template <typename Scalar, class RowSet>
struct Cfg {
  using T = Scalar;
  using Set = RowSet;
};
template <class P>
class ReducedRowsTest : public ::testing::Test {};
using Cfgs = ::testing::Types<Cfg<float, QuadModel<float>>, Cfg<double, QuadModel<double>>,
                              Cfg<float, QuadModel<float>::AllRows>,
                              Cfg<double, QuadModel<double>::AllRows>>;
TYPED_TEST_SUITE(ReducedRowsTest, Cfgs);

constexpr int kStride = 44;  // Nmpc<T, 10, 5>::kMaxVars

template <typename T>
bool same_bits(T a, T b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}

template <class P>
struct Case {
  using T = typename P::T;
  using Rows = detail::ReducedRows<T, QuadModel<T>, 5, kStride, typename P::Set>;
  static constexpr int nr = Rows::kNr, nx = Rows::kNx, nu = Rows::kNu, nw = Rows::kNw;
  static_assert(Rows::kSetOk, "the row set has the hooks");
  typename Rows::Pattern pat{};
  int rel[nr];
  T AB[nx * nw];
  T Ar[nr * nr], Br[nr * nu];
  T L[nr * nr];
  T Qh[nx], Rh[nu];
  T G[nr * nu];  // with G's pattern (gz)

  explicit Case(uint64_t seed) {
    test::Rng rng(seed);
    auto r = [&] { return T(rng.uniform(-1, 1)); };
    for (int i = 0; i < nr; ++i) rel[i] = Rows::row(i);
    for (T& v : AB) v = r();
    for (int i = 0; i < nr; ++i) {
      for (int j = 0; j < nr; ++j)
        if (!pat.nz[i][j]) AB[rel[i] * nw + rel[j]] = T(0);
      for (int a = 0; a < nu; ++a)
        if (!pat.bz[i][a]) AB[rel[i] * nw + nx + a] = T(0);
    }
    for (int i = 0; i < nr; ++i)
      for (int j = i; j < nr; ++j) L[i * nr + j] = L[j * nr + i] = r();
    for (T& v : Qh) v = r() + T(2);
    for (T& v : Rh) v = r() + T(2);
    for (int i = 0; i < nr; ++i)
      for (int a = 0; a < nu; ++a) G[i * nu + a] = pat.gz[i][a] ? r() : T(0);
    Rows::template gather_general<nr>(AB, rel, Ar, Br);
  }
};

TYPED_TEST(ReducedRowsTest, PatternHasStructuralZerosToSkip) {
  using C = Case<TypeParam>;
  const C c(1);
  int zeros = 0;
  for (int i = 0; i < C::nr; ++i)
    for (int j = 0; j < C::nr; ++j) zeros += c.pat.nz[i][j] ? 0 : 1;
  EXPECT_GT(zeros, 0);  // else the fast paths skip nothing and this suite proves little
}

TYPED_TEST(ReducedRowsTest, DiagBlockEqualsItsTwin) {
  using T = typename TypeParam::T;
  using C = Case<TypeParam>;
  using Rows = typename C::Rows;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const C c(seed);
    T ltb1[C::nr * C::nu], ltb2[C::nr * C::nu];
    T h1[C::nu * kStride] = {}, h2[C::nu * kStride] = {};
    Rows::diag_block_reduced(typename Rows::InPlaceAB{c.AB}, c.L, c.Rh, ltb1, h1);
    Rows::template diag_block_general<C::nr>(c.Br, c.L, c.Rh, ltb2, h2);
    for (int i = 0; i < C::nr * C::nu; ++i)
      ASSERT_TRUE(same_bits(ltb1[i], ltb2[i])) << seed << " " << i;
    for (int a = 0; a < C::nu; ++a)
      for (int b = a; b < C::nu; ++b)
        ASSERT_TRUE(same_bits(h1[a * kStride + b], h2[a * kStride + b])) << seed << " " << a << b;
  }
}

TYPED_TEST(ReducedRowsTest, LyapunovEqualsItsTwinInPlaceAndGathered) {
  using T = typename TypeParam::T;
  using C = Case<TypeParam>;
  using Rows = typename C::Rows;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const C c(seed);
    T L1[C::nr * C::nr], L2[C::nr * C::nr], L3[C::nr * C::nr], LA[C::nr * C::nr];
    std::memcpy(L1, c.L, sizeof L1);
    std::memcpy(L2, c.L, sizeof L2);
    std::memcpy(L3, c.L, sizeof L3);
    // In place only where a Pack of R is scalars (the Cortex-M7, double): what Nmpc runs.
    if constexpr (!Pack<T, C::nr>::kVectorized) {
      Rows::lyapunov_reduced(typename Rows::InPlaceAB{c.AB}, c.Qh, L1, LA);
    } else {
      std::memcpy(L1, L3, sizeof L1);
      Rows::template lyapunov_general<C::nr>(c.Ar, c.Qh, c.rel, L1, LA);
    }
    Rows::lyapunov_reduced(typename Rows::GatheredAB{c.Ar, c.Br}, c.Qh, L2, LA);
    Rows::template lyapunov_general<C::nr>(c.Ar, c.Qh, c.rel, L3, LA);
    for (int i = 0; i < C::nr * C::nr; ++i) {
      ASSERT_TRUE(same_bits(L1[i], L3[i])) << seed << " " << i;
      ASSERT_TRUE(same_bits(L2[i], L3[i])) << seed << " " << i;
    }
  }
}

TYPED_TEST(ReducedRowsTest, ForwardAndBlockEqualTheirTwins) {
  using T = typename TypeParam::T;
  using C = Case<TypeParam>;
  using Rows = typename C::Rows;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const C c(seed);
    T G1[C::nr * C::nu], G2[C::nr * C::nu];
    Rows::forward_reduced(c.AB, c.G, G1);
    Rows::template forward_general<C::nr>(c.AB, c.rel, c.G, G2);
    for (int i = 0; i < C::nr * C::nu; ++i)
      ASSERT_TRUE(same_bits(G1[i], G2[i])) << seed << " " << i;
    T ltb[C::nr * C::nu];
    test::Rng rng(seed + 100);
    for (T& v : ltb) v = T(rng.uniform(-1, 1));
    T h1[C::nu * kStride] = {}, h2[C::nu * kStride] = {};
    Rows::block_reduced(c.G, ltb, h1);
    Rows::template block_general<C::nr>(c.G, ltb, h2);
    for (int i = 0; i < C::nu * kStride; ++i)
      ASSERT_TRUE(same_bits(h1[i], h2[i])) << seed << " " << i;
  }
}

TYPED_TEST(ReducedRowsTest, PropagateAdjointAndStepEqualTheirTwins) {
  using T = typename TypeParam::T;
  using C = Case<TypeParam>;
  using Rows = typename C::Rows;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const C c(seed);
    test::Rng rng(seed + 200);
    T gap[C::nx], ek[C::nx], lam[C::nr], lam0[C::nr];
    for (T& v : gap) v = T(rng.uniform(-1, 1));
    for (T& v : ek) v = T(rng.uniform(-1, 1));
    for (T& v : lam) v = T(rng.uniform(-1, 1));
    for (T& v : lam0) v = T(rng.uniform(-1, 1));
    T en1[C::nx] = {}, en2[C::nx] = {};
    Rows::propagate_reduced(c.AB, gap, ek, en1);
    Rows::template propagate_general<C::nr>(c.AB, c.rel, gap, ek, en2);
    for (int i = 0; i < C::nr; ++i)
      ASSERT_TRUE(same_bits(en1[c.rel[i]], en2[c.rel[i]])) << seed << " " << i;
    T l1[C::nr], l2[C::nr];
    std::memcpy(l1, lam0, sizeof l1);
    std::memcpy(l2, lam0, sizeof l2);
    Rows::adjoint_reduced(c.AB, lam, l1);
    Rows::template adjoint_general<C::nr>(c.AB, c.rel, lam, l2);
    for (int i = 0; i < C::nr; ++i) ASSERT_TRUE(same_bits(l1[i], l2[i])) << seed << " " << i;
    T du[C::nu];
    for (T& v : du) v = T(rng.uniform(-1, 1));
    T dn1[C::nx] = {}, dn2[C::nx] = {};
    Rows::step_reduced(c.AB, gap, ek, du, dn1);
    Rows::template step_general<C::nr>(c.AB, c.rel, gap, ek, du, dn2);
    for (int i = 0; i < C::nr; ++i)
      ASSERT_TRUE(same_bits(dn1[c.rel[i]], dn2[c.rel[i]])) << seed << " " << i;
  }
}

}  // namespace
}  // namespace nmpcm::core
