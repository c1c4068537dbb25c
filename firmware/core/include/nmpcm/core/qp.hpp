// Dense convex QP solver for the condensed NMPC subproblem.
//
//   minimise   0.5 z' H z + g' z
//   subject to lb  <= z   <= ub     (simple bounds, handled as +-e_i, never as dense rows)
//              lbA <= A z <= ubA    (general two-sided constraints)
//
// Method: the dual active-set method of Goldfarb and Idnani (1983). It keeps
// J = L^-T Q (H = L L', Q from the QR factorisation of L^-1 N_active) and the
// upper-triangular R of that QR, and updates both with Givens rotations when a
// constraint enters or leaves the active set, so one iteration costs O(n^2)
// (O(n) extra for a simple bound, O(n m) to evaluate the general rows). Warm
// start re-adds the previous active set to the new factorisation; while that set holds only
// bounds on variables decoupled in H (the NMPC's slacks), J is not formed: the solution on it
// comes from two triangular solves with L, and J only when that is not optimal
// (collect_pending / solve_pending). A singular
// (positive semi-definite) H is handled by proximal-point outer iterations on
// H + eps I (see docs/controller.md). No heap, no exceptions; all storage is inside
// the object (see workspace_bytes()).
//
// This header declares the solver; the vector kernels it runs on (dot products, axpy, copies,
// finite scans, back-substitution, with their SSE / Cortex-M7 forms) are in kernels.hpp, and
// the definitions in qp/factorize.hpp (H = L L', J = L^-T, the warm-start permutation),
// qp/active_set.hpp (adding and dropping constraints, the lazy warm start) and qp/solve.hpp
// (the equality-constrained subproblem, the dual iterations, prepare_factorization, solve).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "nmpcm/core/kernels.hpp"

// The steps that factorize(), prepare_factorization() and solve() are split into for reading
// (sort_warm_start, ..., publish) are always inlined: the compiled code is the one function's,
// so the split costs no instructions.
#if defined(__GNUC__)
#define NMPCM_QP_STEP __attribute__((always_inline)) inline
#else
#define NMPCM_QP_STEP inline
#endif

namespace nmpcm::core {

// Outcome of DenseQp::solve(). Same order as nmpc's SolverStatus.
enum class QpStatus : uint8_t {
  kOptimal,        // KKT conditions hold within the tolerances
  kMaxIterations,  // iteration limit reached; solution() is the last iterate clipped to [lb, ub]
  kInfeasible,     // constraints cannot be met; solution() keeps the previous solution
  kNanDetected     // NaN in the data or the iterates; solution() keeps the previous solution
};

// Tolerances of DenseQp. Defaults depend on the precision of T.
template <typename T>
struct QpSettings {
  T primal_tol;        // accepted violation of n'z >= b, relative to (|n| + |b|)
  T dependency_tol;    // |J2' n| / |J' n| below this: n is (nearly) a combination of active normals
  T singular_tol;      // Cholesky pivot / max diag(H) below this: H is treated as singular
  T prox_eps_rel;      // proximal weight relative to max(1, max diag(H)) when H is singular
  T equality_tol;      // ub - lb at or below this (absolute): the pair is an equality
  int max_prox_outer;  // cap on proximal outer iterations (each also counts as one iteration)

  // Defaults tuned for float (24-bit mantissa) or double.
  static constexpr QpSettings defaults() {
    if constexpr (sizeof(T) <= 4) {
      return QpSettings{T(1e-5), T(3e-5), T(1e-4), T(1e-3), T(0), 200};
    } else {
      return QpSettings{T(1e-10), T(1e-10), T(1e-10), T(1e-6), T(0), 200};
    }
  }
};

// Dense QP with compile-time maximum sizes.
//
// H: written by the caller into H() (row stride kMaxVars, H(i, j) = H()[i * kMaxVars + j]);
// only the upper triangle (j >= i) is read. The factorisation overwrites that storage (it is
// the solver's J), so write H again before the next solve() when it changes; a solve() without
// a new H (no non-const H() call since the last factorisation) reuses the factorisation.
//
// General rows: row j is   lbA_j <= a_j' z + c_j z_e <= ubA_j, where a_j is a dense prefix
// (coefficients of z_0..z_{len_j - 1}) at an offset in the row store (rows may share a prefix),
// and c_j z_e an optional extra coefficient on one column e_j with its own value on each side:
// lower side  a_j' z + c_lo_j z_e >= lbA_j,  upper side  a_j' z + c_hi_j z_e <= ubA_j.
// (The NMPC's soft state bounds are such pairs: Gamma du + s >= lo and Gamma du - s <= hi with the
// slack s >= 0, one prefix per stage and state.) With c_lo != c_hi the two sides have different
// normals; they are never active together, which is exact when both cannot be violated at once
// (true for those soft pairs: a'z - s = hi and a'z + s < lo would need s < 0).
// After resize() the layout is dense: row j at offset j * kMaxVars, length n, no extra column
// (A()[j * kMaxVars + i], needs kRowStore >= kMaxVars * kMaxCons); set_row() changes it.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore = (kMaxVars * kMaxCons)>
class DenseQp {
  static_assert(kMaxVars > 0, "need at least one variable");
  static_assert(kMaxVars + kMaxCons < 32767, "constraint ids are int16");
  static_assert(kMaxCons >= 0, "constraint count cannot be negative");
  static_assert(kRowStore >= 0, "row store size cannot be negative");
  static constexpr int kC = kMaxCons > 0 ? kMaxCons : 1;  // storage size (no zero-length arrays)
  static constexpr int kRS = kRowStore > 0 ? kRowStore : 1;
  static constexpr size_t kNv = static_cast<size_t>(kMaxVars);  // array extents
  static constexpr size_t kNc = static_cast<size_t>(kC);
  static constexpr size_t kNr = static_cast<size_t>(kRS);
  static constexpr size_t kNtri = kNv * (kNv + 1) / 2;  // packed triangle
  static constexpr bool kDenseDefault =
      static_cast<long long>(kRowStore) >= static_cast<long long>(kMaxVars) * kMaxCons;

 public:
  using Scalar = T;
  static constexpr int kStride = kMaxVars;  // row stride of H() and of the default A() layout

  DenseQp() { resize(kMaxVars, kMaxCons); }

  // Set the active sizes (clamped to the maxima); clears the data to an
  // unconstrained zero problem (H = I, g = 0, bounds +-inf), the default dense row layout
  // (when the row store holds it; otherwise every row is empty) and the warm start.
  void resize(int n_vars, int n_cons) {
    n_ = n_vars < 0 ? 0 : (n_vars > kMaxVars ? kMaxVars : n_vars);
    m_ = n_cons < 0 ? 0 : (n_cons > kMaxCons ? kMaxCons : n_cons);
    const T inf = std::numeric_limits<T>::infinity();
    for (size_t i = 0; i < kNv * kNv; ++i) J_[i] = T(0);
    for (int i = 0; i < kMaxVars; ++i) {
      J_[i * kMaxVars + i] = T(1);
      g_[i] = T(0);
      lb_[i] = -inf;
      ub_[i] = inf;
      sol_[i] = T(0);
      ybound_[i] = T(0);
    }
    for (size_t i = 0; i < kNr; ++i) rows_[i] = T(0);
    for (int j = 0; j < kC; ++j) {
      row_off_[j] = kDenseDefault ? j * kMaxVars : 0;
      row_len_[j] = static_cast<int16_t>(kDenseDefault ? n_ : 0);
      row_col_[j] = -1;
      row_clo_[j] = T(0);
      row_chi_[j] = T(0);
      lbA_[j] = -inf;
      ubA_[j] = inf;
      ycons_[j] = T(0);
    }
    q_ = 0;
    stage_ = Stage::kCold;
    factor_ = Factor::kInputH;
    iterations_ = 0;
  }

  int n_vars() const { return n_; }
  int n_cons() const { return m_; }

  // R's storage lent to the caller as workspace (kWorkspace values): free from the end of a
  // solve() until the next prepare_factorization() (or a solve() that prepares), which rebuild
  // R from the active set and overwrite it. (The NMPC condenses and runs its line search there.)
  static constexpr int kWorkspace = static_cast<int>(kNtri);
  T* workspace() { return R_; }

  // Problem data, written by the caller before solve().
  T* H() {  // kMaxVars x kMaxVars, upper triangle read; marks H as new
    factor_ = Factor::kInputH;
    return J_;
  }
  T* g() { return g_; }     // n
  T* lb() { return lb_; }   // n, -inf allowed
  T* ub() { return ub_; }   // n, +inf allowed
  T* A() { return rows_; }  // the row store; in the default layout kMaxCons x kMaxVars
  T* row_store() { return rows_; }
  T* lbA() { return lbA_; }          // m, -inf allowed
  T* ubA() { return ubA_; }          // m, +inf allowed
  const T* H() const { return J_; }  // meaningful only before the factorisation
  const T* g() const { return g_; }
  const T* lb() const { return lb_; }
  const T* ub() const { return ub_; }
  const T* A() const { return rows_; }
  const T* row_store() const { return rows_; }
  const T* lbA() const { return lbA_; }
  const T* ubA() const { return ubA_; }

  // Layout of row j: prefix of `length` coefficients at `offset` in the row store, and the
  // extra coefficient on column extra_col (-1: none) with lower_coef / upper_coef on the two
  // sides. False (nothing changed) when it does not fit.
  bool set_row(int j, int offset, int length, int extra_col = -1, T lower_coef = T(0),
               T upper_coef = T(0)) {
    if (j < 0 || j >= kMaxCons || offset < 0 || length < 0 || length > kMaxVars ||
        offset + length > kRowStore || extra_col < -1 || extra_col >= kMaxVars) {
      return false;
    }
    row_off_[j] = offset;
    row_len_[j] = static_cast<int16_t>(length);
    row_col_[j] = static_cast<int16_t>(extra_col);
    row_clo_[j] = extra_col >= 0 ? lower_coef : T(0);
    row_chi_[j] = extra_col >= 0 ? upper_coef : T(0);
    return true;
  }
  // Coefficient of z_i in row j on one side (+1 lower, -1 upper), and a_j'z + c z_e.
  T row_coefficient(int j, int i, int side) const {
    T a = i < row_len_[j] ? rows_[row_off_[j] + i] : T(0);
    if (i == row_col_[j]) a += side > 0 ? row_clo_[j] : row_chi_[j];
    return a;
  }
  T row_value(int j, int side, const T* z) const {
    const T* a = rows_ + row_off_[j];
    const int len = row_len_[j];
    T s = T(0);
    for (int i = 0; i < len; ++i) s += a[i] * z[i];
    if (row_col_[j] >= 0) s += (side > 0 ? row_clo_[j] : row_chi_[j]) * z[row_col_[j]];
    return s;
  }

  // Tolerances; change before solve().
  QpSettings<T>& settings() { return settings_; }
  const QpSettings<T>& settings() const { return settings_; }

  // Forget the active set so the next warm start is a cold start.
  void reset_warm_start() {
    q_ = 0;
    stage_ = Stage::kCold;
  }

  // Solve the problem. max_iterations bounds the number of active-set changes
  // (and proximal outer iterations). warm_start: start from the active set of
  // the previous solve. The factorisation of H is rebuilt from H() unless
  // prepare_factorization() was called since the last solve.
  QpStatus solve(int max_iterations, bool warm_start);

  // The part of solve() that needs only H, the rows, lb and ub: factorise H and re-add the
  // previous active set (warm_start) to the factorisation. Call it when those are final
  // and before g, lbA, ubA are known (the NMPC's preparation phase); the next solve() then
  // only runs the iterations. kOptimal when ready; kNanDetected if H or A is not finite or
  // H is not positive (semi-)definite (solve() then returns that status).
  QpStatus prepare_factorization(bool warm_start);

  const T* solution() const { return sol_; }  // n; never NaN
  // Multipliers with H z + g = y_bound + sum_j y_j n_j, n_j the normal of the side y_j
  // belongs to: y >= 0 where a lower side is active, y <= 0 where an upper side is active,
  // 0 where inactive.
  const T* bound_multipliers() const { return ybound_; }      // n
  const T* constraint_multipliers() const { return ycons_; }  // m
  int iterations() const {
    return iterations_;
  }  // active-set changes (+ proximal outer) of the last solve
  int active_set_size() const { return q_; }  // constraints in the final active set
  bool regularized() const {
    return regularized_;
  }  // last solve used proximal iterations (singular H)

  // Bytes of storage of one solver object (data + factorisation + workspace).
  static constexpr size_t workspace_bytes() { return sizeof(DenseQp); }

 private:
  // Constraint ids: 0..n-1 simple bound on z_i; n..n+m-1 general row j = id - n.
  // An oriented constraint is (id, side): n'z >= b with n = side * e_i or side * (a_j + c e),
  // b = lb (side +1) or -ub (side -1).

  T& J(int i, int j) { return J_[i * kMaxVars + j]; }
  // R upper triangular, packed by columns: R(i, j), i <= j.
  T& R(int i, int j) { return R_[j * (j + 1) / 2 + i]; }

  T bound_value(int id, int side) const {
    if (id < n_) return side > 0 ? lb_[id] : -ub_[id];
    return side > 0 ? lbA_[id - n_] : -ubA_[id - n_];
  }
  bool is_equality(int id) const {
    if (id < n_) return ub_[id] - lb_[id] <= settings_.equality_tol;
    const int j = id - n_;
    return row_clo_[j] == row_chi_[j] && ubA_[j] - lbA_[j] <= settings_.equality_tol;
  }
  // d = J' n.
  void compute_d(int id, int side) {
    if (id < n_) {
      const T* row = J_ + id * kMaxVars;
      if (side > 0) {
        kernels::copy(d_, row, n_);
      } else {
        for (int j = 0; j < n_; ++j) d_[j] = -row[j];
      }
      return;
    }
    const int r = id - n_;
    const T* a = rows_ + row_off_[r];
    const int len = row_len_[r];
    for (int j = 0; j < n_; ++j) d_[j] = T(0);
    for (int i = 0; i < len; ++i) {
      const T ai = side > 0 ? a[i] : -a[i];
      if (ai == T(0)) continue;
      kernels::axpy(d_, ai, J_ + i * kMaxVars, n_);
    }
    const int e = row_col_[r];
    if (e >= 0) {
      const T c = side > 0 ? row_clo_[r] : -row_chi_[r];
      if (c != T(0)) kernels::axpy(d_, c, J_ + e * kMaxVars, n_);
    }
  }
  // |normal| of one side of row j (computed when the row is violated: rarely).
  T row_norm(int j, int side) const {
    const T* a = rows_ + row_off_[j];
    const int len = row_len_[j];
    T s = T(0);
    for (int i = 0; i < len; ++i) s += a[i] * a[i];
    const int e = row_col_[j];
    if (e >= 0) {
      const T c = side > 0 ? row_clo_[j] : row_chi_[j];
      const T ae = e < len ? a[e] : T(0);
      s += T(2) * c * ae + c * c;
    }
    return s > T(0) ? std::sqrt(s) : T(0);
  }

  // Rotation with c a + s b = h, c b - s a = 0. Scaled: in float, a * a + b * b of tiny
  // entries (the J of a badly scaled H holds some below 1e-19) underflows to 0 and the
  // unscaled form turns the whole factorisation into NaN.
  static void givens(T a, T b, T* c, T* s, T* h) {
    const T aa = std::fabs(a);
    const T ab = std::fabs(b);
    const T mx = aa > ab ? aa : ab;
    const T an = a / mx;
    const T bn = b / mx;
    const T hn = std::sqrt(an * an + bn * bn);
    *c = an / hn;
    *s = bn / hn;
    *h = mx * hn;
  }

  // What J_ holds.
  enum class Factor : uint8_t {
    kInputH,    // the caller's H (upper triangle): the next preparation factorises it
    kFailed,    // a permuted H that did not factorise (not the caller's H any more)
    kCholesky,  // the Cholesky factor L (lower triangle), J = L^-T not formed yet; R_ holds
                // diag(H), and the first q_ entries of act_id_ are bounds on variables
                // decoupled in H that are in no factorisation yet (see collect_pending)
    kJ          // J = L^-T Q of the active set (H is gone)
  };
  // What the active set (act_id_, act_side_, q_) holds between calls.
  enum class Stage : uint8_t {
    kCold,         // nothing to warm start from
    kSolved,       // the final active set of the last successful solve()
    kPrepared,     // prepare_factorization() ran since the last solve(), from a cold start
    kPreparedWarm  // ... and re-added a previous active set
  };

  // qp/factorize.hpp
  bool matrices_finite() const;
  bool vectors_finite() const;
  bool factorize(T shift);
  void form_j();
  bool permute_for_bounds(int prev_q);
  void unpermute_rows();
  // qp/active_set.hpp
  int most_violated(int* side, T* slack) const;
  bool add_active(int id, int side, T multiplier);
  bool add_tail_bound(int id, int side);
  void drop_active(int k, bool rotate_w = false);
  bool collect_pending(int prev_q);
  void add_pending();
  bool solve_pending();
  // qp/solve.hpp
  void eqp_gradient(const T* gw);
  void eqp_multipliers();
  void eqp_primal();
  bool drop_negative_multipliers(const T* gw, int max_iterations);
  QpStatus dual_iterations(int max_iterations);
  void write_outputs(const T* z);
  NMPCM_QP_STEP void sort_warm_start(int prev_q);
  NMPCM_QP_STEP bool factorize_input(int prev_q, bool* permuted, bool* fresh_j);
  NMPCM_QP_STEP void readd_active_set(int prev_q, bool permuted, bool fresh_j);
  NMPCM_QP_STEP QpStatus check_data() const;
  NMPCM_QP_STEP bool complete_active_set();
  NMPCM_QP_STEP QpStatus proximal_iterations(int max_iterations, bool warm);
  NMPCM_QP_STEP QpStatus publish(QpStatus status);

  // Problem data.
  int n_ = 0;
  int m_ = 0;
  T g_[kNv];
  T lb_[kNv];
  T ub_[kNv];
  T rows_[kNr];           // row store
  int32_t row_off_[kNc];  // offset of row j's prefix in rows_
  int16_t row_len_[kNc];  // prefix length
  int16_t row_col_[kNc];  // extra column, -1 none
  T row_clo_[kNc];        // extra coefficient, lower side
  T row_chi_[kNc];        // extra coefficient, upper side
  T lbA_[kNc];
  T ubA_[kNc];
  QpSettings<T> settings_ = QpSettings<T>::defaults();

  // Factorisation and active set.
  T J_[kNv * kNv];           // H on input (upper triangle); then J = L^-T Q, n x n, columns
                             // 0..q-1 belong to the active normals
  T R_[kNtri];               // q x q upper triangular (packed), J' N_active = [R; 0]; during
                             // the factorisation its first n entries keep diag(H)
  int q_ = 0;                // active constraints
  int16_t act_id_[kNv];      // q, constraint id of each active constraint
  int8_t act_side_[kNv];     // q, +1 lower side, -1 upper side
  T u_[kNv];                 // q, multipliers (>= 0 for inequalities)
  int8_t state_[kNv + kNc];  // n + m: 0 inactive, +1 / -1 active side
  int16_t first_[kNv];       // envelope of H (factorize())
  int16_t perm_[kNv];        // factorisation order: position i holds variable perm_[i]
  Factor factor_ = Factor::kInputH;  // what J_ holds
  Stage stage_ = Stage::kCold;       // what the active set holds between calls
  bool regularized_ = false;         // the factorisation is of H + prox_eps_ I
  QpStatus prepare_status_ = QpStatus::kOptimal;
  T prox_eps_ = T(0);

  // Iterates and workspace.
  T z_[kNv];   // current primal iterate
  T zs_[kNv];  // primal step direction
  T d_[kNv];   // J' n of the entering constraint
  T r_[kNv];   // dual step direction, q
  T w_[kNv];   // scratch
  int iterations_ = 0;

  // Outputs.
  T sol_[kNv];
  T ybound_[kNv];
  T ycons_[kNc];
};

}  // namespace nmpcm::core

#include "nmpcm/core/qp/active_set.hpp"
#include "nmpcm/core/qp/factorize.hpp"
#include "nmpcm/core/qp/solve.hpp"
