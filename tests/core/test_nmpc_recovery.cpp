// Stability far from the references: the full-state NMPC as the App flies it (float, N = 10,
// shooting interval kFullStateIntervalPeriods control periods: a 1 s horizon; the truth mode's
// disturbance observer and offset-free references) recovers from a 0.4 rad tilt, 3 m off and
// 2 m/s the wrong way, alone and combined, on the nominal plant and on +-15 % mass and inertia
// (the core's model as the plant). The same controller with the 0.2 s horizon (shooting
// interval = control period) does not: the measurement behind the horizon choice
// (docs/controller.md, "Horizon and terminal cost").
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "nmpc_test_util.hpp"
#include "nmpcm/core/disturbance.hpp"
#include "nmpcm/core/full_state_reference.hpp"

namespace nmpcm::core::test {
namespace {

struct RecoveryResult {
  double final_err_m = 0;   // |p - p_set| at the end
  double max_tilt_rad = 0;  // largest |phi|, |theta| in the last 5 s
  int failures = 0;         // infeasible / NaN steps
};

// duration_s of closed loop toward (0, 0, 2) from x0 on a plant with scaled mass / inertia.
RecoveryResult recover(const double x0[12], double mass_scale, double inertia_scale,
                       int interval_periods, double duration_s = 10.0) {
  constexpr double kPeriod = 0.02;
  Nmpc10<float> nmpc;
  auto s = Nmpc10<float>::default_settings(CostLayout::kFullState);
  s.ts_s = float(kPeriod * interval_periods);
  EXPECT_TRUE(nmpc.configure(s));
  QuadModel<double> plant;
  auto p = plant.params();
  p.mass_kg *= mass_scale;
  p.ixx_kgm2 *= inertia_scale;
  p.iyy_kgm2 *= inertia_scale;
  p.izz_kgm2 *= inertia_scale;
  EXPECT_TRUE(plant.set_params(p));
  DisturbanceObserver<float> obs;
  const float mass = nmpc.model().params().mass_kg;
  const float set[3] = {0.0f, 0.0f, 2.0f};
  double x[12];
  std::copy(x0, x0 + 12, x);
  float xf[12];
  for (int i = 0; i < 12; ++i) xf[i] = float(x[i]);
  float u[4] = {nmpc.model().hover_thrust_N(), 0, 0, 0};
  nmpc.reset_trajectory(xf, u);
  RecoveryResult r;
  const int steps = int(std::lround(duration_s / kPeriod));
  for (int k = 0; k < steps; ++k) {
    for (int i = 0; i < 12; ++i) xf[i] = float(x[i]);
    obs.update(xf, k == 0 ? 0.0f : float(kPeriod), u[0], mass, 9.8f);
    nmpc.set_disturbance_accel(obs.accel());
    float y[16], yN[12];
    full_state_reference(xf, set, 0.0f, mass * 9.8f, full_state_guidance_defaults<float>(), false,
                         static_cast<const float*>(nullptr), y, yN);
    const float no_accel[3] = {0, 0, 0};
    offset_free_full_state_reference(no_accel, obs.accel(), 9.8f, mass, false, y, yN);
    nmpc.set_reference_constant(y, yN);
    nmpc.prepare();
    const SolverStatus st = nmpc.feedback(xf, u);
    if (st == SolverStatus::kInfeasible || st == SolverStatus::kNanDetected) ++r.failures;
    double ud[4];
    for (int i = 0; i < 4; ++i) ud[i] = double(u[i]);
    double xn[12];
    Rk4<QuadModel<double>, 5>::integrate(plant, x, ud, kPeriod, xn);
    std::copy(xn, xn + 12, x);
    if ((k + 1) * kPeriod > duration_s - 5.0) {
      r.max_tilt_rad = std::max({r.max_tilt_rad, std::fabs(x[kPhi]), std::fabs(x[kTheta])});
    }
    if (!std::isfinite(x[0]) || std::fabs(x[0]) > 1e3) break;
  }
  r.final_err_m = std::sqrt(x[0] * x[0] + x[1] * x[1] + (x[2] - 2) * (x[2] - 2));
  if (!std::isfinite(r.final_err_m)) r.final_err_m = 1e9;
  return r;
}

// The far states: 0.4 rad of roll, 3 m off in x, 2 m/s the wrong way (away from the setpoint),
// and all three combined (with the tilt pushing away too).
constexpr double kTilted[12] = {0, 0, 2, 0.4, 0, 0, 0, 0, 0, 0, 0, 0};
constexpr double kOff[12] = {3, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0};
constexpr double kWrongWay[12] = {0, 0, 2, 0, 0, 0, 2, 0, 0, 0, 0, 0};
constexpr double kCombined[12] = {3, 0, 2, 0.4, 0.4, 0, 2, 0, 0, 0, 0, 0};

TEST(NmpcRecovery, OneSecondHorizonRecoversFromFarStatesNominalAndPlusMinus15Percent) {
  const double* starts[4] = {kTilted, kOff, kWrongWay, kCombined};
  // Mass and inertia scaled together. 20 s: at 1.15 x mass the hover thrust (23.8 N) leaves
  // 1.2 N below the 25 N bound, and the combined start first loses altitude (8 m off at 10 s).
  const double scales[3][2] = {{1.0, 1.0}, {0.85, 0.85}, {1.15, 1.15}};
  for (const auto& sc : scales) {
    for (int i = 0; i < 4; ++i) {
      const RecoveryResult r = recover(starts[i], sc[0], sc[1], kFullStateIntervalPeriods, 20.0);
      EXPECT_EQ(r.failures, 0) << "start " << i << " mass x" << sc[0];
      EXPECT_LT(r.final_err_m, 0.05) << "start " << i << " mass x" << sc[0];
      EXPECT_LT(r.max_tilt_rad, 0.05) << "start " << i << " mass x" << sc[0];
    }
  }
}

TEST(NmpcRecovery, ShortHorizonDivergesFromTheCombinedState) {
  // The 0.2 s horizon (shooting interval = control period) of the same OCP.
  EXPECT_GT(recover(kCombined, 1.0, 1.0, 1).final_err_m, 1.0);
}

}  // namespace
}  // namespace nmpcm::core::test
