// DenseQp: KKT conditions on random strictly convex and degenerate problems, infeasible and
// NaN detection, warm start (same solution, fewer iterations), iteration cap.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "core_test_util.hpp"
#include "nmpcm/core/qp.hpp"

namespace nmpcm::core {
namespace {

using test::Rng;

constexpr int kN = 24;
constexpr int kM = 16;

template <typename T>
using Qp = DenseQp<T, kN, kM>;

// The solver factorises H in place (H() is its J storage), so the tests keep the H they
// wrote, per solver object, for the KKT checks.
std::map<const void*, Eigen::MatrixXd>& hessians() {
  static std::map<const void*, Eigen::MatrixXd> h;
  return h;
}

template <typename T>
void set_hessian(Qp<T>* qp, const Eigen::MatrixXd& H) {
  const int n = int(H.rows());
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) qp->H()[i * kN + j] = T(H(i, j));
  Eigen::MatrixXd Ht(n, n);  // the values the solver sees (rounded to T)
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) Ht(i, j) = double(T(H(i, j)));
  hessians()[qp] = Ht;
}

struct Kkt {
  double stationarity = 0;  // |H z + g - yb - A'yc|_inf / (1 + |g|_inf)
  double primal = 0;        // largest bound / row violation
  double dual = 0;          // largest multiplier of the wrong sign
  double complementarity = 0;  // largest |y| * slack of its active side
};

// KKT residuals of the solver's output, computed in double from the (T) data.
template <typename T>
Kkt kkt(const Qp<T>& qp) {
  const int n = qp.n_vars();
  const int m = qp.n_cons();
  const T* z = qp.solution();
  const T* yb = qp.bound_multipliers();
  const T* yc = qp.constraint_multipliers();
  const Eigen::MatrixXd& H = hessians().at(&qp);
  Kkt k;
  double gmax = 0;
  for (int i = 0; i < n; ++i) gmax = std::max(gmax, std::fabs(double(qp.g()[i])));
  for (int i = 0; i < n; ++i) {
    double r = double(qp.g()[i]) - double(yb[i]);
    for (int j = 0; j < n; ++j) r += H(i, j) * double(z[j]);
    for (int j = 0; j < m; ++j) r -= double(qp.row_coefficient(j, i, yc[j] >= 0 ? 1 : -1)) * double(yc[j]);
    k.stationarity = std::max(k.stationarity, std::fabs(r) / (1 + gmax));
  }
  auto side = [&](double v, double lo, double hi, double y, double scale) {
    k.primal = std::max({k.primal, (lo - v) / scale, (v - hi) / scale});
    // y >= 0 pairs with the lower side, y <= 0 with the upper side.
    if (y > 0) {
      k.complementarity = std::max(k.complementarity, y * std::fabs(v - lo) / scale);
    } else if (y < 0) {
      k.complementarity = std::max(k.complementarity, -y * std::fabs(hi - v) / scale);
    }
    if (y > 0 && !(lo > -1e29)) k.dual = std::max(k.dual, y);
    if (y < 0 && !(hi < 1e29)) k.dual = std::max(k.dual, -y);
  };
  for (int i = 0; i < n; ++i) side(double(z[i]), double(qp.lb()[i]), double(qp.ub()[i]), double(yb[i]), 1.0);
  for (int j = 0; j < m; ++j) {
    // Each side with its own normal (rows with an extra column have two).
    for (int sd : {1, -1}) {
      double v = 0;
      double an = 0;
      for (int i = 0; i < n; ++i) {
        const double a = double(qp.row_coefficient(j, i, sd));
        v += a * double(z[i]);
        an += a * a;
      }
      const double y = sd > 0 ? std::max(0.0, double(yc[j])) : std::min(0.0, double(yc[j]));
      side(v, sd > 0 ? double(qp.lbA()[j]) : -1e30, sd > 0 ? 1e30 : double(qp.ubA()[j]), y,
           std::max(1e-12, std::sqrt(an)));
    }
  }
  return k;
}

template <typename T>
void expect_kkt(const Qp<T>& qp, double scale = 1.0) {
  const double t = (sizeof(T) <= 4 ? 2e-3 : 1e-8) * scale;
  const Kkt k = kkt(qp);
  EXPECT_LT(k.stationarity, t);
  EXPECT_LT(k.primal, t);
  EXPECT_LT(k.dual, t);
  EXPECT_LT(k.complementarity, t * 10);
}

// Random strictly convex QP: H = M M' + 0.1 n I scaled, feasible box and two-sided rows
// around a random point (so the problem is feasible by construction).
template <typename T>
void random_problem(Qp<T>* qp, int n, int m, uint64_t seed, double box = 1.0, bool psd = false) {
  Rng rng(seed);
  qp->resize(n, m);
  Eigen::MatrixXd M(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) M(i, j) = rng.uniform(-1, 1);
  Eigen::MatrixXd H = M * M.transpose();
  if (psd) {
    // Rank n/2: two copies of the same half.
    Eigen::MatrixXd Mh = M.leftCols(n / 2);
    H = Mh * Mh.transpose();
  } else {
    H += 0.1 * n * Eigen::MatrixXd::Identity(n, n);
  }
  set_hessian(qp, H);
  Eigen::VectorXd zf(n);
  for (int i = 0; i < n; ++i) {
    qp->g()[i] = T(rng.uniform(-10, 10) * (psd ? 1.0 : 1.0 * n));
    zf[i] = rng.uniform(-0.5, 0.5) * box;
    qp->lb()[i] = T(zf[i] - rng.uniform(0.1, 1.0) * box);
    qp->ub()[i] = T(zf[i] + rng.uniform(0.1, 1.0) * box);
  }
  for (int j = 0; j < m; ++j) {
    double v = 0;
    for (int i = 0; i < n; ++i) {
      const double a = rng.uniform(-1, 1);
      qp->A()[j * kN + i] = T(a);
      v += a * zf[i];
    }
    const double lo = rng.uniform(0.0, 1.0);
    qp->lbA()[j] = rng.uniform(0, 1) < 0.3 ? -std::numeric_limits<T>::infinity() : T(v - lo);
    qp->ubA()[j] = T(v + rng.uniform(0.0, 1.0));
  }
}

template <typename T>
class QpTest : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(QpTest, Scalars);

TYPED_TEST(QpTest, UnconstrainedMatchesClosedForm) {
  using T = TypeParam;
  static Qp<T> qp;
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    random_problem(&qp, 12, 0, seed);
    for (int i = 0; i < 12; ++i) {
      qp.lb()[i] = -std::numeric_limits<T>::infinity();
      qp.ub()[i] = std::numeric_limits<T>::infinity();
    }
    ASSERT_EQ(qp.solve(100, false), QpStatus::kOptimal);
    const Eigen::MatrixXd& H = hessians().at(&qp);
    Eigen::VectorXd g(12);
    for (int i = 0; i < 12; ++i) g[i] = double(qp.g()[i]);
    const Eigen::VectorXd z = H.ldlt().solve(-g);
    for (int i = 0; i < 12; ++i) EXPECT_NEAR(double(qp.solution()[i]), z[i], test::tol<T>() * (1 + z.cwiseAbs().maxCoeff()));
    EXPECT_EQ(qp.iterations(), 0);
  }
}

TYPED_TEST(QpTest, RandomBoundedProblemsMeetKkt) {
  using T = TypeParam;
  static Qp<T> qp;
  int active_total = 0;
  for (uint64_t seed = 1; seed <= 40; ++seed) {
    const int n = 4 + int(seed % 20);
    const int m = int(seed % 17);
    random_problem(&qp, n, m, seed);
    ASSERT_EQ(qp.solve(500, false), QpStatus::kOptimal) << "seed " << seed;
    SCOPED_TRACE(seed);
    expect_kkt(qp);
    active_total += qp.active_set_size();
  }
  // The generator produces binding constraints (otherwise this tests nothing).
  EXPECT_GT(active_total, 100);
}

TYPED_TEST(QpTest, AllBoundsActive) {
  using T = TypeParam;
  static Qp<T> qp;
  random_problem(&qp, 10, 0, 7);
  // Gradient pushes every variable out of its box.
  for (int i = 0; i < 10; ++i) qp.g()[i] = T(i % 2 == 0 ? 1e3 : -1e3);
  ASSERT_EQ(qp.solve(100, false), QpStatus::kOptimal);
  EXPECT_EQ(qp.active_set_size(), 10);
  for (int i = 0; i < 10; ++i) {
    EXPECT_EQ(qp.solution()[i], i % 2 == 0 ? qp.lb()[i] : qp.ub()[i]);
  }
  expect_kkt(qp);
}

TYPED_TEST(QpTest, EqualityBoundsAndDegenerateRows) {
  using T = TypeParam;
  static Qp<T> qp;
  random_problem(&qp, 8, 4, 11);
  // z0 fixed, and row 3 a copy of row 2 (linearly dependent normals).
  qp.lb()[0] = qp.ub()[0] = T(0.25);
  for (int i = 0; i < 8; ++i) qp.A()[3 * kN + i] = qp.A()[2 * kN + i];
  qp.lbA()[3] = qp.lbA()[2];
  qp.ubA()[3] = qp.ubA()[2];
  ASSERT_EQ(qp.solve(200, false), QpStatus::kOptimal);
  EXPECT_NEAR(double(qp.solution()[0]), 0.25, 1e-6);
  expect_kkt(qp);
}

TYPED_TEST(QpTest, RankDeficientCostUsesProximalIterations) {
  using T = TypeParam;
  static Qp<T> qp;
  for (uint64_t seed = 1; seed <= 8; ++seed) {
    random_problem(&qp, 10, 3, seed, 1.0, /*psd=*/true);
    const QpStatus st = qp.solve(1000, false);
    ASSERT_EQ(st, QpStatus::kOptimal) << seed;
    EXPECT_TRUE(qp.regularized());
    SCOPED_TRACE(seed);
    expect_kkt(qp, 20.0);
  }
}

TYPED_TEST(QpTest, InfeasibleRowsDetected) {
  using T = TypeParam;
  static Qp<T> qp;
  random_problem(&qp, 4, 2, 3);
  // z0 + z1 >= 10 but the box allows at most ub0 + ub1 < 2.
  for (int i = 0; i < 4; ++i) qp.A()[i] = T(i < 2 ? 1 : 0);
  qp.lbA()[0] = T(10);
  qp.ubA()[0] = std::numeric_limits<T>::infinity();
  const QpStatus st = qp.solve(100, false);
  EXPECT_EQ(st, QpStatus::kInfeasible);
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(std::isfinite(qp.solution()[i]));
  // Crossed bounds.
  random_problem(&qp, 4, 0, 3);
  qp.lb()[2] = T(1);
  qp.ub()[2] = T(0);
  EXPECT_EQ(qp.solve(100, false), QpStatus::kInfeasible);
  // Two contradicting rows.
  random_problem(&qp, 3, 2, 5);
  for (int i = 0; i < 3; ++i) qp.A()[i] = qp.A()[kN + i] = T(i == 2 ? 1 : 0);
  qp.lb()[2] = -std::numeric_limits<T>::infinity();
  qp.ub()[2] = std::numeric_limits<T>::infinity();
  qp.lbA()[0] = T(1);
  qp.ubA()[0] = T(2);
  qp.lbA()[1] = T(-2);
  qp.ubA()[1] = T(0);
  EXPECT_EQ(qp.solve(100, false), QpStatus::kInfeasible);
}

TYPED_TEST(QpTest, NanDataDetectedAndSolutionStaysFinite) {
  using T = TypeParam;
  static Qp<T> qp;
  random_problem(&qp, 6, 2, 9);
  ASSERT_EQ(qp.solve(100, false), QpStatus::kOptimal);
  T before[6];
  for (int i = 0; i < 6; ++i) before[i] = qp.solution()[i];
  qp.g()[3] = std::numeric_limits<T>::quiet_NaN();
  EXPECT_EQ(qp.solve(100, true), QpStatus::kNanDetected);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(qp.solution()[i], before[i]);
  qp.g()[3] = T(0);
  qp.H()[kN + 2] = std::numeric_limits<T>::quiet_NaN();
  EXPECT_EQ(qp.solve(100, false), QpStatus::kNanDetected);
  for (int i = 0; i < 6; ++i) EXPECT_TRUE(std::isfinite(qp.solution()[i]));
}

TYPED_TEST(QpTest, WarmStartSameSolutionFewerIterations) {
  using T = TypeParam;
  static Qp<T> qp;
  int cold_total = 0;
  int warm_total = 0;
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    random_problem(&qp, 20, 10, seed, 0.3);
    ASSERT_EQ(qp.solve(500, false), QpStatus::kOptimal);
    // A nearby problem (what the next RTI sees): small change of g.
    Rng rng(seed + 100);
    for (int i = 0; i < 20; ++i) qp.g()[i] += T(rng.uniform(-0.05, 0.05));
    ASSERT_EQ(qp.solve(500, true), QpStatus::kOptimal);
    const int warm_it = qp.iterations();
    T warm_z[20];
    for (int i = 0; i < 20; ++i) warm_z[i] = qp.solution()[i];
    expect_kkt(qp);
    qp.reset_warm_start();
    ASSERT_EQ(qp.solve(500, true), QpStatus::kOptimal);
    const int cold_it = qp.iterations();
    for (int i = 0; i < 20; ++i)
      EXPECT_NEAR(double(warm_z[i]), double(qp.solution()[i]), 10 * test::tol<T>());
    EXPECT_LE(warm_it, cold_it);
    cold_total += cold_it;
    warm_total += warm_it;
  }
  EXPECT_LT(2 * warm_total, cold_total);
}

TYPED_TEST(QpTest, PreparedFactorizationGivesTheSameSolve) {
  using T = TypeParam;
  static Qp<T> a;
  static Qp<T> b;
  for (uint64_t seed = 1; seed <= 8; ++seed) {
    random_problem(&a, 20, 10, seed, 0.3);
    random_problem(&b, 20, 10, seed, 0.3);
    ASSERT_EQ(a.solve(500, false), QpStatus::kOptimal);
    ASSERT_EQ(b.solve(500, false), QpStatus::kOptimal);
    // b factorises (and re-adds its active set) before g and the row bounds change.
    ASSERT_EQ(b.prepare_factorization(true), QpStatus::kOptimal);
    Rng rng(seed + 50);
    for (int i = 0; i < 20; ++i) {
      const T dg = T(rng.uniform(-0.5, 0.5));
      a.g()[i] += dg;
      b.g()[i] += dg;
    }
    for (int j = 0; j < 10; ++j) {
      const T d = T(rng.uniform(-0.05, 0.05));
      a.ubA()[j] += d;
      b.ubA()[j] += d;
    }
    a.lbA()[0] = b.lbA()[0] = -std::numeric_limits<T>::infinity();  // a side disappears
    ASSERT_EQ(a.solve(500, true), QpStatus::kOptimal);
    ASSERT_EQ(b.solve(500, true), QpStatus::kOptimal);
    EXPECT_EQ(a.iterations(), b.iterations());
    for (int i = 0; i < 20; ++i) EXPECT_EQ(a.solution()[i], b.solution()[i]);
    expect_kkt(b);
  }
}

TYPED_TEST(QpTest, IterationCapReportedAndIterateInsideBounds) {
  using T = TypeParam;
  static Qp<T> qp;
  random_problem(&qp, 20, 8, 21, 0.3);
  ASSERT_EQ(qp.solve(500, false), QpStatus::kOptimal);
  const int needed = qp.iterations();
  ASSERT_GT(needed, 2);
  EXPECT_EQ(qp.solve(needed / 2, false), QpStatus::kMaxIterations);
  EXPECT_LE(qp.iterations(), needed / 2);
  for (int i = 0; i < 20; ++i) {
    EXPECT_TRUE(std::isfinite(qp.solution()[i]));
    EXPECT_GE(qp.solution()[i], qp.lb()[i]);
    EXPECT_LE(qp.solution()[i], qp.ub()[i]);
  }
}

}  // namespace
}  // namespace nmpcm::core
