// The paper's own cascaded PID (paper_pid.hpp) beside this project's tuned one, alone and
// as the reference source of the NMPC-PID layout, on the paper's step (0, 0, 0.15) ->
// (5, 5, 5) m on the core's model. The paper's Table II: NMPCM settles in 8.6 s with 23.5 %
// overshoot, its PID in 14.1 s with 25.2 %. Figures in docs/results.md ("The paper's PID").
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "closed_loop_util.hpp"
#include "nmpcm/core/paper_pid.hpp"
#include "nmpcm/core/ref_point.hpp"

namespace nmpcm::core::test {
namespace {

struct StepFigures {
  double settling_s = 0;     // last time the error norm was outside 5 % of the step norm
  double overshoot_pct = 0;  // largest per-axis overshoot, % of the step
  double max_violation = 0;  // input-bound violation of the commands
  double final_err_m = 0;
};

// 30 s of the paper step: the PID Pid alone (nmpc false) or as the NMPC-PID's reference
// source (Nmpc<float, 10, 5>, paper layout, one RTI per tick).
template <class Pid>
StepFigures paper_step(Pid pid, bool nmpc, double duration_s = 30) {
  using C = Nmpc<float, 10, 5>;
  static C c;
  auto s = C::default_settings(CostLayout::kPaper);
  EXPECT_TRUE(c.configure(s));
  const float ts = s.ts_s;
  using Plant = Rk4<QuadModel<double>, 5>;
  const QuadModel<double> plant;
  float lo[4], hi[4];
  c.model().input_bounds(lo, hi);
  double x[12] = {};
  for (int i = 0; i < 3; ++i) x[i] = kStepStart[i];
  {
    float xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = float(x[i]);
    const float u0[4] = {c.model().hover_thrust_N(), 0, 0, 0};
    c.reset_trajectory(xt, u0);
  }
  const float target[3] = {float(kStepTarget[0]), float(kStepTarget[1]), float(kStepTarget[2])};
  const RefPoint<float> ref = setpoint_ref(target, 0.0f, false, static_cast<const float*>(nullptr));
  double step_norm = 0, peak[3];
  for (int i = 0; i < 3; ++i) {
    step_norm += (kStepTarget[i] - kStepStart[i]) * (kStepTarget[i] - kStepStart[i]);
    peak[i] = x[i];
  }
  step_norm = std::sqrt(step_norm);
  StepFigures f;
  const int steps = int(std::lround(duration_s / double(ts)));
  for (int k = 0; k < steps; ++k) {
    float xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = float(x[i]);
    const auto p = pid.update(xt, ref, ts);
    float u[4] = {p.u[0], p.u[1], p.u[2], p.u[3]};
    if (nmpc) {
      const float y[8] = {target[2], p.phi_ref_rad, p.theta_ref_rad, 0,
                          p.u[0],    p.u[1],        p.u[2],          p.u[3]};
      const float yN[4] = {y[0], y[1], y[2], y[3]};
      c.set_reference_constant(y, yN);
      c.prepare();
      EXPECT_EQ(c.feedback(xt, u), SolverStatus::kOptimal);
    }
    double ud[4];
    for (int i = 0; i < 4; ++i) {
      ud[i] = double(u[i]);
      f.max_violation = std::max({f.max_violation, double(lo[i]) - ud[i], ud[i] - double(hi[i])});
    }
    double xn[12];
    Plant::integrate(plant, x, ud, double(ts), xn);
    std::copy(xn, xn + 12, x);
    double e = 0;
    for (int i = 0; i < 3; ++i) {
      e += (x[i] - kStepTarget[i]) * (x[i] - kStepTarget[i]);
      peak[i] = std::max(peak[i], x[i]);
    }
    e = std::sqrt(e);
    if (e > 0.05 * step_norm) f.settling_s = (k + 1) * double(ts);
    f.final_err_m = e;
  }
  for (int i = 0; i < 3; ++i)
    f.overshoot_pct = std::max(
        f.overshoot_pct, 100.0 * (peak[i] - kStepTarget[i]) / (kStepTarget[i] - kStepStart[i]));
  return f;
}

void print(const char* what, const StepFigures& f) {
  std::printf("[ paper step ] %-22s settling %5.2f s, overshoot %5.1f %%, final %.3f m\n", what,
              f.settling_s, f.overshoot_pct, f.final_err_m);
}

// The outputs stay inside the paper's clamps: U1 in [17.5, 25] N, |U4| <= 0.05 N m.
TEST(PaperPid, OutputsStayInsideThePapersClamps) {
  PaperPid<float> pid;
  float x[12] = {};
  const float far[3] = {50, -50, 40};
  const RefPoint<float> r = setpoint_ref(far, 3.0f, false, static_cast<const float*>(nullptr));
  for (int k = 0; k < 50; ++k) {
    const auto o = pid.update(x, r, 0.02f);
    EXPECT_GE(o.u[kU1], 17.5f);
    EXPECT_LE(o.u[kU1], 25.0f);
    EXPECT_LE(std::fabs(o.u[kU4]), 0.05f);
    EXPECT_LE(std::fabs(o.phi_ref_rad), 0.1f);
    EXPECT_LE(std::fabs(o.theta_ref_rad), 0.1f);
  }
}

// The paper's PID row reproduces on the paper's model: 14.1 s / 25.2 % there.
TEST(PaperPid, PaperGainsReproduceThePapersPidRowOnThePaperStep) {
  const StepFigures paper = paper_step(PaperPid<float>(), false);
  print("pid (paper gains)", paper);
  EXPECT_NEAR(paper.settling_s, 14.1, 1.5);
  EXPECT_NEAR(paper.overshoot_pct, 25.2, 3.0);
  EXPECT_LE(paper.max_violation, 1e-4);
}

// The paper's improvement (NMPCM 8.6 s / 23.5 % over its PID's 14.1 s / 25.2 %) does not
// reproduce: under the NMPC-PID layout the NMPC tracks the PID's own references (attitude
// and inputs, weights 12.5 and 25.75 against 5.75 on z), so it flies what the PID flies,
// with either gain set: within 1 s and 3 points of overshoot of its PID alone.
TEST(PaperPid, NmpcPidFliesItsPidsStepWithEitherGainSet) {
  const StepFigures tuned = paper_step(CascadedPid<float>(), false);
  const StepFigures paper = paper_step(PaperPid<float>(), false);
  const StepFigures nmpc_tuned = paper_step(CascadedPid<float>(), true);
  const StepFigures nmpc_paper = paper_step(PaperPid<float>(), true);
  print("pid (tuned)", tuned);
  print("nmpc-pid (tuned)", nmpc_tuned);
  print("nmpc-pid (paper gains)", nmpc_paper);
  EXPECT_NEAR(nmpc_tuned.settling_s, tuned.settling_s, 1.0);
  EXPECT_NEAR(nmpc_tuned.overshoot_pct, tuned.overshoot_pct, 3.0);
  EXPECT_NEAR(nmpc_paper.settling_s, paper.settling_s, 1.0);
  EXPECT_NEAR(nmpc_paper.overshoot_pct, paper.overshoot_pct, 3.0);
  EXPECT_LE(nmpc_tuned.max_violation, 1e-4);
  EXPECT_LE(nmpc_paper.max_violation, 1e-4);
  // The tuned set settles in well under half the paper's time.
  EXPECT_LT(tuned.settling_s, 0.5 * paper.settling_s);
}

}  // namespace
}  // namespace nmpcm::core::test
