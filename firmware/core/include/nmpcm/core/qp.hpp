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
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>

// Lane shuffle of two 4-float vectors with constant indices (0..3: a's lanes, 4..7: b's):
// GCC's __builtin_shuffle, clang's __builtin_shufflevector (clang builds the fuzz targets).
#if defined(__clang__)
#define NMPCM_QP_SHUFFLE(a, b, i0, i1, i2, i3) __builtin_shufflevector(a, b, i0, i1, i2, i3)
#else
#define NMPCM_QP_SHUFFLE(a, b, i0, i1, i2, i3) \
  __builtin_shuffle(a, b, nmpcm::core::detail::ShuffleMask{i0, i1, i2, i3})
namespace nmpcm::core::detail {
typedef int ShuffleMask __attribute__((vector_size(16)));
}  // namespace nmpcm::core::detail
#endif

// Cortex-M7 (ARMv7E-M with an FPU, float): dot(), dot4() and dot4x4() load 4-float chunks with
// one vldmia (inline asm; GCC emits one vldr per float). Same arithmetic as the portable loops.
#if !defined(NMPCM_QP_M7_VLDM)
#if defined(__ARM_ARCH_7EM__) && defined(__ARM_FP) && (__ARM_FP & 4) && defined(__GNUC__)
#define NMPCM_QP_M7_VLDM 1
#else
#define NMPCM_QP_M7_VLDM 0
#endif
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
template <typename T, int kMaxVars, int kMaxCons, int kRowStore = kMaxVars * kMaxCons>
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
  static constexpr bool kDenseDefault = static_cast<long long>(kRowStore) >=
                                        static_cast<long long>(kMaxVars) * kMaxCons;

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
    have_active_set_ = false;
    prepared_ = false;
    h_is_input_ = true;
    factor_bad_ = false;
    j_is_l_ = false;
    iterations_ = 0;
  }

  int n_vars() const { return n_; }
  int n_cons() const { return m_; }

  // Problem data, written by the caller before solve().
  T* H() {  // kMaxVars x kMaxVars, upper triangle read; marks H as new
    h_is_input_ = true;
    factor_bad_ = false;
    return J_;
  }
  T* g() { return g_; }      // n
  T* lb() { return lb_; }    // n, -inf allowed
  T* ub() { return ub_; }    // n, +inf allowed
  T* A() { return rows_; }   // the row store; in the default layout kMaxCons x kMaxVars
  T* row_store() { return rows_; }
  T* lbA() { return lbA_; }  // m, -inf allowed
  T* ubA() { return ubA_; }  // m, +inf allowed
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
    have_active_set_ = false;
    prepared_ = false;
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
        copy(d_, row, n_);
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
      const T* row = J_ + i * kMaxVars;
      for (int j = 0; j < n_; ++j) d_[j] += ai * row[j];
    }
    const int e = row_col_[r];
    if (e >= 0) {
      const T c = side > 0 ? row_clo_[r] : -row_chi_[r];
      if (c != T(0)) {
        const T* row = J_ + e * kMaxVars;
        for (int j = 0; j < n_; ++j) d_[j] += c * row[j];
      }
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

  // a'b over len entries, four partial sums (fewer loop instructions, shorter FP chains).
  // On x86-64 (SSE2 is its baseline) in float the four sums are the lanes of one vector: the
  // same operations in the same order, so the same result as the scalar form, in a quarter
  // of the instructions.
  static T dot(const T* a, const T* b, int len) {
#if defined(__SSE2__)
    if constexpr (std::is_same_v<T, float>) {
      typedef float V4 __attribute__((vector_size(16)));
      V4 acc = {0.0f, 0.0f, 0.0f, 0.0f};
      int k = 0;
      for (; k + 4 <= len; k += 4) {
        V4 va, vb;
        std::memcpy(&va, a + k, sizeof va);
        std::memcpy(&vb, b + k, sizeof vb);
        acc += va * vb;
      }
      float s0 = acc[0];
      for (; k < len; ++k) s0 += a[k] * b[k];
      return (s0 + acc[1]) + (acc[2] + acc[3]);
    } else if constexpr (std::is_same_v<T, double>) {
      typedef double V2 __attribute__((vector_size(16)));
      V2 acc01 = {0.0, 0.0};
      V2 acc23 = {0.0, 0.0};
      int k = 0;
      for (; k + 4 <= len; k += 4) {
        V2 va, vb, vc, vd;
        std::memcpy(&va, a + k, sizeof va);
        std::memcpy(&vb, b + k, sizeof vb);
        std::memcpy(&vc, a + k + 2, sizeof vc);
        std::memcpy(&vd, b + k + 2, sizeof vd);
        acc01 += va * vb;
        acc23 += vc * vd;
      }
      double s0 = acc01[0];
      for (; k < len; ++k) s0 += a[k] * b[k];
      return (s0 + acc01[1]) + (acc23[0] + acc23[1]);
    }
#endif
    T s0 = T(0), s1 = T(0), s2 = T(0), s3 = T(0);
    int k = 0;
#if NMPCM_QP_M7_VLDM
    if constexpr (std::is_same_v<T, float>) {
      // The loop below with one vldmia per 4-float chunk of a and of b (same vfma chains).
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
            : "cc", "memory", "s0", "s1", "s2", "s3", "s4", "s5", "s6", "s7", "s8", "s9", "s10",
              "s11");
        s0 = acc[0], s1 = acc[1], s2 = acc[2], s3 = acc[3];
        k = (len >> 2) << 2;
      }
    }
#endif
    for (; k + 4 <= len; k += 4) {
      s0 += a[k] * b[k];
      s1 += a[k + 1] * b[k + 1];
      s2 += a[k + 2] * b[k + 2];
      s3 += a[k + 3] * b[k + 3];
    }
    for (; k < len; ++k) s0 += a[k] * b[k];
    return (s0 + s1) + (s2 + s3);
  }

  // dot(a_r, b, len) for the four rows a_r (b loaded once per chunk), each with dot()'s
  // arithmetic: the same results.
  static void dot4(const T* a0, const T* a1, const T* a2, const T* a3, const T* b, int len,
                   T out[4]) {
#if defined(__SSE2__)
    if constexpr (std::is_same_v<T, float>) {
      typedef float V4 __attribute__((vector_size(16)));
      V4 c0 = {0.0f, 0.0f, 0.0f, 0.0f};
      V4 c1 = c0, c2 = c0, c3 = c0;
      int k = 0;
      for (; k + 4 <= len; k += 4) {
        V4 vb, v0, v1, v2, v3;
        std::memcpy(&vb, b + k, sizeof vb);
        std::memcpy(&v0, a0 + k, sizeof v0);
        std::memcpy(&v1, a1 + k, sizeof v1);
        std::memcpy(&v2, a2 + k, sizeof v2);
        std::memcpy(&v3, a3 + k, sizeof v3);
        c0 += v0 * vb;
        c1 += v1 * vb;
        c2 += v2 * vb;
        c3 += v3 * vb;
      }
      float s0 = c0[0], s1 = c1[0], s2 = c2[0], s3 = c3[0];
      for (; k < len; ++k) {
        s0 += a0[k] * b[k];
        s1 += a1[k] * b[k];
        s2 += a2[k] * b[k];
        s3 += a3[k] * b[k];
      }
      out[0] = (s0 + c0[1]) + (c0[2] + c0[3]);
      out[1] = (s1 + c1[1]) + (c1[2] + c1[3]);
      out[2] = (s2 + c2[1]) + (c2[2] + c2[3]);
      out[3] = (s3 + c3[1]) + (c3[2] + c3[3]);
      return;
    }
#endif
    // Scalar (the Cortex-M7): each b[k] loaded once for the four rows.
    T s0[4] = {}, s1[4] = {}, s2[4] = {}, s3[4] = {};  // partial sums of row 0..3
    int k = 0;
#if NMPCM_QP_M7_VLDM
    if constexpr (std::is_same_v<T, float>) {
      // The same vfma chains as the loop below (so the same sums), but each 4-float chunk of b
      // and of the rows comes in with one vldmia: 23 instructions per chunk instead of ~43.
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
            : [pb] "+r"(pb), [p0] "+r"(p0), [p1] "+r"(p1), [p2] "+r"(p2), [p3] "+r"(p3),
              [n] "+r"(blocks)
            : [acc] "r"(acc), [z] "r"(zero)
            : "cc", "memory", "s0", "s1", "s2", "s3", "s4", "s5", "s6", "s7", "s8", "s9", "s10",
              "s11", "s12", "s13", "s14", "s15", "s16", "s17", "s18", "s19", "s20", "s21", "s22",
              "s23", "s24", "s25", "s26", "s27", "s28", "s29", "s30", "s31");
        for (int q = 0; q < 4; ++q) {
          s0[q] = acc[q];
          s1[q] = acc[4 + q];
          s2[q] = acc[8 + q];
          s3[q] = acc[12 + q];
        }
        k = (len >> 2) << 2;
      }
    }
#endif
    for (; k + 4 <= len; k += 4) {
      const T b0 = b[k], b1 = b[k + 1], b2 = b[k + 2], b3 = b[k + 3];
      s0[0] += a0[k] * b0;
      s0[1] += a0[k + 1] * b1;
      s0[2] += a0[k + 2] * b2;
      s0[3] += a0[k + 3] * b3;
      s1[0] += a1[k] * b0;
      s1[1] += a1[k + 1] * b1;
      s1[2] += a1[k + 2] * b2;
      s1[3] += a1[k + 3] * b3;
      s2[0] += a2[k] * b0;
      s2[1] += a2[k + 1] * b1;
      s2[2] += a2[k + 2] * b2;
      s2[3] += a2[k + 3] * b3;
      s3[0] += a3[k] * b0;
      s3[1] += a3[k + 1] * b1;
      s3[2] += a3[k + 2] * b2;
      s3[3] += a3[k + 3] * b3;
    }
    for (; k < len; ++k) {
      const T bk = b[k];
      s0[0] += a0[k] * bk;
      s1[0] += a1[k] * bk;
      s2[0] += a2[k] * bk;
      s3[0] += a3[k] * bk;
    }
    out[0] = (s0[0] + s0[1]) + (s0[2] + s0[3]);
    out[1] = (s1[0] + s1[1]) + (s1[2] + s1[3]);
    out[2] = (s2[0] + s2[1]) + (s2[2] + s2[3]);
    out[3] = (s3[0] + s3[1]) + (s3[2] + s3[3]);
  }

  // d[c][r] = a_r' b_c over len entries (0 when len <= 0) for the four rows
  // a_r = a + r * kMaxVars and the four rows b_c = b + c * kMaxVars: the Cholesky's 4 x 4
  // blocks (factorize()). Two passes of four rows against two, each row chunk loaded once
  // per pass; one sum per entry on the M7 and in the portable form, four lanes summed as
  // (l0 + l2) + (l1 + l3) with SSE.
  static void dot4x4(const T* a, const T* b, int len, T d[4][4]) {
    dot4x4p(a, b, b + kMaxVars, b + 2 * kMaxVars, b + 3 * kMaxVars, len, d);
  }
  // The same with the four b_c anywhere.
  static void dot4x4p(const T* a, const T* bc0, const T* bc1, const T* bc2, const T* bc3, int len,
                      T d[4][4]) {
    const T* a0 = a;
    const T* a1 = a + kMaxVars;
    const T* a2 = a1 + kMaxVars;
    const T* a3 = a2 + kMaxVars;
#if defined(__SSE2__)
    if constexpr (std::is_same_v<T, float>) {
      typedef float V4 __attribute__((vector_size(16)));
      for (int c = 0; c < 4; c += 2) {
        const float* b0 = c == 0 ? bc0 : bc2;
        const float* b1 = c == 0 ? bc1 : bc3;
        const V4 zero = {0.0f, 0.0f, 0.0f, 0.0f};
        V4 x0 = zero, x1 = zero, x2 = zero, x3 = zero;  // rows 0..3 against b0
        V4 y0 = zero, y1 = zero, y2 = zero, y3 = zero;  // rows 0..3 against b1
        int k = 0;
        for (; k + 4 <= len; k += 4) {
          V4 vb0, vb1, v;
          std::memcpy(&vb0, b0 + k, sizeof vb0);
          std::memcpy(&vb1, b1 + k, sizeof vb1);
          std::memcpy(&v, a0 + k, sizeof v);
          x0 += v * vb0;
          y0 += v * vb1;
          std::memcpy(&v, a1 + k, sizeof v);
          x1 += v * vb0;
          y1 += v * vb1;
          std::memcpy(&v, a2 + k, sizeof v);
          x2 += v * vb0;
          y2 += v * vb1;
          std::memcpy(&v, a3 + k, sizeof v);
          x3 += v * vb0;
          y3 += v * vb1;
        }
        // Lane sums of four vectors into one (a 4 x 4 transpose folded into the adds).
        const auto hsum4 = [](V4 p0, V4 p1, V4 p2, V4 p3) {
          const V4 u = NMPCM_QP_SHUFFLE(p0, p1, 0, 4, 1, 5) +
                       NMPCM_QP_SHUFFLE(p0, p1, 2, 6, 3, 7);
          const V4 w = NMPCM_QP_SHUFFLE(p2, p3, 0, 4, 1, 5) +
                       NMPCM_QP_SHUFFLE(p2, p3, 2, 6, 3, 7);
          return NMPCM_QP_SHUFFLE(u, w, 0, 1, 4, 5) + NMPCM_QP_SHUFFLE(u, w, 2, 3, 6, 7);
        };
        V4 sx = hsum4(x0, x1, x2, x3);
        V4 sy = hsum4(y0, y1, y2, y3);
        for (; k < len; ++k) {
          const V4 ak = {a0[k], a1[k], a2[k], a3[k]};
          sx += ak * b0[k];
          sy += ak * b1[k];
        }
        std::memcpy(d[c], &sx, sizeof sx);
        std::memcpy(d[c + 1], &sy, sizeof sy);
      }
      return;
    }
#endif
    for (int c = 0; c < 4; c += 2) {
      const T* b0 = c == 0 ? bc0 : bc2;
      const T* b1 = c == 0 ? bc1 : bc3;
      T x0 = T(0), x1 = T(0), x2 = T(0), x3 = T(0);
      T y0 = T(0), y1 = T(0), y2 = T(0), y3 = T(0);
      int k = 0;
#if NMPCM_QP_M7_VLDM
      if constexpr (std::is_same_v<T, float>) {
        // An odd 4-float chunk, then 8-float chunks: per chunk one vldmia for each of b0, b1
        // and the four rows and 2 vfma per row and float (one chain per entry, in k order as
        // the loop below: the same sums as with 4-float chunks, fewer loads and branches).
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
                "s11", "s12", "s13", "s14", "s15", "s16", "s17", "s18", "s19", "s20", "s21",
                "s22", "s23", "s24", "s25", "s26", "s27", "s28", "s29", "s30", "s31");
          k = (len >> 2) << 2;
          if (k == len) continue;
          x0 = acc[0], x1 = acc[1], x2 = acc[2], x3 = acc[3];
          y0 = acc[4], y1 = acc[5], y2 = acc[6], y3 = acc[7];
        }
      }
#endif
      for (; k < len; ++k) {
        const T u = b0[k], v = b1[k];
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

  // dst[0..len) = src[0..len) (no overlap). On the M7 (float) 8 floats per vldmia/vstmia pair:
  // GCC copies one float per vldmia/vstmia.
  static void copy(T* dst, const T* src, int len) {
    int k = 0;
#if NMPCM_QP_M7_VLDM
    if constexpr (std::is_same_v<T, float>) {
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
    }
#endif
    for (; k < len; ++k) dst[k] = src[k];
  }

  // w[k] += g[0] r0[k] + g[1] r1[k] + g[2] r2[k] + g[3] r3[k] for k < len, accumulated in that
  // order (one fma chain per entry). On the M7 (float) 4-float chunks with one vldmia per row
  // and one vldmia/vstmia of w: 24 instructions per 16 multiply-adds.
  static void axpy4(T* w, const T* r0, const T* r1, const T* r2, const T* r3, const T g[4],
                    int len) {
    int k = 0;
#if NMPCM_QP_M7_VLDM
    if constexpr (std::is_same_v<T, float>) {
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
            : [pw] "+r"(pw), [p0] "+r"(p0), [p1] "+r"(p1), [p2] "+r"(p2), [p3] "+r"(p3),
              [n] "+r"(blocks)
            : [g] "r"(g)
            : "cc", "memory", "s4", "s5", "s6", "s7", "s8", "s9", "s10", "s11", "s12", "s13",
              "s14", "s15", "s16", "s17", "s18", "s19", "s24", "s25", "s26", "s27");
        k = (len >> 2) << 2;
      }
    }
#endif
    const T g0 = g[0], g1 = g[1], g2 = g[2], g3 = g[3];  // (w may alias g for the compiler)
    for (; k < len; ++k) {
      T a = w[k];
      a += g0 * r0[k];
      a += g1 * r1[k];
      a += g2 * r2[k];
      a += g3 * r3[k];
      w[k] = a;
    }
  }

  static constexpr T kZeros[kNv] = {};  // zero_sum() (read-only data, not RAM)

  // The sum of a[k] * 0 over len entries: 0 when all are finite, NaN otherwise (entries may be
  // counted more than once). With SSE the tail is one more 4-float chunk ending at a + len
  // (overlapping the last full one) instead of a scalar loop.
  // The last four unknowns i-3..i of an upper-triangular solve, in place in v: c_k[j] is the
  // coefficient of unknown i-3+k in equation j (c3 the column of unknown i). neg: the four
  // solutions negated, unknown i first (for the axpy4 that subtracts their columns).
  static void back4(T* v, int i, const T* c3, const T* c2, const T* c1, const T* c0, T neg[4]) {
    const T x3 = v[i] / c3[i];
    const T x2 = (v[i - 1] - c3[i - 1] * x3) / c2[i - 1];
    const T x1 = (v[i - 2] - c3[i - 2] * x3 - c2[i - 2] * x2) / c1[i - 2];
    const T x0 = (v[i - 3] - c3[i - 3] * x3 - c2[i - 3] * x2 - c1[i - 3] * x1) / c0[i - 3];
    v[i] = x3;
    v[i - 1] = x2;
    v[i - 2] = x1;
    v[i - 3] = x0;
    neg[0] = -x3;
    neg[1] = -x2;
    neg[2] = -x1;
    neg[3] = -x0;
  }

  static T zero_sum(const T* a, int len) {
#if defined(__SSE2__)
    if constexpr (std::is_same_v<T, float>) {
      typedef float V4 __attribute__((vector_size(16)));
      if (len >= 4) {
        const V4 zero = {0.0f, 0.0f, 0.0f, 0.0f};
        V4 v;
        std::memcpy(&v, a + len - 4, sizeof v);
        V4 acc = v * zero;
        for (int k = 0; k + 4 <= len; k += 4) {
          std::memcpy(&v, a + k, sizeof v);
          acc += v * zero;
        }
        return (acc[0] + acc[1]) + (acc[2] + acc[3]);
      }
    }
#endif
    return dot(a, kZeros, len);
  }

  bool factorize(T shift);
  void form_j();
  bool collect_pending(int prev_q);
  void add_pending();
  bool solve_pending();
  int most_violated(int* side, T* slack) const;
  bool permute_for_bounds(int prev_q);
  void unpermute_rows();
  bool add_active(int id, int side, T multiplier);
  bool add_tail_bound(int id, int side);
  void drop_active(int k, bool rotate_w = false);
  void eqp_gradient(const T* gw);
  void eqp_multipliers();
  void eqp_primal();
  bool drop_negative_multipliers(const T* gw, int max_iterations);
  QpStatus dual_iterations(int max_iterations);
  bool matrices_finite() const;
  bool vectors_finite() const;
  void write_outputs(const T* z);

  // Problem data.
  int n_ = 0;
  int m_ = 0;
  T g_[kNv];
  T lb_[kNv];
  T ub_[kNv];
  T rows_[kNr];                // row store
  int32_t row_off_[kNc];       // offset of row j's prefix in rows_
  int16_t row_len_[kNc];       // prefix length
  int16_t row_col_[kNc];       // extra column, -1 none
  T row_clo_[kNc];             // extra coefficient, lower side
  T row_chi_[kNc];             // extra coefficient, upper side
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
  bool have_active_set_ = false;
  bool regularized_ = false;
  bool prepared_ = false;        // prepare_factorization() ran since the last solve()
  bool prepared_warm_ = false;   // ... and re-added a previous active set
  bool h_is_input_ = true;       // J_ holds H (not a factorisation)
  bool factor_bad_ = false;      // J_ holds neither (a permuted H that did not factorise)
  bool j_is_l_ = false;          // J_ holds the Cholesky factor L (lower triangle), J = L^-T
                                 // not formed yet, R_ holds diag(H), and the first q_ entries
                                 // of act_id_ are bounds on variables decoupled in H that are
                                 // in no factorisation yet (see collect_pending)
  QpStatus prepare_status_ = QpStatus::kOptimal;
  T prox_eps_ = T(0);

  // Iterates and workspace.
  T z_[kNv];      // current primal iterate
  T zs_[kNv];     // primal step direction
  T d_[kNv];      // J' n of the entering constraint
  T r_[kNv];      // dual step direction, q
  T w_[kNv];      // scratch
  int iterations_ = 0;

  // Outputs.
  T sol_[kNv];
  T ybound_[kNv];
  T ycons_[kNc];
};

// ---------------------------------------------------------------------------
// Implementation.

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::matrices_finite() const {
  // x * 0 is 0 for a finite x and NaN for inf or NaN, so the sum is 0 exactly when every
  // entry of H (upper triangle) and of the rows is finite (a branch-free scan): zero_sum()
  // over contiguous runs (SSE lanes on x86, dot() with zeros in vldmia chunks on the M7).
  bool nan_bound = false;
  for (int i = 0; i < n_; ++i) nan_bound |= (lb_[i] != lb_[i]) | (ub_[i] != ub_[i]);
  if (nan_bound) return false;
  T bad = T(0);
  if (h_is_input_) {  // else J_ holds the (finite) factorisation of an unchanged H
    for (int i = 0; i < n_; ++i) bad += zero_sum(J_ + i * kMaxVars + i, n_ - i);
  }
  for (int j = 0; j < m_; ++j) {
    bad += zero_sum(rows_ + row_off_[j], row_len_[j]);
    bad += row_clo_[j] * T(0) + row_chi_[j] * T(0);
  }
  return bad == T(0);
}

// NaN (not inf: infinite bounds are allowed) in the vectors.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::vectors_finite() const {
  for (int i = 0; i < n_; ++i) {
    if (!std::isfinite(g_[i]) || std::isnan(lb_[i]) || std::isnan(ub_[i])) return false;
  }
  for (int j = 0; j < m_; ++j) {
    if (std::isnan(lbA_[j]) || std::isnan(ubA_[j])) return false;
  }
  return true;
}

// Cholesky H + shift I = L L' in place: H is read from the upper triangle of J_ (and
// diag(H) kept in R_, free until the active set is built), L written to the lower triangle, so a
// failed attempt leaves H intact for a retry with a shift. (form_j() then makes J = L^-T, which
// overwrites H.) Returns false if a pivot is below singular_tol * max diag (H singular).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::factorize(T shift) {
  const int n = n_;
  const T* hdiag = R_;
  T max_diag = T(0);
  for (int i = 0; i < n; ++i) {
    const T h = hdiag[i];
    if (h > max_diag) max_diag = h;
  }
  const T pivot_min = settings_.singular_tol * (max_diag > T(1) ? max_diag : T(1));
  // Envelope: first_[i] = first k <= i with H(k, i) != 0. L keeps it (L(i, k) = 0 for
  // k < first_[i]), so the dot products below start there: the NMPC's slacks, decoupled in
  // H (first_ = i), cost nothing in either triangle.
  for (int i = 0; i < n; ++i) {
    int k = 0;
    while (k < i && J_[k * kMaxVars + i] == T(0)) ++k;
    first_[i] = static_cast<int16_t>(k);
  }
  // L lower triangular, row-major so the inner products run along rows. H(i, j), i > j, is
  // H(j, i) of the upper triangle: row j of J_, contiguous in i. Outside the envelope L is
  // written as 0, so a sum over k may start below a row's first_ (the extra terms are 0).
  //
  // Four columns j0..j0+3 at a time (left-looking, blocked): their 4 x 4 diagonal block, then
  // each group of four rows below, take the sums over the columns before j0 from dot4x4 (over
  // a multiple of four entries for the NMPC's dense inputs: no tail, no per-row reductions),
  // then the terms within the block by forward substitution with the diagonal block.
  int j0 = 0;
  for (; j0 + 4 <= n; j0 += 4) {
    T* p0 = J_ + j0 * kMaxVars;  // pivot rows j0..j0+3
    T* p1 = p0 + kMaxVars;
    T* p2 = p1 + kMaxVars;
    T* p3 = p2 + kMaxVars;
    int fp = first_[j0];
    for (int c = 1; c < 4; ++c) fp = first_[j0 + c] < fp ? first_[j0 + c] : fp;
    T d[4][4];
    dot4x4(p0 + fp, p0 + fp, j0 - fp, d);
    T inv[4];
    for (int c = 0; c < 4; ++c) {
      T* lc = p0 + c * kMaxVars;
      T s = hdiag[j0 + c] + shift - d[c][c];
      for (int q = 0; q < c; ++q) s -= lc[j0 + q] * lc[j0 + q];
      if (!(s > pivot_min)) return false;
      const T l = std::sqrt(s);
      inv[c] = T(1) / l;
      lc[j0 + c] = l;
      for (int r = c + 1; r < 4; ++r) {
        T* lr = p0 + r * kMaxVars;
        T x = lc[j0 + r] - d[c][r];
        for (int q = 0; q < c; ++q) x -= lr[j0 + q] * lc[j0 + q];
        lr[j0 + c] = x * inv[c];
      }
    }
    const T b10 = p1[j0], b20 = p2[j0], b21 = p2[j0 + 1];
    const T b30 = p3[j0], b31 = p3[j0 + 1], b32 = p3[j0 + 2];
    int i = j0 + 4;
    for (; i + 4 <= n; i += 4) {
      T* a0 = J_ + i * kMaxVars;
      int fa = first_[i];
      for (int r = 1; r < 4; ++r) fa = first_[i + r] < fa ? first_[i + r] : fa;
      if (fa >= j0 + 4) {  // the four rows start after this block (the NMPC's slacks)
        for (int r = 0; r < 4; ++r) {
          T* lr = a0 + r * kMaxVars;
          lr[j0] = lr[j0 + 1] = lr[j0 + 2] = lr[j0 + 3] = T(0);
        }
        continue;
      }
      const int f = fa > fp ? fa : fp;  // below f all four rows or all pivot rows are 0
      dot4x4(a0 + f, p0 + f, j0 - f, d);
#if defined(__SSE2__)
      if constexpr (std::is_same_v<T, float>) {
        // The substitution below with the four rows as the lanes (the same operations per
        // entry), then transposed into the rows.
        typedef float V4 __attribute__((vector_size(16)));
          V4 h0, h1, h2, h3, e0, e1, e2, e3;
        std::memcpy(&h0, p0 + i, sizeof h0);
        std::memcpy(&h1, p1 + i, sizeof h1);
        std::memcpy(&h2, p2 + i, sizeof h2);
        std::memcpy(&h3, p3 + i, sizeof h3);
        std::memcpy(&e0, d[0], sizeof e0);
        std::memcpy(&e1, d[1], sizeof e1);
        std::memcpy(&e2, d[2], sizeof e2);
        std::memcpy(&e3, d[3], sizeof e3);
        const V4 x0 = (h0 - e0) * inv[0];
        const V4 x1 = (h1 - e1 - x0 * b10) * inv[1];
        const V4 x2 = (h2 - e2 - x0 * b20 - x1 * b21) * inv[2];
        const V4 x3 = (h3 - e3 - x0 * b30 - x1 * b31 - x2 * b32) * inv[3];
        const V4 t0 = NMPCM_QP_SHUFFLE(x0, x1, 0, 4, 1, 5);
        const V4 t1 = NMPCM_QP_SHUFFLE(x0, x1, 2, 6, 3, 7);
        const V4 t2 = NMPCM_QP_SHUFFLE(x2, x3, 0, 4, 1, 5);
        const V4 t3 = NMPCM_QP_SHUFFLE(x2, x3, 2, 6, 3, 7);
        const V4 r0 = NMPCM_QP_SHUFFLE(t0, t2, 0, 1, 4, 5);
        const V4 r1 = NMPCM_QP_SHUFFLE(t0, t2, 2, 3, 6, 7);
        const V4 r2 = NMPCM_QP_SHUFFLE(t1, t3, 0, 1, 4, 5);
        const V4 r3 = NMPCM_QP_SHUFFLE(t1, t3, 2, 3, 6, 7);
        std::memcpy(a0 + j0, &r0, sizeof r0);
        std::memcpy(a0 + kMaxVars + j0, &r1, sizeof r1);
        std::memcpy(a0 + 2 * kMaxVars + j0, &r2, sizeof r2);
        std::memcpy(a0 + 3 * kMaxVars + j0, &r3, sizeof r3);
        continue;
      }
#endif
      for (int r = 0; r < 4; ++r) {
        T* lr = a0 + r * kMaxVars;
        const T x0 = (p0[i + r] - d[0][r]) * inv[0];
        const T x1 = (p1[i + r] - d[1][r] - x0 * b10) * inv[1];
        const T x2 = (p2[i + r] - d[2][r] - x0 * b20 - x1 * b21) * inv[2];
        const T x3 = (p3[i + r] - d[3][r] - x0 * b30 - x1 * b31 - x2 * b32) * inv[3];
        lr[j0] = x0;
        lr[j0 + 1] = x1;
        lr[j0 + 2] = x2;
        lr[j0 + 3] = x3;
      }
    }
    for (; i < n; ++i) {  // fewer than four rows left: one at a time
      T* li = J_ + i * kMaxVars;
      const int fi = first_[i];
      if (fi >= j0 + 4) {
        li[j0] = li[j0 + 1] = li[j0 + 2] = li[j0 + 3] = T(0);
        continue;
      }
      for (int c = 0; c < 4; ++c) {
        const int j = j0 + c;
        if (j < fi) {
          li[j] = T(0);
          continue;
        }
        const T* lj = p0 + c * kMaxVars;
        const int f = fi > first_[j] ? fi : first_[j];
        li[j] = (lj[i] - dot(li + f, lj + f, j - f)) * inv[c];
      }
    }
  }
  // The last n % 4 columns one at a time (rows four at a time where they share the range).
  for (int j = j0; j < n; ++j) {
    T* lj = J_ + j * kMaxVars;
    const int fj = first_[j];
    const T s = hdiag[j] + shift - dot(lj + fj, lj + fj, j - fj);
    if (!(s > pivot_min)) return false;
    const T ljj = std::sqrt(s);
    const T inv = T(1) / ljj;
    lj[j] = ljj;
    for (int i = j + 1; i < n; ++i) {
      T* li = J_ + i * kMaxVars;
      const int fi = first_[i];
      if (j < fi) {
        li[j] = T(0);
        continue;
      }
      if (fi <= fj && i + 3 < n && first_[i + 1] <= fj && first_[i + 2] <= fj &&
          first_[i + 3] <= fj) {
        // Four rows over the same range [fj, j) (the dense input block): lj read once.
        T* l1 = li + kMaxVars;
        T* l2 = l1 + kMaxVars;
        T* l3 = l2 + kMaxVars;
        T d[4];
        dot4(li + fj, l1 + fj, l2 + fj, l3 + fj, lj + fj, j - fj, d);
        li[j] = (lj[i] - d[0]) * inv;
        l1[j] = (lj[i + 1] - d[1]) * inv;
        l2[j] = (lj[i + 2] - d[2]) * inv;
        l3[j] = (lj[i + 3] - d[3]) * inv;
        i += 3;
        continue;
      }
      const int f = fi > fj ? fi : fj;
      li[j] = (lj[i] - dot(li + f, lj + f, j - f)) * inv;
    }
  }
  return true;
}

// J = L^-T from the Cholesky factor in J_'s lower triangle (factorize()), with J's columns in
// reverse order: J(v, c) = Linv(n-1-c, v), nonzero for c <= n-1-v (any column order gives
// J'HJ = I). Then J'e_v, the d of a bound on z_v, is zero beyond column n-1-v: bounds added
// from the last variable down (the NMPC's slacks, always at their bound 0, then late inputs)
// need few or no rotations. H is gone from here on.
//
// Column v of Linv solves L x = e_v by forward substitution, x_i = (delta_iv - L(i, v..i-1)
// x(v..i-1)) / L(i,i); it is row v of J (reversed). Four columns v0..v0+3 at a time, in the
// scratch vectors w_, zs_, r_, d_: each row of L is read once for the four (dot4) and the
// rows v0..v0+3 of L, which no later column needs, then take rows v0..v0+3 of J.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::form_j() {
  const int n = n_;
  T* const x[4] = {w_, zs_, r_, d_};
  for (int v0 = 0; v0 < n; v0 += 4) {
    const int b = n - v0 < 4 ? n - v0 : 4;  // columns in this block
    // The block's own rows: x_c(i) = 0 for i < v0 + c.
    for (int r = 0; r < b; ++r) {
      const int i = v0 + r;
      const T* li = J_ + i * kMaxVars;
      for (int c = 0; c < 4; ++c) {
        T s = c == r ? T(1) : T(0);
        for (int k = v0 + c; k < i; ++k) s -= li[k] * x[c][k];
        x[c][i] = c <= r ? s / li[i] : T(0);
      }
    }
    int i = v0 + b;
    // Four rows i..i+3 at a time: the sums over [f, i) for the 4 x 4 (row, column) pairs from
    // dot4x4p, then the terms within the four rows by forward substitution.
    // (Only with four rows below a full block: kMaxVars >= 8.)
    if constexpr (kMaxVars >= 8) {
      for (; i + 4 <= n; i += 4) {
        const T* l0 = J_ + i * kMaxVars;
        int f = first_[i];
        for (int r = 1; r < 4; ++r) f = first_[i + r] < f ? first_[i + r] : f;
        f = f > v0 ? f : v0;  // L(i + r, k) = 0 for k < f
        T dd[4][4];  // dd[c][r]: L(i + r, f..i-1) x_c(f..i-1)
        dot4x4p(l0 + f, x[0] + f, x[1] + f, x[2] + f, x[3] + f, i - f, dd);
        const T* l1 = l0 + kMaxVars;
        const T* l2 = l1 + kMaxVars;
        const T* l3 = l2 + kMaxVars;
        const T a00 = l0[i], a11 = l1[i + 1], a22 = l2[i + 2], a33 = l3[i + 3];
        const T a10 = l1[i], a20 = l2[i], a21 = l2[i + 1];
        const T a30 = l3[i], a31 = l3[i + 1], a32 = l3[i + 2];
        for (int c = 0; c < 4; ++c) {
          T* xc = x[c] + i;
          const T y0 = -dd[c][0] / a00;
          const T y1 = -(dd[c][1] + a10 * y0) / a11;
          const T y2 = -(dd[c][2] + a20 * y0 + a21 * y1) / a22;
          const T y3 = -(dd[c][3] + a30 * y0 + a31 * y1 + a32 * y2) / a33;
          xc[0] = y0;
          xc[1] = y1;
          xc[2] = y2;
          xc[3] = y3;
        }
      }
    }
    for (; i < n; ++i) {
      const T* li = J_ + i * kMaxVars;
      const int f = first_[i] > v0 ? first_[i] : v0;  // L(i, k) = 0 for k < first_[i]
      if (f >= i) {  // nothing of the block's columns reaches row i (the NMPC's slacks)
        x[0][i] = x[1][i] = x[2][i] = x[3][i] = T(0);
        continue;
      }
      T dd[4];
      dot4(x[0] + f, x[1] + f, x[2] + f, x[3] + f, li + f, i - f, dd);
      const T lii = li[i];
      x[0][i] = -dd[0] / lii;
      x[1][i] = -dd[1] / lii;
      x[2][i] = -dd[2] / lii;
      x[3][i] = -dd[3] / lii;
    }
    for (int c = 0; c < b; ++c) {
      const int v = v0 + c;
      T* row = J_ + v * kMaxVars;
      const T* xc = x[c];
      for (int k = v; k < n; ++k) row[n - 1 - k] = xc[k];
      for (int col = n - v; col < n; ++col) row[col] = T(0);
    }
  }
  j_is_l_ = false;
}

// The most violated inactive constraint at z_ (violation scaled by |n|), -1 if none: its id,
// side and slack n'z - b.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
int DenseQp<T, kMaxVars, kMaxCons, kRowStore>::most_violated(int* p_side, T* p_slack) const {
  const int n = n_;
  const int m = m_;
  const T tol = settings_.primal_tol;
  // Most violated constraint, violation scaled by |n|.
  int p = -1;
  T p_viol = T(0);  // most negative scaled slack
  for (int i = 0; i < n; ++i) {
    if (state_[i] != 0) continue;
    const T zi = z_[i];
    const T s_lo = zi - lb_[i];
    const T s_hi = ub_[i] - zi;
    if (s_lo < -tol * (T(1) + std::fabs(lb_[i])) && s_lo < p_viol) {
      p = i, *p_side = 1, p_viol = s_lo, *p_slack = s_lo;
    }
    if (s_hi < -tol * (T(1) + std::fabs(ub_[i])) && s_hi < p_viol) {
      p = i, *p_side = -1, p_viol = s_hi, *p_slack = s_hi;
    }
  }
  for (int j = 0; j < m; ++j) {
    if (state_[n + j] != 0) continue;
    const T v = dot(rows_ + row_off_[j], z_, row_len_[j]);
    const int e = row_col_[j];
    const T ze = e >= 0 ? z_[e] : T(0);
    const T s_lo = v + row_clo_[j] * ze - lbA_[j];
    const T s_hi = ubA_[j] - v - row_chi_[j] * ze;
    if (s_lo < T(0)) {
      const T an = row_norm(j, 1);
      const T scale = an > T(0) ? T(1) / an : T(1);
      if (s_lo < -tol * (an + std::fabs(lbA_[j])) && s_lo * scale < p_viol) {
        p = n + j, *p_side = 1, p_viol = s_lo * scale, *p_slack = s_lo;
      }
    }
    if (s_hi < T(0)) {
      const T an = row_norm(j, -1);
      const T scale = an > T(0) ? T(1) / an : T(1);
      if (s_hi < -tol * (an + std::fabs(ubA_[j])) && s_hi * scale < p_viol) {
        p = n + j, *p_side = -1, p_viol = s_hi * scale, *p_slack = s_hi;
      }
    }
  }
  return p;
}

// Lazy warm start (prepare_factorization, J_ holding L): when every constraint to re-add (the
// previous active set, then the equal bounds) is a bound on a variable decoupled in H (zero
// row and column of H off the diagonal: for the NMPC its slacks), they become the first q_
// entries of act_id_ without J; true then. False (nothing changed) when one is not.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::collect_pending(int prev_q) {
  const int n = n_;
  const int m = m_;
  // Variable v is decoupled when H(k, v) = 0 for k < v (first_[v] == v) and H(v, j) = 0 for
  // j > v (first_[j] > v for all j > v: perm_, free without a permutation, holds the suffix
  // minima of first_).
  int16_t minf = static_cast<int16_t>(n);
  for (int v = n - 1; v >= 0; --v) {
    perm_[v] = minf;
    if (first_[v] < minf) minf = first_[v];
  }
  const auto decoupled = [&](int v) { return first_[v] == v && perm_[v] > v; };
  bool ok = true;
  for (int k = 0; k < prev_q && ok; ++k) {
    const int id = act_id_[k];
    if (id >= n + m) continue;
    if (id >= n) {
      ok = false;
    } else if (std::isfinite(bound_value(id, act_side_[k]))) {
      if (decoupled(id)) {
        state_[id] = act_side_[k];
      } else {
        ok = false;
      }
    }
  }
  for (int v = n - 1; v >= 0 && ok; --v) {
    if (state_[v] != 0 || !is_equality(v) || !std::isfinite(lb_[v])) continue;
    if (decoupled(v)) {
      state_[v] = 2;  // an equal bound to add (marked apart from the previous set)
    } else {
      ok = false;
    }
  }
  for (int v = 0; v < n; ++v) perm_[v] = static_cast<int16_t>(v);
  if (!ok) {
    for (int v = 0; v < n; ++v) state_[v] = 0;
    return false;
  }
  // In place, in the order the eager path adds them (entry k is read before entry q <= k is
  // written). The active set of one solve has distinct ids.
  int q = 0;
  for (int k = 0; k < prev_q; ++k) {
    const int id = act_id_[k];
    const int side = act_side_[k];
    if (id >= n || !std::isfinite(bound_value(id, side))) continue;
    act_id_[q] = static_cast<int16_t>(id);
    act_side_[q] = static_cast<int8_t>(side);
    u_[q] = T(0);
    ++q;
  }
  for (int v = n - 1; v >= 0; --v) {
    if (state_[v] != 2) continue;
    state_[v] = 1;
    act_id_[q] = static_cast<int16_t>(v);
    act_side_[q] = 1;
    u_[q] = T(0);
    ++q;
  }
  q_ = q;
  return true;
}

// The pending set of collect_pending() into the factorisation (J formed by form_j()), in its
// order, as the eager path adds it.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::add_pending() {
  const int pq = q_;
  for (int k = 0; k < pq; ++k) state_[act_id_[k]] = 0;
  q_ = 0;
  for (int k = 0; k < pq; ++k) {
    const int id = act_id_[k];
    const int side = act_side_[k];
    compute_d(id, side);
    add_active(id, side, T(0));
  }
}

// With J_ holding L and the pending bounds (all on decoupled variables): z = -H^-1 g by
// L y = -g, L' z = y, then the bounded entries at their bounds (decoupled: no other entry
// changes), their multipliers u = side (H_vv z_v + g_v). True when that is the solution:
// no inequality multiplier negative, no inactive constraint violated (dual_iterations'
// test). Then z_, u_ and the active set are final.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::solve_pending() {
  const int n = n_;
  const T* hdiag = R_;
  // L y = -g, four rows at a time: their sums over [f, i) from dot4 (L is stored as 0 outside
  // the envelope), then the terms within the four rows.
  int i = 0;
  if constexpr (kMaxVars >= 4) {  // (four rows need n >= 4)
    for (; i + 4 <= n; i += 4) {
      const T* l0 = J_ + i * kMaxVars;
      const T* l1 = l0 + kMaxVars;
      const T* l2 = l1 + kMaxVars;
      const T* l3 = l2 + kMaxVars;
      int f = first_[i];
      for (int r = 1; r < 4; ++r) f = first_[i + r] < f ? first_[i + r] : f;
      T dd[4];
      dot4(l0 + f, l1 + f, l2 + f, l3 + f, z_ + f, i - f, dd);
      const T y0 = (-g_[i] - dd[0]) / l0[i];
      const T y1 = (-g_[i + 1] - dd[1] - l1[i] * y0) / l1[i + 1];
      const T y2 = (-g_[i + 2] - dd[2] - l2[i] * y0 - l2[i + 1] * y1) / l2[i + 2];
      const T y3 = (-g_[i + 3] - dd[3] - l3[i] * y0 - l3[i + 1] * y1 - l3[i + 2] * y2) / l3[i + 3];
      z_[i] = y0;
      z_[i + 1] = y1;
      z_[i + 2] = y2;
      z_[i + 3] = y3;
    }
  }
  for (; i < n; ++i) {
    const T* li = J_ + i * kMaxVars;
    const int f = first_[i];
    z_[i] = (-g_[i] - dot(li + f, z_ + f, i - f)) / li[i];
  }
  // L' z = y from the last row up, four rows at a time: the four unknowns, then their
  // columns' terms subtracted from the entries before them in one axpy4 pass.
  i = n - 1;
  if constexpr (kMaxVars >= 4) {
    for (; i >= 3; i -= 4) {
      const T* l3 = J_ + i * kMaxVars;
      const T* l2 = l3 - kMaxVars;
      const T* l1 = l2 - kMaxVars;
      const T* l0 = l1 - kMaxVars;
      T neg[4];
      back4(z_, i, l3, l2, l1, l0, neg);
      int f = first_[i];
      for (int r = 1; r < 4; ++r) f = first_[i - r] < f ? first_[i - r] : f;
      if (f < i - 3) axpy4(z_ + f, l3 + f, l2 + f, l1 + f, l0 + f, neg, i - 3 - f);
    }
  }
  for (; i >= 0; --i) {
    const T* li = J_ + i * kMaxVars;
    const T x = z_[i] / li[i];
    z_[i] = x;
    for (int k = first_[i]; k < i; ++k) z_[k] -= li[k] * x;
  }
  for (int k = 0; k < q_; ++k) {
    const int v = act_id_[k];
    const int side = act_side_[k];
    const T zv = side > 0 ? lb_[v] : ub_[v];
    z_[v] = zv;
    u_[k] = (side > 0 ? T(1) : T(-1)) * (hdiag[v] * zv + g_[v]);
    if (!is_equality(v) && u_[k] < T(0)) return false;
  }
  int side = 0;
  T slack = T(0);
  return most_violated(&side, &slack) < 0;
}

// Warm-start bounds for free: with J(v, c) = Linv(n-1-c, v), the bound on the variable at
// factorisation position p has d = J'e_v zero beyond column n-1-p, so if the k-th bound to be
// re-added sits at position n-1-k it needs no rotation at all. When the natural order would
// need many rotations (active bounds on early variables: the NMPC's first inputs), H is
// permuted symmetrically into that order here (the bounds in re-add order from the end, the
// other variables in natural order before them) and J's rows are permuted back after the
// factorisation (unpermute_rows). The warm-start set is already sorted (bounds first).
// Returns whether it permuted.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::permute_for_bounds(int prev_q) {
  const int n = n_;
  // The bounds in re-add order (state_ marks them; cleared again below).
  int nb = 0;
  long rotations = 0;  // rotations the natural order would need
  for (int k = 0; k < prev_q && act_id_[k] < n; ++k) {
    const int v = act_id_[k];
    if (state_[v] != 0 || !std::isfinite(bound_value(v, act_side_[k]))) continue;
    state_[v] = 1;
    const int r = (n - 1 - v) - nb;
    if (r > 0) rotations += r;
    perm_[n - 1 - nb] = static_cast<int16_t>(v);
    ++nb;
  }
  for (int v = n - 1; v >= 0; --v) {
    if (state_[v] != 0 || !is_equality(v) || !std::isfinite(lb_[v])) continue;
    state_[v] = 1;
    const int r = (n - 1 - v) - nb;
    if (r > 0) rotations += r;
    perm_[n - 1 - nb] = static_cast<int16_t>(v);
    ++nb;
  }
  // A rotation costs ~n multiply-adds on J (~12 instructions per row on the M7); the
  // permutation and moving J's rows back ~20 k instructions at n = 43 (measured on the M7):
  // about as much as n / 2 rotations.
  const bool worth = rotations > static_cast<long>(n / 2);
  if (worth) {
    int p = 0;
    for (int v = 0; v < n; ++v) {
      if (state_[v] == 0) perm_[p++] = static_cast<int16_t>(v);
    }
  }
  for (int v = 0; v < n; ++v) state_[v] = 0;
  if (!worth) return false;
  // The upper triangle of M(i, j) = H(perm_[i], perm_[j]), all factorize() reads: H's upper
  // triangle (diagonal included) packed by rows into R_ (free until the active set is built),
  // first_[v] (free until factorize()) = where row v starts in it minus v, so H(a, b), a <= b,
  // is R_[first_[a] + b]; then each entry of M gathered from there.
  {
    int off = 0;
    for (int v = 0; v < n; ++v) {
      first_[v] = static_cast<int16_t>(off - v);
      copy(R_ + off, J_ + v * kMaxVars + v, n - v);
      off += n - v;
    }
  }
  for (int i = 0; i < n; ++i) {
    T* mi = J_ + i * kMaxVars;
    const int a = perm_[i];
    const T* pa = R_ + first_[a];
    int j = i;
    while (j < n) {  // runs of b >= a (row a of H's upper triangle) and b < a (column a)
      for (int b = perm_[j]; b >= a; b = perm_[j]) {
        mi[j] = pa[b];
        if (++j == n) break;
      }
      if (j == n) break;
      for (int b = perm_[j]; b < a; b = perm_[j]) {
        mi[j] = R_[first_[b] + a];
        if (++j == n) break;
      }
    }
  }
  return true;
}

// J's rows back to the variables' order: the row at position i belongs to variable perm_[i].
// "Pull" along the cycles (each row copied once, w_ holding a cycle's first row) with the
// inverse permutation in first_ (the envelope is not needed once J is formed).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::unpermute_rows() {
  const int n = n_;
  int16_t* const pos = first_;  // pos[v]: the position holding variable v's row
  for (int i = 0; i < n; ++i) pos[perm_[i]] = static_cast<int16_t>(i);
  for (int v0 = 0; v0 < n; ++v0) {
    if (state_[v0] != 0 || pos[v0] == v0) continue;
    copy(w_, J_ + v0 * kMaxVars, n);
    int v = v0;
    for (;;) {
      state_[v] = 1;
      const int src = pos[v];
      T* const rv = J_ + v * kMaxVars;
      if (src == v0) {
        copy(rv, w_, n);
        break;
      }
      copy(rv, J_ + src * kMaxVars, n);
      v = src;
    }
  }
  for (int v = 0; v < n; ++v) state_[v] = 0;
}

// Add the oriented constraint whose d = J'n is in d_. Zeroes d_[q+1..n-1]
// by Givens rotations applied to the columns of J. False if n depends on
// the active normals (nothing changed then).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::add_active(int id, int side, T multiplier) {
  const int n = n_;
  const int q = q_;
  if (q >= n) return false;
  // d_[jl + 1..n-1] = 0 (a bound re-added at its factorisation position: jl = q, no rotation).
  int jl = n - 1;
  while (jl > q && d_[jl] == T(0)) --jl;
  T d1 = T(0);
  for (int j = 0; j < q; ++j) d1 += d_[j] * d_[j];
  T d2 = T(0);
  for (int j = q; j <= jl; ++j) d2 += d_[j] * d_[j];
  const T dall = d1 + d2;
  const T dep = settings_.dependency_tol;
  if (!(d2 > dep * dep * dall)) return false;
  for (int j = jl; j > q; --j) {
    const T b = d_[j];
    if (b == T(0)) continue;
    const T a = d_[j - 1];
    T c, s, h;
    givens(a, b, &c, &s, &h);
    d_[j - 1] = h;
    d_[j] = T(0);
    for (int i = 0; i < n; ++i) {
      T* row = J_ + i * kMaxVars;
      const T t1 = row[j - 1];
      const T t2 = row[j];
      row[j - 1] = c * t1 + s * t2;
      row[j] = c * t2 - s * t1;
    }
  }
  for (int i = 0; i <= q; ++i) R(i, q) = d_[i];
  act_id_[q] = static_cast<int16_t>(id);
  act_side_[q] = static_cast<int8_t>(side);
  u_[q] = multiplier;
  state_[id] = static_cast<int8_t>(side);
  q_ = q + 1;
  return true;
}

// add_active(id, side, 0) for a bound whose d = side J'e_id is zero beyond column q_ (J as
// form_j() left it, the bound's variable at factorisation position n-1-q_): no rotation, so
// only d's first q_ + 1 entries are read, straight from J's row.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::add_tail_bound(int id, int side) {
  const int q = q_;
  if (q >= n_) return false;
  const T* row = J_ + id * kMaxVars;
  const T d1 = dot(row, row, q);
  const T d2 = row[q] * row[q];
  const T dep = settings_.dependency_tol;
  if (!(d2 > dep * dep * (d1 + d2))) return false;
  T* const rq = R_ + q * (q + 1) / 2;  // R(0..q, q)
  if (side > 0) {
    copy(rq, row, q + 1);
  } else {
    for (int i = 0; i <= q; ++i) rq[i] = -row[i];
  }
  act_id_[q] = static_cast<int16_t>(id);
  act_side_[q] = static_cast<int8_t>(side);
  u_[q] = T(0);
  state_[id] = static_cast<int8_t>(side);
  q_ = q + 1;
  return true;
}

// Remove active constraint k: shift R's columns left and restore the
// triangle with Givens rotations on its rows (and the same on J's columns, and with
// rotate_w on w_ = J' g of eqp_gradient()).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::drop_active(int k, bool rotate_w) {
  const int n = n_;
  const int q = q_;
  state_[act_id_[k]] = 0;
  // Shift R's columns left; the subdiagonal entry each shifted column gains (its old
  // diagonal) does not fit the packed column and waits in zs_[l].
  T* const sub = zs_;
  for (int l = k; l < q - 1; ++l) {
    for (int i = 0; i <= l; ++i) R(i, l) = R(i, l + 1);
    sub[l] = R(l + 1, l + 1);
    act_id_[l] = act_id_[l + 1];
    act_side_[l] = act_side_[l + 1];
    u_[l] = u_[l + 1];
  }
  for (int l = k; l < q - 1; ++l) {
    const T a = R(l, l);
    const T b = sub[l];
    if (b == T(0)) continue;
    T c, s, h;
    givens(a, b, &c, &s, &h);
    R(l, l) = h;
    if (rotate_w) {
      const T t1 = w_[l];
      const T t2 = w_[l + 1];
      w_[l] = c * t1 + s * t2;
      w_[l + 1] = c * t2 - s * t1;
    }
    for (int col = l + 1; col < q - 1; ++col) {
      const T t1 = R(l, col);
      const T t2 = R(l + 1, col);
      R(l, col) = c * t1 + s * t2;
      R(l + 1, col) = c * t2 - s * t1;
    }
    for (int i = 0; i < n; ++i) {
      T* row = J_ + i * kMaxVars;
      const T t1 = row[l];
      const T t2 = row[l + 1];
      row[l] = c * t1 + s * t2;
      row[l + 1] = c * t2 - s * t1;
    }
  }
  q_ = q - 1;
}

// Minimiser of the equality-constrained problem on the active set and its multipliers,
//   z = J1 R^-T b - J2 J2' gw,  R u = R^-T b + J1' gw,
// in three parts: w_ = J' gw (eqp_gradient; drop_active(k, true) keeps it), v = R^-T b
// and u (eqp_multipliers, O(q^2)), z (eqp_primal).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::eqp_gradient(const T* gw) {
  const int n = n_;
  // w_ = J' gw, four rows of J per pass over w_
  for (int j = 0; j < n; ++j) w_[j] = T(0);
  int i0 = 0;
  for (; i0 + 4 <= n; i0 += 4) {
    const T* g4 = gw + i0;
    if (g4[0] == T(0) && g4[1] == T(0) && g4[2] == T(0) && g4[3] == T(0)) continue;
    const T* r0 = J_ + i0 * kMaxVars;
    axpy4(w_, r0, r0 + kMaxVars, r0 + 2 * kMaxVars, r0 + 3 * kMaxVars, g4, n);
  }
  for (; i0 < n; ++i0) {
    const T gi = gw[i0];
    if (gi == T(0)) continue;
    const T* row = J_ + i0 * kMaxVars;
    for (int j = 0; j < n; ++j) w_[j] += gi * row[j];
  }
}

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::eqp_multipliers() {
  const int q = q_;
  // v = R^-T b (forward substitution; R's columns are contiguous) into r_, four columns at a
  // time: their sums over the entries before them from dot4, then the terms among the four.
  int i = 0;
  if constexpr (kMaxVars >= 4) {
    for (; i + 4 <= q; i += 4) {
      const T* c0 = R_ + i * (i + 1) / 2;  // R(0..i, i)
      const T* c1 = c0 + i + 1;
      const T* c2 = c1 + i + 2;
      const T* c3 = c2 + i + 3;
      T dd[4];
      dot4(c0, c1, c2, c3, r_, i, dd);
      const T v0 = (bound_value(act_id_[i], act_side_[i]) - dd[0]) / c0[i];
      const T v1 = (bound_value(act_id_[i + 1], act_side_[i + 1]) - dd[1] - c1[i] * v0) /
                   c1[i + 1];
      const T v2 = (bound_value(act_id_[i + 2], act_side_[i + 2]) - dd[2] - c2[i] * v0 -
                    c2[i + 1] * v1) / c2[i + 2];
      const T v3 = (bound_value(act_id_[i + 3], act_side_[i + 3]) - dd[3] - c3[i] * v0 -
                    c3[i + 1] * v1 - c3[i + 2] * v2) / c3[i + 3];
      r_[i] = v0;
      r_[i + 1] = v1;
      r_[i + 2] = v2;
      r_[i + 3] = v3;
    }
  }
  for (; i < q; ++i) {
    const T s = bound_value(act_id_[i], act_side_[i]) - dot(R_ + i * (i + 1) / 2, r_, i);
    r_[i] = s / R(i, i);
  }
  // u = R^-1 (v + J1' gw) from the last entry up, by columns: four unknowns, then their
  // columns' terms subtracted from the entries before them in one axpy4 pass.
  for (int k = 0; k < q; ++k) u_[k] = r_[k] + w_[k];
  i = q - 1;
  if constexpr (kMaxVars >= 4) {
    for (; i >= 3; i -= 4) {
      const T* c3 = R_ + i * (i + 1) / 2;  // R(0..i, i)
      const T* c2 = c3 - i;
      const T* c1 = c2 - (i - 1);
      const T* c0 = c1 - (i - 2);
      T neg[4];
      back4(u_, i, c3, c2, c1, c0, neg);
      if (i > 3) axpy4(u_, c3, c2, c1, c0, neg, i - 3);
    }
  }
  const int top = i;  // columns above top are subtracted already
  for (; i >= 0; --i) {
    T s = u_[i];
    for (int k = i + 1; k <= top; ++k) s -= R(i, k) * u_[k];
    u_[i] = s / R(i, i);
  }
}

// Make the start dual feasible: drop the most negative inequality multiplier
// and re-solve until none is negative. False when the iteration limit hits.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
bool DenseQp<T, kMaxVars, kMaxCons, kRowStore>::drop_negative_multipliers(const T* gw, int max_iterations) {
  // J' gw once: a drop rotates it with J's columns, so each re-solve is O(q^2) (z only at
  // the end).
  eqp_gradient(gw);
  for (;;) {
    eqp_multipliers();
    int worst = -1;
    T worst_u = T(0);
    for (int k = 0; k < q_; ++k) {
      if (is_equality(act_id_[k])) continue;
      if (u_[k] < worst_u) {
        worst_u = u_[k];
        worst = k;
      }
    }
    if (worst < 0 || iterations_ >= max_iterations) {
      eqp_primal();
      return worst < 0;
    }
    drop_active(worst, true);
    ++iterations_;
  }
}

// z = J y, y = [v; -J2' gw] (v in r_ from eqp_multipliers(), y in zs_), four rows at a time.
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::eqp_primal() {
  const int n = n_;
  const int q = q_;
  T* const y = zs_;
  for (int j = 0; j < q; ++j) y[j] = r_[j];
  for (int j = q; j < n; ++j) y[j] = -w_[j];
  int iz = 0;
  for (; iz + 4 <= n; iz += 4) {
    const T* row = J_ + iz * kMaxVars;
    dot4(row, row + kMaxVars, row + 2 * kMaxVars, row + 3 * kMaxVars, y, n, z_ + iz);
  }
  for (; iz < n; ++iz) z_[iz] = dot(J_ + iz * kMaxVars, y, n);
}

// Goldfarb-Idnani iterations from a dual-feasible start (z_, u_ solve the
// equality problem of the active set).
template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
QpStatus DenseQp<T, kMaxVars, kMaxCons, kRowStore>::dual_iterations(int max_iterations) {
  const int n = n_;
  const T inf = std::numeric_limits<T>::infinity();
  const T dep2 = settings_.dependency_tol * settings_.dependency_tol;
  for (;;) {
    int p_side = 0;
    T p_slack = T(0);
    const int p = most_violated(&p_side, &p_slack);
    if (p < 0) return QpStatus::kOptimal;

    T u_p = T(0);  // multiplier of the entering constraint
    T s_p = p_slack;
    for (;;) {
      if (iterations_ >= max_iterations) return QpStatus::kMaxIterations;
      compute_d(p, p_side);
      const int q = q_;
      // Primal direction zs = J2 d2 and its curvature d2'd2 = zs'n_p.
      T d2 = T(0);
      T dall = T(0);
      for (int j = 0; j < n; ++j) {
        const T dj2 = d_[j] * d_[j];
        dall += dj2;
        if (j >= q) d2 += dj2;
      }
      const bool primal_step = d2 > dep2 * dall;
      if (primal_step) {
        for (int i = 0; i < n; ++i) {
          const T* row = J_ + i * kMaxVars;
          T s = T(0);
          for (int j = q; j < n; ++j) s += row[j] * d_[j];
          zs_[i] = s;
        }
      }
      // Dual direction r = R^-1 d1.
      for (int i = q - 1; i >= 0; --i) {
        T s = d_[i];
        for (int k = i + 1; k < q; ++k) s -= R(i, k) * r_[k];
        r_[i] = s / R(i, i);
      }
      // Partial step: largest t keeping the inequality multipliers >= 0.
      T t1 = inf;
      int l = -1;
      for (int k = 0; k < q; ++k) {
        if (r_[k] > T(0) && !is_equality(act_id_[k])) {
          const T t = u_[k] / r_[k];
          if (t < t1) {
            t1 = t;
            l = k;
          }
        }
      }
      // Full step: makes the entering constraint active.
      const T t2 = primal_step ? -s_p / d2 : inf;
      const T t = t1 < t2 ? t1 : t2;
      if (t == inf) return QpStatus::kInfeasible;
      if (std::isnan(t)) return QpStatus::kNanDetected;
      if (primal_step) {
        for (int i = 0; i < n; ++i) z_[i] += t * zs_[i];
        s_p += t * d2;
      }
      for (int k = 0; k < q; ++k) u_[k] -= t * r_[k];
      u_p += t;
      ++iterations_;
      if (primal_step && t2 <= t1) {
        if (!add_active(p, p_side, u_p)) return QpStatus::kInfeasible;  // cannot happen: d2 checked
        break;
      }
      drop_active(l);
    }
  }
}

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
void DenseQp<T, kMaxVars, kMaxCons, kRowStore>::write_outputs(const T* z) {
  for (int i = 0; i < n_; ++i) {
    sol_[i] = z[i];
    ybound_[i] = T(0);
  }
  for (int j = 0; j < m_; ++j) ycons_[j] = T(0);
  for (int k = 0; k < q_; ++k) {
    const int id = act_id_[k];
    const T y = act_side_[k] > 0 ? u_[k] : -u_[k];
    if (id < n_) {
      ybound_[id] = y;
      // An active bound holds exactly (the factorised solve leaves rounding error), so
      // a caller's hard bounds (the NMPC's input bounds) are never exceeded by an ulp.
      sol_[id] = act_side_[k] > 0 ? lb_[id] : ub_[id];
    } else {
      ycons_[id - n_] = y;
    }
  }
}

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
QpStatus DenseQp<T, kMaxVars, kMaxCons, kRowStore>::prepare_factorization(bool warm_start) {
  const int n = n_;
  const int m = m_;
  // The previous active set is the warm start (a preparation not yet consumed by a solve
  // holds it re-added); it stays in act_id_/act_side_ and is re-added in place below.
  const bool warm = warm_start && (have_active_set_ || prepared_);
  const int prev_q = warm ? q_ : 0;
  q_ = 0;
  have_active_set_ = false;
  prepared_ = true;
  prepared_warm_ = warm;
  for (int i = 0; i < n + m; ++i) state_[i] = 0;
  if (!matrices_finite()) return prepare_status_ = QpStatus::kNanDetected;
  if (!h_is_input_ && factor_bad_) return prepare_status_ = QpStatus::kNanDetected;
  // Warm-start order: bounds first, from the last variable down (cheap with the
  // factorisation's column order), then the rows in their previous order (insertion sort:
  // stable, q is small).
  for (int k = 1; k < prev_q; ++k) {
    const int16_t id = act_id_[k];
    const int8_t side = act_side_[k];
    const int key = id < n ? n - id : n + 1;  // bounds: larger id first; rows after
    int l = k - 1;
    while (l >= 0 && (act_id_[l] < n ? n - act_id_[l] : n + 1) > key) {
      act_id_[l + 1] = act_id_[l];
      act_side_[l + 1] = act_side_[l];
      --l;
    }
    act_id_[l + 1] = id;
    act_side_[l + 1] = side;
  }
  // Factorise (unless H is unchanged since the last factorisation: any J with J'HJ = I is a
  // valid start, so the rotated J of the last solve is reused); a singular H gets the
  // proximal term eps I.
  bool permuted = false;  // J's rows were permuted back: first_[v] is v's position
  bool fresh_j = false;   // J as form_j() left it (no rotation yet)
  if (h_is_input_) {
    j_is_l_ = false;
    permuted = permute_for_bounds(prev_q);
    T* hdiag = R_;  // diag(H), for a retry with a shift
    for (int i = 0; i < n; ++i) hdiag[i] = J_[i * kMaxVars + i];
    prox_eps_ = T(0);
    regularized_ = false;
    if (!factorize(T(0))) {
      T max_diag = T(1);
      for (int i = 0; i < n; ++i) {
        const T h = hdiag[i];
        if (h > max_diag) max_diag = h;
      }
      prox_eps_ = settings_.prox_eps_rel * max_diag;
      regularized_ = true;
      if (!factorize(prox_eps_)) {
        // H indefinite or not symmetric. A permuted H is not the caller's any more: a solve
        // without a new H reports the same.
        if (permuted) {
          h_is_input_ = false;
          factor_bad_ = true;
        }
        return prepare_status_ = QpStatus::kNanDetected;
      }
    }
    j_is_l_ = true;
    if (permuted) {
      form_j();
      unpermute_rows();
      fresh_j = true;
    }
    h_is_input_ = false;
    factor_bad_ = false;
  }
  // J = L^-T only when needed: not while every constraint to re-add is a bound on a variable
  // decoupled in H (the NMPC's slacks at their bound 0: its usual tick), see solve_pending().
  if (j_is_l_) {
    if (!regularized_ && collect_pending(prev_q)) return prepare_status_ = QpStatus::kOptimal;
    form_j();
    fresh_j = true;
  }

  // The previous active set, in place (entry k is read before add_active() writes entry
  // q_ <= k), then the equal simple bounds not in it (never dropped). The general rows'
  // bounds are not known yet: solve() drops a re-added row whose side is now infinite.
  // Bounds first, from the last variable down (cheap with the factorisation's column order),
  // then the rows in their previous order (insertion sort: stable, q is small).
  // While every add so far was a bound at factorisation position n-1-q_ (the order
  // permute_for_bounds() set up; without a permutation the last variables, the NMPC's
  // slacks) J has not been rotated and the next such bound needs no rotation either.
  bool tail = fresh_j;
  const auto at_tail = [&](int id) {
    if (!tail || id >= n) return tail = false;
    return tail = (permuted ? first_[id] : id) == n - 1 - q_;
  };
  for (int k = 0; k < prev_q; ++k) {
    const int id = act_id_[k];
    const int side = act_side_[k];
    if (id >= n + m || state_[id] != 0) continue;
    if (id < n && !std::isfinite(bound_value(id, side))) continue;
    if (at_tail(id)) {
      add_tail_bound(id, side);
      continue;
    }
    compute_d(id, side);
    add_active(id, side, T(0));
  }
  for (int id = n - 1; id >= 0; --id) {
    if (state_[id] != 0 || !is_equality(id) || !std::isfinite(lb_[id])) continue;
    if (at_tail(id)) {
      add_tail_bound(id, 1);
      continue;
    }
    compute_d(id, 1);
    add_active(id, 1, T(0));  // a dependent one is checked as a violated bound later
  }
  return prepare_status_ = QpStatus::kOptimal;
}

template <typename T, int kMaxVars, int kMaxCons, int kRowStore>
QpStatus DenseQp<T, kMaxVars, kMaxCons, kRowStore>::solve(int max_iterations, bool warm_start) {
  const int n = n_;
  const int m = m_;
  iterations_ = 0;
  if (!prepared_) prepare_factorization(warm_start);
  prepared_ = false;
  const bool warm = prepared_warm_;
  if (prepare_status_ != QpStatus::kOptimal) {
    q_ = 0;
    return prepare_status_;
  }
  if (!vectors_finite()) {
    q_ = 0;
    return QpStatus::kNanDetected;
  }
  for (int i = 0; i < n; ++i) {
    if (lb_[i] > ub_[i]) {
      q_ = 0;
      return QpStatus::kInfeasible;
    }
  }
  for (int j = 0; j < m; ++j) {
    if (lbA_[j] > ubA_[j]) {
      q_ = 0;
      return QpStatus::kInfeasible;
    }
  }
  QpStatus status = QpStatus::kOptimal;
  bool solved = false;
  if (j_is_l_) {
    // Without J: the solution on the active set of bounds on decoupled variables by two
    // triangular solves; J is formed and the set added only when that is not the solution.
    bool simple = true;
    for (int k = 0; k < q_; ++k) {
      if (!std::isfinite(bound_value(act_id_[k], act_side_[k]))) simple = false;
    }
    for (int id = n; id < n + m && simple; ++id) {
      if (state_[id] == 0 && is_equality(id) && std::isfinite(bound_value(id, 1))) simple = false;
    }
    solved = simple && solve_pending();
    if (!solved) {
      form_j();
      add_pending();
    }
  }
  // Re-added rows whose side has no bound now leave; equal general rows join.
  for (int k = q_ - 1; k >= 0 && !solved; --k) {
    if (!std::isfinite(bound_value(act_id_[k], act_side_[k]))) drop_active(k);
  }
  for (int id = n; id < n + m && !solved; ++id) {
    if (state_[id] != 0 || !is_equality(id) || !std::isfinite(bound_value(id, 1))) continue;
    compute_d(id, 1);
    add_active(id, 1, T(0));  // a dependent equality is checked as a violated row later
  }

  if (solved) {
    // z_, u_ and the active set are final.
  } else if (!regularized_) {
    if (!drop_negative_multipliers(g_, max_iterations)) {
      status = QpStatus::kMaxIterations;
    } else {
      status = dual_iterations(max_iterations);
    }
  } else {
    // Proximal point: min 0.5 z'(H + eps I)z + (g - eps z_k)'z, z_k -> solution. The centre
    // z_k lives in ybound_ (an output written only at the end).
    T* const zprev_ = ybound_;
    T gmax = T(0);
    for (int i = 0; i < n; ++i) {
      zprev_[i] = warm ? sol_[i] : T(0);
      const T a = std::fabs(g_[i]);
      if (a > gmax) gmax = a;
    }
    const T stat_tol = settings_.primal_tol * (T(1) + gmax);
    int outer = 0;
    for (;;) {
      // The effective linear term lives in d_: only drop_negative_multipliers() reads it,
      // and compute_d() overwrites d_ only in the iterations after it.
      for (int i = 0; i < n; ++i) d_[i] = g_[i] - prox_eps_ * zprev_[i];
      if (!drop_negative_multipliers(d_, max_iterations)) {
        status = QpStatus::kMaxIterations;
        break;
      }
      status = dual_iterations(max_iterations);
      if (status != QpStatus::kOptimal) break;
      T dz = T(0);
      for (int i = 0; i < n; ++i) {
        const T a = std::fabs(z_[i] - zprev_[i]);
        if (a > dz) dz = a;
        zprev_[i] = z_[i];
      }
      if (prox_eps_ * dz <= stat_tol) break;
      ++outer;
      if (outer >= settings_.max_prox_outer || iterations_ >= max_iterations) {
        status = QpStatus::kMaxIterations;
        break;
      }
      ++iterations_;
    }
  }

  // Never hand out NaN: check the iterate before publishing it.
  if (status != QpStatus::kInfeasible && status != QpStatus::kNanDetected) {
    for (int i = 0; i < n; ++i) {
      if (!std::isfinite(z_[i])) status = QpStatus::kNanDetected;
    }
    for (int k = 0; k < q_; ++k) {
      if (!std::isfinite(u_[k])) status = QpStatus::kNanDetected;
    }
  }
  if (status == QpStatus::kInfeasible || status == QpStatus::kNanDetected) {
    // solution() keeps the previous solution; no multipliers (ybound_ may have held the
    // proximal centre).
    q_ = 0;
    for (int i = 0; i < n; ++i) ybound_[i] = T(0);
    for (int j = 0; j < m; ++j) ycons_[j] = T(0);
    return status;
  }
  if (status == QpStatus::kMaxIterations) {
    // The iterate meets its active constraints only; keep it inside the bounds.
    for (int i = 0; i < n; ++i) {
      if (z_[i] < lb_[i]) z_[i] = lb_[i];
      if (z_[i] > ub_[i]) z_[i] = ub_[i];
    }
  }
  write_outputs(z_);
  have_active_set_ = true;
  return status;
}

}  // namespace nmpcm::core
