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
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/pack.hpp"
#include "nmpcm/core/qp.hpp"
#include "nmpcm/core/quad_model.hpp"

namespace nmpcm::core {

// Outcome of an NMPC step; same order as protocol::SolverStatus.
enum class SolverStatus : uint8_t { kOptimal, kMaxIterations, kInfeasible, kNanDetected };

// Which outputs the least-squares cost tracks.
enum class CostLayout : uint8_t {
  kPaper,      // y = [z phi theta psi U1 U2 U3 U4], yN = [z phi theta psi] (NMPC-PID)
  kFullState,  // y = [x(12) u(4)], yN = [x(12)]
};

// Whether a model's reduced sensitivity rows (model.hpp, HasReducedSens) are nr states.
template <class Model>
constexpr bool reduced_sens_fits(int nr) {
  if constexpr (HasReducedSens<Model>::value) {
    return 2 * Model::kRedQ == nr;
  } else {
    return false;
  }
}

template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model = QuadModel<T>>
class Nmpc {
 public:
  using Scalar = T;
  static constexpr int kHorizonMax = kMaxHorizon;
  static constexpr int kSteps = kIntegratorSteps;
  static constexpr int kNx = Model::kNx;
  static constexpr int kNu = Model::kNu;
  static constexpr int kNw = kNx + kNu;
  static constexpr int kMaxNy = kNx + kNu;  // stage outputs
  static constexpr int kMaxNyN = kNx;       // terminal outputs
  static constexpr int kMaxSoft = 4;        // soft-bounded states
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
    int horizon;            // N, 1..kMaxHorizon
    T ts_s;                 // shooting interval [s]
    CostLayout layout;      // which outputs are tracked
    int max_qp_iterations;  // active-set iteration cap per QP (bounded worst case)
    typename Model::Params model;  // model parameters (mass_kg etc.) and input bounds
    T W[dim(kMaxNy)];            // diagonal of W, first ny(layout) used
    T WN[dim(kMaxNyN)];          // diagonal of WN, first nyN(layout) used
    bool use_custom_weights;  // false: configure() takes the layout's default W, WN
    int num_soft;           // soft-bounded states used
    SoftBound soft[dim(kMaxSoft)];
    T slack_l1;             // exact-penalty weight per unit of violation
    T slack_l2;             // small quadratic slack weight (keeps the QP Hessian definite)
  };

  // Stage / terminal output counts of a layout.
  static constexpr int ny(CostLayout l) { return l == CostLayout::kPaper ? 8 : kNx + kNu; }
  static constexpr int nyN(CostLayout l) { return l == CostLayout::kPaper ? 4 : kNx; }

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
      const T w[16] = {T(0.2),  T(0.2),  T(0.2),  T(0.4),   T(0.4),   T(0.4),   T(7),     T(7),
                       T(7),    T(0.03), T(0.03), T(0.03),  T(0.008), T(0.025), T(0.025), T(0.025)};
      for (int i = 0; i < 16; ++i) W[i] = w[i];
      const T wn[12] = {T(6.5), T(6.5), T(6.5), T(350), T(350), T(350),
                        T(60),  T(60),  T(60),  T(800), T(800), T(800)};
      for (int i = 0; i < 12; ++i) WN[i] = wn[i];
    }
  }

  Nmpc() { configure(default_settings(CostLayout::kFullState)); }

  // Apply settings. False (nothing changed) if invalid. Resets trajectory and warm start.
  bool configure(const Settings& s) {
    if (s.horizon < 1 || s.horizon > kMaxHorizon || !(s.ts_s > T(0)) ||
        s.max_qp_iterations < 1 || s.num_soft < 0 || s.num_soft > kMaxSoft ||
        !(s.slack_l1 >= T(0)) || !(s.slack_l2 > T(0))) {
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
    if (c.layout == CostLayout::kPaper) {
      const int sel[8] = {kZ, kPhi, kTheta, kPsi, kNx + kU1, kNx + kU2, kNx + kU3, kNx + kU4};
      for (int i = 0; i < 8; ++i) ysel_[i] = sel[i];
      for (int i = 0; i < 4; ++i) yNsel_[i] = sel[i];
    } else {
      for (int i = 0; i < kNw; ++i) ysel_[i] = i;
      for (int i = 0; i < kNx; ++i) yNsel_[i] = i;
    }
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
                                    T u0[dim(kNu)]) {
    for (int i = 0; i < kNx; ++i) {
      if (!std::isfinite(x0[i])) {
        fallback_input(u0);
        status_ = SolverStatus::kNanDetected;
        return status_;
      }
    }
    if (pending_shift_) shift();
    for (int i = 0; i < kNx; ++i) xs_[i] = x0[i];
    sqp_iterations_ = 0;
    merit_mu_ = T(0);
    status_ = SolverStatus::kMaxIterations;
    const T dx0[dim(kNx)] = {};
    int total_qp = 0;
    for (int it = 0; it < max_sqp_iterations; ++it) {
      linearize_and_condense(false);  // all rows: the line search's merit reads every gap
      const SolverStatus qs = solve_qp(dx0);
      total_qp += qp_iterations_;
      ++sqp_iterations_;
      if (qs == SolverStatus::kInfeasible || qs == SolverStatus::kNanDetected) {
        status_ = qs;
        break;
      }
      compute_step(dx0);
      const T step = step_norm();
      const T alpha = line_search();
      expand(dx0, alpha);
      if (step * alpha <= tolerance && max_gap() <= tolerance && qs == SolverStatus::kOptimal) {
        status_ = SolverStatus::kOptimal;
        break;
      }
    }
    qp_iterations_ = total_qp;
    prepared_ = false;
    pending_shift_ = true;
    if (status_ == SolverStatus::kInfeasible || status_ == SolverStatus::kNanDetected) {
      fallback_input(u0);
    } else {
      for (int i = 0; i < kNu; ++i) u0[i] = clip(us_[i], ulo_[i], uhi_[i]);
    }
    return status_;
  }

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

  // R: the states with a cost weight or a soft bound, closed under the model's coupling (a state
  // whose derivative depends on state j makes j relevant). A model without the
  // state_coupling() hook (model.hpp) keeps all states.
  void select_relevant_states(const Settings& c) {
    bool rel[dim(kNx)] = {};
    if constexpr (HasStateCoupling<Model>::value) {
      for (int i = 0; i < kNx; ++i) rel[i] = Qh_[i] != T(0) || QhN_[i] != T(0);
      for (int j = 0; j < c.num_soft; ++j) rel[c.soft[j].state] = true;
      for (bool grown = true; grown;) {
        grown = false;
        for (int i = 0; i < kNx; ++i) {
          if (!rel[i]) continue;
          for (int j = 0; j < kNx; ++j) {
            if (!rel[j] && Model::state_coupling(i, j)) rel[j] = grown = true;
          }
        }
      }
    } else {
      for (int i = 0; i < kNx; ++i) rel[i] = true;
    }
    red_ok_ = false;
    if constexpr (kReducedPossible) {
      // R inside the model's closed reduced set: R is that set, and prepare() integrates
      // only its sensitivity rows (Rk4::integrate_sens_reduced).
      bool inside = true;
      for (int i = 0; i < kNx; ++i) {
        bool in_red = false;
        for (int r = 0; r < kSmallNr; ++r) in_red = in_red || Integrator::reduced_row(r) == i;
        if (rel[i] && !in_red) inside = false;
      }
      if (inside) {
        red_ok_ = true;
        for (int i = 0; i < kNx; ++i) rel[i] = false;
        for (int r = 0; r < kSmallNr; ++r) rel[Integrator::reduced_row(r)] = true;
      }
    }
    nrel_ = 0;
    for (int i = 0; i < kNx; ++i) nrel_ += rel[i] ? 1 : 0;
    // Pad R to kSmallNr with irrelevant states (linearize_and_condense), or take all states.
    for (int i = 0; i < kNx && nrel_ < kSmallNr; ++i) {
      if (!rel[i]) {
        rel[i] = true;
        ++nrel_;
      }
    }
    if (nrel_ > kSmallNr) {
      for (int i = 0; i < kNx; ++i) rel[i] = true;
    }
    nrel_ = 0;
    for (int i = 0; i < kNx; ++i)
      if (rel[i]) rel_[nrel_++] = i;
  }

  // Previous solution one interval ahead; the last input and state are repeated.
  void shift() {
    for (int k = 0; k < N_; ++k)
      for (int i = 0; i < kNx; ++i) xs_[k * kNx + i] = xs_[(k + 1) * kNx + i];
    for (int k = 0; k + 1 < N_; ++k)
      for (int i = 0; i < kNu; ++i) us_[k * kNu + i] = us_[(k + 1) * kNu + i];
    pending_shift_ = false;
  }

  void fallback_input(T u0[dim(kNu)]) {
    // us_[0] is the previous plan's input for this interval (prepare() shifted it).
    for (int i = 0; i < kNu; ++i) {
      const T v = us_[i];
      u0[i] = std::isfinite(v) ? clip(v, ulo_[i], uhi_[i]) : clip(T(0), ulo_[i], uhi_[i]);
    }
    if (!std::isfinite(us_[0])) u0[kU1] = clip(model_.hover_thrust_N(), ulo_[0], uhi_[0]);
  }

  // Integrate all intervals, condense the Hessian and the soft-constraint rows, on the
  // relevant states R with their count as a compile-time size (kSmallNr when R fits in it,
  // padded with irrelevant states: still exact, they only cost work; all kNx states otherwise).
  static constexpr int kSmallNr = kNx < 8 ? kNx : 8;
  // The model's reduced sensitivity rows (model.hpp, HasReducedSens) as R: when they are
  // kSmallNr states (the quadrotor: z, the angles, vz, the rates).
  static constexpr bool kReducedPossible = reduced_sens_fits<Model>(kSmallNr);
  // reduced: R is the model's reduced set (red_ok_) and only its rows of the sensitivities are
  // formed; the other states are simulated (their gaps closed, see linearize_and_condense_on).
  void linearize_and_condense(bool reduced) {
    if (nrel_ == kSmallNr) {
      linearize_and_condense_on<kSmallNr>(reduced);
    } else {
      linearize_and_condense_on<kNx>(false);
    }
  }

  // The structural pattern of A on the reduced rows R (R = Integrator::reduced_row order, what
  // configure() sets when red_ok_): A(i, j) can be nonzero only for i == j or when x_i reads
  // x_j through a chain of the model's state_coupling (over one interval, every chain is
  // taken); dense without state_coupling. An input column a of B on R is nonzero where the
  // model's red_varies says so (an input with no kRedCol column has the identity's column in
  // integrate_sens_reduced: zero).
  struct ReducedAPattern {
    bool nz[dim(kSmallNr)][dim(kSmallNr)];
    bool bz[dim(kSmallNr)][dim(kNu)];  // pattern of B on R
    bool gz[dim(kSmallNr)][dim(kNu)];  // pattern of G = Gamma_{k,n} on R
    constexpr ReducedAPattern() : nz(), bz(), gz() {
      bool reach[dim(kNx)][dim(kNx)] = {};  // reach[i][j]: x_i depends on x_j
      for (int i = 0; i < kNx; ++i) {
        for (int j = 0; j < kNx; ++j) {
          if constexpr (HasStateCoupling<Model>::value) {
            reach[i][j] = i == j || Model::state_coupling(i, j);
          } else {
            reach[i][j] = true;
          }
        }
      }
      for (int m = 0; m < kNx; ++m)  // transitive closure (Warshall)
        for (int i = 0; i < kNx; ++i)
          for (int j = 0; j < kNx; ++j) reach[i][j] = reach[i][j] || (reach[i][m] && reach[m][j]);
      if constexpr (kReducedPossible) {
        for (int i = 0; i < kSmallNr; ++i)
          for (int j = 0; j < kSmallNr; ++j)
            nz[i][j] = reach[Integrator::reduced_row(i)][Integrator::reduced_row(j)];
        // B on R: row i (q or v row of acceleration row i % kRedQ) in input a's column where
        // the model says that row varies (red_varies); G = A..A B: B's pattern through A's.
        for (int j = 0; j < Model::kRedCols; ++j) {
          const int a = Model::kSensCol[Model::kRedCol[j]] - kNx;
          if (a < 0) continue;
          for (int i = 0; i < kSmallNr; ++i) bz[i][a] = Model::red_varies(i % Model::kRedQ, j);
        }
        for (int i = 0; i < kSmallNr; ++i)
          for (int a = 0; a < kNu; ++a)
            for (int m = 0; m < kSmallNr; ++m) gz[i][a] = gz[i][a] || (nz[i][m] && bz[m][a]);
      }
    }
  };

  // One step of the backward Lyapunov recursion on the reduced rows, L <- Qh + A' L A (Ar: A
  // on R, LA: workspace), with A's structural pattern at compile time: the same sums in the
  // same order as the general loops of linearize_and_condense_on (structural zeros skipped,
  // the other zero entries add exact zeros). Where a Pack of kSmallNr is scalars (the
  // Cortex-M7) L A is formed entry by entry over A's pattern too; with SSE by whole rows.
  // A(m, c): entry (m, c) of A on R.
  template <class AOf>
  __attribute__((always_inline)) void lyapunov_reduced(const AOf& A, T* L, T* LA) const {
    constexpr int nr = kSmallNr;
    static constexpr ReducedAPattern pat{};
    using PR = Pack<T, nr>;
    if constexpr (PR::kVectorized) {
      for (int r = 0; r < nr; ++r) {
        PR acc = PR::zero();
        const T* lr = L + r * nr;
        for (int m = 0; m < nr; ++m) acc.fma(lr[m], A.row(m));
        acc.store(LA + r * nr);
      }
    } else {
      for (int r = 0; r < nr; ++r) {
        const T* lr = L + r * nr;
#pragma GCC unroll 8
        for (int c = 0; c < nr; ++c) {
          T acc = T(0);
#pragma GCC unroll 8
          for (int m = 0; m < nr; ++m) {
            if (pat.nz[m][c]) acc += lr[m] * A(m, c);
          }
          LA[r * nr + c] = acc;
        }
      }
    }
#pragma GCC unroll 8
    for (int r = 0; r < nr; ++r) {
      PR acc = PR::zero();
#pragma GCC unroll 8
      for (int m = 0; m < nr; ++m) {
        if (pat.nz[m][r]) acc.fma_from(r, A(m, r), LA + m * nr);
      }
      T* lr = L + r * nr;
      lr[r] = acc[r] + Qh_[Integrator::reduced_row(r)];
      for (int c = r + 1; c < nr; ++c) lr[c] = L[c * nr + r] = acc[c];
    }
  }

  // A and B on R: gathered (Ar, Br: rows of nr and nu, what Packs of rows read), or read in
  // place from stage i's [A B] with the reduced rows' map at compile time.
  struct GatheredAB {
    const T* Ar;
    const T* Br;
    T operator()(int m, int c) const { return Ar[m * kSmallNr + c]; }
    const T* row(int m) const { return Ar + m * kSmallNr; }
    T b(int r, int a) const { return Br[r * kNu + a]; }
  };
  struct InPlaceAB {
    const T* AB;
    T operator()(int m, int c) const {
      return AB[Integrator::reduced_row(m) * kNw + Integrator::reduced_row(c)];
    }
    T b(int r, int a) const { return AB[Integrator::reduced_row(r) * kNw + kNx + a]; }
  };

  // L B (into ltb, transposed: nr x nu) and the diagonal block Rh + B' L B (upper triangle
  // into hdiag, rows kMaxVars apart) on the reduced rows with scalar lanes (Pack<T, nu> not
  // vectorised): B's structural zeros and the lower triangle left out; the same sums in the
  // same order as the general loops.
  void diag_block_reduced(const InPlaceAB& A, const T* L, T* ltb, T* hdiag) const {
    constexpr int nr = kSmallNr;
    static constexpr ReducedAPattern pat{};
    for (int c = 0; c < nr; ++c) {
      const T* lc = L + c * nr;
#pragma GCC unroll 4
      for (int a = 0; a < kNu; ++a) {
        T acc = T(0);
#pragma GCC unroll 8
        for (int r = 0; r < nr; ++r) {
          if (pat.bz[r][a]) acc += lc[r] * A.b(r, a);
        }
        ltb[c * kNu + a] = acc;
      }
    }
#pragma GCC unroll 4
    for (int a = 0; a < kNu; ++a) {
#pragma GCC unroll 4
      for (int b = a; b < kNu; ++b) {
        T acc = a == b ? Rh_[a] : T(0);
#pragma GCC unroll 8
        for (int r = 0; r < nr; ++r) {
          if (pat.bz[r][b]) acc += ltb[r * kNu + a] * A.b(r, b);
        }
        hdiag[a * kMaxVars + b] = acc;
      }
    }
  }

  // G2 = A_k G on the reduced rows with the pattern and the row map known at compile time
  // (linearize_and_condense_on's forward products when ab_reduced_): the same sums in the same
  // order as the general loop (which skips the entries that are zero at run time; the
  // structural zeros skipped here are among them, the others add exact zeros).
  static void forward_reduced(const T* ABk, const T* G, T* G2) {
    static constexpr ReducedAPattern pat{};
    using PU = Pack<T, kNu>;
    if constexpr (PU::kVectorized) {
#pragma GCC unroll 8
      for (int i = 0; i < kSmallNr; ++i) {
        PU acc = PU::zero();
        const T* arow = ABk + Integrator::reduced_row(i) * kNw;
#pragma GCC unroll 8
        for (int m = 0; m < kSmallNr; ++m) {
          if (!pat.nz[i][m]) continue;
          acc.fma(arow[Integrator::reduced_row(m)], G + m * kNu);
        }
        acc.store(G2 + i * kNu);
      }
    } else {  // scalar lanes: G's structural zeros skipped too
#pragma GCC unroll 8
      for (int i = 0; i < kSmallNr; ++i) {
        const T* arow = ABk + Integrator::reduced_row(i) * kNw;
#pragma GCC unroll 4
        for (int a = 0; a < kNu; ++a) {
          T acc = T(0);
#pragma GCC unroll 8
          for (int m = 0; m < kSmallNr; ++m) {
            if (pat.nz[i][m] && pat.gz[m][a])
              acc += arow[Integrator::reduced_row(m)] * G[m * kNu + a];
          }
          G2[i * kNu + a] = acc;
        }
      }
    }
  }

  // The feedback's recursions on the reduced rows with A's pattern at compile time (see
  // forward_reduced): e_{k+1} = A_k e_k + gap_k on R, and lam2 += A_k' lam; the same sums in the
  // same order as the general loops of solve_qp_on, the structural zeros' terms left out.
  static void propagate_reduced(const T* AB, const T* gap, const T* ek, T* en) {
    static constexpr ReducedAPattern pat{};
#pragma GCC unroll 8
    for (int i = 0; i < kSmallNr; ++i) {
      const int r = Integrator::reduced_row(i);
      T acc = gap[r];
#pragma GCC unroll 8
      for (int j = 0; j < kSmallNr; ++j) {
        if (pat.nz[i][j]) acc += AB[r * kNw + Integrator::reduced_row(j)] * ek[Integrator::reduced_row(j)];
      }
      en[r] = acc;
    }
  }
  static void adjoint_reduced(const T* AB, const T* lam, T* lam2) {
    static constexpr ReducedAPattern pat{};
#pragma GCC unroll 8
    for (int i = 0; i < kSmallNr; ++i) {
      const T l = lam[i];
      const T* arow = AB + Integrator::reduced_row(i) * kNw;
#pragma GCC unroll 8
      for (int j = 0; j < kSmallNr; ++j) {
        if (pat.nz[i][j]) lam2[j] += arow[Integrator::reduced_row(j)] * l;
      }
    }
  }

  // The block H_{n,k-1} = G' LtB_{k-1} (rows n nu + b, b < nu; hblk: its first entry in H)
  // with G's structural zeros skipped: the same sums in the same order as the general loop.
  static void block_reduced(const T* G, const T* ltb, T* hblk) {
    static constexpr ReducedAPattern pat{};
    using PU = Pack<T, kNu>;
    PU hb[dim(kNu)];
    for (int b = 0; b < kNu; ++b) hb[b] = PU::zero();
#pragma GCC unroll 8
    for (int i = 0; i < kSmallNr; ++i) {
      const PU li = PU::load(ltb + i * kNu);
#pragma GCC unroll 4
      for (int b = 0; b < kNu; ++b) {
        if (pat.gz[i][b]) hb[b].fma(G[i * kNu + b], li);
      }
    }
    for (int b = 0; b < kNu; ++b) hb[b].store(hblk + b * kMaxVars);
  }

  template <int nr>
  void linearize_and_condense_on(bool reduced) {
    const T ts = settings_.ts_s;
    ab_reduced_ = false;
    if constexpr (kReducedPossible && nr == kSmallNr) {
      if (reduced) {
        // Only the rows R of [A_k B_k]. The states outside R affect neither the cost, the soft
        // rows nor the dynamics of R: they follow a simulation of the iterate (x_{k+1} =
        // phi(x_k, u_k) on them, gaps zero, no step: compute_step()), so states() stays a
        // consistent trajectory without their sensitivities.
        ab_reduced_ = true;
        bool in_r[dim(kNx)] = {};
        for (int i = 0; i < nr; ++i) in_r[rel_[i]] = true;
        for (int k = 0; k < N_; ++k) {
          T xn[dim(kNx)];
          Integrator::integrate_sens_reduced(model_, xs_ + k * kNx, us_ + k * kNu, ts, xn,
                                             AB_ + k * kNx * kNw);
          T* xk1 = xs_ + (k + 1) * kNx;
          for (int i = 0; i < kNx; ++i) {
            if (in_r[i]) {
              gap_[k * kNx + i] = xn[i] - xk1[i];
            } else {
              xk1[i] = xn[i];
              gap_[k * kNx + i] = T(0);
            }
          }
        }
      }
    }
    if (!ab_reduced_) {
      for (int k = 0; k < N_; ++k) {
        T xn[dim(kNx)];
        Integrator::integrate_sens(model_, xs_ + k * kNx, us_ + k * kNu, ts, xn,
                                   AB_ + k * kNx * kNw);
        for (int i = 0; i < kNx; ++i) gap_[k * kNx + i] = xn[i] - xs_[(k + 1) * kNx + i];
      }
    }
    T* H = qp_.H();
    // Only the relevant states R (configure(): the states the cost and the soft rows read,
    // closed under the model's coupling) enter the condensed QP: rows R of A_k have nonzeros in
    // the columns R only, so all products below run over R (8 of 12 states in the paper
    // layout: z, vz, the angles and the rates). Ar, Br: rows/columns R of A_i, B_i.
    // Backward Lyapunov recursion on R: L_N = QhN, L_i = Qh + A_i' L_{i+1} A_i (symmetric:
    // the upper triangle is formed and mirrored); with it LtB_i = L_{i+1} B_i (nr x nu, the
    // transpose of B_i' L_{i+1}) and the diagonal blocks H_ii = Rh + B_i' L_{i+1} B_i.
    // The products run on rows of nu (or nr) values as one Pack (pack4.hpp): one SSE
    // register per 4 floats on x86, scalars on the Cortex-M7, the same sums either way.
    using PU = Pack<T, kNu>;
    using PR = Pack<T, nr>;
    T L[dim(kNx * kNx)];
    T LA[dim(kNx * kNx)];
    for (int i = 0; i < nr * nr; ++i) L[i] = T(0);
    for (int i = 0; i < nr; ++i) L[i * nr + i] = QhN_[rel_[i]];
    for (int i = N_ - 1; i >= 0; --i) {
      if constexpr (kReducedPossible && nr == kSmallNr && !PU::kVectorized) {
        if (ab_reduced_) {  // scalar lanes: everything in place, over the patterns
          const InPlaceAB A{AB_ + i * kNx * kNw};
          diag_block_reduced(A, L, LtB_ + i * kNu * kNx, H + i * kNu * kMaxVars + i * kNu);
          if (i == 0) break;
          lyapunov_reduced(A, L, LA);
          continue;
        }
      }
      T Ar[dim(nr * nr)];
      T Br[dim(nr * kNu)];
      for (int r = 0; r < nr; ++r) {
        const T* row = AB_ + i * kNx * kNw + rel_[r] * kNw;
        for (int c = 0; c < nr; ++c) Ar[r * nr + c] = row[rel_[c]];
        for (int a = 0; a < kNu; ++a) Br[r * kNu + a] = row[kNx + a];
      }
      T* ltb = LtB_ + i * kNu * kNx;
      for (int c = 0; c < nr; ++c) {
        PU acc = PU::zero();
        const T* lc = L + c * nr;  // L symmetric: (L B)[c][:] = sum_r L[c][r] B[r][:]
        for (int r = 0; r < nr; ++r) acc.fma(lc[r], Br + r * kNu);
        acc.store(ltb + c * kNu);
      }
      for (int a = 0; a < kNu; ++a) {
        T init[dim(kNu)] = {};
        init[a] = Rh_[a];
        PU acc = PU::load(init);
        for (int r = 0; r < nr; ++r) acc.fma(ltb[r * kNu + a], Br + r * kNu);
        T* hrow = H + (i * kNu + a) * kMaxVars + i * kNu;
        hrow[a] = acc[a];
        for (int b = a + 1; b < kNu; ++b) hrow[b] = acc[b];  // the QP reads the upper triangle
      }
      if (i == 0) break;
      if constexpr (kReducedPossible && nr == kSmallNr) {
        if (ab_reduced_) {
          lyapunov_reduced(GatheredAB{Ar, Br}, L, LA);
          continue;
        }
      }
      // LA = L * A by contiguous rows: LA[r][:] = sum_m L[r][m] A[m][:].
      for (int r = 0; r < nr; ++r) {
        PR acc = PR::zero();
        const T* lr = L + r * nr;
        for (int m = 0; m < nr; ++m) acc.fma(lr[m], Ar + m * nr);
        acc.store(LA + r * nr);
      }
      // L = Qh + A' LA: row r = sum_m A[m][r] LA[m][:], upper triangle (columns >= r; a
      // vector pack forms the whole row), then mirrored.
      for (int r = 0; r < nr; ++r) {
        PR acc = PR::zero();
        for (int m = 0; m < nr; ++m) {
          const T a = Ar[m * nr + r];
          if (a == T(0)) continue;  // structural zeros of A (about half for the quadrotor)
          acc.fma_from(r, a, LA + m * nr);
        }
        T* lr = L + r * nr;
        lr[r] = acc[r] + Qh_[rel_[r]];
        for (int c = r + 1; c < nr; ++c) lr[c] = L[c * nr + r] = acc[c];
      }
    }
    // Forward columns G = Gamma_{k,n} = A_{k-1}..A_{n+1} B_n (only one kept): off-diagonal
    // blocks H_{k-1,n} = B_{k-1}' L_k G and the soft rows sign * G[state] of stage k. G holds
    // the rows R only, compactly (row i for state rel_[i], the soft states are in R).
    T* Aqp = qp_.row_store();
    T Ga[dim(nr * kNu)];
    T Gb[dim(nr * kNu)];
    T* G = Ga;  // this stage's G; G2 receives the next (the two swap)
    T* G2 = Gb;
    int soft_pos[dim(kMaxSoft)];
    for (int j = 0; j < ns_; ++j) {
      soft_pos[j] = 0;
      for (int i = 0; i < nr; ++i)
        if (rel_[i] == settings_.soft[j].state) soft_pos[j] = i;
    }
    for (int n = 0; n < N_; ++n) {
      const T* ABn = AB_ + n * kNx * kNw;
      for (int i = 0; i < nr; ++i)
        for (int a = 0; a < kNu; ++a) G[i * kNu + a] = ABn[rel_[i] * kNw + kNx + a];
      for (int k = n + 1; k <= N_; ++k) {
        for (int j = 0; j < ns_; ++j) {
          T* row = Aqp + soft_row_offset(k, j) + n * kNu;
          const T* gs = G + soft_pos[j] * kNu;
          for (int a = 0; a < kNu; ++a) row[a] = gs[a];
        }
        if (k - 1 > n) {
          // Row b of the block (row n nu + b of H, upper triangle): sum_i G[i][b] LtB[i][:].
          const T* ltb = LtB_ + (k - 1) * kNu * kNx;
          T* hblk = H + n * kNu * kMaxVars + (k - 1) * kNu;
          bool done = false;
          if constexpr (kReducedPossible && nr == kSmallNr) {
            if (ab_reduced_) {
              block_reduced(G, ltb, hblk);
              done = true;
            }
          }
          if (!done) {
            PU hb[dim(kNu)];
            for (int b = 0; b < kNu; ++b) hb[b] = PU::zero();
            for (int i = 0; i < nr; ++i) {
              const PU li = PU::load(ltb + i * kNu);
              const T* gi = G + i * kNu;
              for (int b = 0; b < kNu; ++b) hb[b].fma(gi[b], li);
            }
            for (int b = 0; b < kNu; ++b) hb[b].store(hblk + b * kMaxVars);
          }
        }
        if (k < N_) {
          const T* ABk = AB_ + k * kNx * kNw;
          bool done = false;
          if constexpr (kReducedPossible && nr == kSmallNr) {
            if (ab_reduced_) {
              forward_reduced(ABk, G, G2);
              done = true;
            }
          }
          if (!done) {
            for (int i = 0; i < nr; ++i) {
              PU acc = PU::zero();
              const T* arow = ABk + rel_[i] * kNw;
              for (int m = 0; m < nr; ++m) {
                const T a = arow[rel_[m]];
                if (a == T(0)) continue;
                acc.fma(a, G + m * kNu);
              }
              acc.store(G2 + i * kNu);
            }
          }
          T* const t = G;
          G = G2;
          G2 = t;
        }
      }
    }
    // Slack block: diagonal 2 l2, no coupling with the inputs.
    const int s0 = N_ * kNu;
    for (int j = 0; j < ns_; ++j) {
      T* hr = H + (s0 + j) * kMaxVars;
      for (int c = s0 + j; c < nvars_; ++c) hr[c] = T(0);  // upper triangle only
      for (int r = 0; r < s0; ++r) H[r * kMaxVars + s0 + j] = T(0);
      hr[s0 + j] = T(2) * settings_.slack_l2;
    }
    // Input bounds of the step.
    T* lb = qp_.lb();
    T* ub = qp_.ub();
    for (int k = 0; k < N_; ++k) {
      for (int a = 0; a < kNu; ++a) {
        lb[k * kNu + a] = ulo_[a] - us_[k * kNu + a];
        ub[k * kNu + a] = uhi_[a] - us_[k * kNu + a];
      }
    }
    for (int j = 0; j < ns_; ++j) {
      lb[s0 + j] = T(0);
      ub[s0 + j] = kQpInfinity;
    }
    // H, A and the input bounds are final: factorise and re-add the warm-start active set
    // here, so feedback() only builds the gradient and bounds and iterates.
    qp_.prepare_factorization(warm_);
    prepared_ = true;
  }

  // Gradient, constraint bounds and the QP for the initial-state step dx0.
  SolverStatus solve_qp(const T dx0[dim(kNx)]) {
    if (nrel_ == kSmallNr) return solve_qp_on<kSmallNr>(dx0);
    return solve_qp_on<kNx>(dx0);
  }

  // The recursions run over the relevant states R only: the rows R of A_k are zero outside
  // the columns R, the cost and the soft rows read only R, so the adjoint is zero outside R
  // (dropping those terms drops exact zeros: the same sums in the same order). Entries of
  // e outside R are not formed.
  template <int nr>
  SolverStatus solve_qp_on(const T dx0[dim(kNx)]) {
    // e_k: state deviation with zero input step, e_0 = dx0, e_{k+1} = A_k e_k + gap_k. It lives
    // in dx_ (the state step, which compute_step() writes only after the QP).
    T* const e_ = dx_;
    int rel[dim(nr)];
    for (int i = 0; i < nr; ++i) rel[i] = rel_[i];
    for (int i = 0; i < kNx; ++i) e_[i] = dx0[i];
    for (int k = 0; k < N_; ++k) {
      const T* AB = AB_ + k * kNx * kNw;
      const T* ek = e_ + k * kNx;
      T* en = e_ + (k + 1) * kNx;
      if constexpr (kReducedPossible && nr == kSmallNr) {
        if (ab_reduced_) {
          propagate_reduced(AB, gap_ + k * kNx, ek, en);
          continue;
        }
      }
      for (int i = 0; i < nr; ++i) {
        const int r = rel[i];
        T acc = gap_[k * kNx + r];
        for (int j = 0; j < nr; ++j) acc += AB[r * kNw + rel[j]] * ek[rel[j]];
        en[r] = acc;
      }
    }
    // Backward adjoint: lam_N = QhN e_N + gN, lam_k = Qh e_k + g_k + A_k' lam_{k+1};
    // gradient of the input step g_n = gu_n + B_n' lam_{n+1}.
    // lam (and lam2) hold the adjoint on R, index i for state rel[i].
    T* g = qp_.g();
    T lam[dim(nr)];
    T lam2[dim(nr)];
    {
      T gx[dim(kNx)];
      terminal_gradient(gx);
      for (int i = 0; i < nr; ++i) lam[i] = QhN_[rel[i]] * e_[N_ * kNx + rel[i]] + gx[rel[i]];
    }
    for (int n = N_ - 1; n >= 0; --n) {
      const T* AB = AB_ + n * kNx * kNw;
      T gu[dim(kNu)];
      T gx[dim(kNx)];
      stage_gradient(n, gx, gu);
      for (int a = 0; a < kNu; ++a) {
        T acc = gu[a];
        for (int i = 0; i < nr; ++i) acc += AB[rel[i] * kNw + kNx + a] * lam[i];
        g[n * kNu + a] = acc;
      }
      if (n == 0) break;
      for (int j = 0; j < nr; ++j) lam2[j] = Qh_[rel[j]] * e_[n * kNx + rel[j]] + gx[rel[j]];
      bool done = false;
      if constexpr (kReducedPossible && nr == kSmallNr) {
        if (ab_reduced_) {
          adjoint_reduced(AB, lam, lam2);
          done = true;
        }
      }
      if (!done) {
        for (int i = 0; i < nr; ++i) {
          const T l = lam[i];
          const T* arow = AB + rel[i] * kNw;
          for (int j = 0; j < nr; ++j) lam2[j] += arow[rel[j]] * l;
        }
      }
      for (int j = 0; j < nr; ++j) lam[j] = lam2[j];
    }
    const int s0 = N_ * kNu;
    for (int j = 0; j < ns_; ++j) g[s0 + j] = settings_.slack_l1;
    // Soft rows: lower - s <= (xbar + e + Gamma du)[state] <= upper + s, as bounds on Gamma du
    // (+ s on the lower side, - s on the upper side).
    T* lbA = qp_.lbA();
    T* ubA = qp_.ubA();
    for (int k = 1; k <= N_; ++k) {
      for (int j = 0; j < ns_; ++j) {
        const SoftBound& sb = settings_.soft[j];
        const T x = xs_[k * kNx + sb.state] + e_[k * kNx + sb.state];
        const int ri = qp_row(k, j);
        lbA[ri] = sb.lower > -kNoBound ? sb.lower - x : -kQpInfinity;
        ubA[ri] = sb.upper < kNoBound ? sb.upper - x : kQpInfinity;
      }
    }
    const QpStatus qs = qp_.solve(settings_.max_qp_iterations, warm_);
    qp_iterations_ = qp_.iterations();
    warm_ = true;
    const T* z = qp_.solution();
    for (int i = 0; i < nvars_; ++i) {
      if (!std::isfinite(z[i])) {
        warm_ = false;
        return SolverStatus::kNanDetected;
      }
    }
    switch (qs) {
      case QpStatus::kOptimal:
        return SolverStatus::kOptimal;
      case QpStatus::kMaxIterations:
        return SolverStatus::kMaxIterations;
      case QpStatus::kInfeasible:
        warm_ = false;
        return SolverStatus::kInfeasible;
      case QpStatus::kNanDetected:
      default:
        warm_ = false;
        return SolverStatus::kNanDetected;
    }
  }

  // gx (kNx), gu (kNu): gradient of stage n's cost at the current trajectory.
  void stage_gradient(int n, T gx[dim(kNx)], T gu[dim(kNu)]) const {
    for (int i = 0; i < kNx; ++i) gx[i] = T(0);
    for (int i = 0; i < kNu; ++i) gu[i] = T(0);
    const T* y = yref_ + n * kMaxNy;
    const T* x = xs_ + n * kNx;
    const T* u = us_ + n * kNu;
    for (int j = 0; j < ny_; ++j) {
      const int s = ysel_[j];
      const T w2 = T(2) * settings_.W[j];
      if (s < kNx)
        gx[s] += w2 * (x[s] - y[j]);
      else
        gu[s - kNx] += w2 * (u[s - kNx] - y[j]);
    }
  }

  void terminal_gradient(T gx[dim(kNx)]) const {
    for (int i = 0; i < kNx; ++i) gx[i] = T(0);
    const T* x = xs_ + N_ * kNx;
    for (int j = 0; j < nyN_; ++j) {
      const int s = yNsel_[j];
      gx[s] += T(2) * settings_.WN[j] * (x[s] - yN_[j]);
    }
  }

  // Full-step state trajectory dx_ of the QP solution (dx_0 = dx0).
  void compute_step(const T dx0[dim(kNx)]) {
    const T* z = qp_.solution();
    for (int i = 0; i < kNx; ++i) dx_[i] = dx0[i];
    if constexpr (kReducedPossible) {
      if (ab_reduced_) {
        // Rows R from their rows of [A_k B_k] (zero outside the columns R); the other states
        // keep their simulated trajectory (no step after the first node).
        int rel[dim(kSmallNr)];
        for (int i = 0; i < kSmallNr; ++i) rel[i] = rel_[i];
        for (int k = 0; k < N_; ++k) {
          const T* AB = AB_ + k * kNx * kNw;
          const T* du = z + k * kNu;
          T* dn = dx_ + (k + 1) * kNx;
          for (int i = 0; i < kNx; ++i) dn[i] = T(0);
          for (int i = 0; i < kSmallNr; ++i) {
            const int r = rel[i];
            T acc = gap_[k * kNx + r];
            for (int j = 0; j < kSmallNr; ++j) acc += AB[r * kNw + rel[j]] * dx_[k * kNx + rel[j]];
            for (int a = 0; a < kNu; ++a) acc += AB[r * kNw + kNx + a] * du[a];
            dn[r] = acc;
          }
        }
        return;
      }
    }
    for (int k = 0; k < N_; ++k) {
      const T* AB = AB_ + k * kNx * kNw;
      const T* du = z + k * kNu;
      for (int r = 0; r < kNx; ++r) {
        T acc = gap_[k * kNx + r];
        for (int m = 0; m < kNx; ++m) acc += AB[r * kNw + m] * dx_[k * kNx + m];
        for (int a = 0; a < kNu; ++a) acc += AB[r * kNw + kNx + a] * du[a];
        dx_[(k + 1) * kNx + r] = acc;
      }
    }
  }

  T step_norm() const {
    const T* z = qp_.solution();
    T m = T(0);
    for (int i = 0; i < (N_ + 1) * kNx; ++i) m = std::fabs(dx_[i]) > m ? std::fabs(dx_[i]) : m;
    for (int i = 0; i < N_ * kNu; ++i) m = std::fabs(z[i]) > m ? std::fabs(z[i]) : m;
    for (int j = 0; j < ns_; ++j) {
      const T d = std::fabs(z[N_ * kNu + j] - slack_[j]);
      m = d > m ? d : m;
    }
    return m;
  }

  // Apply alpha * step (alpha = 1: feedback). For feedback the step is computed here.
  void expand(const T dx0[dim(kNx)], T alpha) {
    if (alpha == T(1) && !step_ready_) compute_step(dx0);
    step_ready_ = false;
    const T* z = qp_.solution();
    for (int i = 0; i < (N_ + 1) * kNx; ++i) xs_[i] += alpha * dx_[i];
    for (int i = 0; i < N_ * kNu; ++i) us_[i] += alpha * z[i];
    for (int j = 0; j < ns_; ++j) slack_[j] += alpha * (z[N_ * kNu + j] - slack_[j]);
  }

  // l1 merit phi = objective + mu * (shooting gaps + soft-row violations), Armijo
  // backtracking along the SQP step. mu stays above the largest multiplier estimate, so the
  // step is a descent direction of phi: D phi = grad f'd - mu |c|_1 < 0.
  T line_search() {
    step_ready_ = true;
    const T* z = qp_.solution();
    // Directional derivative of the objective along the step.
    T dfd = T(0);
    T gx[dim(kNx)];
    T gu[dim(kNu)];
    for (int n = 0; n < N_; ++n) {
      stage_gradient(n, gx, gu);
      for (int i = 0; i < kNx; ++i) dfd += gx[i] * dx_[n * kNx + i];
      for (int a = 0; a < kNu; ++a) dfd += gu[a] * z[n * kNu + a];
    }
    terminal_gradient(gx);
    for (int i = 0; i < kNx; ++i) dfd += gx[i] * dx_[N_ * kNx + i];
    for (int j = 0; j < ns_; ++j) {
      dfd += (settings_.slack_l1 + T(2) * settings_.slack_l2 * slack_[j]) *
             (z[N_ * kNu + j] - slack_[j]);
    }
    const T lam = multiplier_bound();
    if (T(2) * lam + T(1) > merit_mu_) merit_mu_ = T(2) * lam + T(1);
    const T mu = merit_mu_;
    const T viol0 = violation(xs_, us_, slack_);
    const T m0 = objective_of(xs_, us_, slack_) + mu * viol0;
    T D = dfd - mu * viol0;
    if (D > T(0)) D = T(0);
    T alpha = T(1);
    for (int it = 0; it < 30; ++it) {
      for (int i = 0; i < (N_ + 1) * kNx; ++i) xt_[i] = xs_[i] + alpha * dx_[i];
      for (int i = 0; i < N_ * kNu; ++i) ut_[i] = us_[i] + alpha * z[i];
      for (int j = 0; j < ns_; ++j) st_[j] = slack_[j] + alpha * (z[N_ * kNu + j] - slack_[j]);
      const T m1 = objective_of(xt_, ut_, st_) + mu * violation(xt_, ut_, st_);
      if (m1 <= m0 + T(1e-4) * alpha * D + T(16) * eps() * (T(1) + std::fabs(m0))) return alpha;
      alpha *= T(0.5);
    }
    return alpha;
  }

  static constexpr T eps() { return std::numeric_limits<T>::epsilon(); }

  // Bound on the dynamics multipliers of the QP solution: the adjoint recursion of the
  // stationarity conditions, lam_N = QhN dx_N + gN, lam_k = Qh dx_k + g_k + A_k' lam_{k+1},
  // plus the soft rows' multipliers.
  T multiplier_bound() const {
    T gx[dim(kNx)];
    T gu[dim(kNu)];
    T lam[dim(kNx)];
    T lam2[dim(kNx)];
    T ysum = T(0);
    const T* yc = qp_.constraint_multipliers();
    for (int i = 0; i < ncons_; ++i) ysum += std::fabs(yc[i]);
    terminal_gradient(gx);
    T m = T(0);
    for (int i = 0; i < kNx; ++i) {
      lam[i] = QhN_[i] * dx_[N_ * kNx + i] + gx[i];
      m = std::fabs(lam[i]) > m ? std::fabs(lam[i]) : m;
    }
    for (int k = N_ - 1; k >= 1; --k) {
      stage_gradient(k, gx, gu);
      const T* AB = AB_ + k * kNx * kNw;
      for (int c = 0; c < kNx; ++c) lam2[c] = Qh_[c] * dx_[k * kNx + c] + gx[c];
      for (int r = 0; r < kNx; ++r) {
        const T* arow = AB + r * kNw;
        for (int c = 0; c < kNx; ++c) lam2[c] += arow[c] * lam[r];
      }
      for (int c = 0; c < kNx; ++c) {
        lam[c] = lam2[c];
        m = std::fabs(lam[c]) > m ? std::fabs(lam[c]) : m;
      }
    }
    return m + ysum;
  }

  // l1 norm of the shooting gaps and soft-row violations of a trajectory.
  T violation(const T* xs, const T* us, const T* sl) const {
    T viol = T(0);
    for (int k = 0; k < N_; ++k) {
      T xn[dim(kNx)];
      Integrator::integrate(model_, xs + k * kNx, us + k * kNu, settings_.ts_s, xn);
      for (int i = 0; i < kNx; ++i) viol += std::fabs(xn[i] - xs[(k + 1) * kNx + i]);
    }
    for (int k = 1; k <= N_; ++k) {
      for (int r = 0; r < nrows_; ++r) {
        const T v = row_sign_[r] * xs[k * kNx + row_state_[r]] - sl[row_slack_[r]] - row_bound_[r];
        if (v > T(0)) viol += v;
      }
    }
    return viol;
  }

  T objective_of(const T* xs, const T* us, const T* sl) const {
    T J = T(0);
    for (int k = 0; k < N_; ++k) {
      const T* y = yref_ + k * kMaxNy;
      for (int j = 0; j < ny_; ++j) {
        const int s = ysel_[j];
        const T v = s < kNx ? xs[k * kNx + s] : us[k * kNu + s - kNx];
        const T d = v - y[j];
        J += settings_.W[j] * d * d;
      }
    }
    for (int j = 0; j < nyN_; ++j) {
      const T d = xs[N_ * kNx + yNsel_[j]] - yN_[j];
      J += settings_.WN[j] * d * d;
    }
    for (int j = 0; j < ns_; ++j) J += settings_.slack_l1 * sl[j] + settings_.slack_l2 * sl[j] * sl[j];
    return J;
  }

  static constexpr T kQpInfinity = T(1e20);

  // Configuration.
  Settings settings_{};
  Model model_{};
  int N_ = 0;
  int ny_ = 0;
  int nyN_ = 0;
  int ysel_[dim(kMaxNy)] = {};   // output j of a stage: state index, or kNx + input index
  int yNsel_[dim(kMaxNyN)] = {};
  T Qh_[dim(kNx)] = {};          // 2 * stage state weights (diagonal)
  T Rh_[dim(kNu)] = {};          // 2 * stage input weights
  T QhN_[dim(kNx)] = {};         // 2 * terminal weights
  T ulo_[dim(kNu)] = {};
  T uhi_[dim(kNu)] = {};
  int ns_ = 0;              // slacks
  int nrows_ = 0;           // soft rows per stage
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
  T LtB_[dim(kMaxHorizon * kNx * kNu)] = {}; // N x (nr x nu): L_{i+1} B_i on R
  int nrel_ = kNx;                           // relevant states R (see linearize_and_condense)
  int rel_[dim(kNx)] = {};
  T dx_[dim((kMaxHorizon + 1) * kNx)] = {};  // (N+1) x nx: state step; during solve_qp() the
                                             // free response e to dx0 and the gaps
  // Line-search trial point (solve_to_convergence only).
  T xt_[dim((kMaxHorizon + 1) * kNx)] = {};
  T ut_[dim(kMaxHorizon * kNu)] = {};
  T st_[dim(kMaxSoft)] = {};
  Qp qp_{};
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
