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
  double stationarity = 0;     // |H z + g - yb - A'yc|_inf / (1 + |g|_inf)
  double primal = 0;           // largest bound / row violation
  double dual = 0;             // largest multiplier of the wrong sign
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
    for (int j = 0; j < m; ++j)
      r -= double(qp.row_coefficient(j, i, yc[j] >= 0 ? 1 : -1)) * double(yc[j]);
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
  for (int i = 0; i < n; ++i)
    side(double(z[i]), double(qp.lb()[i]), double(qp.ub()[i]), double(yb[i]), 1.0);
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
    for (int i = 0; i < 12; ++i)
      EXPECT_NEAR(double(qp.solution()[i]), z[i], test::tol<T>() * (1 + z.cwiseAbs().maxCoeff()));
    EXPECT_EQ(qp.iterations(), 0);
  }
}

// Hessians with structure in their envelope (factorize() skips the zeros before each
// column's first nonzero and works in 4 x 4 blocks): banded, an arrow (last rows dense),
// decoupled variables anywhere (not only last), at every size 1..kN so that blocks start
// and end inside the structure. Unconstrained: the closed form; with bounds and rows: KKT.
TYPED_TEST(QpTest, StructuredEnvelopesMatchClosedFormAndMeetKkt) {
  using T = TypeParam;
  static Qp<T> qp;
  Rng rng(99);
  int checked = 0;
  for (int kind = 0; kind < 4; ++kind) {
    for (int n = 1; n <= kN; ++n) {
      Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n, n);
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          bool nz = false;
          if (kind == 0) nz = std::abs(i - j) <= 2;                  // band
          if (kind == 1) nz = std::abs(i - j) <= 1 || j >= n - 3;    // arrow
          if (kind == 2) nz = (i % 5 != 2 && j % 5 != 2) || i == j;  // decoupled 2, 7, 12, ..
          if (kind == 3) nz = (i / 6 == j / 6) || i == j;            // 6 x 6 diagonal blocks
          if (nz) M(i, j) = rng.uniform(-1, 1);
        }
      }
      Eigen::MatrixXd H = M * M.transpose() + 0.5 * Eigen::MatrixXd::Identity(n, n);
      for (int bounded = 0; bounded < 2; ++bounded) {
        const int m = bounded ? n / 3 : 0;
        qp.resize(n, m);
        set_hessian(&qp, H);
        for (int i = 0; i < n; ++i) {
          qp.g()[i] = T(rng.uniform(-5, 5));
          qp.lb()[i] = bounded ? T(-0.3) : -std::numeric_limits<T>::infinity();
          qp.ub()[i] = bounded ? T(0.4) : std::numeric_limits<T>::infinity();
        }
        for (int j = 0; j < m; ++j) {
          for (int i = 0; i < n; ++i) qp.A()[j * kN + i] = T(rng.uniform(-1, 1));
          qp.lbA()[j] = T(-0.5);
          qp.ubA()[j] = T(0.5);
        }
        SCOPED_TRACE(::testing::Message()
                     << "kind " << kind << " n " << n << " bounded " << bounded);
        ASSERT_EQ(qp.solve(500, false), QpStatus::kOptimal);
        expect_kkt(qp);
        if (!bounded) {
          const Eigen::MatrixXd& Ht = hessians().at(&qp);
          Eigen::VectorXd g(n);
          for (int i = 0; i < n; ++i) g[i] = double(qp.g()[i]);
          const Eigen::VectorXd z = Ht.ldlt().solve(-g);
          for (int i = 0; i < n; ++i)
            EXPECT_NEAR(double(qp.solution()[i]), z[i],
                        test::tol<T>() * (1 + z.cwiseAbs().maxCoeff()));
        }
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked, 4 * kN * 2);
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

namespace nmpcm::core {
namespace {

// The NMPC's row layout: soft pairs  lo - s <= a'z <= hi + s  stored once per row as a prefix
// (a lower block-triangular pattern: row r of "stage" k uses the first 4k variables) with the
// slack s >= 0 on the extra column (+1 on the lower side, -1 on the upper side). Checked against
// the KKT conditions (each side with its own normal) and against the same problem written with
// two dense one-sided rows per pair.
constexpr int kStages = 5;
constexpr int kNs = 2;                    // slacks (soft "states")
constexpr int kVars = 4 * kStages + kNs;  // 22
constexpr int kPairs = kStages * kNs;     // 10
constexpr int kStore = kNs * 4 * kStages * (kStages + 1) / 2;
template <typename T>
using SoftQp = DenseQp<T, kVars, kPairs, kStore>;
template <typename T>
using DenseRowsQp = DenseQp<T, kVars, 2 * kPairs>;

template <typename T>
void soft_problem(SoftQp<T>* qp, DenseRowsQp<T>* dense, uint64_t seed, Eigen::MatrixXd* Hout) {
  Rng rng(seed);
  const int n = kVars;
  qp->resize(n, kPairs);
  dense->resize(n, 2 * kPairs);
  Eigen::MatrixXd M(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) M(i, j) = rng.uniform(-1, 1);
  Eigen::MatrixXd H = M * M.transpose() + 0.5 * n * Eigen::MatrixXd::Identity(n, n);
  // Slacks: decoupled, small quadratic weight; linear weight = exact penalty.
  for (int s = 0; s < kNs; ++s) {
    const int c = 4 * kStages + s;
    for (int i = 0; i < n; ++i) H(i, c) = H(c, i) = 0;
    H(c, c) = 2.0;
  }
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      qp->H()[i * kVars + j] = T(H(i, j));
      dense->H()[i * kVars + j] = T(H(i, j));
      (*Hout)(i, j) = double(T(H(i, j)));
    }
  for (int i = 0; i < n; ++i) {
    const bool slack = i >= 4 * kStages;
    const T gi = T(slack ? 50.0 : rng.uniform(-30, 30));
    qp->g()[i] = dense->g()[i] = gi;
    qp->lb()[i] = dense->lb()[i] = T(slack ? 0.0 : -1.0);
    qp->ub()[i] = dense->ub()[i] = slack ? std::numeric_limits<T>::infinity() : T(1.0);
  }
  T* store = qp->row_store();
  int off = 0;
  for (int k = 1; k <= kStages; ++k) {
    for (int s = 0; s < kNs; ++s) {
      const int r = (k - 1) * kNs + s;
      const int len = 4 * k;
      ASSERT_TRUE(qp->set_row(r, off, len, 4 * kStages + s, T(1), T(-1)));
      for (int i = 0; i < len; ++i) store[off + i] = T(rng.uniform(-1, 1));
      // Tight band (often violated at the unconstrained optimum), one side sometimes open.
      const double lo = rng.uniform(-0.6, -0.05);
      const double hi = rng.uniform(0.05, 0.6);
      qp->lbA()[r] = rng.uniform(0, 1) < 0.2 ? -std::numeric_limits<T>::infinity() : T(lo);
      qp->ubA()[r] = T(hi);
      // Dense equivalent: a'z + s >= lo and a'z - s <= hi.
      T* lo_row = dense->A() + (2 * r) * kVars;
      T* hi_row = dense->A() + (2 * r + 1) * kVars;
      for (int i = 0; i < len; ++i) lo_row[i] = hi_row[i] = store[off + i];
      lo_row[4 * kStages + s] = T(1);
      hi_row[4 * kStages + s] = T(-1);
      dense->lbA()[2 * r] = qp->lbA()[r];
      dense->ubA()[2 * r + 1] = qp->ubA()[r];
      off += len;
    }
  }
}

// KKT of the structured QP, sides with their own normals.
template <typename T>
double soft_kkt(const SoftQp<T>& qp, const Eigen::MatrixXd& H) {
  const int n = qp.n_vars();
  const int m = qp.n_cons();
  const T* z = qp.solution();
  const T* yb = qp.bound_multipliers();
  const T* yc = qp.constraint_multipliers();
  double worst = 0;
  double gmax = 0;
  for (int i = 0; i < n; ++i) gmax = std::max(gmax, std::fabs(double(qp.g()[i])));
  for (int i = 0; i < n; ++i) {
    double r = double(qp.g()[i]) - double(yb[i]);
    for (int j = 0; j < n; ++j) r += H(i, j) * double(z[j]);
    for (int j = 0; j < m; ++j)
      r -= double(qp.row_coefficient(j, i, yc[j] >= 0 ? 1 : -1)) * double(yc[j]);
    worst = std::max(worst, std::fabs(r) / (1 + gmax));
    worst = std::max({worst, double(qp.lb()[i]) - double(z[i]), double(z[i]) - double(qp.ub()[i])});
  }
  for (int j = 0; j < m; ++j) {
    const double vlo = double(qp.row_value(j, 1, z));
    const double vhi = double(qp.row_value(j, -1, z));
    worst = std::max({worst, double(qp.lbA()[j]) - vlo, vhi - double(qp.ubA()[j])});
    if (yc[j] > 0)
      worst = std::max(worst, double(yc[j]) * std::fabs(vlo - double(qp.lbA()[j])) / (1 + gmax));
    if (yc[j] < 0)
      worst = std::max(worst, -double(yc[j]) * std::fabs(double(qp.ubA()[j]) - vhi) / (1 + gmax));
  }
  return worst;
}

template <typename T>
class SoftRowsTest : public ::testing::Test {};
TYPED_TEST_SUITE(SoftRowsTest, Scalars);

TYPED_TEST(SoftRowsTest, PrefixRowsWithSlackColumnMeetKktAndMatchDenseRows) {
  using T = TypeParam;
  static SoftQp<T> qp;
  static DenseRowsQp<T> dense;
  const double tol = sizeof(T) <= 4 ? 2e-3 : 1e-8;
  Eigen::MatrixXd H(kVars, kVars);
  int active_rows = 0;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    SCOPED_TRACE(seed);
    soft_problem(&qp, &dense, seed, &H);
    ASSERT_EQ(qp.solve(500, false), QpStatus::kOptimal);
    ASSERT_EQ(dense.solve(500, false), QpStatus::kOptimal);
    EXPECT_LT(soft_kkt(qp, H), tol);
    for (int i = 0; i < kVars; ++i)
      EXPECT_NEAR(double(qp.solution()[i]), double(dense.solution()[i]), 50 * tol);
    for (int j = 0; j < kPairs; ++j) active_rows += qp.constraint_multipliers()[j] != T(0);
    // Warm: the next problem of a sequence (g moved), with the factorisation reused (H unchanged).
    Rng rng(seed + 7);
    for (int i = 0; i < 4 * kStages; ++i) qp.g()[i] += T(rng.uniform(-2, 2));
    const QpStatus st = qp.solve(500, true);
    ASSERT_EQ(st, QpStatus::kOptimal);
    EXPECT_LT(soft_kkt(qp, H), tol);
  }
  EXPECT_GT(active_rows, 20);  // the rows bind (otherwise this tests nothing)
}

// The NMPC's usual tick: a new H, and a warm start whose active set is the slacks' bounds
// (variables decoupled in H). The solver then forms no J = L^-T: two triangular solves give the
// solution when nothing else binds (no iteration; checked against the closed form), and when a
// row is violated it falls back to the full method (same solution as a cold start).
TYPED_TEST(SoftRowsTest, WarmStartOnDecoupledBoundsWithoutTheInverse) {
  using T = TypeParam;
  static SoftQp<T> qp;
  static DenseRowsQp<T> dense;
  const double tol = sizeof(T) <= 4 ? 2e-3 : 1e-8;
  constexpr int nu = 4 * kStages;
  Eigen::MatrixXd H(kVars, kVars);
  const auto write_h = [&]() {
    for (int i = 0; i < kVars; ++i)
      for (int j = 0; j < kVars; ++j) qp.H()[i * kVars + j] = T(H(i, j));
  };
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    SCOPED_TRACE(seed);
    soft_problem(&qp, &dense, seed, &H);
    for (int i = 0; i < nu; ++i) {
      qp.lb()[i] = T(-100);
      qp.ub()[i] = T(100);
    }
    for (int j = 0; j < kPairs; ++j) {
      qp.lbA()[j] = T(-1e4);
      qp.ubA()[j] = T(1e4);
    }
    ASSERT_EQ(qp.solve(500, false), QpStatus::kOptimal);
    EXPECT_EQ(qp.active_set_size(), kNs);  // the slacks at 0
    Rng rng(seed + 3);
    write_h();
    for (int i = 0; i < nu; ++i) qp.g()[i] += T(rng.uniform(-1, 1));
    ASSERT_EQ(qp.solve(500, true), QpStatus::kOptimal);
    EXPECT_EQ(qp.iterations(), 0);
    EXPECT_EQ(qp.active_set_size(), kNs);
    EXPECT_LT(soft_kkt(qp, H), tol);
    Eigen::VectorXd g(nu);
    for (int i = 0; i < nu; ++i) g[i] = double(qp.g()[i]);
    const Eigen::VectorXd z = -H.topLeftCorner(nu, nu).ldlt().solve(g);
    for (int i = 0; i < nu; ++i)
      EXPECT_NEAR(double(qp.solution()[i]), z[i], tol * (1 + std::fabs(z[i])));
    for (int s = 0; s < kNs; ++s) {
      EXPECT_EQ(qp.solution()[nu + s], T(0));
      EXPECT_NEAR(double(qp.bound_multipliers()[nu + s]), double(qp.g()[nu + s]), tol * 50);
    }
    // A row now binds: the warm start on the slacks is not the solution any more.
    write_h();
    const int r = kPairs - 1;
    const T v = qp.row_value(r, -1, qp.solution());
    qp.ubA()[r] = v - T(0.5);
    qp.lbA()[r] = v - T(2);
    ASSERT_EQ(qp.solve(500, true), QpStatus::kOptimal);
    EXPECT_GT(qp.iterations(), 0);
    EXPECT_LT(soft_kkt(qp, H), tol);
    T warm_z[kVars];
    for (int i = 0; i < kVars; ++i) warm_z[i] = qp.solution()[i];
    write_h();
    qp.reset_warm_start();
    ASSERT_EQ(qp.solve(500, false), QpStatus::kOptimal);
    for (int i = 0; i < kVars; ++i)
      EXPECT_NEAR(double(warm_z[i]), double(qp.solution()[i]), 50 * tol);
  }
}

TYPED_TEST(SoftRowsTest, SetRowRejectsLayoutsOutsideTheStore) {
  using T = TypeParam;
  static SoftQp<T> qp;
  EXPECT_FALSE(qp.set_row(0, kStore - 3, 4));
  EXPECT_FALSE(qp.set_row(kPairs, 0, 4));
  EXPECT_FALSE(qp.set_row(0, 0, kVars + 1));
  EXPECT_FALSE(qp.set_row(0, 0, 4, kVars));
  EXPECT_TRUE(qp.set_row(0, kStore - 4, 4, kVars - 1, T(1), T(-1)));
}

// A solve without a new H reuses the factorisation: same result as writing H again.
TYPED_TEST(QpTest, UnchangedHessianReusesTheFactorisation) {
  using T = TypeParam;
  static Qp<T> a;
  static Qp<T> b;
  for (uint64_t seed = 1; seed <= 6; ++seed) {
    random_problem(&a, 18, 8, seed, 0.3);
    random_problem(&b, 18, 8, seed, 0.3);
    ASSERT_EQ(a.solve(500, false), QpStatus::kOptimal);
    ASSERT_EQ(b.solve(500, false), QpStatus::kOptimal);
    Rng rng(seed + 3);
    for (int i = 0; i < 18; ++i) {
      const T dg = T(rng.uniform(-1, 1));
      a.g()[i] += dg;
      b.g()[i] += dg;
    }
    // b gets its H written again (a fresh factorisation), a reuses its rotated J.
    set_hessian(&b, hessians().at(&a));
    ASSERT_EQ(a.solve(500, true), QpStatus::kOptimal);
    ASSERT_EQ(b.solve(500, true), QpStatus::kOptimal);
    for (int i = 0; i < 18; ++i)
      EXPECT_NEAR(double(a.solution()[i]), double(b.solution()[i]), 20 * test::tol<T>());
    expect_kkt(a);
  }
}

}  // namespace
}  // namespace nmpcm::core

namespace nmpcm::core {
namespace {

// Warm start with many active bounds on the first variables (the NMPC's saturated first
// inputs): the factorisation is permuted so that they are re-added without rotations. The
// warm solve of the same problem needs no iteration and agrees with a cold solve; a nearby
// problem meets KKT.
TYPED_TEST(QpTest, WarmStartWithEarlyBoundsActiveAgreesWithColdStart) {
  using T = TypeParam;
  static Qp<T> warm;
  static Qp<T> cold;
  for (uint64_t seed = 1; seed <= 6; ++seed) {
    SCOPED_TRACE(seed);
    random_problem(&warm, kN, 6, seed, 0.3);
    for (int i = 0; i < kN / 2; ++i) warm.g()[i] = T(i % 2 == 0 ? 400 : -400);
    ASSERT_EQ(warm.solve(500, false), QpStatus::kOptimal);
    int early = 0;
    for (int i = 0; i < kN / 2; ++i) early += warm.bound_multipliers()[i] != T(0);
    ASSERT_GE(early, kN / 3);
    // Same problem, H written again (a new factorisation, permuted for the warm-start bounds).
    set_hessian(&warm, hessians().at(&warm));
    ASSERT_EQ(warm.solve(500, true), QpStatus::kOptimal);
    EXPECT_EQ(warm.iterations(), 0);
    expect_kkt(warm);
    // A nearby problem, warm, against the same problem solved cold.
    Rng rng(seed + 11);
    for (int i = 0; i < kN; ++i) warm.g()[i] += T(rng.uniform(-20, 20));
    set_hessian(&warm, hessians().at(&warm));
    ASSERT_EQ(warm.solve(500, true), QpStatus::kOptimal);
    expect_kkt(warm);
    random_problem(&cold, kN, 6, seed, 0.3);
    for (int i = 0; i < kN; ++i) cold.g()[i] = warm.g()[i];
    ASSERT_EQ(cold.solve(500, false), QpStatus::kOptimal);
    for (int i = 0; i < kN; ++i)
      EXPECT_NEAR(double(warm.solution()[i]), double(cold.solution()[i]), 100 * test::tol<T>());
  }
}

}  // namespace
}  // namespace nmpcm::core
