// The core's dense QP on the Cortex-M7 in float and double: problems with a
// known optimum, and random strictly convex problems checked against the KKT
// conditions (H z + g = y_bound + A' y_cons, feasibility, complementarity).
#include <cmath>
#include <cstdint>

#include "nmpcm/core/qp.hpp"
#include "target_test.hpp"

using nmpcm::core::DenseQp;
using nmpcm::core::QpStatus;

namespace {

// Small deterministic generator (no <random> on the target).
struct Lcg {
  uint32_t s;
  double next() {  // uniform in [-1, 1)
    s = s * 1664525u + 1013904223u;
    return static_cast<double>(s >> 8) / 8388608.0 - 1.0;
  }
};

constexpr int kN = 12, kM = 8;

// The solver factorises H in place (H() is its J storage): the H of the last random problem,
// rounded to the solver's scalar, for the KKT check.
double g_h[kN][kN];

// Fills a random problem: H = B B' + I, g random, |z| <= 1, random rows with
// two-sided bounds that contain z = 0 (so it is feasible).
template <typename T>
void random_problem(DenseQp<T, kN, kM>* qp, uint32_t seed) {
  Lcg r{seed};
  qp->resize(kN, kM);
  double B[kN][kN];
  for (auto& row : B)
    for (double& v : row) v = r.next();
  for (int i = 0; i < kN; ++i) {
    for (int j = 0; j < kN; ++j) {
      double h = (i == j) ? 1.0 : 0.0;
      for (int k = 0; k < kN; ++k) h += B[i][k] * B[j][k];
      qp->H()[i * kN + j] = static_cast<T>(h);
      g_h[i][j] = static_cast<double>(static_cast<T>(h));
    }
    qp->g()[i] = static_cast<T>(8.0 * r.next());
    qp->lb()[i] = T(-1);
    qp->ub()[i] = T(1);
  }
  for (int c = 0; c < kM; ++c) {
    for (int j = 0; j < kN; ++j) qp->A()[c * kN + j] = static_cast<T>(r.next());
    qp->lbA()[c] = static_cast<T>(-0.2 - 0.5 * (r.next() + 1.0));
    qp->ubA()[c] = static_cast<T>(0.2 + 0.5 * (r.next() + 1.0));
  }
}

// Largest violation of the KKT conditions, scaled to the data.
template <typename T>
double kkt_residual(const DenseQp<T, kN, kM>& qp) {
  const T* z = qp.solution();
  const T* yb = qp.bound_multipliers();
  const T* yc = qp.constraint_multipliers();
  double worst = 0.0;
  auto upd = [&worst](double v) { worst = std::fabs(v) > worst ? std::fabs(v) : worst; };
  for (int i = 0; i < kN; ++i) {
    double s = static_cast<double>(qp.g()[i]) - static_cast<double>(yb[i]);
    for (int j = 0; j < kN; ++j) s += g_h[i][j] * static_cast<double>(z[j]);
    for (int c = 0; c < kM; ++c) s -= static_cast<double>(qp.A()[c * kN + i] * yc[c]);
    upd(s);
    const double zi = static_cast<double>(z[i]);
    upd(std::fmax(0.0, static_cast<double>(qp.lb()[i]) - zi));
    upd(std::fmax(0.0, zi - static_cast<double>(qp.ub()[i])));
    // Complementarity: a multiplier only where its side is active.
    if (yb[i] > T(0)) upd(static_cast<double>(yb[i]) * (zi - static_cast<double>(qp.lb()[i])));
    if (yb[i] < T(0)) upd(static_cast<double>(yb[i]) * (static_cast<double>(qp.ub()[i]) - zi));
  }
  for (int c = 0; c < kM; ++c) {
    double az = 0.0;
    for (int j = 0; j < kN; ++j) az += static_cast<double>(qp.A()[c * kN + j] * z[j]);
    upd(std::fmax(0.0, static_cast<double>(qp.lbA()[c]) - az));
    upd(std::fmax(0.0, az - static_cast<double>(qp.ubA()[c])));
    if (yc[c] > T(0)) upd(static_cast<double>(yc[c]) * (az - static_cast<double>(qp.lbA()[c])));
    if (yc[c] < T(0)) upd(static_cast<double>(yc[c]) * (static_cast<double>(qp.ubA()[c]) - az));
  }
  return worst;
}

template <typename T>
void check_random_problems(double tol) {
  static DenseQp<T, kN, kM> qp;  // static: keeps the test's stack small
  int optimal = 0;
  double worst = 0.0;
  for (uint32_t seed = 1; seed <= 20; ++seed) {
    random_problem(&qp, seed);
    if (qp.solve(100, false) == QpStatus::kOptimal) ++optimal;
    const double r = kkt_residual(qp);
    worst = r > worst ? r : worst;
  }
  NMPCM_EXPECT_EQ(optimal, 20);
  NMPCM_EXPECT_NEAR(worst, 0.0, tol);
}

}  // namespace

// min 0.5 |z|^2 - z1 - z2  s.t. z1 + z2 <= 1  ->  z = (0.5, 0.5), y = -0.5.
NMPCM_TEST(Qp, KnownOptimumWithOneActiveRow) {
  DenseQp<float, 4, 2> qp;  // spare capacity: exercises n < kMaxVars
  qp.resize(2, 1);
  qp.H()[0] = 1.0f;
  qp.H()[1] = 0.0f;
  qp.H()[2] = 0.0f;
  qp.H()[3] = 1.0f;
  qp.g()[0] = -1.0f;
  qp.g()[1] = -1.0f;
  qp.A()[0] = 1.0f;
  qp.A()[1] = 1.0f;
  qp.ubA()[0] = 1.0f;
  NMPCM_EXPECT_TRUE(qp.solve(20, false) == QpStatus::kOptimal);
  NMPCM_EXPECT_NEAR(qp.solution()[0], 0.5f, 1e-5f);
  NMPCM_EXPECT_NEAR(qp.solution()[1], 0.5f, 1e-5f);
  NMPCM_EXPECT_NEAR(qp.constraint_multipliers()[0], -0.5f, 1e-5f);
}

// min 0.5 z^2 - 3 z, z <= 1 -> z = 1 on the bound.
NMPCM_TEST(Qp, KnownOptimumOnABound) {
  DenseQp<float, 3, 1> qp;
  qp.resize(1, 0);
  qp.H()[0] = 1.0f;
  qp.g()[0] = -3.0f;
  qp.ub()[0] = 1.0f;
  NMPCM_EXPECT_TRUE(qp.solve(20, false) == QpStatus::kOptimal);
  NMPCM_EXPECT_NEAR(qp.solution()[0], 1.0f, 1e-6f);
  NMPCM_EXPECT_NEAR(qp.bound_multipliers()[0], -2.0f, 1e-5f);
}

NMPCM_TEST(Qp, RandomProblemsMeetKktInFloat) {
  check_random_problems<float>(2e-3);
}

NMPCM_TEST(Qp, RandomProblemsMeetKktInDouble) {
  check_random_problems<double>(1e-8);
}

// A warm start from the previous problem's active set (not from this problem's optimum)
// reaches the cold start's optimum of a perturbed problem in no more iterations.
NMPCM_TEST(Qp, WarmStartAgreesWithColdStart) {
  static DenseQp<float, kN, kM> qp;
  static DenseQp<float, kN, kM> cold;
  random_problem(&qp, 7);
  NMPCM_ASSERT_TRUE(qp.solve(100, false) == QpStatus::kOptimal);  // the previous problem
  float previous[kN];
  for (int i = 0; i < kN; ++i) previous[i] = qp.solution()[i];
  random_problem(&cold, 7);
  for (int i = 0; i < kN; ++i) {
    qp.g()[i] += 0.3f;
    cold.g()[i] += 0.3f;
  }
  NMPCM_ASSERT_TRUE(cold.solve(100, false) == QpStatus::kOptimal);
  NMPCM_ASSERT_TRUE(qp.solve(100, true) == QpStatus::kOptimal);
  float moved = 0.0f;  // the warm start begins away from the new optimum
  for (int i = 0; i < kN; ++i) {
    NMPCM_EXPECT_NEAR(qp.solution()[i], cold.solution()[i], 1e-4f);
    moved = std::fmax(moved, std::fabs(cold.solution()[i] - previous[i]));
  }
  NMPCM_EXPECT_TRUE(moved > 1e-2f);
  NMPCM_EXPECT_TRUE(qp.iterations() <= cold.iterations());
}

// NaN in the data is reported, and the solution never becomes NaN.
NMPCM_TEST(Qp, NanInDataIsReportedNotPropagated) {
  static DenseQp<float, kN, kM> qp;
  random_problem(&qp, 3);
  NMPCM_ASSERT_TRUE(qp.solve(100, false) == QpStatus::kOptimal);
  qp.g()[4] = __builtin_nanf("");
  NMPCM_EXPECT_TRUE(qp.solve(100, false) == QpStatus::kNanDetected);
  for (int i = 0; i < kN; ++i) NMPCM_EXPECT_TRUE(qp.solution()[i] == qp.solution()[i]);
}
