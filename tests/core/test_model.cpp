// QuadModel Jacobians and the RK4 sensitivities against central finite differences, in
// double and float; f_sens (sparsity exploited) against the dense product.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "core_test_util.hpp"
#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/model.hpp"
#include "nmpcm/core/quad_model.hpp"

namespace nmpcm::core {
namespace {

using test::Rng;
constexpr int kNx = QuadModel<double>::kNx;
constexpr int kNu = QuadModel<double>::kNu;
constexpr int kNw = kNx + kNu;

template <typename T>
void random_point(Rng* rng, T x[kNx], T u[kNu]) {
  for (int i = 0; i < 3; ++i) x[i] = T(rng->uniform(-5, 5));
  for (int i = 3; i < 6; ++i) x[i] = T(rng->uniform(-0.8, 0.8));
  for (int i = 6; i < 9; ++i) x[i] = T(rng->uniform(-3, 3));
  for (int i = 9; i < 12; ++i) x[i] = T(rng->uniform(-2, 2));
  u[0] = T(rng->uniform(17.5, 25));
  for (int i = 1; i < 4; ++i) u[i] = T(rng->uniform(-0.1, 0.1));
}

template <typename T>
class ModelTest : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(ModelTest, Scalars);

// Finite-difference step and tolerance per precision: central differences have error
// O(h^2) + O(eps/h).
template <typename T>
constexpr T fd_step() {
  return sizeof(T) <= 4 ? T(3e-3) : T(1e-6);
}
template <typename T>
constexpr double fd_tol() {
  return sizeof(T) <= 4 ? 2e-2 : 1e-7;
}

TYPED_TEST(ModelTest, JacobiansMatchCentralDifferences) {
  using T = TypeParam;
  const QuadModel<T> m;
  Rng rng(1);
  for (int trial = 0; trial < 20; ++trial) {
    T x[kNx], u[kNu];
    random_point(&rng, x, u);
    T A[kNx * kNx], B[kNx * kNu];
    m.jacobians(x, u, A, B);
    const T h = fd_step<T>();
    for (int c = 0; c < kNw; ++c) {
      T xp[kNx], xm[kNx], up[kNu], um[kNu];
      std::copy(x, x + kNx, xp);
      std::copy(x, x + kNx, xm);
      std::copy(u, u + kNu, up);
      std::copy(u, u + kNu, um);
      if (c < kNx) {
        xp[c] += h;
        xm[c] -= h;
      } else {
        up[c - kNx] += h;
        um[c - kNx] -= h;
      }
      T fp[kNx], fm[kNx];
      m.f(xp, up, fp);
      m.f(xm, um, fm);
      for (int r = 0; r < kNx; ++r) {
        const double fd = (double(fp[r]) - double(fm[r])) / (2.0 * double(h));
        const double an = c < kNx ? double(A[r * kNx + c]) : double(B[r * kNu + c - kNx]);
        EXPECT_NEAR(an, fd, fd_tol<T>() * (1 + std::fabs(fd))) << "row " << r << " col " << c;
      }
    }
  }
}

TYPED_TEST(ModelTest, SparseSensitivityProductMatchesDense) {
  using T = TypeParam;
  const QuadModel<T> m;
  Rng rng(2);
  for (int trial = 0; trial < 10; ++trial) {
    T x[kNx], u[kNu], S[kNx * kNw];
    random_point(&rng, x, u);
    for (int i = 0; i < kNx * kNw; ++i) S[i] = T(rng.uniform(-1, 1));
    T xd1[kNx], xd2[kNx], dS1[kNx * kNw], dS2[kNx * kNw];
    m.f_sens(x, u, S, xd1, dS1);
    dense_f_sens(m, x, u, S, xd2, dS2);
    for (int i = 0; i < kNx; ++i) EXPECT_NEAR(double(xd1[i]), double(xd2[i]), 1e-5);
    for (int i = 0; i < kNx * kNw; ++i)
      EXPECT_NEAR(double(dS1[i]), double(dS2[i]), test::tol<T>() * (1 + std::fabs(double(dS2[i]))));
  }
}

// f_sens_structured (what Rk4 uses) equals f_sens for every S with the sensitivity structure,
// and that structure is closed: one RK4 interval from [I 0] stays inside it.
TYPED_TEST(ModelTest, StructuredSensitivityMatchesGeneralOnSensitivityStructure) {
  using T = TypeParam;
  const QuadModel<T> m;
  Rng rng(3);
  // Structurally nonzero columns per row block (positions, angles, velocities, rates).
  auto may_be_nonzero = [](int r, int c) {
    const bool ang_col = c >= kPhi && c <= kPsi;
    const bool rate_col = c >= kPhiDot && c <= kPsiDot;
    const bool torque_col = c >= kNx + kU2;
    if (r >= kPhiDot) return rate_col || torque_col;
    if (r >= kPhi && r <= kPsi) return ang_col || rate_col || torque_col;
    if (r >= kVx && r <= kVz) return c >= kPhi && !(c >= kX && c <= kZ);
    return true;
  };
  for (int trial = 0; trial < 10; ++trial) {
    T x[kNx], u[kNu], S[kNx * kNw];
    random_point(&rng, x, u);
    for (int r = 0; r < kNx; ++r)
      for (int c = 0; c < kNw; ++c)
        S[r * kNw + c] = may_be_nonzero(r, c) ? T(rng.uniform(-1, 1)) : T(0);
    T xd1[kNx], xd2[kNx], dS1[kNx * kNw], dS2[kNx * kNw];
    m.f_sens_structured(x, u, S, xd1, dS1);
    m.f_sens(x, u, S, xd2, dS2);
    for (int i = 0; i < kNx; ++i) EXPECT_EQ(xd1[i], xd2[i]);
    for (int i = 0; i < kNx * kNw; ++i)
      EXPECT_NEAR(double(dS1[i]), double(dS2[i]), 1e-12 * (1 + std::fabs(double(dS2[i])))) << i;
  }
  T x[kNx], u[kNu], xn[kNx], AB[kNx * kNw];
  random_point(&rng, x, u);
  Rk4<QuadModel<T>, 5>::integrate_sens(m, x, u, T(0.02), xn, AB);
  for (int r = 0; r < kNx; ++r) {
    for (int c = 0; c < kNw; ++c) {
      if (!may_be_nonzero(r, c) && r != c) {
        EXPECT_EQ(AB[r * kNw + c], T(0)) << r << "," << c;
      }
    }
  }
}

// The compact path of Rk4 (closed-form position/velocity columns, the rest integrated) and the
// second-order path integrate_sens() takes for the quadrotor (q' = v, stage values of the
// angle and rate rows only) give the states and sensitivities of the full 16-column
// integration in the textbook RK4 form; integrate_sens() and integrate() give bit-identical
// states (the shooting gaps of prepare() and of the line search agree).
TYPED_TEST(ModelTest, CompactSensitivityIntegrationMatchesFull) {
  using T = TypeParam;
  using I = Rk4<QuadModel<T>, 3>;
  static_assert(HasSecondOrderSens<QuadModel<T>>::value,
                "the quadrotor has the second-order hooks");
  const QuadModel<T> m;
  Rng rng(4);
  for (int trial = 0; trial < 5; ++trial) {
    T x[kNx], u[kNu];
    random_point(&rng, x, u);
    T xn1[kNx], xn2[kNx], xn3[kNx], xn4[kNx], xn5[kNx];
    T AB1[kNx * kNw], AB2[kNx * kNw], AB3[kNx * kNw];
    I::integrate_sens(m, x, u, T(0.02), xn1, AB1);
    I::integrate_sens_full(m, x, u, T(0.02), xn2, AB2);
    I::integrate_sens_compact(m, x, u, T(0.02), xn3, AB3);
    I::integrate(m, x, u, T(0.02), xn4);
    I::integrate_first_order(m, x, u, T(0.02), xn5);
    for (int i = 0; i < kNx; ++i) {
      EXPECT_EQ(xn1[i], xn4[i]) << i;
      EXPECT_EQ(xn3[i], xn2[i]) << i;
      EXPECT_EQ(xn5[i], xn2[i]) << i;
      EXPECT_NEAR(double(xn1[i]), double(xn2[i]), test::tol<T>() * (1 + std::fabs(double(xn2[i]))))
          << i;
    }
    for (int i = 0; i < kNx * kNw; ++i) {
      EXPECT_NEAR(double(AB1[i]), double(AB2[i]), test::tol<T>() * (1 + std::fabs(double(AB2[i]))))
          << i;
      EXPECT_NEAR(double(AB3[i]), double(AB2[i]), test::tol<T>() * (1 + std::fabs(double(AB2[i]))))
          << i;
    }
  }
}

// accel_sens() equals the acceleration rows of f_sens_compact() on a compact S with the
// sensitivity structure, and accel() the acceleration rows of f().
TYPED_TEST(ModelTest, AccelSensMatchesCompactSensitivity) {
  using T = TypeParam;
  using M = QuadModel<T>;
  constexpr int nc = M::kSensCols;
  const M m;
  Rng rng(11);
  for (int trial = 0; trial < 5; ++trial) {
    T x[kNx], u[kNu];
    random_point(&rng, x, u);
    T S[kNx * nc];
    for (int r = 0; r < kNx; ++r) {
      for (int c = 0; c < nc; ++c) {
        const bool zero = (r >= kPhiDot && (c < 3 || c == 6)) || (r >= kPhi && r <= kPsi && c == 6);
        S[r * nc + c] = zero ? T(0) : T(rng.uniform(-1, 1));
      }
    }
    T Sd[M::kAccDeps * nc];
    for (int d = 0; d < M::kAccDeps; ++d)
      for (int c = 0; c < nc; ++c) Sd[d * nc + c] = S[M::kAccDep[d] * nc + c];
    T xd[kNx], dS[kNx * nc], a[6], a2[6], dA[6 * nc];
    m.f_sens_compact(x, u, S, xd, dS);
    m.accel_sens(x, u, Sd, a, dA);
    m.accel(x, u, a2);
    for (int i = 0; i < 6; ++i) {
      EXPECT_EQ(a[i], a2[i]) << i;
      EXPECT_NEAR(double(a[i]), double(xd[6 + i]),
                  test::tol<T>() * (1 + std::fabs(double(xd[6 + i]))))
          << i;
    }
    for (int i = 0; i < 6 * nc; ++i) {
      const double ref = double(dS[6 * nc + i]);
      EXPECT_NEAR(double(dA[i]), ref, test::tol<T>() * (1 + std::fabs(ref))) << i;
    }
  }
}

// The reduced path (z, the angles, vz and the rates: the closed subsystem the paper layout's
// cost and soft bounds read) gives those rows of integrate_sens() bit for bit, the same
// states, and the other rows untouched outside the closed-form columns; red_sens() (with
// red_input()) gives accel_sens()'s rows of vz' and the rate derivatives.
TYPED_TEST(ModelTest, ReducedSensitivityRowsEqualFullRows) {
  using T = TypeParam;
  using M = QuadModel<T>;
  using I = Rk4<M, 5>;
  static_assert(HasReducedSens<M>::value, "the quadrotor has the reduced hooks");
  constexpr int nc = M::kSensCols;
  const M m;
  Rng rng(21);
  bool red[kNx] = {};
  for (int r = 0; r < 2 * M::kRedQ; ++r) red[I::reduced_row(r)] = true;
  EXPECT_EQ(I::reduced_row(0), kZ);
  EXPECT_EQ(I::reduced_row(7), kPsiDot);
  for (int trial = 0; trial < 5; ++trial) {
    T x[kNx], u[kNu];
    random_point(&rng, x, u);
    T xn1[kNx], xn2[kNx], AB1[kNx * kNw], AB2[kNx * kNw];
    const T sentinel = T(1234.5);
    for (int i = 0; i < kNx * kNw; ++i) AB2[i] = sentinel;
    I::integrate_sens(m, x, u, T(0.02), xn1, AB1);
    I::integrate_sens_reduced(m, x, u, T(0.02), xn2, AB2);
    for (int i = 0; i < kNx; ++i) EXPECT_EQ(xn1[i], xn2[i]) << i;
    for (int r = 0; r < kNx; ++r) {
      for (int c = 0; c < kNw; ++c) {
        const bool fixed_col = c < kNx && (c <= kZ || (c >= kVx && c <= kVz));
        if (red[r] || fixed_col) {
          EXPECT_EQ(AB1[r * kNw + c], AB2[r * kNw + c]) << r << "," << c;
        } else {
          EXPECT_EQ(AB2[r * kNw + c], sentinel) << r << "," << c;
        }
      }
    }
    // One column at a time: random stage values of the reduced rows with the structure
    // accel_sens() assumes (the rate rows zero in the angle and U1 columns, the angle rows in
    // the U1 column); red_sens() plus
    // the input term give accel_sens()'s rows of vz' and the rate derivatives.
    T Sd[M::kAccDeps * nc];
    T Sr[2 * M::kRedQ][nc];
    for (int r = 0; r < 2 * M::kRedQ; ++r) {
      const bool rate_row = r >= M::kRedQ + 1;
      const bool angle_row = r >= 1 && r < M::kRedQ;
      for (int c = 0; c < nc; ++c) {
        const bool zero = (rate_row && (c < 3 || c == 6)) || (angle_row && c == 6);
        Sr[r][c] = zero ? T(0) : T(rng.uniform(-1, 1));
      }
    }
    for (int d = 0; d < M::kAccDeps; ++d) {
      int r = -1;
      for (int i = 0; i < 2 * M::kRedQ; ++i)
        if (I::reduced_row(i) == M::kAccDep[d]) r = i;
      ASSERT_GE(r, 0);
      for (int c = 0; c < nc; ++c) Sd[d * nc + c] = Sr[r][c];
    }
    T a1[6], a2[6], dA[6 * nc];
    typename M::RedJac jac;
    m.accel_sens(x, u, Sd, a1, dA);
    m.accel_red(x, u, a2, &jac);
    for (int i = 0; i < 6; ++i) EXPECT_EQ(a1[i], a2[i]) << i;
    for (int c = 0; c < nc; ++c) {
      T q[M::kRedQ], v[M::kRedQ], dAr[M::kRedQ];
      for (int i = 0; i < M::kRedQ; ++i) {
        q[i] = Sr[i][c];
        v[i] = Sr[M::kRedQ + i][c];
      }
      M::red_sens(jac, q, v, dAr);
      int j = -1;
      for (int k = 0; k < M::kRedCols; ++k)
        if (M::kRedCol[k] == c) j = k;
      for (int r = 0; r < M::kRedQ; ++r)
        if (j >= 0 && M::red_input_in(r, j)) dAr[r] += m.red_input(jac, r);
      for (int i = 0; i < M::kRedQ; ++i)
        EXPECT_EQ(dAr[i], dA[(M::kRedQRow[i]) * nc + c]) << i << "," << c;
    }
  }
}

// The all-rows set (the full-state layout's): every row of AB column by column, bit for bit the
// 12-row second-order integrate_sens(), at random points, for 1 and 5 steps.
TYPED_TEST(ModelTest, ColumnWiseSensitivitiesOnAllRowsEqualIntegrateSens) {
  using T = TypeParam;
  using M = QuadModel<T>;
  static_assert(HasAllRowsSens<M>::value, "the quadrotor has the all-rows hook");
  const M m;
  Rng rng(33);
  for (int trial = 0; trial < 6; ++trial) {
    T x[kNx], u[kNu];
    random_point(&rng, x, u);
    T xn1[kNx], xn2[kNx], xn3[kNx], xn4[kNx];
    T AB1[kNx * kNw], AB2[kNx * kNw], AB3[kNx * kNw], AB4[kNx * kNw];
    for (int i = 0; i < kNx * kNw; ++i) AB2[i] = AB4[i] = T(1234.5);
    Rk4<M, 5>::integrate_sens(m, x, u, T(0.02), xn1, AB1);
    Rk4<M, 5>::integrate_sens_columns(m, x, u, T(0.02), xn2, AB2);
    Rk4<M, 1>::integrate_sens(m, x, u, T(0.05), xn3, AB3);
    Rk4<M, 1>::integrate_sens_columns(m, x, u, T(0.05), xn4, AB4);
    for (int i = 0; i < kNx; ++i) {
      EXPECT_EQ(xn1[i], xn2[i]) << i;
      EXPECT_EQ(xn3[i], xn4[i]) << i;
    }
    for (int i = 0; i < kNx * kNw; ++i) {
      EXPECT_EQ(AB1[i], AB2[i]) << "S = 5, row " << i / kNw << ", column " << i % kNw;
      EXPECT_EQ(AB3[i], AB4[i]) << "S = 1, row " << i / kNw << ", column " << i % kNw;
    }
  }
}

TYPED_TEST(ModelTest, HoverIsAnEquilibrium) {
  using T = TypeParam;
  const QuadModel<T> m;
  T x[kNx] = {};
  x[kX] = T(1);
  x[kZ] = T(3);
  x[kPsi] = T(0.7);  // any yaw
  const T u[kNu] = {m.hover_thrust_N(), T(0), T(0), T(0)};
  T xd[kNx];
  m.f(x, u, xd);
  for (int i = 0; i < kNx; ++i) EXPECT_NEAR(double(xd[i]), 0.0, 1e-6) << i;
}

template <int kSteps, typename T>
void check_rk4_sensitivities() {
  using I = Rk4<QuadModel<T>, kSteps>;
  const QuadModel<T> m;
  Rng rng(3 + kSteps);
  const T dt = T(0.02);
  for (int trial = 0; trial < 10; ++trial) {
    T x[kNx], u[kNu];
    random_point(&rng, x, u);
    T xn[kNx], xn2[kNx], AB[kNx * kNw];
    I::integrate_sens(m, x, u, dt, xn, AB);
    I::integrate(m, x, u, dt, xn2);
    for (int i = 0; i < kNx; ++i)
      EXPECT_NEAR(double(xn[i]), double(xn2[i]), 1e-6 * (1 + std::fabs(double(xn2[i]))));
    const T h = fd_step<T>();
    for (int c = 0; c < kNw; ++c) {
      T xp[kNx], xm[kNx], up[kNu], um[kNu];
      std::copy(x, x + kNx, xp);
      std::copy(x, x + kNx, xm);
      std::copy(u, u + kNu, up);
      std::copy(u, u + kNu, um);
      if (c < kNx) {
        xp[c] += h;
        xm[c] -= h;
      } else {
        up[c - kNx] += h;
        um[c - kNx] -= h;
      }
      T fp[kNx], fm[kNx];
      I::integrate(m, xp, up, dt, fp);
      I::integrate(m, xm, um, dt, fm);
      for (int r = 0; r < kNx; ++r) {
        const double fd = (double(fp[r]) - double(fm[r])) / (2.0 * double(h));
        // Float differences of values near |x| ~ 5 lose about eps * 5 / h.
        const double t = sizeof(T) <= 4 ? 3e-3 * (1 + std::fabs(double(x[r]))) : 1e-7;
        EXPECT_NEAR(double(AB[r * kNw + c]), fd, t * (1 + std::fabs(fd)))
            << "row " << r << " col " << c;
      }
    }
  }
}

TYPED_TEST(ModelTest, Rk4SensitivitiesMatchCentralDifferences) {
  check_rk4_sensitivities<1, TypeParam>();
  check_rk4_sensitivities<5, TypeParam>();
  check_rk4_sensitivities<9, TypeParam>();
}

TEST(ModelTest, Rk4IsFourthOrder) {
  // Halving the step cuts the one-interval error ~16x (reference: 9 steps of 0.1 s / 9 vs 1..2
  // steps).
  const QuadModel<double> m;
  Rng rng(7);
  double x[kNx], u[kNu];
  random_point(&rng, x, u);
  double x1[kNx], x2[kNx], xr[kNx];
  const double dt = 0.2;
  Rk4<QuadModel<double>, 1>::integrate(m, x, u, dt, x1);
  Rk4<QuadModel<double>, 2>::integrate(m, x, u, dt, x2);
  // Reference: 9 steps applied 4 times over dt/4.
  double xs[kNx];
  std::copy(x, x + kNx, xs);
  for (int k = 0; k < 4; ++k) {
    Rk4<QuadModel<double>, 9>::integrate(m, xs, u, dt / 4, xr);
    std::copy(xr, xr + kNx, xs);
  }
  double e1 = 0, e2 = 0;
  for (int i = 0; i < kNx; ++i) {
    e1 = std::max(e1, std::fabs(x1[i] - xr[i]));
    e2 = std::max(e2, std::fabs(x2[i] - xr[i]));
  }
  ASSERT_GT(e1, 0);
  EXPECT_GT(e1 / e2, 10.0);
  EXPECT_LT(e1 / e2, 24.0);
}

TEST(ModelTest, SetParamsRejectsInvalid) {
  QuadModel<double> m;
  auto p = QuadModel<double>::default_params();
  p.mass_kg = -1;
  EXPECT_FALSE(m.set_params(p));
  EXPECT_DOUBLE_EQ(m.params().mass_kg, 2.11);
  p = QuadModel<double>::default_params();
  p.u1_min_N = 30;
  EXPECT_FALSE(m.set_params(p));
  p = QuadModel<double>::default_params();
  p.mass_kg = 2.5;
  EXPECT_TRUE(m.set_params(p));
  EXPECT_DOUBLE_EQ(m.hover_thrust_N(), 2.5 * 9.8);
}

}  // namespace
}  // namespace nmpcm::core

// The NMPC's yaw residual wrap: unchanged inside [-pi, pi], the short way outside it, one
// fmod (not 1e30 / 2 pi loop turns) far outside it, and a non-finite residual returned.
TEST(ModelAngle, WrapResidualIsBoundedForAnyInput) {
  using nmpcm::core::wrap_residual;
  EXPECT_EQ(wrap_residual(1.25f), 1.25f);
  EXPECT_NEAR(wrap_residual(3.0f + 6.2831853f), 3.0f, 1e-5f);
  EXPECT_NEAR(wrap_residual(-3.5f), -3.5f + 6.2831853f, 1e-6f);
  const float far = wrap_residual(1e30f);
  EXPECT_LE(std::fabs(far), 3.1415927f);
  EXPECT_TRUE(std::isinf(wrap_residual(std::numeric_limits<float>::infinity())));
  EXPECT_TRUE(std::isnan(wrap_residual(std::numeric_limits<float>::quiet_NaN())));
}
