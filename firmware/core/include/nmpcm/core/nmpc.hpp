// Real-time-iteration NMPC (multiple shooting, RK4 sensitivities, Gauss-Newton Hessian, full
// condensing, warm-started dense active-set QP), static memory, templated on the scalar.
//
// One control step:   set_reference*() ; prepare() ; feedback(x0, u0)
//   prepare():  shift of the previous solution, integration + sensitivities of every interval,
//               condensed Hessian (O(N^2) backward recursion), soft-constraint rows, and the
//               QP's factorisation with the warm-start active set (DenseQp::prepare_factorization).
//   feedback(): everything that needs x0 or the references: gradient (O(N) vector recursions),
//               constraint bounds, the QP, u0, expansion of the step.
// OCP (same as host/ipopt's IpoptNmpc):
//   min  sum_{k<N} ||h(x_k,u_k) - y_k||^2_W + ||hN(x_N) - yN||^2_WN + sum_j (l1 s_j + l2 s_j^2)
//   s.t. x_0 = x0, x_{k+1} = phi(x_k, u_k) (RK4, kIntegratorSteps steps over ts_s),
//        u_lo <= u_k <= u_hi (hard), s >= 0,
//        lower_j - s_j <= x_k[state_j] <= upper_j + s_j, k = 1..N  (soft: exact l1 penalty,
//        one slack per soft-bounded state over the whole horizon, so the QP is always feasible).
// h and hN select states/inputs (linear), so the Gauss-Newton Hessian is exact for the cost.
//
// The parts: this header is the interface (settings, configure, the RTI's two phases, the
// full SQP, accessors) and the state; the definitions of the algorithm sit beside it,
//   detail/nmpc_condensing.hpp  prepare(): R, integration with sensitivities, condensing
//   detail/nmpc_feedback.hpp    feedback(): free response, gradient, soft-row bounds, QP, step
//   detail/nmpc_sqp.hpp         solve_to_convergence(): line search, merit, multipliers
//   detail/reduced_rows.hpp     the products on R: each fast path beside its reference twin
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "nmpcm/core/detail/reduced_rows.hpp"
#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/kernels/pack.hpp"
#include "nmpcm/core/qp.hpp"
#include "nmpcm/core/quad_model.hpp"

namespace nmpcm::core {

// Outcome of an NMPC step; the same values as protocol::SolverStatus (the App carries it on
// the wire; static_asserts in firmware/app/src/app.cpp).
enum class SolverStatus : uint8_t { kOptimal, kMaxIterations, kInfeasible, kNanDetected };

// Which outputs the least-squares cost tracks.
enum class CostLayout : uint8_t {
  kPaper,      // y = [z phi theta psi U1 U2 U3 U4], yN = [z phi theta psi] (NMPC-PID)
  kFullState,  // y = [x(12) u(4)], yN = [x(12)]
};
// The full-state layout's shooting interval in control periods: N = 10 intervals of 5 x 20 ms
// plan 1 s ahead, which is what makes it recover from states far from its references (a 0.2 s
// horizon diverges there, with the diagonal or the DARE's terminal weight: docs/controller.md,
// "Horizon and terminal cost"). The App and the host's IPOPT baseline set ts_s from it.
inline constexpr int kFullStateIntervalPeriods = 5;

template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model = QuadModel<T>>
class Nmpc {
 public:
  using Scalar = T;
  static constexpr int kHorizonMax = kMaxHorizon;
  static constexpr int kSteps = kIntegratorSteps;
  static constexpr int kNx = Model::kNx;
  static constexpr int kNu = Model::kNu;
  static constexpr int kNw = kNx + kNu;
  static constexpr int kAngle = AngleState<Model>::value;  // residual on the circle, or -1
  static constexpr int kMaxNy = kNx + kNu;                 // stage outputs
  static constexpr int kMaxNyN = kNx;                      // terminal outputs
  static constexpr int kMaxSoft = 4;                       // soft-bounded states
  static constexpr int kMaxRowsPerStage = 2 * kMaxSoft;
  static constexpr int kMaxVars = kMaxHorizon * kNu + kMaxSoft;
  // QP rows: one two-sided row per stage and soft bound, lower - s <= x_k[state] <= upper + s
  // (Gamma du + s >= ..., Gamma du - s <= ...: the prefix Gamma_k[state] stored once). The
  // state at stage k depends on du_0..du_{k-1} only, so the row of stage k is a prefix of
  // k * nu coefficients: the row store holds kMaxSoft * nu * N (N + 1) / 2 values.
  static constexpr int kMaxCons = kMaxHorizon * kMaxSoft;
  static constexpr int kRowStore = kMaxSoft * kNu * kMaxHorizon * (kMaxHorizon + 1) / 2;
  static_assert(kMaxHorizon >= 1, "horizon");
  using Qp = DenseQp<T, kMaxVars, kMaxCons, kRowStore>;
  using Integrator = Rk4<Model, kIntegratorSteps>;
  // Bound value meaning "no bound" for soft bounds.
  static constexpr T kNoBound = T(1e30);

  // A soft bound lower <= x[state] <= upper (either side may be +-kNoBound).
  struct SoftBound {
    int state;
    T lower;
    T upper;
  };

  // Everything configure() takes. Start from default_settings(layout).
  struct Settings {
    int horizon;                   // N, 1..kMaxHorizon
    T ts_s;                        // shooting interval [s]
    CostLayout layout;             // which outputs are tracked
    int max_qp_iterations;         // active-set iteration cap per QP (bounded worst case)
    typename Model::Params model;  // model parameters (mass_kg etc.) and input bounds
    T W[dim(kMaxNy)];              // diagonal of W, first ny(layout) used
    T WN[dim(kMaxNyN)];            // diagonal of WN, first nyN(layout) used
    bool use_custom_weights;       // false: configure() takes the layout's default W, WN
    int num_soft;                  // soft-bounded states used
    SoftBound soft[dim(kMaxSoft)];
    T slack_l1;  // exact-penalty weight per unit of violation
    T slack_l2;  // small quadratic slack weight (keeps the QP Hessian definite)
  };

  // Stage / terminal output counts of a layout.
  static constexpr int ny(CostLayout l) { return l == CostLayout::kPaper ? 8 : kNx + kNu; }
  static constexpr int nyN(CostLayout l) { return l == CostLayout::kPaper ? 4 : kNx; }
  // What output j of a stage reads in layout l: its index in w = [x; u] (h and hN select; the
  // terminal outputs are the first nyN(l)). The OCP's one definition of h, hN: host/ipopt's
  // IpoptNmpc takes it from here.
  static constexpr int output_index(CostLayout l, int j) {
    constexpr int kPaperSel[8] = {kZ,        kPhi,      kTheta,    kPsi,
                                  kNx + kU1, kNx + kU2, kNx + kU3, kNx + kU4};
    return l == CostLayout::kPaper ? kPaperSel[j] : j;
  }

  // Defaults: Ts = 0.02 s, N = min(10, kMaxHorizon); kPaper: the paper's weights;
  // kFullState: the weights tuned at N = 10 for the references of full_state_reference.hpp
  // (docs/controller.md); soft |phi|,|theta| <= 0.5 rad and z >= 0.
  static Settings default_settings(CostLayout layout) {
    Settings s{};
    const int n_default = 10;
    s.horizon = kMaxHorizon < n_default ? kMaxHorizon : n_default;
    s.ts_s = T(0.02);
    s.layout = layout;
    s.max_qp_iterations = 100;
    s.model = Model::default_params();
    default_weights(layout, s.W, s.WN);
    s.use_custom_weights = false;
    s.num_soft = 3;
    s.soft[0] = SoftBound{kZ, T(0), kNoBound};
    s.soft[1] = SoftBound{kPhi, T(-0.5), T(0.5)};
    s.soft[2] = SoftBound{kTheta, T(-0.5), T(0.5)};
    s.soft[3] = SoftBound{kPsi, -kNoBound, kNoBound};
    s.slack_l1 = T(1000);
    s.slack_l2 = T(10);
    return s;
  }

  // The layout's default weights.
  static void default_weights(CostLayout layout, T W[dim(kMaxNy)], T WN[dim(kMaxNyN)]) {
    for (int i = 0; i < kMaxNy; ++i) W[i] = T(0);
    for (int i = 0; i < kMaxNyN; ++i) WN[i] = T(0);
    if (layout == CostLayout::kPaper) {
      const T w[8] = {T(5.75), T(12.5), T(12.5), T(12.5), T(0.25), T(25.75), T(25.75), T(25.75)};
      for (int i = 0; i < 8; ++i) W[i] = w[i];
      for (int i = 0; i < 4; ++i) WN[i] = T(0.25);
    } else {
      // Tuned on the paper's step with N = 10, Ts = 0.02 s, with the guidance references of
      // full_state_reference.hpp (docs/controller.md, "Full-state weights"): position,
      // attitude, velocity, rates, U1, torques. The stage cost tracks the velocity reference;
      // the terminal weights on attitude and rates make the 0.2 s horizon end level and at rest.
      const T w[16] = {T(0.2), T(0.2),  T(0.2),  T(0.4),  T(0.4),   T(0.4),   T(7),     T(7),
                       T(7),   T(0.03), T(0.03), T(0.03), T(0.008), T(0.025), T(0.025), T(0.025)};
      for (int i = 0; i < 16; ++i) W[i] = w[i];
      const T wn[12] = {T(6.5), T(6.5), T(6.5), T(350), T(350), T(350),
                        T(60),  T(60),  T(60),  T(800), T(800), T(800)};
      for (int i = 0; i < 12; ++i) WN[i] = wn[i];
    }
  }

  Nmpc() { configure(default_settings(CostLayout::kFullState)); }

  // Apply settings. False (nothing changed) if invalid. Resets trajectory and warm start.
  bool configure(const Settings& s) {
    if (s.horizon < 1 || s.horizon > kMaxHorizon || !(s.ts_s > T(0)) || s.max_qp_iterations < 1 ||
        s.num_soft < 0 || s.num_soft > kMaxSoft || !(s.slack_l1 >= T(0)) || !(s.slack_l2 > T(0))) {
      return false;
    }
    for (int j = 0; j < s.num_soft; ++j) {
      if (s.soft[j].state < 0 || s.soft[j].state >= kNx || !(s.soft[j].lower <= s.soft[j].upper))
        return false;
    }
    Model m;
    if (!m.set_params(s.model)) return false;
    Settings c = s;
    if (!c.use_custom_weights) default_weights(c.layout, c.W, c.WN);
    const int n_y = ny(c.layout);
    const int n_yN = nyN(c.layout);
    for (int i = 0; i < n_y; ++i)
      if (!(c.W[i] >= T(0)) || !std::isfinite(c.W[i])) return false;
    for (int i = 0; i < n_yN; ++i)
      if (!(c.WN[i] >= T(0)) || !std::isfinite(c.WN[i])) return false;

    settings_ = c;
    model_ = m;
    N_ = c.horizon;
    ny_ = n_y;
    nyN_ = n_yN;
    for (int j = 0; j < ny_; ++j) ysel_[j] = output_index(c.layout, j);
    for (int j = 0; j < nyN_; ++j) yNsel_[j] = output_index(c.layout, j);
    // Diagonal Gauss-Newton Hessian blocks (factor 2: the cost has no 1/2).
    for (int i = 0; i < kNx; ++i) Qh_[i] = QhN_[i] = T(0);
    for (int i = 0; i < kNu; ++i) Rh_[i] = T(0);
    for (int j = 0; j < ny_; ++j) {
      if (ysel_[j] < kNx)
        Qh_[ysel_[j]] += T(2) * c.W[j];
      else
        Rh_[ysel_[j] - kNx] += T(2) * c.W[j];
    }
    for (int j = 0; j < nyN_; ++j) QhN_[yNsel_[j]] += T(2) * c.WN[j];
    model_.input_bounds(ulo_, uhi_);
    select_relevant_states(c);

    // One-sided soft rows (for violation(), the line search's merit): one per finite side of
    // each soft bound: sign * x[state] - s_j <= bound. The QP takes them as two-sided rows.
    ns_ = c.num_soft;
    nrows_ = 0;
    for (int j = 0; j < ns_; ++j) {
      if (c.soft[j].upper < kNoBound) add_row(c.soft[j].state, T(1), c.soft[j].upper, j);
      if (c.soft[j].lower > -kNoBound) add_row(c.soft[j].state, T(-1), -c.soft[j].lower, j);
    }
    nvars_ = N_ * kNu + ns_;
    ncons_ = N_ * ns_;
    qp_.resize(nvars_, ncons_);
    for (int k = 1; k <= N_; ++k) {
      for (int j = 0; j < ns_; ++j) {
        qp_.set_row(qp_row(k, j), soft_row_offset(k, j), k * kNu, N_ * kNu + j, T(1), T(-1));
      }
    }

    // Initial guess: hover at the origin, zero references except hover thrust.
    T x0[dim(kNx)] = {};
    T u0[dim(kNu)] = {};
    u0[kU1] = model_.hover_thrust_N();
    reset_trajectory(x0, u0);
    T y[dim(kMaxNy)] = {};
    T yN[dim(kMaxNyN)] = {};
    for (int j = 0; j < ny_; ++j) y[j] = ysel_[j] >= kNx ? u0[ysel_[j] - kNx] : T(0);
    set_reference_constant(y, yN);
    return true;
  }

  // The active settings (weights resolved).
  const Settings& settings() const { return settings_; }
  // The model with the active parameters.
  const Model& model() const { return model_; }
  // Active horizon N.
  int horizon() const { return N_; }
  // Offset-free MPC: the estimated external acceleration [m/s^2, world] (disturbance force /
  // mass) the prediction model adds to its velocity equations from the next linearisation on
  // (QuadModel::set_disturbance_accel; held constant over the horizon). configure() clears it.
  void set_disturbance_accel(const T accel_W_mps2[3]) {
    model_.set_disturbance_accel(accel_W_mps2);
  }

  // Initial guess: every node at x, every input at u (clipped). Clears the warm start.
  void reset_trajectory(const T x[dim(kNx)], const T u[dim(kNu)]) {
    for (int k = 0; k <= N_; ++k)
      for (int i = 0; i < kNx; ++i) xs_[k * kNx + i] = x[i];
    for (int k = 0; k < N_; ++k)
      for (int i = 0; i < kNu; ++i) us_[k * kNu + i] = clip(u[i], ulo_[i], uhi_[i]);
    for (int j = 0; j < kMaxSoft; ++j) slack_[j] = T(0);
    pending_shift_ = false;
    prepared_ = false;
    warm_ = false;
  }

  // Reference of one stage: stage 0..N-1 takes ny values, stage N takes nyN values.
  void set_reference(int stage, const T* y) {
    if (stage < 0 || stage > N_) return;
    if (stage == N_) {
      for (int j = 0; j < nyN_; ++j) yN_[j] = y[j];
    } else {
      for (int j = 0; j < ny_; ++j) yref_[stage * kMaxNy + j] = y[j];
    }
  }

  // The same reference for every stage (y: ny values) and the terminal (yN: nyN values).
  void set_reference_constant(const T* y, const T* yN) {
    for (int k = 0; k < N_; ++k) set_reference(k, y);
    set_reference(N_, yN);
  }

  // Everything that does not need the new x0 or the references: shift of the previous
  // solution, integration with sensitivities, condensed Hessian and constraint matrix.
  void prepare() {
    if (pending_shift_) shift();
    linearize_and_condense(red_ok_);
  }

  // The latency-critical half: x0 (12 values) in, u0 (4 values) out. u0 is never NaN: on a QP
  // failure it is the shifted previous input clipped to the bounds, and the status says why.
  SolverStatus feedback(const T x0[dim(kNx)], T u0[dim(kNu)]) {
    // Without a prepare() since the last step, do it now (shift included), so that
    // feedback() alone is the one-shot RTI and gives the same result as the split.
    if (!prepared_) prepare();
    prepared_ = false;
    pending_shift_ = true;
    for (int i = 0; i < kNx; ++i) {
      if (!std::isfinite(x0[i])) {
        fallback_input(u0);
        status_ = SolverStatus::kNanDetected;
        return status_;
      }
    }
    T dx0[dim(kNx)];
    for (int i = 0; i < kNx; ++i) dx0[i] = x0[i] - xs_[i];
    status_ = solve_qp(dx0);
    if (status_ == SolverStatus::kInfeasible || status_ == SolverStatus::kNanDetected) {
      fallback_input(u0);
      return status_;
    }
    expand(dx0, T(1));
    for (int i = 0; i < kNu; ++i) u0[i] = clip(us_[i], ulo_[i], uhi_[i]);
    return status_;
  }

  // Full SQP from the current trajectory (x_0 fixed to x0) until the step and the shooting gaps
  // are below tolerance, with a backtracking line search on an l1 merit function. u0 as in
  // feedback(). Leaves the solution in states()/inputs(); a following prepare() shifts it.
  SolverStatus solve_to_convergence(const T x0[dim(kNx)], int max_sqp_iterations, T tolerance,
                                    T u0[dim(kNu)]);

  // QP iterations of the last feedback (sum over SQP iterations after solve_to_convergence).
  int qp_iterations() const { return qp_iterations_; }
  // SQP iterations of the last solve_to_convergence().
  int sqp_iterations() const { return sqp_iterations_; }
  // Status of the last feedback / solve_to_convergence.
  SolverStatus status() const { return status_; }
  // OCP objective at the current trajectory and references.
  T objective() const { return objective_of(xs_, us_, slack_); }
  // Current trajectory: (N+1) x 12 states, N x 4 inputs, row-major.
  const T* states() const { return xs_; }
  const T* inputs() const { return us_; }
  // Slack of each soft bound (num_soft values).
  const T* slacks() const { return slack_; }
  // Largest shooting gap |phi(x_k,u_k) - x_{k+1}| of the last linearisation.
  T max_gap() const {
    T g = T(0);
    for (int i = 0; i < N_ * kNx; ++i) g = std::fabs(gap_[i]) > g ? std::fabs(gap_[i]) : g;
    return g;
  }
  // Bytes of this object (all the solver's memory: no heap, nothing else).
  static constexpr size_t workspace_bytes() { return sizeof(Nmpc); }

 private:
  static T clip(T v, T lo, T hi) { return v < lo ? lo : (v > hi ? hi : v); }
  // QP row of soft bound j at stage k (1..N), and where its prefix Gamma_k[state] starts in
  // the QP's row store (stage by stage, the ns_ prefixes of k * nu values of stage k).
  int qp_row(int stage, int j) const { return (stage - 1) * ns_ + j; }
  int soft_row_offset(int stage, int j) const {
    return ns_ * kNu * (stage - 1) * stage / 2 + j * stage * kNu;
  }

  void add_row(int state, T sign, T bound, int slack) {
    row_state_[nrows_] = state;
    row_sign_[nrows_] = sign;
    row_bound_[nrows_] = bound;
    row_slack_[nrows_] = slack;
    ++nrows_;
  }

  using Rows = detail::ReducedRows<T, Model, kIntegratorSteps, kMaxVars>;
  static constexpr int kSmallNr = Rows::kSmallNr;  // R's compile-time size
  static constexpr bool kReducedPossible = Rows::kReducedPossible;
  // All states in R (the full-state layout): the fast paths on the model's all-rows set, whose
  // sensitivities are formed column by column (Rk4::integrate_sens_columns).
  using AllRows = detail::ReducedRows<T, Model, kIntegratorSteps, kMaxVars,
                                      typename detail::AllRowsOf<Model>::type>;
  static constexpr bool kAllRowsPossible = HasAllRowsSens<Model>::value;

  // prepare() (detail/nmpc_condensing.hpp).
  void select_relevant_states(const Settings& c);
  void linearize_and_condense(bool reduced);
  template <int nr>
  void linearize_and_condense_on(bool reduced);
  template <int nr>
  void linearize_intervals(bool reduced);
  template <int nr>
  void condense_backward(T* H);
  void finish_condensing(T* H);

  // feedback() (detail/nmpc_feedback.hpp).
  SolverStatus solve_qp(const T dx0[dim(kNx)]);
  template <int nr>
  SolverStatus solve_qp_on(const T dx0[dim(kNx)]);
  template <int nr>
  void free_response(const T dx0[dim(kNx)], const int* rel);
  template <int nr>
  void input_gradient(const int* rel);
  void soft_row_bounds();
  SolverStatus run_qp();
  void stage_gradient(int n, T gx[dim(kNx)], T gu[dim(kNu)]) const;
  void terminal_gradient(T gx[dim(kNx)]) const;
  void compute_step(const T dx0[dim(kNx)]);
  void expand(const T dx0[dim(kNx)], T alpha);
  void shift();
  void fallback_input(T u0[dim(kNu)]);

  // solve_to_convergence() (detail/nmpc_sqp.hpp).
  T step_norm() const;
  T line_search();
  T multiplier_bound() const;
  T violation(const T* xs, const T* us, const T* sl) const;
  T objective_of(const T* xs, const T* us, const T* sl) const;

  static constexpr T eps() { return std::numeric_limits<T>::epsilon(); }

  static constexpr T kQpInfinity = T(1e20);

  // Configuration.
  Settings settings_{};
  Model model_{};
  int N_ = 0;
  int ny_ = 0;
  int nyN_ = 0;
  int ysel_[dim(kMaxNy)] = {};  // output j of a stage: state index, or kNx + input index
  int yNsel_[dim(kMaxNyN)] = {};
  T Qh_[dim(kNx)] = {};   // 2 * stage state weights (diagonal)
  T Rh_[dim(kNu)] = {};   // 2 * stage input weights
  T QhN_[dim(kNx)] = {};  // 2 * terminal weights
  T ulo_[dim(kNu)] = {};
  T uhi_[dim(kNu)] = {};
  int ns_ = 0;     // slacks
  int nrows_ = 0;  // soft rows per stage
  int row_state_[dim(kMaxRowsPerStage)] = {};
  T row_sign_[dim(kMaxRowsPerStage)] = {};
  T row_bound_[dim(kMaxRowsPerStage)] = {};
  int row_slack_[dim(kMaxRowsPerStage)] = {};
  int nvars_ = 0;
  int ncons_ = 0;
  // References.
  T yref_[dim(kMaxHorizon * kMaxNy)] = {};  // N x ny
  T yN_[dim(kMaxNyN)] = {};
  // Iterate.
  T xs_[dim((kMaxHorizon + 1) * kNx)] = {};  // (N+1) x nx
  T us_[dim(kMaxHorizon * kNu)] = {};        // N x nu
  T slack_[dim(kMaxSoft)] = {};
  // Linearisation.
  T AB_[dim(kMaxHorizon * kNx * kNw)] = {};  // N x (nx x (nx+nu)): [A_k B_k]
  T gap_[dim(kMaxHorizon * kNx)] = {};       // N x nx: phi(x_k,u_k) - x_{k+1}
  int nrel_ = kNx;                           // relevant states R (see linearize_and_condense)
  int rel_[dim(kNx)] = {};
  T dx_[dim((kMaxHorizon + 1) * kNx)] = {};  // (N+1) x nx: state step; during solve_qp() the
                                             // free response e to dx0 and the gaps
  Qp qp_{};
  // Workspace that lives only between a QP solve and the next QP preparation: the condensing's
  // L_{i+1} B_i (N x (nr x nu), prepare() before the factorisation) and the line search's trial
  // point (solve_to_convergence() after the QP). It is the QP's R storage
  // (DenseQp::workspace(), free then) when that is large enough, else its own (N < 4).
  static constexpr int kLtbSize = kMaxHorizon * kNx * kNu;
  static constexpr int kTrialSize = (kMaxHorizon + 1) * kNx + kMaxHorizon * kNu + kMaxSoft;
  static constexpr int kScratchSize = kLtbSize > kTrialSize ? kLtbSize : kTrialSize;
  static constexpr bool kScratchInQp = Qp::kWorkspace >= kScratchSize;
  T own_scratch_[dim(kScratchInQp ? 1 : kScratchSize)] = {};
  T* scratch() { return kScratchInQp ? qp_.workspace() : own_scratch_; }
  T* ltb_store() { return scratch(); }
  // Trial point: states (N+1) x nx, inputs N x nu, slacks.
  T* trial_x() { return scratch(); }
  T* trial_u() { return scratch() + (kMaxHorizon + 1) * kNx; }
  T* trial_s() { return scratch() + (kMaxHorizon + 1) * kNx + kMaxHorizon * kNu; }
  // Flags and counters.
  bool prepared_ = false;
  bool pending_shift_ = false;
  bool warm_ = false;
  bool step_ready_ = false;
  bool red_ok_ = false;      // R is the model's reduced set (configure())
  bool ab_reduced_ = false;  // AB_ holds only the rows R of the sensitivities (prepare())
  SolverStatus status_ = SolverStatus::kOptimal;  // (beside the flags: no padding)
  int qp_iterations_ = 0;
  int sqp_iterations_ = 0;
  T merit_mu_ = T(0);  // l1 merit weight of the running solve_to_convergence()
};

}  // namespace nmpcm::core

#include "nmpcm/core/detail/nmpc_condensing.hpp"
#include "nmpcm/core/detail/nmpc_feedback.hpp"
#include "nmpcm/core/detail/nmpc_sqp.hpp"
