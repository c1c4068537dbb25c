// Offset-free control's pieces in the core: the model's disturbance acceleration, the
// truth mode's disturbance observer, the thrust-vector inversion, and the PID's feed-forward,
// each on the core's own model as the plant.
#include <gtest/gtest.h>

#include <cmath>

#include "nmpcm/core/disturbance.hpp"
#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/pid.hpp"
#include "nmpcm/core/quad_model.hpp"

namespace nmpcm::core {
namespace dist_test {

constexpr int kNxD = QuadModel<double>::kNx;
constexpr int kNwD = QuadModel<double>::kNw;

TEST(DisturbanceModel, AddsTheAccelerationToTheVelocityRowsOnly) {
  QuadModel<double> m0, md;
  const double d[3] = {0.4, -0.3, 0.2};
  md.set_disturbance_accel(d);
  const double x[12] = {1, 2, 3, 0.1, -0.2, 0.3, 0.5, -0.4, 0.2, 0.3, -0.1, 0.2};
  const double u[4] = {22.0, 0.02, -0.03, 0.01};
  double f0[12], fd[12];
  m0.f(x, u, f0);
  md.f(x, u, fd);
  for (int i = 0; i < 12; ++i) {
    const double expect = (i >= kVx && i <= kVz) ? d[i - kVx] : 0.0;
    EXPECT_NEAR(fd[i] - f0[i], expect, 1e-12) << i;
  }
}

TEST(DisturbanceModel, SensitivitiesUnchangedStatesShiftedByTheConstantAcceleration) {
  // d is constant in x and u: the RK4 sensitivities are the same bits, and the translational
  // states move by d dt^2 / 2 and d dt over one interval.
  QuadModel<double> m0, md;
  const double d[3] = {0.5, 0.25, -0.1};
  md.set_disturbance_accel(d);
  const double x[12] = {0, 0, 1, 0.05, -0.1, 0.2, 1, -1, 0.3, 0.2, 0.1, -0.2};
  const double u[4] = {21.0, 0.05, -0.02, 0.01};
  const double dt = 0.02;
  double x0n[12], xdn[12], AB0[kNxD * kNwD], ABd[kNxD * kNwD];
  Rk4<QuadModel<double>, 5>::integrate_sens(m0, x, u, dt, x0n, AB0);
  Rk4<QuadModel<double>, 5>::integrate_sens(md, x, u, dt, xdn, ABd);
  for (int i = 0; i < kNxD * kNwD; ++i) EXPECT_EQ(AB0[i], ABd[i]) << i;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(xdn[i] - x0n[i], 0.5 * d[i] * dt * dt, 1e-12);
    EXPECT_NEAR(xdn[kVx + i] - x0n[kVx + i], d[i] * dt, 1e-12);
  }
  for (int i = kPhi; i <= kPsi; ++i) EXPECT_EQ(xdn[i], x0n[i]);
}

TEST(DisturbanceModel, ThrustAttitudeInvertsTheTranslationalModel) {
  // The model's acceleration at (phi, theta, psi, U1) gives back the same angles and thrust.
  QuadModel<double> m;
  const double cases[4][4] = {
      {0.1, -0.2, 0.0, 22}, {-0.3, 0.25, 1.2, 24}, {0.0, 0.0, -2.5, 20}, {0.2, 0.3, 3.0, 18}};
  for (const auto& c : cases) {
    double x[12] = {};
    x[kPhi] = c[0];
    x[kTheta] = c[1];
    x[kPsi] = c[2];
    const double u[4] = {c[3], 0, 0, 0};
    double f[12];
    m.f(x, u, f);
    double phi = 0, theta = 0, u1 = 0;
    thrust_attitude(f + kVx, 9.8, 2.11, c[2], &phi, &theta, &u1);
    EXPECT_NEAR(phi, c[0], 1e-12);
    EXPECT_NEAR(theta, c[1], 1e-12);
    EXPECT_NEAR(u1, c[3], 1e-12);
  }
}

// Hover at the origin of a plant pushed by the constant force m d, the PID on the true state
// with (ff = true) or without the observer's estimate as feed-forward; returns the final
// position error [m] after duration_s and the observer's estimate.
double pid_hover_in_force(const double d[3], bool ff, double duration_s, double d_hat[3]) {
  QuadModel<double> plant;
  plant.set_disturbance_accel(d);
  CascadedPid<double> pid;
  DisturbanceObserver<double> obs;
  double x[12] = {};
  x[kZ] = 1.0;
  const double ref[3] = {0, 0, 1};
  const double ts = 0.02;
  double u[4] = {plant.hover_thrust_N(), 0, 0, 0};
  bool first = true;
  for (int k = 0; k < int(duration_s / ts); ++k) {
    obs.update(x, first ? 0.0 : ts, u[0], 2.11, 9.8);
    first = false;
    if (ff) pid.set_disturbance_accel(obs.accel());
    const auto out = pid.update_position(x, ref, 0.0, ts);
    for (int i = 0; i < 4; ++i) u[i] = out.u[i];
    double xn[12];
    Rk4<QuadModel<double>, 5>::integrate(plant, x, u, ts, xn);
    for (int i = 0; i < 12; ++i) x[i] = xn[i];
  }
  for (int i = 0; i < 3; ++i) d_hat[i] = obs.accel()[i];
  return std::sqrt(x[0] * x[0] + x[1] * x[1] + (x[2] - 1) * (x[2] - 1));
}

TEST(DisturbanceObserver, EstimatesAConstantForceAndThePidFeedForwardRemovesTheOffset) {
  const double d[3] = {1.0 / 2.11, -0.5 / 2.11, 0.3 / 2.11};  // (1, -0.5, 0.3) N on 2.11 kg
  double d_hat[3];
  const double err_ff = pid_hover_in_force(d, true, 20.0, d_hat);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(d_hat[i], d[i], 0.01 * 0.474) << i;
  // 2 cm: the figure; what is left decays with the attitude integrator's slow mode
  // (ki_att / kp_att: about 30 s), not with the estimate.
  EXPECT_LT(err_ff, 0.02);
  // Without the feed-forward the PID (no horizontal integrator) keeps the offset d / kp_xy.
  const double err_plain = pid_hover_in_force(d, false, 20.0, d_hat);
  EXPECT_GT(err_plain, 1.0);
}

TEST(DisturbanceObserver, HeldOnTheGroundAtLowThrustAndOnBadSamplesBoundedAlways) {
  DisturbanceObserver<double> obs;
  double x[12] = {};
  x[kZ] = 1.0;
  EXPECT_FALSE(obs.update(x, 0.0, 20.0, 2.11, 9.8));  // first sample: nothing to difference
  x[kVx] = 0.1;                                       // 5 m/s^2 of unexplained acceleration
  EXPECT_TRUE(obs.update(x, 0.02, 2.11 * 9.8, 2.11, 9.8));
  const double held = obs.accel()[0];
  EXPECT_GT(held, 0.0);
  // On the ground (z below 5 cm): held.
  double g[12] = {};
  g[kZ] = 0.01;
  g[kVx] = 1.0;
  EXPECT_FALSE(obs.update(g, 0.02, 2.11 * 9.8, 2.11, 9.8));
  EXPECT_EQ(obs.accel()[0], held);
  // Thrust off: held.
  x[kVx] = 2.0;
  EXPECT_FALSE(obs.update(x, 0.02, 0.0, 2.11, 9.8));
  EXPECT_FALSE(obs.update(x, 0.02, 0.0, 2.11, 9.8));
  EXPECT_EQ(obs.accel()[0], held);
  // Non-finite sample: held, the last sample kept.
  x[kVx] = NAN;
  EXPECT_FALSE(obs.update(x, 0.02, 20.0, 2.11, 9.8));
  EXPECT_EQ(obs.accel()[0], held);
  // A velocity jump of 100 m/s^2 for many samples: clamped at the limit (5 m/s^2).
  double v = 2.0;
  for (int k = 0; k < 100; ++k) {
    v += 2.0;
    x[kVx] = std::fmod(v, 40.0);
    obs.update(x, 0.02, 2.11 * 9.8, 2.11, 9.8);
    EXPECT_LE(std::fabs(obs.accel()[0]), 5.0);
  }
}

}  // namespace dist_test
}  // namespace nmpcm::core
