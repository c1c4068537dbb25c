// The gust-rejection limit as one IPOPT problem (see gust_bound.hpp).
#include "nmpcm/ipopt/gust_bound.hpp"

#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "nmpcm/core/integrator.hpp"
#include "shooting_blocks.hpp"

namespace nmpcm::ipopt {
namespace {

constexpr int kNx = detail::kShootNx;  // the multiple-shooting layout of shooting_blocks.hpp
constexpr int kNw = detail::kShootNw;
constexpr int kNu = kNw - kNx;
using Model = core::QuadModel<double>;
using Rk = core::Rk4<Model, 4>;  // 4 RK4 steps per control period in the OCP
constexpr double kInf = 2e19;
constexpr double kReg = 1e-8;  // input regularisation: makes the optimum unique, not the bound

int intervals_of(const GustBoundSettings& s) {
  return static_cast<int>(std::lround((s.gust_duration_s + s.after_s) / s.ts_s));
}

// Branch 0: the gust as set; branch 1 (end_unknown): the same gust never ending.
void accel_at(const GustBoundSettings& s, int branch, int k, double a[3]) {
  const double t = (k + 0.5) * s.ts_s;  // the interval's midpoint: on or off for all of it
  const bool on = branch == 1 || t < s.gust_duration_s;
  for (int i = 0; i < 3; ++i) a[i] = (s.wind_N[i] + (on ? s.gust_N[i] : 0.0)) / s.model.mass_kg;
}

class GustTnlp : public Ipopt::TNLP {
 public:
  using Index = Ipopt::Index;
  using Number = Ipopt::Number;

  GustTnlp(const GustBoundSettings& s, const double x0[kNx], const double trim[kNu],
           const std::vector<double>* start)
      : s_(s), K_(intervals_of(s)), B_(s.end_unknown ? 2 : 1) {
    model_.set_params(s.model);
    model_.input_bounds(ulo_, uhi_);
    std::copy(x0, x0 + kNx, x0_);
    std::copy(trim, trim + kNu, trim_);
    // Deviation rows: pos2 <= t where scored, pos2 <= cap^2 elsewhere (if capped).
    const bool capped = std::isfinite(s.max_dev_cap_m);
    for (int b = 0; b < B_; ++b) {
      row0_[b] = b == 0 ? 0 : row0_[b - 1] + K_ * kNx + static_cast<int>(rows_[b - 1].size());
      for (int k = 1; k <= K_; ++k) {
        const bool scored =
            k * s.ts_s >= s.score_from_s - 1e-9 && (b == 0 || !s.score_first_branch_only);
        if (scored || capped) rows_[b].push_back({k, scored});
      }
    }
    // Non-anticipative: both branches share their inputs until the end is detected.
    shared_ = B_ == 2 ? std::min(K_, static_cast<int>(std::lround(s.gust_duration_s / s.ts_s)) +
                                         s.delay_periods)
                      : 0;
    n_ = B_ * branch_size() + 1;
    m_ = shared_row0() + shared_ * kNu;
    w_.assign(static_cast<size_t>(n_), 0.0);
    if (start != nullptr && static_cast<int>(start->size()) == n_) start_ = *start;
  }
  int intervals() const { return K_; }
  int branches() const { return B_; }
  int branch_size() const { return K_ * kNw + kNx; }
  int x_index(int k, int b = 0) const { return b * branch_size() + k * kNw; }
  int u_index(int k, int b = 0) const { return b * branch_size() + k * kNw + kNx; }
  int t_index() const { return B_ * branch_size(); }
  const std::vector<double>& solution() const { return w_; }

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag,
                    IndexStyleEnum& index_style) override {
    n = n_;
    m = m_;
    nnz_jac_g = B_ * K_ * (kNx * kNw + kNx) + shared_ * kNu * 2;
    for (int b = 0; b < B_; ++b) nnz_jac_g += static_cast<int>(rows_[b].size()) * 4;
    nnz_h_lag = 0;  // limited-memory quasi-Newton
    index_style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Index n, Number* x_l, Number* x_u, Index m, Number* g_l,
                       Number* g_u) override {
    detail::all_free(n, x_l, x_u, kInf);
    for (int b = 0; b < B_; ++b) {
      for (int i = 0; i < kNx; ++i) x_l[x_index(0, b) + i] = x_u[x_index(0, b) + i] = x0_[i];
      for (int k = 0; k < K_; ++k) {
        for (int a = 0; a < kNu; ++a) {
          const bool held = k < s_.delay_periods;
          x_l[u_index(k, b) + a] = held ? trim_[a] : ulo_[a];
          x_u[u_index(k, b) + a] = held ? trim_[a] : uhi_[a];
        }
      }
    }
    if (s_.rest_at_end) {
      for (int i : {core::kPhi, core::kTheta, core::kVx, core::kVy, core::kVz, core::kPhiDot,
                    core::kThetaDot, core::kPsiDot})
        x_l[x_index(K_) + i] = x_u[x_index(K_) + i] = x0_[i];
    }
    x_l[t_index()] = 0.0;
    const double cap2 = s_.max_dev_cap_m * s_.max_dev_cap_m;
    if (std::isfinite(s_.max_dev_cap_m)) x_u[t_index()] = cap2;
    for (Index r = 0; r < m; ++r) g_l[r] = g_u[r] = 0.0;
    for (int b = 0; b < B_; ++b) {
      const int r0 = row0_[b] + K_ * kNx;
      for (size_t j = 0; j < rows_[b].size(); ++j) {
        g_l[r0 + static_cast<int>(j)] = -kInf;
        if (!rows_[b][j].scored) g_u[r0 + static_cast<int>(j)] = cap2;
      }
    }
    return true;
  }

  bool get_starting_point(Index, bool init_x, Number* x, bool init_z, Number*, Number*, Index,
                          bool init_lambda, Number*) override {
    if (init_z || init_lambda) return false;
    if (!init_x) return true;
    if (!start_.empty()) {
      // A previous solution of the same layout; t raised to this problem's scored rows.
      std::copy(start_.begin(), start_.end(), x);
      double dev = 0;
      for (int b = 0; b < B_; ++b)
        for (const Row& row : rows_[b])
          if (row.scored) dev = std::max(dev, pos2(x + x_index(row.k, b)));
      x[t_index()] = dev;
      return true;
    }
    // The trimmed hover, left alone: the gust pushes it away (a feasible start).
    double dev = 0;
    for (int b = 0; b < B_; ++b) {
      double xk[kNx];
      std::copy(x0_, x0_ + kNx, xk);
      for (int k = 0; k < K_; ++k) {
        std::copy(xk, xk + kNx, x + x_index(k, b));
        std::copy(trim_, trim_ + kNu, x + u_index(k, b));
        const Model m = model_at(b, k);
        double xn[kNx];
        Rk::integrate(m, xk, trim_, s_.ts_s, xn);
        std::copy(xn, xn + kNx, xk);
      }
      std::copy(xk, xk + kNx, x + x_index(K_, b));
      for (const Row& row : rows_[b])
        if (row.scored) dev = std::max(dev, pos2(x + x_index(row.k, b)));
    }
    x[t_index()] = dev;
    return true;
  }

  bool eval_f(Index, const Number* x, bool, Number& obj) override {
    double J = x[t_index()];
    for (int b = 0; b < B_; ++b)
      for (int k = 0; k < K_; ++k)
        for (int a = 0; a < kNu; ++a) {
          const double d = x[u_index(k, b) + a] - trim_[a];
          J += kReg * d * d;
        }
    obj = J;
    return true;
  }

  bool eval_grad_f(Index n, const Number* x, bool, Number* g) override {
    std::fill(g, g + n, 0.0);
    for (int b = 0; b < B_; ++b)
      for (int k = 0; k < K_; ++k)
        for (int a = 0; a < kNu; ++a)
          g[u_index(k, b) + a] = 2 * kReg * (x[u_index(k, b) + a] - trim_[a]);
    g[t_index()] = 1.0;
    return true;
  }

  bool eval_g(Index, const Number* x, bool, Index, Number* g) override {
    for (int b = 0; b < B_; ++b) {
      Number* gb = g + row0_[b];
      for (int k = 0; k < K_; ++k) {
        const Model m = model_at(b, k);
        double xn[kNx];
        Rk::integrate(m, x + x_index(k, b), x + u_index(k, b), s_.ts_s, xn);
        for (int i = 0; i < kNx; ++i) gb[k * kNx + i] = xn[i] - x[x_index(k + 1, b) + i];
      }
      int r = K_ * kNx;
      for (const Row& row : rows_[b])
        gb[r++] = pos2(x + x_index(row.k, b)) - (row.scored ? x[t_index()] : 0.0);
    }
    int r = shared_row0();
    for (int k = 0; k < shared_; ++k)
      for (int a = 0; a < kNu; ++a) g[r++] = x[u_index(k, 0) + a] - x[u_index(k, 1) + a];
    return true;
  }

  bool eval_jac_g(Index, const Number* x, bool, Index, Index, Index* iRow, Index* jCol,
                  Number* values) override {
    int e = 0;
    if (values == nullptr) {
      for (int b = 0; b < B_; ++b) {
        const int r0 = row0_[b];
        e += detail::shooting_jac_structure(K_, r0, x_index(0, b), iRow + e, jCol + e);
        int r = r0 + K_ * kNx;
        for (const Row& row : rows_[b]) {
          for (int i = 0; i < 3; ++i) {
            iRow[e] = r;
            jCol[e] = x_index(row.k, b) + i;
            ++e;
          }
          iRow[e] = r;
          jCol[e] = t_index();
          ++e;
          ++r;
        }
      }
      int r = shared_row0();
      for (int k = 0; k < shared_; ++k) {
        for (int a = 0; a < kNu; ++a) {
          for (int b = 0; b < 2; ++b) {
            iRow[e] = r;
            jCol[e] = u_index(k, b) + a;
            ++e;
          }
          ++r;
        }
      }
      return true;
    }
    double AB[kNx * kNw];
    for (int b = 0; b < B_; ++b) {
      for (int k = 0; k < K_; ++k) {
        const Model m = model_at(b, k);
        double xn[kNx];
        Rk::integrate_sens(m, x + x_index(k, b), x + u_index(k, b), s_.ts_s, xn, AB);
        e += detail::shooting_jac_values(AB, values + e);
      }
      for (const Row& row : rows_[b]) {
        for (int i = 0; i < 3; ++i) values[e++] = 2 * x[x_index(row.k, b) + i];
        values[e++] = row.scored ? -1.0 : 0.0;  // a cap row has no t (a structural zero)
      }
    }
    for (int k = 0; k < shared_ * kNu; ++k) {
      values[e++] = 1.0;
      values[e++] = -1.0;
    }
    return true;
  }

  void finalize_solution(Ipopt::SolverReturn, Index n, const Number* x, const Number*,
                         const Number*, Index, const Number*, const Number*, Number,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    std::copy(x, x + n, w_.begin());
  }

 private:
  static double pos2(const double* x) { return x[0] * x[0] + x[1] * x[1] + x[2] * x[2]; }
  // The shared-input rows follow every branch's block (dynamics, then deviation rows).
  int shared_row0() const {
    return row0_[B_ - 1] + K_ * kNx + static_cast<int>(rows_[B_ - 1].size());
  }
  Model model_at(int b, int k) const {
    Model m = model_;
    double a[3];
    accel_at(s_, b, k, a);
    m.set_disturbance_accel(a);
    return m;
  }

  GustBoundSettings s_;
  int K_;
  int B_;
  int shared_ = 0;
  Model model_;
  double ulo_[kNu], uhi_[kNu];
  double x0_[kNx] = {}, trim_[kNu] = {};
  struct Row {
    int k;        // the state x_k
    bool scored;  // pos2 <= t; otherwise pos2 <= cap^2
  };
  std::vector<Row> rows_[2];
  int row0_[2] = {};
  int n_ = 0, m_ = 0;
  std::vector<double> w_;
  std::vector<double> start_;  // empty: the hover left alone
};

}  // namespace

bool gust_trim(const Model::Params& p, const double wind_N[3], double x0[12], double u[4]) {
  // The thrust must cancel m g up and the wind: its direction gives roll and pitch (yaw 0),
  // found by Newton on the model's accelerations (f) in (phi, theta, U1).
  Model m;
  if (!m.set_params(p)) return false;
  const double a_w[3] = {wind_N[0] / p.mass_kg, wind_N[1] / p.mass_kg, wind_N[2] / p.mass_kg};
  m.set_disturbance_accel(a_w);
  double v[3] = {0, 0, m.hover_thrust_N()};  // phi, theta, U1
  const auto acc = [&](const double q[3], double out[3]) {
    double x[kNx] = {}, uu[kNu] = {q[2], 0, 0, 0}, xd[kNx];
    x[core::kPhi] = q[0];
    x[core::kTheta] = q[1];
    m.f(x, uu, xd);
    for (int i = 0; i < 3; ++i) out[i] = xd[core::kVx + i];
  };
  for (int it = 0; it < 50; ++it) {
    double r[3], J[3][3];
    acc(v, r);
    if (std::fabs(r[0]) + std::fabs(r[1]) + std::fabs(r[2]) < 1e-13) break;
    for (int c = 0; c < 3; ++c) {
      double q[3] = {v[0], v[1], v[2]}, rp[3];
      const double h = 1e-7 * (1 + std::fabs(v[c]));
      q[c] += h;
      acc(q, rp);
      for (int i = 0; i < 3; ++i) J[i][c] = (rp[i] - r[i]) / h;
    }
    // Solve J d = -r (Cramer).
    const auto det3 = [](double A[3][3]) {
      return A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
             A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
             A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
    };
    const double D = det3(J);
    if (std::fabs(D) < 1e-14) return false;
    for (int c = 0; c < 3; ++c) {
      double A[3][3];
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) A[i][j] = j == c ? -r[i] : J[i][j];
      v[c] += det3(A) / D;
    }
  }
  double r[3];
  acc(v, r);
  std::fill(x0, x0 + kNx, 0.0);
  x0[core::kPhi] = v[0];
  x0[core::kTheta] = v[1];
  u[0] = v[2];
  u[1] = u[2] = u[3] = 0;
  return std::fabs(r[0]) + std::fabs(r[1]) + std::fabs(r[2]) < 1e-9 && v[2] >= p.u1_min_N &&
         v[2] <= p.u1_max_N;
}

GustBoundResult solve_gust_bound(const GustBoundSettings& s, const std::vector<double>* start) {
  if (!(s.ts_s > 0) || !(s.gust_duration_s > 0) || !(s.after_s >= 0) || s.delay_periods < 0 ||
      intervals_of(s) < 1 || s.delay_periods > intervals_of(s) || !(s.max_dev_cap_m > 0))
    throw std::invalid_argument("solve_gust_bound: bad settings");
  GustBoundResult r;
  if (!gust_trim(s.model, s.wind_N, r.x0, r.trim))
    throw std::invalid_argument("solve_gust_bound: no trim in that wind");
  Ipopt::SmartPtr<GustTnlp> nlp = new GustTnlp(s, r.x0, r.trim, start);
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  Ipopt::OptionsList& o = *app->Options();
  o.SetNumericValue("tol", s.tol);
  o.SetNumericValue("constr_viol_tol", 1e-9);
  o.SetNumericValue("acceptable_tol", 1e-6);
  o.SetIntegerValue("max_iter", s.max_iterations);
  o.SetIntegerValue("print_level", s.print_level);
  o.SetStringValue("sb", "yes");
  o.SetStringValue("hessian_approximation", "limited-memory");
  o.SetStringValue("mu_strategy", "adaptive");
  o.SetStringValue("fixed_variable_treatment", "make_parameter");
  o.SetNumericValue("bound_relax_factor", 0.0);  // the input bounds exactly
  if (app->Initialize() != Ipopt::Solve_Succeeded)
    throw std::runtime_error("solve_gust_bound: IPOPT failed to initialise");
  const Ipopt::ApplicationReturnStatus st = app->OptimizeTNLP(nlp);
  r.status = static_cast<int>(st);
  r.converged = st == Ipopt::Solve_Succeeded || st == Ipopt::Solved_To_Acceptable_Level;
  Ipopt::SmartPtr<Ipopt::SolveStatistics> ss = app->Statistics();
  r.iterations = IsValid(ss) ? ss->IterationCount() : 0;
  const int K = nlp->intervals();
  r.intervals = K;
  const std::vector<double>& w = nlp->solution();
  r.solution = w;
  r.states.resize(static_cast<size_t>((K + 1) * kNx));
  r.inputs.resize(static_cast<size_t>(K * kNu));
  for (int k = 0; k <= K; ++k)
    for (int i = 0; i < kNx; ++i)
      r.states[static_cast<size_t>(k * kNx + i)] = w[static_cast<size_t>(nlp->x_index(k) + i)];
  for (int k = 0; k < K; ++k)
    for (int a = 0; a < kNu; ++a)
      r.inputs[static_cast<size_t>(k * kNu + a)] = w[static_cast<size_t>(nlp->u_index(k) + a)];
  for (int b = 0; b < nlp->branches(); ++b) {
    for (int k = 0; k <= K; ++k) {
      const double* x = &w[static_cast<size_t>(nlp->x_index(k, b))];
      const double dev = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
      if (k * s.ts_s >= s.score_from_s - 1e-9 && (b == 0 || !s.score_first_branch_only))
        r.max_dev_m = std::max(r.max_dev_m, dev);
      r.max_dev_run_m = std::max(r.max_dev_run_m, dev);
      r.max_tilt_rad =
          std::max({r.max_tilt_rad, std::fabs(x[core::kPhi]), std::fabs(x[core::kTheta])});
    }
  }
  return r;
}

SettlingBound settling_bound(const GustBoundSettings& s, double radius_m, double resolution_s,
                             const GustBoundResult* min_max) {
  if (!(radius_m > 0) || !(resolution_s > 0))
    throw std::invalid_argument("settling_bound: bad radius or resolution");
  SettlingBound out;
  // Feasible(T): the deviation over [end + T, end + after_s] can be held <= radius (the first
  // branch), every branch within the cap. A solve that does not converge counts as infeasible.
  // Without a cap the second branch of an unknown end constrains nothing (it is not scored):
  // the problem is the known end's, solved without the idle branch.
  const bool idle_branch = s.end_unknown && !std::isfinite(s.max_dev_cap_m);
  // Each solve starts from the last feasible solution (the min-max optimum first): it keeps
  // the cap and the dynamics, so only t (and, once, the rest at the end) must move.
  std::vector<double> start;
  const auto solve = [&](double T) {
    GustBoundSettings q = s;
    if (idle_branch) q.end_unknown = false;
    q.score_from_s = s.gust_duration_s + T;
    q.rest_at_end = true;
    q.score_first_branch_only = true;
    GustBoundResult r = solve_gust_bound(q, &start);
    out.log.push_back({T, r.status, r.iterations, r.max_dev_m, r.max_dev_run_m});
    ++out.solves;
    if (!r.converged) ++out.not_converged;
    return r;
  };
  const auto feasible = [&](double T) {
    GustBoundResult r = solve(T);
    const bool ok = r.converged && r.max_dev_m <= radius_m;
    if (ok) start = std::move(r.solution);
    return ok;
  };
  double lo = 0, hi = s.after_s;
  out.settling_s = hi;
  if (std::isfinite(s.max_dev_cap_m)) {
    // A cap below the min-max deviation cannot be kept whatever T: no bisection (near that
    // point IPOPT tends to run out of iterations rather than detect the infeasibility).
    GustBoundSettings q = s;
    q.score_from_s = 0;
    q.rest_at_end = false;
    q.score_first_branch_only = false;
    q.max_dev_cap_m = std::numeric_limits<double>::infinity();
    const GustBoundResult mm = min_max != nullptr ? *min_max : solve_gust_bound(q);
    if (min_max == nullptr) ++out.solves;
    if (mm.converged && mm.max_dev_m > s.max_dev_cap_m) {
      out.outcome = SettlingBound::Outcome::kInfeasible;
      out.status_at_after = mm.status;
      return out;
    }
    if (mm.converged) start = mm.solution;
  }
  GustBoundResult last = solve(hi);
  out.status_at_after = last.status;
  if (!last.converged) {
    const bool infeasible = last.status == Ipopt::Infeasible_Problem_Detected;
    out.outcome =
        infeasible ? SettlingBound::Outcome::kInfeasible : SettlingBound::Outcome::kNotConverged;
    return out;
  }
  if (last.max_dev_m > radius_m) {
    out.outcome = SettlingBound::Outcome::kNotBack;
    return out;
  }
  out.outcome = SettlingBound::Outcome::kSettled;
  start = std::move(last.solution);
  if (feasible(lo)) {
    out.settling_s = lo;
    return out;
  }
  while (hi - lo > resolution_s) {
    const double mid = 0.5 * (lo + hi);
    (feasible(mid) ? hi : lo) = mid;
  }
  out.settling_s = hi;
  return out;
}

double min_settling_s(const GustBoundSettings& s, double radius_m, double resolution_s,
                      bool* found) {
  const SettlingBound b = settling_bound(s, radius_m, resolution_s);
  if (found != nullptr) *found = b.outcome == SettlingBound::Outcome::kSettled;
  return b.settling_s;
}

double simulate_max_dev(const GustBoundSettings& s, const GustBoundResult& r, int sub_steps) {
  Model base;
  base.set_params(s.model);
  double x[kNx];
  std::copy(r.x0, r.x0 + kNx, x);
  const double h = s.ts_s / sub_steps;
  double dev = 0;
  for (int k = 0; k < r.intervals; ++k) {
    Model m = base;
    double a[3];
    accel_at(s, 0, k, a);
    m.set_disturbance_accel(a);
    for (int j = 0; j < sub_steps; ++j) {
      double xn[kNx];
      core::Rk4<Model, 1>::integrate(m, x, &r.inputs[static_cast<size_t>(k * kNu)], h, xn);
      std::copy(xn, xn + kNx, x);
    }
    if ((k + 1) * s.ts_s >= s.score_from_s - 1e-9)
      dev = std::max(dev, std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]));
  }
  return dev;
}

}  // namespace nmpcm::ipopt
