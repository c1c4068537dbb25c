// Closed loop of the core's controllers on a moving reference, on the core's own model
// (double RK4 plant): an analytic trajectory is sampled into a RefPoint preview (stage k at
// t + k Ts, as the firmware's preview), and each controller reads it the way the App does
// (firmware/app/src/app.cpp, App::run_controller):
//   kPid      CascadedPid::update on stage 0 (feed-forward when smooth)
//   kNmpcPid  paper layout, references from that PID (constant over the horizon)
//   kNmpcFull full-state layout: per-stage flatness references when smooth
//             (full_state_preview_reference), the guidance law for a raw setpoint.
#pragma once

#include <algorithm>
#include <cmath>
#include <functional>
#include <vector>

#include "nmpcm/core/full_state_reference.hpp"
#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/nmpc.hpp"
#include "nmpcm/core/pid.hpp"
#include "nmpcm/core/quad_model.hpp"
#include "nmpcm/core/ref_point.hpp"

namespace nmpcm::core::test {

inline constexpr double kTrackPi = 3.14159265358979323846;

// A reference as a function of time (double precision, exact derivatives).
using Trajectory = std::function<RefPoint<double>(double t_s)>;

// x = cx + ax sin(w t), y = cy + ay sin(2 w t), z = cz, w = 2 pi / period (the scenario
// type "figure8" of sim/scenario.cpp), yaw fixed.
inline Trajectory figure_eight(double ax, double ay, double z, double period_s, double yaw) {
  return [=](double t) {
    const double w = 2 * kTrackPi / period_s;
    RefPoint<double> r{};
    r.pos_W[0] = ax * std::sin(w * t);
    r.pos_W[1] = ay * std::sin(2 * w * t);
    r.pos_W[2] = z;
    r.vel_W[0] = ax * w * std::cos(w * t);
    r.vel_W[1] = 2 * ay * w * std::cos(2 * w * t);
    r.acc_W[0] = -ax * w * w * std::sin(w * t);
    r.acc_W[1] = -4 * ay * w * w * std::sin(2 * w * t);
    r.yaw = yaw;
    r.smooth = true;
    return r;
  };
}

// A climbing helix around the z axis from (radius, 0, z0): x = r cos(w t), y = r sin(w t),
// z = z0 + climb t, and a yaw turn yaw0 -> yaw1 over turn_s (half-cosine, rate zero at both
// ends) (the scenario type "helix" of sim/scenario.cpp).
inline Trajectory helix(double radius, double period_s, double z0, double climb_mps, double yaw0,
                        double yaw1, double turn_s) {
  return [=](double t) {
    const double w = 2 * kTrackPi / period_s;
    RefPoint<double> r{};
    r.pos_W[0] = radius * std::cos(w * t);
    r.pos_W[1] = radius * std::sin(w * t);
    r.pos_W[2] = z0 + climb_mps * t;
    r.vel_W[0] = -radius * w * std::sin(w * t);
    r.vel_W[1] = radius * w * std::cos(w * t);
    r.vel_W[2] = climb_mps;
    r.acc_W[0] = -radius * w * w * std::cos(w * t);
    r.acc_W[1] = -radius * w * w * std::sin(w * t);
    const double s = std::min(std::max(t / turn_s, 0.0), 1.0);
    r.yaw = yaw0 + (yaw1 - yaw0) * 0.5 * (1 - std::cos(kTrackPi * s));
    r.yaw_rate =
        s > 0 && s < 1 ? (yaw1 - yaw0) * 0.5 * kTrackPi / turn_s * std::sin(kTrackPi * s) : 0;
    r.smooth = true;
    return r;
  };
}

// A raw setpoint at p with yaw steps: yaws[i] from times[i] on (not smooth).
inline Trajectory yaw_steps(const double p[3], std::vector<double> times,
                            std::vector<double> yaws) {
  const double q[3] = {p[0], p[1], p[2]};
  return [=](double t) {
    double yaw = yaws.front();
    for (size_t i = 0; i < times.size(); ++i)
      if (t >= times[i]) yaw = yaws[i];
    return setpoint_ref(q, yaw, false, static_cast<const double*>(nullptr));
  };
}

enum class Kind { kPid, kNmpcPid, kNmpcFull };

struct TrackResult {
  double rmse_m = 0;  // position error norm over the scoring window
  double max_m = 0;
  double yaw_rmse_rad = 0;  // yaw error on the circle over the scoring window
  double yaw_final_rad = 0;
  double max_input_violation = 0;
  int failures = 0;
  std::vector<double> yaw_rad;  // the plant's yaw (continuous), every tick
  std::vector<double> t_s;
};

template <typename T>
RefPoint<T> cast_ref(const RefPoint<double>& r) {
  RefPoint<T> o{};
  for (int i = 0; i < 3; ++i) {
    o.pos_W[i] = T(r.pos_W[i]);
    o.vel_W[i] = T(r.vel_W[i]);
    o.acc_W[i] = T(r.acc_W[i]);
  }
  o.yaw = T(r.yaw);
  o.yaw_rate = T(r.yaw_rate);
  o.att[0] = T(r.att[0]);
  o.att[1] = T(r.att[1]);
  o.smooth = r.smooth;
  o.attitude = r.attitude;
  return o;
}

// duration_s of closed loop from x0 (12), scored from score_from_s on. pid_gains: the PID's
// (default: its tuned set).
template <int N = 10>
TrackResult track(
    Kind kind, const Trajectory& ref, const double x0[12], double duration_s, double score_from_s,
    const typename CascadedPid<float>::Gains& pid_gains = CascadedPid<float>::default_gains()) {
  using C = Nmpc<float, N, 5>;
  static C c;  // static: the workspace is large for the stack
  const CostLayout layout = kind == Kind::kNmpcPid ? CostLayout::kPaper : CostLayout::kFullState;
  auto s = C::default_settings(layout);
  s.horizon = N;
  c.configure(s);
  const float ts = s.ts_s;
  using Plant = Rk4<QuadModel<double>, 5>;
  const QuadModel<double> plant;
  CascadedPid<float> pid(pid_gains);
  float lo[4], hi[4];
  c.model().input_bounds(lo, hi);
  double x[12];
  std::copy(x0, x0 + 12, x);
  {
    float xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = float(x[i]);
    const float u0[4] = {c.model().hover_thrust_N(), 0, 0, 0};
    c.reset_trajectory(xt, u0);
  }
  TrackResult r;
  double se = 0, sy = 0;
  int scored = 0;
  const int steps = int(std::lround(duration_s / double(ts)));
  RefPoint<float> preview[N + 1];
  for (int k = 0; k < steps; ++k) {
    const double t = k * double(ts);
    for (int j = 0; j <= N; ++j) preview[j] = cast_ref<float>(ref(t + j * double(ts)));
    float xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = float(x[i]);
    const RefPoint<float>& r0 = preview[0];
    const auto p = pid.update(xt, r0, ts);
    float u[4] = {p.u[0], p.u[1], p.u[2], p.u[3]};
    if (kind != Kind::kPid) {
      const float psi_ref = yaw_near(xt[kPsi], r0.yaw);
      if (kind == Kind::kNmpcPid) {
        // As the App: yaw from the PID's braking profile.
        const float y[8] = {r0.pos_W[2], p.phi_ref_rad, p.theta_ref_rad, p.psi_ref_rad,
                            p.u[0],      p.u[1],        p.u[2],          p.u[3]};
        const float yN[4] = {y[0], y[1], y[2], y[3]};
        c.set_reference_constant(y, yN);
      } else if (r0.smooth) {
        full_state_preview_reference(xt, preview, N, ts, c.model().params().mass_kg,
                                     c.model().params().gravity_mps2,
                                     full_state_guidance_defaults<float>(),
                                     [&](int j, const float* yj) { c.set_reference(j, yj); });
      } else {
        float y[16], yN[12];
        full_state_reference(xt, r0.pos_W, psi_ref, c.model().hover_thrust_N(),
                             full_state_guidance_defaults<float>(), false,
                             static_cast<const float*>(nullptr), y, yN);
        c.set_reference_constant(y, yN);
      }
      c.prepare();
      const SolverStatus st = c.feedback(xt, u);
      if (st == SolverStatus::kInfeasible || st == SolverStatus::kNanDetected) ++r.failures;
    }
    double ud[4];
    for (int i = 0; i < 4; ++i) {
      ud[i] = double(u[i]);
      r.max_input_violation =
          std::max({r.max_input_violation, double(lo[i]) - ud[i], ud[i] - double(hi[i])});
    }
    double xn[12];
    Plant::integrate(plant, x, ud, double(ts), xn);
    std::copy(xn, xn + 12, x);
    const double tn = t + double(ts);
    const RefPoint<double> rn = ref(tn);
    double e = 0;
    for (int i = 0; i < 3; ++i) e += (x[i] - rn.pos_W[i]) * (x[i] - rn.pos_W[i]);
    e = std::sqrt(e);
    const double ey = wrap_angle(x[kPsi] - rn.yaw);
    r.t_s.push_back(tn);
    r.yaw_rad.push_back(x[kPsi]);
    r.yaw_final_rad = ey;
    if (tn >= score_from_s) {
      se += e * e;
      sy += ey * ey;
      ++scored;
      r.max_m = std::max(r.max_m, e);
    }
  }
  r.rmse_m = scored ? std::sqrt(se / scored) : 0;
  r.yaw_rmse_rad = scored ? std::sqrt(sy / scored) : 0;
  return r;
}

}  // namespace nmpcm::core::test
