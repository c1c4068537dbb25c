// The DARE solver of riccati.hpp (structure-preserving doubling) against a reference solution:
// the plain Riccati recursion iterated to convergence in double with Eigen, on the full-state
// layout's weights and the quadrotor's hover linearisation (nominal and +-15 % mass and
// inertia), in double and float.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>

#include "nmpcm/core/nmpc.hpp"
#include "nmpcm/core/quad_model.hpp"
#include "nmpcm/core/riccati.hpp"

namespace nmpcm::core {
namespace riccati_test {

using Mat12 = Eigen::Matrix<double, 12, 12, Eigen::RowMajor>;
using Mat12x4 = Eigen::Matrix<double, 12, 4, Eigen::RowMajor>;

// P = Q + A' P A - A' P B (R + B' P B)^-1 B' P A, iterated from P = Q until it stops changing.
Mat12 reference_dare(const Mat12& A, const Mat12x4& B, const Eigen::VectorXd& q,
                     const Eigen::VectorXd& r, int* iterations) {
  const Mat12 Q = q.asDiagonal();
  const Eigen::Matrix4d R = r.asDiagonal();
  Mat12 P = Q;
  for (int it = 0; it < 2000000; ++it) {
    const Eigen::Matrix4d S = R + B.transpose() * P * B;
    const Eigen::Matrix<double, 4, 12> K = S.ldlt().solve(B.transpose() * P * A);
    const Mat12 Pn = Q + A.transpose() * P * A - A.transpose() * P * B * K;
    const double change = (Pn - P).cwiseAbs().maxCoeff();
    P = 0.5 * (Pn + Pn.transpose());
    if (change <= 1e-13 * P.cwiseAbs().maxCoeff()) {
      *iterations = it + 1;
      return P;
    }
  }
  *iterations = -1;
  return P;
}

template <typename T>
void check_against_reference(double mass_scale, double inertia_scale, double tol) {
  QuadModel<T> m;
  auto p = QuadModel<T>::default_params();
  p.mass_kg = T(double(p.mass_kg) * mass_scale);
  p.ixx_kgm2 = T(double(p.ixx_kgm2) * inertia_scale);
  p.iyy_kgm2 = T(double(p.iyy_kgm2) * inertia_scale);
  p.izz_kgm2 = T(double(p.izz_kgm2) * inertia_scale);
  ASSERT_TRUE(m.set_params(p));
  T W[16], WN[12];
  Nmpc<T, 10, 5>::default_weights(CostLayout::kFullState, W, WN);
  T A[144], B[48], P[144];
  hover_linearization<QuadModel<T>, 5>(m, T(0.02), A, B);
  int its = 0;
  ASSERT_EQ((solve_dare<T, 12, 4>(A, B, W, W + 12, P, 40, T(sizeof(T) <= 4 ? 1e-6 : 1e-13), &its)),
            DareStatus::kConverged);
  EXPECT_LE(its, 30);
  // The reference from the same linearisation, in double.
  Mat12 Ad;
  Mat12x4 Bd;
  for (int i = 0; i < 144; ++i) Ad.data()[i] = double(A[i]);
  for (int i = 0; i < 48; ++i) Bd.data()[i] = double(B[i]);
  Eigen::VectorXd q(12), r(4);
  for (int i = 0; i < 12; ++i) q[i] = double(W[i]);
  for (int i = 0; i < 4; ++i) r[i] = double(W[12 + i]);
  int ref_its = 0;
  const Mat12 Pref = reference_dare(Ad, Bd, q, r, &ref_its);
  ASSERT_GT(ref_its, 0);
  const double scale = Pref.cwiseAbs().maxCoeff();
  double err = 0;
  for (int i = 0; i < 144; ++i) err = std::max(err, std::fabs(double(P[i]) - Pref.data()[i]));
  EXPECT_LE(err, tol * scale) << "doubling steps " << its << ", recursion steps " << ref_its;
  // The LQR closed loop A - B K is stable (spectral radius < 1).
  const Eigen::Matrix4d S = r.asDiagonal().toDenseMatrix() + Bd.transpose() * Pref * Bd;
  const Eigen::Matrix<double, 4, 12> K = S.ldlt().solve(Bd.transpose() * Pref * Ad);
  const Mat12 Acl = Ad - Bd * K;
  EXPECT_LT(Acl.eigenvalues().cwiseAbs().maxCoeff(), 1.0);
}

TEST(Riccati, DoublingMatchesTheIteratedRecursionDouble) {
  check_against_reference<double>(1.0, 1.0, 1e-9);
  check_against_reference<double>(0.85, 0.85, 1e-9);
  check_against_reference<double>(1.15, 1.15, 1e-9);
}

TEST(Riccati, DoublingMatchesTheIteratedRecursionFloat) {
  check_against_reference<float>(1.0, 1.0, 2e-3);
  check_against_reference<float>(1.15, 0.85, 2e-3);
}

TEST(Riccati, RefusesWeightsThatAreNotPositive) {
  double A[144] = {}, B[48] = {}, P[144];
  for (int i = 0; i < 12; ++i) A[i * 12 + i] = 1;
  double q[12], r[4] = {1, 1, 1, 1};
  for (double& v : q) v = 1;
  q[3] = 0;
  EXPECT_EQ((solve_dare<double, 12, 4>(A, B, q, r, P)), DareStatus::kBadWeights);
}

}  // namespace riccati_test
}  // namespace nmpcm::core
