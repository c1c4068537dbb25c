// Closed-loop real-time-iteration benchmark on the Cortex-M7 (QEMU mps2-an500).
//
// One image per configuration, fixed at compile time:
//   NMPCM_BENCH_HORIZON  N (the NMPC's kMaxHorizon and the horizon used)
//   NMPCM_BENCH_STEPS    RK4 steps per shooting interval
//   NMPCM_BENCH_DOUBLE   0 float, 1 double (the controller's scalar)
//   NMPCM_BENCH_FULL     0 NMPC-PID (the paper's cost layout: the cascaded PID gives the
//                        attitude and input references), 1 full-state NMPC
//   NMPCM_BENCH_TRAJ     0 the paper's step (raw setpoint), 1 the shipped figure8 as a smooth
//                        RefPoint preview (PID feed-forward; full state: per-stage flatness
//                        references, full_state_preview_reference), started on it
// The plant is the controller's own nominal model (QuadModel<double>, RK4 with 8 steps per
// control period), so the loop measures the controller, not model mismatch. Scenario: the
// paper's step from (0, 0, 0.15) m to (5, 5, 5) m (or the figure eight), Ts = 0.02 s,
// kTicks control steps.
//
// Per tick the instruction counter (bsp::instructions(), -icount shift=0) is read around
//   feedback phase: PID + references + Nmpc::feedback(x0)   (what the command waits for)
//   reference:      the PID and references alone (part of the feedback phase; the preview
//                   itself is sampled before it, as the firmware's trajectory evaluator would)
//   preparation:    Nmpc::prepare() for the next tick       (after the command is out)
// and one line is printed by semihosting at the end (scripts/bench_m7.sh parses it):
//   BENCH key=value ...
// Exit status: 0 when the run completed with finite inputs, 1 otherwise.
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nmpcm/boards/qemu_m7/bsp.hpp"
#include "nmpcm/core/full_state_reference.hpp"
#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/nmpc.hpp"
#include "nmpcm/core/pid.hpp"
#include "nmpcm/core/quad_model.hpp"
#include "nmpcm/core/ref_point.hpp"

#ifndef NMPCM_BENCH_HORIZON
#error "NMPCM_BENCH_HORIZON must be defined"
#endif
#ifndef NMPCM_BENCH_STEPS
#error "NMPCM_BENCH_STEPS must be defined"
#endif
#ifndef NMPCM_BENCH_DOUBLE
#define NMPCM_BENCH_DOUBLE 0
#endif
#ifndef NMPCM_BENCH_FULL
#define NMPCM_BENCH_FULL 0
#endif
#ifndef NMPCM_BENCH_TRAJ
#define NMPCM_BENCH_TRAJ 0
#endif

namespace {

namespace bsp = nmpcm::boards::qemu_m7;
namespace core = nmpcm::core;

#if NMPCM_BENCH_DOUBLE
using Scalar = double;
constexpr const char* kPrecision = "double";
#else
using Scalar = float;
constexpr const char* kPrecision = "float";
#endif

constexpr int kHorizon = NMPCM_BENCH_HORIZON;
constexpr int kSteps = NMPCM_BENCH_STEPS;
constexpr bool kFullState = NMPCM_BENCH_FULL != 0;
constexpr bool kTraj = NMPCM_BENCH_TRAJ != 0;
constexpr int kTicks = 500;     // 10 s of the paper's step at Ts = 0.02 s
constexpr double kTs = 0.02;    // [s] control period = shooting interval
constexpr int kPlantSteps = 8;  // RK4 steps of the plant per control period

using Controller = core::Nmpc<Scalar, kHorizon, kSteps>;
using PlantModel = core::QuadModel<double>;
using Plant = core::Rk4<PlantModel, kPlantSteps>;

// Static: the solver's memory is part of the image's .bss (what the size report shows).
Controller g_nmpc;
core::CascadedPid<Scalar> g_pid;
uint32_t g_prepare[kTicks];
uint32_t g_feedback[kTicks];
uint32_t g_total[kTicks];
uint32_t g_reference[kTicks];
core::RefPoint<Scalar> g_preview[kHorizon + 1];

// The shipped figure8 (sim/scenarios/figure8.json): x = 2 sin(w t), y = sin(2 w t), z = 1.5,
// w = 2 pi / 10 s; exact derivatives.
core::RefPoint<Scalar> figure8_at(double t) {
  const double w = 2.0 * 3.14159265358979323846 / 10.0;
  core::RefPoint<Scalar> r{};
  r.pos_W[0] = static_cast<Scalar>(2.0 * std::sin(w * t));
  r.pos_W[1] = static_cast<Scalar>(std::sin(2.0 * w * t));
  r.pos_W[2] = Scalar(1.5);
  r.vel_W[0] = static_cast<Scalar>(2.0 * w * std::cos(w * t));
  r.vel_W[1] = static_cast<Scalar>(2.0 * w * std::cos(2.0 * w * t));
  r.acc_W[0] = static_cast<Scalar>(-2.0 * w * w * std::sin(w * t));
  r.acc_W[1] = static_cast<Scalar>(-4.0 * w * w * std::sin(2.0 * w * t));
  r.smooth = true;
  return r;
}

struct Summary {
  uint64_t mean;
  uint32_t p50;
  uint32_t p99;
  uint32_t max;
};

// FNV-1a over n bytes, continued from h: the commands' bits (u_hash), so two builds can be
// compared for identical results, not only for their counts.
uint32_t fnv1a(uint32_t h, const void* p, size_t n) {
  const auto* b = static_cast<const unsigned char*>(p);
  for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 16777619u;
  return h;
}

// Nearest-rank percentiles; sorts v in place (outside the measured region).
Summary summarise(uint32_t* v, int n) {
  uint64_t sum = 0;
  for (int i = 0; i < n; ++i) sum += v[i];
  for (int i = 1; i < n; ++i) {
    const uint32_t key = v[i];
    int j = i - 1;
    while (j >= 0 && v[j] > key) {
      v[j + 1] = v[j];
      --j;
    }
    v[j + 1] = key;
  }
  auto rank = [n](int percent) {
    const int r = (percent * n + 99) / 100;  // ceil(p n / 100)
    return r < 1 ? 0 : r - 1;
  };
  return Summary{sum / static_cast<uint64_t>(n), v[rank(50)], v[rank(99)], v[n - 1]};
}

void print_summary(const char* name, const Summary& s) {
  bsp::TextBuf t;
  t.str(" ").str(name).str("_mean=").u64(s.mean);
  t.str(" ").str(name).str("_p50=").u64(s.p50);
  t.str(" ").str(name).str("_p99=").u64(s.p99);
  t.str(" ").str(name).str("_max=").u64(s.max);
  bsp::semihost_write(t.c_str());
}

}  // namespace

int main() {
  // Controller configuration (the paper's step, Ts = 0.02 s).
  Controller::Settings settings = Controller::default_settings(
      kFullState ? core::CostLayout::kFullState : core::CostLayout::kPaper);
  settings.horizon = kHorizon;
  settings.ts_s = static_cast<Scalar>(kTs);
  if (!g_nmpc.configure(settings)) {
    bsp::semihost_write("BENCH error=configure_failed\n");
    return 1;
  }
  const PlantModel plant;

  double x[core::kStateSize] = {};
  x[core::kZ] = 0.15;
  const double target[3] = {5.0, 5.0, 5.0};
  if (kTraj) {  // on the figure eight at t = 0
    const core::RefPoint<Scalar> r0 = figure8_at(0.0);
    for (int i = 0; i < 3; ++i) {
      x[core::kX + i] = static_cast<double>(r0.pos_W[i]);
      x[core::kVx + i] = static_cast<double>(r0.vel_W[i]);
    }
  }
  const Scalar target_T[3] = {Scalar(5), Scalar(5), Scalar(5)};

  // Initial guess: hover at the start (the PID's hover thrust).
  {
    Scalar x0[core::kStateSize];
    for (int i = 0; i < core::kStateSize; ++i) x0[i] = static_cast<Scalar>(x[i]);
    Scalar u0[core::kInputSize] = {g_nmpc.model().hover_thrust_N(), Scalar(0), Scalar(0),
                                   Scalar(0)};
    g_nmpc.reset_trajectory(x0, u0);
    g_nmpc.prepare();
  }

  int qp_iter_max = 0;
  uint64_t qp_iter_sum = 0;
  int not_optimal = 0;
  bool finite = true;
  double max_abs_u[core::kInputSize] = {};
  uint32_t u_hash = 2166136261u;
  double err_final = 0.0;
  for (int k = 0; k < kTicks; ++k) {
    Scalar x0[core::kStateSize];
    for (int i = 0; i < core::kStateSize; ++i) x0[i] = static_cast<Scalar>(x[i]);
    Scalar u[core::kInputSize];

    if (kTraj)
      for (int j = 0; j <= kHorizon; ++j) g_preview[j] = figure8_at((k + j) * kTs);
    const uint64_t t0 = bsp::instructions();
    // Feedback phase: references from the PID (NMPC-PID) or the setpoint (full state).
    if (kTraj && kFullState) {
      core::full_state_preview_reference(
          x0, g_preview, kHorizon, static_cast<Scalar>(kTs), g_nmpc.model().params().mass_kg,
          g_nmpc.model().params().gravity_mps2, core::full_state_guidance_defaults<Scalar>(),
          [](int j, const Scalar* yj) { g_nmpc.set_reference(j, yj); });
    } else if (kTraj) {
      const auto pid = g_pid.update(x0, g_preview[0], static_cast<Scalar>(kTs));
      const Scalar y[8] = {g_preview[0].pos_W[2],
                           pid.phi_ref_rad,
                           pid.theta_ref_rad,
                           Scalar(0),
                           pid.u[0],
                           pid.u[1],
                           pid.u[2],
                           pid.u[3]};
      const Scalar yN[4] = {y[0], y[1], y[2], y[3]};
      g_nmpc.set_reference_constant(y, yN);
    } else if (kFullState) {
      Scalar y[Controller::kMaxNy] = {};
      Scalar yN[Controller::kMaxNyN] = {};
      for (int i = 0; i < 3; ++i) y[i] = yN[i] = target_T[i];
      y[core::kStateSize + core::kU1] = g_nmpc.model().hover_thrust_N();
      g_nmpc.set_reference_constant(y, yN);
    } else {
      const auto pid = g_pid.update_position(x0, target_T, Scalar(0), static_cast<Scalar>(kTs));
      const Scalar y[8] = {target_T[2], pid.phi_ref_rad, pid.theta_ref_rad, Scalar(0),
                           pid.u[0],    pid.u[1],        pid.u[2],          pid.u[3]};
      const Scalar yN[4] = {target_T[2], pid.phi_ref_rad, pid.theta_ref_rad, Scalar(0)};
      g_nmpc.set_reference_constant(y, yN);
    }
    const uint64_t tr = bsp::instructions();
    const core::SolverStatus status = g_nmpc.feedback(x0, u);
    const uint64_t t1 = bsp::instructions();
    g_nmpc.prepare();
    const uint64_t t2 = bsp::instructions();

    g_feedback[k] = static_cast<uint32_t>(t1 - t0);
    g_reference[k] = static_cast<uint32_t>(tr - t0);
    g_prepare[k] = static_cast<uint32_t>(t2 - t1);
    g_total[k] = static_cast<uint32_t>(t2 - t0);
    const int it = g_nmpc.qp_iterations();
    qp_iter_sum += static_cast<uint64_t>(it);
    qp_iter_max = it > qp_iter_max ? it : qp_iter_max;
    if (status != core::SolverStatus::kOptimal) ++not_optimal;

    double ud[core::kInputSize];
    for (int i = 0; i < core::kInputSize; ++i) {
      u_hash = fnv1a(u_hash, &u[i], sizeof(Scalar));
      ud[i] = static_cast<double>(u[i]);
      finite = finite && std::isfinite(ud[i]);
      max_abs_u[i] = std::fabs(ud[i]) > max_abs_u[i] ? std::fabs(ud[i]) : max_abs_u[i];
    }
    double xn[core::kStateSize];
    Plant::integrate(plant, x, ud, kTs, xn);
    for (int i = 0; i < core::kStateSize; ++i) x[i] = xn[i];
  }
  {
    double e2 = 0.0;
    const core::RefPoint<Scalar> rf = figure8_at(kTicks * kTs);
    for (int i = 0; i < 3; ++i) {
      const double p = kTraj ? static_cast<double>(rf.pos_W[i]) : target[i];
      e2 += (x[i] - p) * (x[i] - p);
    }
    err_final = std::sqrt(e2);
  }
  const size_t stack_bytes = bsp::stack_high_water_bytes();

  bsp::TextBuf t;
  t.str("BENCH horizon=").i64(kHorizon).str(" integrator_steps=").i64(kSteps);
  t.str(" precision=").str(kPrecision).str(" layout=").str(kFullState ? "full" : "paper");
  if (kTraj) t.str("-traj");
  t.str(" ticks=").i64(kTicks);
  bsp::semihost_write(t.c_str());
  print_summary("prepare", summarise(g_prepare, kTicks));
  print_summary("feedback", summarise(g_feedback, kTicks));
  print_summary("total", summarise(g_total, kTicks));
  print_summary("reference", summarise(g_reference, kTicks));
  t.clear();
  t.str(" qp_iterations_mean=").f(static_cast<double>(qp_iter_sum) / kTicks, 2);
  t.str(" qp_iterations_max=").i64(qp_iter_max).str(" not_optimal=").i64(not_optimal);
  t.str(" stack_bytes=").u64(stack_bytes).str(" static_ram_bytes=").u64(bsp::static_ram_bytes());
  t.str(" flash_bytes=").u64(bsp::flash_bytes());
  t.str(" nmpc_bytes=").u64(Controller::workspace_bytes());
  bsp::semihost_write(t.c_str());
  t.clear();
  t.str(" final_error_m=").f(err_final, 4).str(" max_u1_N=").f(max_abs_u[0], 3);
  t.str(" max_torque_Nm=").f(std::fmax(max_abs_u[1], std::fmax(max_abs_u[2], max_abs_u[3])), 4);
  t.str(" finite=").i64(finite ? 1 : 0).str(" u_hash=").u64(u_hash).str("\n");
  bsp::semihost_write(t.c_str());
  return finite ? 0 : 1;
}
