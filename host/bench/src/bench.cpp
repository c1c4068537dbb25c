// nmpcm-bench: closed-loop RTIs of the paper step (0, 0, 0.15) -> (5, 5, 5) m on the nominal
// model, timing prepare() and feedback() separately, for float and double, over horizons and
// integrator steps; the IPOPT-converged NMPC of the same configuration for the ratio.
//
//   nmpcm-bench                       the default sweep: N in {10, 20}, steps in {1, 5}
//   nmpcm-bench --full-sweep          N in {4, 6, ..., 20}, steps in {1..9} (the paper's Fig. 10)
//   nmpcm-bench --json                one JSON object per configuration and line
//   nmpcm-bench --horizon 10 --integrator-steps 5 --iterations 200 --precision float
//                                     exactly 200 closed-loop RTIs of one configuration and
//                                     nothing else (for valgrind --tool=callgrind, see
//                                     scripts/bench_callgrind.sh: bench_prepare() and
//                                     bench_feedback() are the functions to collect)
//
// Every configuration is Nmpc<T, 20, S> run with horizon N (the loops run over N only);
// the workspace column is sizeof(Nmpc<T, N, S>), the memory of an image built for that N.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#if !defined(NMPCM_BENCH_NO_DUMP) && __has_include(<valgrind/callgrind.h>)
#include <valgrind/callgrind.h>
#define NMPCM_BENCH_DUMP(what) CALLGRIND_DUMP_STATS_AT(what)
#else
#define NMPCM_BENCH_DUMP(what) ((void)0)
#endif

#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/nmpc.hpp"
#include "nmpcm/core/pid.hpp"
#include "nmpcm/ipopt/ipopt_nmpc.hpp"

namespace {

using namespace nmpcm;
using core::CostLayout;
using Clock = std::chrono::steady_clock;
constexpr int kMaxN = 20;

struct Options {
  int horizon = 0;
  int steps = 0;
  int iterations = 500;
  std::string precision = "both";
  std::string layout = "paper";
  bool full_sweep = false;
  bool json = false;
  int ipopt_steps = 20;
};

struct Result {
  std::string precision;
  int N = 0;
  int steps = 0;
  size_t workspace = 0;
  std::vector<double> prep_us, fb_us;
  std::vector<int> qp_it;
  int failures = 0;
  double final_err_m = 0;
  double ipopt_mean_us = 0;
};

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / double(v.size());
}
template <class V>
double pct(V v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t i =
      std::min(v.size() - 1, size_t(std::ceil(p / 100.0 * double(v.size()))) - (p > 0 ? 1 : 0));
  return double(v[i]);
}

// Not inlined, so that callgrind's inclusive counts split the tick into its two halves.
template <class C>
__attribute__((noinline)) void bench_prepare(C* c) {
  c->prepare();
}
template <class C>
__attribute__((noinline)) core::SolverStatus bench_feedback(C* c, const typename C::Scalar* x,
                                                            typename C::Scalar* u) {
  return c->feedback(x, u);
}

// The measured unit: what the firmware does per tick. Under callgrind (scripts/bench_callgrind.sh
// collects inside bench_prepare and bench_feedback only) the counters are dumped after each
// half, so every RTI's prepare and feedback counts land in their own dump (outside valgrind
// the client requests are a few no-op instructions).
template <class C>
__attribute__((noinline)) core::SolverStatus rti_once(C* c, const typename C::Scalar* x,
                                                      typename C::Scalar* u, double* prep_us,
                                                      double* fb_us) {
  const auto t0 = Clock::now();
  bench_prepare(c);
  const auto t1 = Clock::now();
  NMPCM_BENCH_DUMP("prepare");
  const core::SolverStatus st = bench_feedback(c, x, u);
  const auto t2 = Clock::now();
  NMPCM_BENCH_DUMP("feedback");
  *prep_us = std::chrono::duration<double, std::micro>(t1 - t0).count();
  *fb_us = std::chrono::duration<double, std::micro>(t2 - t1).count();
  return st;
}

template <typename T>
void references(CostLayout layout, core::CascadedPid<T>* pid, const core::QuadModel<T>& m,
                const T x[12], T ts, T y[16], T yN[12]) {
  const T target[3] = {T(5), T(5), T(5)};
  for (int i = 0; i < 16; ++i) y[i] = T(0);
  for (int i = 0; i < 12; ++i) yN[i] = T(0);
  if (layout == CostLayout::kPaper) {
    const auto out = pid->update_position(x, target, T(0), ts);
    const T yy[8] = {target[2], out.phi_ref_rad, out.theta_ref_rad, T(0),
                     out.u[0],  out.u[1],        out.u[2],          out.u[3]};
    for (int i = 0; i < 8; ++i) y[i] = yy[i];
    for (int i = 0; i < 4; ++i) yN[i] = yy[i];
  } else {
    for (int i = 0; i < 3; ++i) y[i] = yN[i] = target[i];
    y[12] = m.hover_thrust_N();
  }
}

template <typename T, int S>
Result run(const Options& o, int N, CostLayout layout, bool with_ipopt) {
  using C = core::Nmpc<T, kMaxN, S>;
  static C c;  // static: ~170-350 kB
  auto s = C::default_settings(layout);
  s.horizon = N;
  Result r;
  r.precision = sizeof(T) == 4 ? "float" : "double";
  r.N = N;
  r.steps = S;
  if (!c.configure(s)) {
    std::fprintf(stderr, "configure failed for N=%d\n", N);
    return r;
  }
  using Plant = core::Rk4<core::QuadModel<double>, 5>;
  const core::QuadModel<double> plant;
  core::CascadedPid<T> pid;
  double x[12] = {};
  x[core::kZ] = 0.15;
  {
    T xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = T(x[i]);
    const T u0[4] = {c.model().hover_thrust_N(), T(0), T(0), T(0)};
    c.reset_trajectory(xt, u0);
  }
  r.prep_us.reserve(size_t(o.iterations));
  r.fb_us.reserve(size_t(o.iterations));
  r.qp_it.reserve(size_t(o.iterations));
  for (int k = 0; k < o.iterations; ++k) {
    T xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = T(x[i]);
    T y[16], yN[12];
    references(layout, &pid, c.model(), xt, s.ts_s, y, yN);
    c.set_reference_constant(y, yN);
    T u[4];
    double pu = 0, fu = 0;
    const core::SolverStatus st = rti_once(&c, xt, u, &pu, &fu);
    if (st == core::SolverStatus::kInfeasible || st == core::SolverStatus::kNanDetected) {
      ++r.failures;
      std::fprintf(stderr, "%s N=%d S=%d tick %d: status %d (fallback input used)\n",
                   sizeof(T) == 4 ? "float" : "double", N, S, k, int(st));
    }
    r.prep_us.push_back(pu);
    r.fb_us.push_back(fu);
    r.qp_it.push_back(c.qp_iterations());
    double ud[4] = {double(u[0]), double(u[1]), double(u[2]), double(u[3])};
    double xn[12];
    Plant::integrate(plant, x, ud, double(s.ts_s), xn);
    std::copy(xn, xn + 12, x);
  }
  r.final_err_m =
      std::sqrt((x[0] - 5) * (x[0] - 5) + (x[1] - 5) * (x[1] - 5) + (x[2] - 5) * (x[2] - 5));
  if (with_ipopt && o.ipopt_steps > 0) {
    // IPOPT-converged NMPC, same OCP, on the first ipopt_steps ticks of the same step.
    ipopt::IpoptNmpc ip(ipopt::IpoptNmpcSettings::from_nmpc(c.settings(), S));
    core::CascadedPid<double> pidd;
    const core::QuadModel<double> md;
    double xi[12] = {};
    xi[core::kZ] = 0.15;
    const int ny = C::ny(layout);
    std::vector<double> yref(size_t(N * ny));
    std::vector<double> times;
    for (int k = 0; k < o.ipopt_steps; ++k) {
      double y[16], yN[12];
      references(layout, &pidd, md, xi, 0.02, y, yN);
      for (int j = 0; j < N; ++j) std::copy(y, y + ny, yref.begin() + j * ny);
      double u[4];
      ipopt::IpoptNmpcStats st;
      ip.solve(xi, yref.data(), yN, u, &st);
      times.push_back(st.solve_time_us);
      double xn[12];
      Plant::integrate(plant, xi, u, 0.02, xn);
      std::copy(xn, xn + 12, xi);
    }
    r.ipopt_mean_us = mean(times);
  }
  return r;
}

template <typename T, int N, int S>
constexpr size_t workspace() {
  return sizeof(core::Nmpc<T, N, S>);
}

template <typename T, int S, int... Ns>
size_t workspace_of(int N, std::integer_sequence<int, Ns...>) {
  size_t out = 0;
  ((out = (Ns == N ? workspace<T, Ns, S>() : out)), ...);
  return out;
}

template <typename T, int... Ss>
Result dispatch(const Options& o, int N, int S, CostLayout layout, bool with_ipopt,
                std::integer_sequence<int, Ss...>) {
  Result r;
  ((S == Ss ? (void)(r = run<T, Ss>(o, N, layout, with_ipopt),
                     r.workspace = workspace_of<T, Ss>(
                         N, std::integer_sequence<int, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13,
                                                  14, 15, 16, 17, 18, 19, 20>{}))
            : (void)0),
   ...);
  return r;
}

void print(const Result& r, bool json, bool with_ipopt) {
  const double pm = mean(r.prep_us), fm = mean(r.fb_us);
  std::vector<double> tot(r.prep_us.size());
  for (size_t i = 0; i < tot.size(); ++i) tot[i] = r.prep_us[i] + r.fb_us[i];
  if (json) {
    std::printf(
        "{\"precision\":\"%s\",\"horizon\":%d,\"integrator_steps\":%d,\"iterations\":%zu,"
        "\"prepare_mean_us\":%.3f,\"prepare_p99_us\":%.3f,\"feedback_mean_us\":%.3f,\"feedback_p99_"
        "us\":%.3f,"
        "\"rti_p50_us\":%.3f,\"rti_p99_us\":%.3f,\"rti_max_us\":%.3f,\"qp_iterations_p50\":%.0f,"
        "\"qp_iterations_max\":%.0f,\"workspace_bytes\":%zu,\"failures\":%d,\"final_error_m\":%.4f",
        r.precision.c_str(), r.N, r.steps, r.prep_us.size(), pm, pct(r.prep_us, 99), fm,
        pct(r.fb_us, 99), pct(tot, 50), pct(tot, 99), pct(tot, 100), pct(r.qp_it, 50),
        pct(r.qp_it, 100), r.workspace, r.failures, r.final_err_m);
    if (with_ipopt)
      std::printf(",\"ipopt_mean_us\":%.1f,\"ipopt_ratio\":%.1f", r.ipopt_mean_us,
                  r.ipopt_mean_us / (pm + fm));
    std::printf("}\n");
  } else {
    std::printf(
        "%-6s %3d %2d | %8.1f %8.1f | %8.1f %8.1f | %8.1f %8.1f %8.1f | %3.0f %3.0f | %8zu | %2d",
        r.precision.c_str(), r.N, r.steps, pm, pct(r.prep_us, 99), fm, pct(r.fb_us, 99),
        pct(tot, 50), pct(tot, 99), pct(tot, 100), pct(r.qp_it, 50), pct(r.qp_it, 100), r.workspace,
        r.failures);
    if (with_ipopt) std::printf(" | %9.1f %6.1f", r.ipopt_mean_us, r.ipopt_mean_us / (pm + fm));
    std::printf("\n");
  }
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  bool no_ipopt = false;
  CLI::App app{"nmpcm-bench: NMPC solve times on the host (closed-loop paper step)"};
  app.add_option("--horizon", o.horizon, "only this horizon N (2..20)");
  app.add_option("--integrator-steps", o.steps,
                 "only this number of RK4 steps per interval (1..9)");
  app.add_option("--iterations", o.iterations, "closed-loop RTIs per configuration");
  app.add_option("--precision", o.precision, "float, double or both")
      ->check(CLI::IsMember({"float", "double", "both"}));
  app.add_option("--layout", o.layout, "cost layout: paper (NMPC-PID) or full")
      ->check(CLI::IsMember({"paper", "full"}));
  app.add_flag("--full-sweep", o.full_sweep, "N in {4,...,20} x steps in {1..9}");
  app.add_flag("--json", o.json, "one JSON object per line");
  app.add_option("--ipopt-steps", o.ipopt_steps,
                 "IPOPT solves per configuration for the ratio (0: none)");
  app.add_flag("--no-ipopt", no_ipopt, "skip the IPOPT baseline");
  CLI11_PARSE(app, argc, argv);
  const CostLayout layout = o.layout == "paper" ? CostLayout::kPaper : CostLayout::kFullState;
  // A single configuration given explicitly: exactly K RTIs, nothing else (callgrind).
  const bool single = o.horizon > 0 && o.steps > 0;
  const bool with_ipopt = !single && !no_ipopt;
  std::vector<int> Ns, Ss;
  if (o.horizon > 0) {
    Ns = {o.horizon};
  } else if (o.full_sweep) {
    for (int n = 4; n <= 20; n += 2) Ns.push_back(n);
  } else {
    Ns = {10, 20};
  }
  if (o.steps > 0) {
    Ss = {o.steps};
  } else if (o.full_sweep) {
    for (int s = 1; s <= 9; ++s) Ss.push_back(s);
  } else {
    Ss = {1, 5};
  }
  for (int n : Ns) {
    if (n < 2 || n > kMaxN) {
      std::fprintf(stderr, "horizon must be in 2..%d\n", kMaxN);
      return 2;
    }
  }
  for (int s : Ss) {
    if (s < 1 || s > 9) {
      std::fprintf(stderr, "integrator steps must be in 1..9\n");
      return 2;
    }
  }
  std::vector<std::string> precs;
  if (o.precision != "double") precs.push_back("float");
  if (o.precision != "float") precs.push_back("double");
  if (!o.json && !single) {
    std::printf(
        "layout %s, %d closed-loop RTIs of the paper step per configuration, times in us%s\n",
        o.layout.c_str(), o.iterations,
        with_ipopt ? "; IPOPT: mean of the first solves of the same step" : "");
    std::printf("%-6s %3s %2s | %8s %8s | %8s %8s | %8s %8s %8s | %3s %3s | %8s | %2s%s\n", "prec",
                "N", "S", "prep", "prep99", "fb", "fb99", "rti50", "rti99", "rtimax", "qp", "qpM",
                "bytes", "F", with_ipopt ? " |  ipopt_us  ratio" : "");
  }
  const auto seq = std::integer_sequence<int, 1, 2, 3, 4, 5, 6, 7, 8, 9>{};
  for (const std::string& p : precs) {
    for (int n : Ns) {
      for (int s : Ss) {
        // IPOPT is double only: run it once per (N, S), with the double rows.
        const bool ip = with_ipopt && (p == "double" || o.precision == "float");
        const Result r = p == "float" ? dispatch<float>(o, n, s, layout, ip, seq)
                                      : dispatch<double>(o, n, s, layout, ip, seq);
        if (!single)
          print(r, o.json, ip);
        else if (!o.json)
          std::printf("%d RTIs done, %d failures, final error %.4f m\n", o.iterations, r.failures,
                      r.final_err_m);
      }
    }
  }
  return 0;
}
