// The controller core on the Cortex-M7 (compiled with the target's flags and
// FPU): RK4 sensitivities against finite differences, the mixer's inverse,
// the PID at hover, and a short NMPC closed loop on the nominal model.
#include <cmath>
#include <cstdint>

#include "nmpcm/core/full_state_reference.hpp"
#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/mixer.hpp"
#include "nmpcm/core/nmpc.hpp"
#include "nmpcm/core/pid.hpp"
#include "nmpcm/core/quad_model.hpp"
#include "target_test.hpp"

namespace core = nmpcm::core;

namespace {

// A non-trivial state and input (tilted, rotating, moving, thrust above hover).
void sample_point(double x[core::kStateSize], double u[core::kInputSize]) {
  const double xs[core::kStateSize] = {0.3, -0.2, 1.5,  0.12, -0.08, 0.4,
                                       0.5, 0.1,  -0.3, 0.2,  -0.1,  0.05};
  const double us[core::kInputSize] = {21.5, 0.02, -0.03, 0.01};
  for (int i = 0; i < core::kStateSize; ++i) x[i] = xs[i];
  for (int i = 0; i < core::kInputSize; ++i) u[i] = us[i];
}

}  // namespace

// d phi / d(x, u) of the RK4 map against central differences, in double on the FPU.
NMPCM_TEST(Core, Rk4SensitivitiesMatchFiniteDifferences) {
  using Model = core::QuadModel<double>;
  using Rk = core::Rk4<Model, 5>;
  constexpr int kNx = Model::kNx, kNu = Model::kNu, kNw = kNx + kNu;
  const Model model;
  double x[kNx], u[kNu];
  sample_point(x, u);
  static double AB[kNx * kNw];
  double xn[kNx];
  Rk::integrate_sens(model, x, u, 0.02, xn, AB);
  double worst = 0.0;
  for (int c = 0; c < kNw; ++c) {
    double xp[kNx], xm[kNx], up[kNu], um[kNu];
    for (int i = 0; i < kNx; ++i) xp[i] = xm[i] = x[i];
    for (int i = 0; i < kNu; ++i) up[i] = um[i] = u[i];
    const double h = 1e-6;
    if (c < kNx) {
      xp[c] += h;
      xm[c] -= h;
    } else {
      up[c - kNx] += h;
      um[c - kNx] -= h;
    }
    double fp[kNx], fm[kNx];
    Rk::integrate(model, xp, up, 0.02, fp);
    Rk::integrate(model, xm, um, 0.02, fm);
    for (int r = 0; r < kNx; ++r) {
      const double fd = (fp[r] - fm[r]) / (2.0 * h);
      const double d = std::fabs(fd - AB[r * kNw + c]);
      worst = d > worst ? d : worst;
    }
  }
  NMPCM_EXPECT_NEAR(worst, 0.0, 1e-7);
}

// The full-state layout's column-wise sensitivities on all rows (Rk4::integrate_sens_columns)
// are bit for bit the 12-row integrate_sens() with the target's FPU and fused multiply-adds,
// in float, at the sample point and a hover-like one.
NMPCM_TEST(Core, ColumnWiseAllRowsSensitivitiesEqualIntegrateSensBitForBit) {
  using Model = core::QuadModel<float>;
  using Rk = core::Rk4<Model, 5>;
  constexpr int kNx = Model::kNx, kNu = Model::kNu, kNw = kNx + kNu;
  const Model model;
  double xd[kNx], ud[kNu];
  sample_point(xd, ud);
  int mismatches = 0;
  for (int pt = 0; pt < 2; ++pt) {
    float x[kNx], u[kNu];
    for (int i = 0; i < kNx; ++i) x[i] = pt == 0 ? static_cast<float>(xd[i]) : 0.0f;
    for (int i = 0; i < kNu; ++i) u[i] = pt == 0 ? static_cast<float>(ud[i]) : 0.0f;
    if (pt == 1) {
      x[core::kZ] = 1.0f;
      x[core::kPhi] = 0.01f;
      u[core::kU1] = 20.7f;
    }
    static float AB1[kNx * kNw], AB2[kNx * kNw];
    float xn1[kNx], xn2[kNx];
    Rk::integrate_sens(model, x, u, 0.02f, xn1, AB1);
    Rk::integrate_sens_columns(model, x, u, 0.02f, xn2, AB2);
    for (int i = 0; i < kNx; ++i) mismatches += xn1[i] == xn2[i] ? 0 : 1;
    for (int i = 0; i < kNx * kNw; ++i) mismatches += AB1[i] == AB2[i] ? 0 : 1;
  }
  NMPCM_EXPECT_EQ(mismatches, 0);
}

// U -> rotor speeds -> U is the identity inside the rotor limits; beyond, saturation is reported.
NMPCM_TEST(Core, MixerInvertsAndReportsSaturation) {
  const core::Mixer<float> mixer;
  const float u[4] = {20.68f, 0.03f, -0.02f, 0.01f};
  float w[4], back[4];
  NMPCM_EXPECT_TRUE(mixer.mix(u, w) == core::MixStatus::kOk);
  mixer.unmix(w, back);
  for (int i = 0; i < 4; ++i) NMPCM_EXPECT_NEAR(back[i], u[i], 1e-4f * (1.0f + std::fabs(u[i])));
  const float too_much[4] = {20.0f, 5.0f, 0.0f, 0.0f};  // 5 N m of roll: beyond any rotor
  uint8_t mask = 0;
  NMPCM_EXPECT_TRUE(mixer.mix(too_much, w, &mask) == core::MixStatus::kSaturated);
  NMPCM_EXPECT_TRUE(mask != 0);
  for (float v : w) NMPCM_EXPECT_TRUE(v >= 0.0f && v <= mixer.rotor_max_radps());
}

// At rest on the setpoint the PID commands hover thrust and no torque.
NMPCM_TEST(Core, PidHoldsHover) {
  core::CascadedPid<float> pid;
  float x[core::kStateSize] = {};
  x[core::kX] = 1.0f;
  x[core::kY] = -2.0f;
  x[core::kZ] = 3.0f;
  const float ref[3] = {1.0f, -2.0f, 3.0f};
  const auto out = pid.update_position(x, ref, 0.0f, 0.02f);
  NMPCM_EXPECT_NEAR(out.u[core::kU1], 2.11f * 9.8f, 1e-3f);
  for (int i = core::kU2; i <= core::kU4; ++i) NMPCM_EXPECT_NEAR(out.u[i], 0.0f, 1e-6f);
}

// Full-state NMPC (float, N = 10, 2 RK4 steps) closes a loop on its own model from
// (0, 0, 0.15) m to (0, 0, 1) m within 5 s, every tick optimal and inside the bounds. The
// references are shaped each tick as the firmware shapes them (full_state_reference.hpp):
// the full-state weights are tuned for that guidance, not for a raw step.
NMPCM_TEST(Core, NmpcClosedLoopReachesSetpoint) {
  using Nmpc = core::Nmpc<float, 10, 2>;
  static Nmpc nmpc;  // static: the solver's memory stays off the test's stack
  Nmpc::Settings s = Nmpc::default_settings(core::CostLayout::kFullState);
  s.horizon = 10;
  s.ts_s = 0.02f;
  NMPCM_ASSERT_TRUE(nmpc.configure(s));
  const core::QuadModel<double> plant;
  double x[core::kStateSize] = {};
  x[core::kZ] = 0.15;
  const float target[3] = {0.0f, 0.0f, 1.0f};
  float y[Nmpc::kMaxNy] = {};
  float yN[Nmpc::kMaxNyN] = {};
  int not_optimal = 0;
  bool in_bounds = true;
  for (int k = 0; k < 250; ++k) {
    float x0[core::kStateSize];
    for (int i = 0; i < core::kStateSize; ++i) x0[i] = static_cast<float>(x[i]);
    core::full_state_reference(x0, target, 0.0f, nmpc.model().hover_thrust_N(),
                               core::full_state_guidance_defaults<float>(), false,
                               static_cast<const float*>(nullptr), y, yN);
    nmpc.set_reference_constant(y, yN);
    float u[core::kInputSize];
    if (nmpc.feedback(x0, u) != core::SolverStatus::kOptimal) ++not_optimal;
    nmpc.prepare();
    in_bounds = in_bounds && u[0] >= 17.5f && u[0] <= 25.0f;
    for (int i = 1; i < 4; ++i) in_bounds = in_bounds && std::fabs(u[i]) <= 0.1f;
    const double ud[4] = {static_cast<double>(u[0]), static_cast<double>(u[1]),
                          static_cast<double>(u[2]), static_cast<double>(u[3])};
    double xn[core::kStateSize];
    core::Rk4<core::QuadModel<double>, 4>::integrate(plant, x, ud, 0.02, xn);
    for (int i = 0; i < core::kStateSize; ++i) x[i] = xn[i];
  }
  double err = 0.0;
  for (int i = 0; i < 3; ++i) {
    const double d = x[i] - static_cast<double>(target[i]);
    err += d * d;
  }
  NMPCM_EXPECT_NEAR(std::sqrt(err), 0.0, 0.1);
  NMPCM_EXPECT_EQ(not_optimal, 0);
  NMPCM_EXPECT_TRUE(in_bounds);
}
