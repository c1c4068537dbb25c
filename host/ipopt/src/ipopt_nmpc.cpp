// IpoptNmpc: the core's OCP as an IPOPT TNLP (see ipopt_nmpc.hpp).
#include "nmpcm/ipopt/ipopt_nmpc.hpp"

#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "shooting_blocks.hpp"

namespace nmpcm::ipopt {
namespace {

using Model = core::QuadModel<double>;
constexpr int kNx = 12;
constexpr int kNu = 4;
constexpr int kNw = kNx + kNu;
constexpr double kNoBound = 1e30;
constexpr double kIpoptInf = 2e19;  // IPOPT's default nlp_upper_bound_inf is 1e19

using SensFn = void (*)(const Model&, const double*, const double*, double, double*, double*);

template <int S>
void sens_impl(const Model& m, const double* x, const double* u, double dt, double* xn,
               double* AB) {
  core::Rk4<Model, S>::integrate_sens(m, x, u, dt, xn, AB);
}

SensFn sens_for(int steps) {
  switch (steps) {
    case 1:
      return &sens_impl<1>;
    case 2:
      return &sens_impl<2>;
    case 3:
      return &sens_impl<3>;
    case 4:
      return &sens_impl<4>;
    case 5:
      return &sens_impl<5>;
    case 6:
      return &sens_impl<6>;
    case 7:
      return &sens_impl<7>;
    case 8:
      return &sens_impl<8>;
    case 9:
      return &sens_impl<9>;
    default:
      return nullptr;
  }
}

// The OCP with variables w = [x_0 u_0 x_1 u_1 ... x_{N-1} u_{N-1} x_N s_0..s_{ns-1}].
class OcpTnlp : public Ipopt::TNLP {
 public:
  using Index = Ipopt::Index;
  using Number = Ipopt::Number;

  OcpTnlp(const IpoptNmpcSettings& s, SensFn sens) : s_(s), sens_(sens) {
    model_.set_params(s.model);
    model_.input_bounds(ulo_, uhi_);
    N_ = s.horizon;
    // The outputs h, hN of the layout: the core's definition (Nmpc::output_index).
    using CoreOcp = core::Nmpc<double, 1, 1>;
    ny_ = CoreOcp::ny(s.layout);
    nyN_ = CoreOcp::nyN(s.layout);
    for (int j = 0; j < ny_; ++j) ysel_.push_back(CoreOcp::output_index(s.layout, j));
    for (int j = 0; j < nyN_; ++j) yNsel_.push_back(CoreOcp::output_index(s.layout, j));
    ns_ = s.num_soft;
    for (int j = 0; j < ns_; ++j) {
      if (s.soft[j].upper < kNoBound)
        rows_.push_back(Row{s.soft[j].state, 1.0, s.soft[j].upper, j});
      if (s.soft[j].lower > -kNoBound)
        rows_.push_back(Row{s.soft[j].state, -1.0, -s.soft[j].lower, j});
    }
    n_ = N_ * kNw + kNx + ns_;
    m_ = N_ * kNx + N_ * static_cast<int>(rows_.size());
    yref_.assign(static_cast<size_t>(N_ * ny_), 0.0);
    yN_.assign(static_cast<size_t>(nyN_), 0.0);
    w_.assign(static_cast<size_t>(n_), 0.0);
    wstart_.assign(static_cast<size_t>(n_), 0.0);
  }

  int n() const { return n_; }
  int x_index(int k) const { return k * kNw; }
  int u_index(int k) const { return k * kNw + kNx; }
  int s_index(int j) const { return N_ * kNw + kNx + j; }

  void set_problem(const double* x0, const double* yref, const double* yN) {
    std::copy(x0, x0 + kNx, x0_);
    std::copy(yref, yref + N_ * ny_, yref_.begin());
    std::copy(yN, yN + nyN_, yN_.begin());
  }
  std::vector<double>& start() { return wstart_; }
  const std::vector<double>& solution() const { return w_; }
  double objective_value() const { return obj_; }

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag,
                    IndexStyleEnum& index_style) override {
    n = n_;
    m = m_;
    // Dynamics: [A B] dense (12 x 16) and -I per interval; soft rows: 2 entries each.
    nnz_jac_g = N_ * (kNx * kNw + kNx) + N_ * static_cast<int>(rows_.size()) * 2;
    // Lower triangle of each interval's 16 x 16 block, x_N's 12 x 12 block (terminal cost
    // diagonal, stored lower triangle for simplicity), slacks' diagonal.
    nnz_h_lag = N_ * (kNw * (kNw + 1) / 2) + kNx + ns_;
    index_style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Index n, Number* x_l, Number* x_u, Index m, Number* g_l,
                       Number* g_u) override {
    detail::all_free(n, x_l, x_u, kIpoptInf);
    for (int i = 0; i < kNx; ++i) x_l[i] = x_u[i] = x0_[i];
    for (int k = 0; k < N_; ++k) {
      for (int a = 0; a < kNu; ++a) {
        x_l[u_index(k) + a] = ulo_[a];
        x_u[u_index(k) + a] = uhi_[a];
      }
    }
    for (int j = 0; j < ns_; ++j) x_l[s_index(j)] = 0.0;
    for (Index i = 0; i < N_ * kNx; ++i) g_l[i] = g_u[i] = 0.0;
    int r = N_ * kNx;
    for (int k = 1; k <= N_; ++k) {
      for (const Row& row : rows_) {
        g_l[r] = -kIpoptInf;
        g_u[r] = row.bound;
        ++r;
      }
    }
    return r == m;
  }

  bool get_starting_point(Index n, bool init_x, Number* x, bool init_z, Number*, Number*, Index,
                          bool init_lambda, Number*) override {
    if (!init_x || init_z || init_lambda) return !init_z && !init_lambda;
    std::copy(wstart_.begin(), wstart_.begin() + n, x);
    for (int i = 0; i < kNx; ++i) x[i] = x0_[i];
    return true;
  }

  // The cost residual of output state s: the yaw's on the circle, as the RTI's
  // (core::AngleState of the model).
  static double residual(int s, double d) {
    return s == core::AngleState<core::QuadModel<double>>::value ? core::wrap_residual(d) : d;
  }

  bool eval_f(Index, const Number* x, bool, Number& obj) override {
    double J = 0;
    for (int k = 0; k < N_; ++k) {
      for (int j = 0; j < ny_; ++j) {
        const double d =
            residual(ysel_[j], x[x_index(k) + ysel_[j]] - yref_[static_cast<size_t>(k * ny_ + j)]);
        J += s_.W[j] * d * d;
      }
    }
    for (int j = 0; j < nyN_; ++j) {
      const double d =
          residual(yNsel_[j], x[x_index(N_) + yNsel_[j]] - yN_[static_cast<size_t>(j)]);
      J += s_.WN[j] * d * d;
    }
    for (int j = 0; j < ns_; ++j) {
      const double v = x[s_index(j)];
      J += s_.slack_l1 * v + s_.slack_l2 * v * v;
    }
    obj = J;
    return true;
  }

  bool eval_grad_f(Index n, const Number* x, bool, Number* g) override {
    std::fill(g, g + n, 0.0);
    for (int k = 0; k < N_; ++k) {
      for (int j = 0; j < ny_; ++j) {
        const int i = x_index(k) + ysel_[j];
        g[i] += 2 * s_.W[j] * residual(ysel_[j], x[i] - yref_[static_cast<size_t>(k * ny_ + j)]);
      }
    }
    for (int j = 0; j < nyN_; ++j) {
      const int i = x_index(N_) + yNsel_[j];
      g[i] += 2 * s_.WN[j] * residual(yNsel_[j], x[i] - yN_[static_cast<size_t>(j)]);
    }
    for (int j = 0; j < ns_; ++j) g[s_index(j)] = s_.slack_l1 + 2 * s_.slack_l2 * x[s_index(j)];
    return true;
  }

  bool eval_g(Index, const Number* x, bool, Index, Number* g) override {
    double AB[kNx * kNw];
    for (int k = 0; k < N_; ++k) {
      double xn[kNx];
      sens_(model_, x + x_index(k), x + u_index(k), s_.ts_s, xn, AB);
      for (int i = 0; i < kNx; ++i) g[k * kNx + i] = xn[i] - x[x_index(k + 1) + i];
    }
    int r = N_ * kNx;
    for (int k = 1; k <= N_; ++k) {
      for (const Row& row : rows_)
        g[r++] = row.sign * x[x_index(k) + row.state] - x[s_index(row.slack)];
    }
    return true;
  }

  bool eval_jac_g(Index, const Number* x, bool, Index, Index, Index* iRow, Index* jCol,
                  Number* values) override {
    int e = 0;
    if (values == nullptr) {
      e += detail::shooting_jac_structure(N_, 0, 0, iRow, jCol);
      int r = N_ * kNx;
      for (int k = 1; k <= N_; ++k) {
        for (const Row& row : rows_) {
          iRow[e] = r;
          jCol[e] = x_index(k) + row.state;
          ++e;
          iRow[e] = r;
          jCol[e] = s_index(row.slack);
          ++e;
          ++r;
        }
      }
      return true;
    }
    double AB[kNx * kNw];
    for (int k = 0; k < N_; ++k) {
      double xn[kNx];
      sens_(model_, x + x_index(k), x + u_index(k), s_.ts_s, xn, AB);
      e += detail::shooting_jac_values(AB, values + e);
    }
    for (int k = 1; k <= N_; ++k) {
      for (const Row& row : rows_) {
        values[e++] = row.sign;
        values[e++] = -1.0;
      }
    }
    return true;
  }

  bool eval_h(Index, const Number* x, bool, Number obj_factor, Index, const Number* lambda, bool,
              Index, Index* iRow, Index* jCol, Number* values) override {
    int e = 0;
    if (values == nullptr) {
      for (int k = 0; k < N_; ++k) {
        for (int r = 0; r < kNw; ++r) {
          for (int c = 0; c <= r; ++c) {
            iRow[e] = x_index(k) + r;
            jCol[e] = x_index(k) + c;
            ++e;
          }
        }
      }
      for (int i = 0; i < kNx; ++i) {
        iRow[e] = jCol[e] = x_index(N_) + i;
        ++e;
      }
      for (int j = 0; j < ns_; ++j) {
        iRow[e] = jCol[e] = s_index(j);
        ++e;
      }
      return true;
    }
    double Wd[kNw] = {};
    for (int j = 0; j < ny_; ++j) Wd[ysel_[j]] += 2 * s_.W[j];
    for (int k = 0; k < N_; ++k) {
      // Dynamics curvature: d/dw (AB(w)' lambda_k) by central differences.
      double Hk[kNw][kNw];
      const double* lam = lambda + k * kNx;
      double w[kNw];
      std::copy(x + x_index(k), x + x_index(k) + kNw, w);
      for (int c = 0; c < kNw; ++c) {
        const double h = 1e-6 * (1 + std::fabs(w[c]));
        double gp[kNw], gm[kNw];
        for (int sgn = 0; sgn < 2; ++sgn) {
          double wt[kNw];
          std::copy(w, w + kNw, wt);
          wt[c] += sgn == 0 ? h : -h;
          double xn[kNx], AB[kNx * kNw];
          sens_(model_, wt, wt + kNx, s_.ts_s, xn, AB);
          double* out = sgn == 0 ? gp : gm;
          for (int a = 0; a < kNw; ++a) {
            double acc = 0;
            for (int i = 0; i < kNx; ++i) acc += AB[i * kNw + a] * lam[i];
            out[a] = acc;
          }
        }
        for (int a = 0; a < kNw; ++a) Hk[a][c] = (gp[a] - gm[a]) / (2 * h);
      }
      for (int r = 0; r < kNw; ++r) {
        for (int c = 0; c <= r; ++c) {
          double v = 0.5 * (Hk[r][c] + Hk[c][r]);
          if (r == c) v += obj_factor * Wd[r];
          values[e++] = v;
        }
      }
    }
    double WNd[kNx] = {};
    for (int j = 0; j < nyN_; ++j) WNd[yNsel_[j]] += 2 * s_.WN[j];
    for (int i = 0; i < kNx; ++i) values[e++] = obj_factor * WNd[i];
    for (int j = 0; j < ns_; ++j) values[e++] = obj_factor * 2 * s_.slack_l2;
    return true;
  }

  void finalize_solution(Ipopt::SolverReturn, Index n, const Number* x, const Number*,
                         const Number*, Index, const Number*, const Number*, Number obj_value,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    std::copy(x, x + n, w_.begin());
    obj_ = obj_value;
  }

 private:
  struct Row {
    int state;
    double sign;
    double bound;
    int slack;
  };
  IpoptNmpcSettings s_;
  SensFn sens_;
  Model model_;
  double ulo_[kNu], uhi_[kNu];
  int N_ = 0, ny_ = 0, nyN_ = 0, ns_ = 0, n_ = 0, m_ = 0;
  std::vector<int> ysel_, yNsel_;
  std::vector<Row> rows_;
  double x0_[kNx] = {};
  std::vector<double> yref_, yN_;
  std::vector<double> w_, wstart_;
  double obj_ = 0;
};

}  // namespace

struct IpoptNmpc::Impl {
  IpoptNmpcSettings s;
  Ipopt::SmartPtr<OcpTnlp> nlp;
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app;
  bool have_solution = false;
  std::vector<double> xs, us, sl;
};

IpoptNmpc::IpoptNmpc(const IpoptNmpcSettings& s) : impl_(std::make_unique<Impl>()) {
  const SensFn sens = sens_for(s.integrator_steps);
  if (s.horizon < 1 || !(s.ts_s > 0) || sens == nullptr || s.num_soft < 0 ||
      s.num_soft > IpoptNmpcSettings::kMaxSoft || !(s.slack_l2 > 0) || !(s.slack_l1 >= 0)) {
    throw std::invalid_argument("IpoptNmpc: invalid settings");
  }
  for (int i = 0; i < IpoptNmpcSettings::kMaxNy; ++i)
    if (!(s.W[i] >= 0)) throw std::invalid_argument("IpoptNmpc: negative stage weight");
  for (int i = 0; i < kNx; ++i)
    if (!(s.WN[i] >= 0)) throw std::invalid_argument("IpoptNmpc: negative terminal weight");
  for (int j = 0; j < s.num_soft; ++j)
    if (s.soft[j].state < 0 || s.soft[j].state >= kNx || !(s.soft[j].lower <= s.soft[j].upper))
      throw std::invalid_argument("IpoptNmpc: bad soft bound");
  Model probe;
  if (!probe.set_params(s.model)) throw std::invalid_argument("IpoptNmpc: bad model parameters");
  impl_->s = s;
  impl_->nlp = new OcpTnlp(s, sens);
  impl_->app = IpoptApplicationFactory();
  Ipopt::OptionsList& o = *impl_->app->Options();
  o.SetNumericValue("tol", s.tol);
  o.SetNumericValue("constr_viol_tol", s.tol);
  o.SetNumericValue("acceptable_tol", 1e3 * s.tol);
  o.SetIntegerValue("max_iter", s.max_iterations);
  o.SetIntegerValue("print_level", s.print_level);
  o.SetStringValue("sb", "yes");
  o.SetStringValue("mu_strategy", "adaptive");
  o.SetStringValue("fixed_variable_treatment", "make_parameter");
  // IPOPT relaxes bounds by 1e-8 by default; the slacks would go to -1e-8 and the input
  // bounds could be exceeded: the comparison with the core needs the exact bounds.
  o.SetNumericValue("bound_relax_factor", 0.0);
  if (impl_->app->Initialize() != Ipopt::Solve_Succeeded) {
    throw std::runtime_error("IpoptNmpc: IPOPT failed to initialise");
  }
  impl_->xs.assign(static_cast<size_t>((s.horizon + 1) * kNx), 0.0);
  impl_->us.assign(static_cast<size_t>(s.horizon * kNu), 0.0);
  impl_->sl.assign(static_cast<size_t>(s.num_soft), 0.0);
}

IpoptNmpc::~IpoptNmpc() = default;

void IpoptNmpc::reset() {
  impl_->have_solution = false;
}
const IpoptNmpcSettings& IpoptNmpc::settings() const {
  return impl_->s;
}
const double* IpoptNmpc::states() const {
  return impl_->xs.data();
}
const double* IpoptNmpc::inputs() const {
  return impl_->us.data();
}
const double* IpoptNmpc::slacks() const {
  return impl_->sl.data();
}

bool IpoptNmpc::solve(const double x0[12], const double* yref, const double* yN, double u0[4],
                      IpoptNmpcStats* stats) {
  Impl& m = *impl_;
  const int N = m.s.horizon;
  OcpTnlp& nlp = *m.nlp;
  Model model;
  model.set_params(m.s.model);
  double lo[kNu], hi[kNu];
  model.input_bounds(lo, hi);
  // Initial guess: the previous solution shifted by one interval, or hover at x0.
  std::vector<double>& w = nlp.start();
  if (m.s.warm_start && m.have_solution) {
    for (int k = 0; k < N; ++k) {
      const int src = std::min(k + 1, N - 1);
      for (int i = 0; i < kNx; ++i)
        w[static_cast<size_t>(nlp.x_index(k) + i)] = m.xs[static_cast<size_t>((k + 1) * kNx + i)];
      for (int a = 0; a < kNu; ++a)
        w[static_cast<size_t>(nlp.u_index(k) + a)] = m.us[static_cast<size_t>(src * kNu + a)];
    }
    for (int i = 0; i < kNx; ++i)
      w[static_cast<size_t>(nlp.x_index(N) + i)] = m.xs[static_cast<size_t>(N * kNx + i)];
    for (int j = 0; j < m.s.num_soft; ++j)
      w[static_cast<size_t>(nlp.s_index(j))] = m.sl[static_cast<size_t>(j)];
  } else {
    for (int k = 0; k <= N; ++k)
      for (int i = 0; i < kNx; ++i) w[static_cast<size_t>(nlp.x_index(k) + i)] = x0[i];
    for (int k = 0; k < N; ++k) {
      for (int a = 0; a < kNu; ++a) {
        const double v = a == 0 ? model.hover_thrust_N() : 0.0;
        w[static_cast<size_t>(nlp.u_index(k) + a)] = std::clamp(v, lo[a], hi[a]);
      }
    }
    for (int j = 0; j < m.s.num_soft; ++j) w[static_cast<size_t>(nlp.s_index(j))] = 0.0;
  }
  nlp.set_problem(x0, yref, yN);
  const auto t0 = std::chrono::steady_clock::now();
  const Ipopt::ApplicationReturnStatus st = m.app->OptimizeTNLP(m.nlp);
  const auto t1 = std::chrono::steady_clock::now();
  const bool ok = st == Ipopt::Solve_Succeeded || st == Ipopt::Solved_To_Acceptable_Level;
  const std::vector<double>& sol = nlp.solution();
  bool finite = true;
  for (double v : sol) finite = finite && std::isfinite(v);
  if (ok && finite) {
    for (int k = 0; k <= N; ++k)
      for (int i = 0; i < kNx; ++i)
        m.xs[static_cast<size_t>(k * kNx + i)] = sol[static_cast<size_t>(nlp.x_index(k) + i)];
    for (int k = 0; k < N; ++k)
      for (int a = 0; a < kNu; ++a)
        m.us[static_cast<size_t>(k * kNu + a)] = sol[static_cast<size_t>(nlp.u_index(k) + a)];
    for (int j = 0; j < m.s.num_soft; ++j)
      m.sl[static_cast<size_t>(j)] = sol[static_cast<size_t>(nlp.s_index(j))];
    m.have_solution = true;
    for (int a = 0; a < kNu; ++a) u0[a] = std::clamp(m.us[static_cast<size_t>(a)], lo[a], hi[a]);
  } else {
    m.have_solution = false;
    for (int a = 0; a < kNu; ++a) {
      const double v = finite ? sol[static_cast<size_t>(nlp.u_index(0) + a)]
                              : (a == 0 ? model.hover_thrust_N() : 0.0);
      u0[a] = std::clamp(std::isfinite(v) ? v : 0.0, lo[a], hi[a]);
    }
  }
  if (stats != nullptr) {
    stats->status = static_cast<int>(st);
    stats->converged = ok;
    stats->objective = nlp.objective_value();
    stats->solve_time_us = std::chrono::duration<double, std::micro>(t1 - t0).count();
    Ipopt::SmartPtr<Ipopt::SolveStatistics> ss = m.app->Statistics();
    stats->iterations = IsValid(ss) ? ss->IterationCount() : 0;
  }
  return ok && finite;
}

}  // namespace nmpcm::ipopt
