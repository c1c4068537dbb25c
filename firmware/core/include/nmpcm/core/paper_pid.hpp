// The paper's own cascaded PID, as its authors' repository runs it (aralab-unr/NMPCM,
// nmpcpidquad/src/cascadedpid.cpp; gains in issue 15): the gain set the paper's Table II
// compares NMPCM with, written here from its structure (not its code) against this
// project's model and conventions. Selectable beside CascadedPid's tuned gains (the App's
// Config.pid_gains, the rig's --pid-gains): as `pid` and as the reference source of
// `nmpc-pid`.
//
// Structure (every derivative is the difference quotient of the loop's own error, as there):
//   altitude  U1 = PID(z_ref - z) + 20.678 N, clamped to [17.5, 25] N (no tilt compensation)
//   yaw       U4 = PID(yaw error on the circle), clamped to +-0.05 N m
//   x, y      PD on the world position errors -> pitch/roll references (rotated by yaw as
//             the model's small-angle inversion), clamped to +-0.1 rad
//   attitude  roll/pitch rate references 1.25 (angle_ref - angle), clamped to +-0.3 rad/s;
//             PID on the rate errors -> U2, U3, clamped to +-0.1 N m
// Integrals are clamped (altitude and yaw +-0.075, rates +-0.05). The paper's loop starts
// with zero previous errors, so its first derivative sees the whole error (one tick at the
// thrust bound on the paper step), as there. Attitude mode: the roll/pitch references are
// given. No feed-forward: it is the paper's controller as published. No heap, any scalar.
#pragma once

#include <cmath>

#include "nmpcm/core/quad_params.hpp"
#include "nmpcm/core/ref_point.hpp"

namespace nmpcm::core {

template <typename T>
class PaperPid {
 public:
  struct Gains {
    T kp_z, ki_z, kd_z;           // [N/m, N/(m s), N s/m]
    T u1_offset_N;                // [N] added to the altitude PID
    T kp_yaw, ki_yaw, kd_yaw;     // [N m/rad, ...]
    T u4_limit_Nm;                // [N m]
    T kp_xy, kd_xy;               // [rad/m, rad s/m]
    T tilt_limit_rad;             // [rad]
    T k_angle_per_s;              // [1/s] angle error -> rate reference
    T rate_limit_radps;           // [rad/s]
    T kp_rate, ki_rate, kd_rate;  // [N m s/rad, N m/rad, N m s^2/rad]
    T int_limit_z_yaw;            // [m s], [rad s]
    T int_limit_rate;             // [rad]
    T u1_min_N, u1_max_N, torque_max_Nm;
  };

  /// What one update produced (CascadedPid's form): U1..U4 and the attitude references.
  struct Output {
    T u[kInputSize];
    T phi_ref_rad;
    T theta_ref_rad;
  };

  /// The paper's gains (issue 15, from its repository).
  static Gains paper_gains() {
    Gains g{};
    g.kp_z = T(8.0);
    g.ki_z = T(0.0);
    g.kd_z = T(5.75);
    g.u1_offset_N = T(20.678);
    g.kp_yaw = T(3.25);
    g.ki_yaw = T(0.5);
    g.kd_yaw = T(1.75);
    g.u4_limit_Nm = T(0.05);
    g.kp_xy = T(0.05);
    g.kd_xy = T(0.25);
    g.tilt_limit_rad = T(0.1);
    g.k_angle_per_s = T(1.25);
    g.rate_limit_radps = T(0.3);
    g.kp_rate = T(0.75);
    g.ki_rate = T(0.05);
    g.kd_rate = T(0.05);
    g.int_limit_z_yaw = T(0.075);
    g.int_limit_rate = T(0.05);
    g.u1_min_N = T(17.5);
    g.u1_max_N = T(25.0);
    g.torque_max_Nm = T(0.1);
    return g;
  }

  PaperPid() : g_(paper_gains()) {}

  void reset() {
    for (int i = 0; i < kLoops; ++i) prev_[i] = int_[i] = T(0);
  }

  /// One reference sample (position or attitude mode; smooth ignored: no feed-forward).
  Output update(const T x[kStateSize], const RefPoint<T>& r, T dt_s) {
    const T dt = std::isfinite(dt_s) && dt_s > T(0) ? dt_s : T(0);
    Output out{};
    const T e_yaw = wrap(r.yaw - x[kPsi]);
    out.u[kU1] =
        clamp(pid(kZLoop, r.pos_W[2] - x[kZ], g_.kp_z, g_.ki_z, g_.kd_z, g_.int_limit_z_yaw, dt) +
                  g_.u1_offset_N,
              g_.u1_min_N, g_.u1_max_N);
    out.u[kU4] =
        clamp(pid(kYawLoop, e_yaw, g_.kp_yaw, g_.ki_yaw, g_.kd_yaw, g_.int_limit_z_yaw, dt),
              -g_.u4_limit_Nm, g_.u4_limit_Nm);
    T phi_ref = r.att[0], theta_ref = r.att[1];
    if (!r.attitude) {
      const T pitch_w = pid(kXLoop, r.pos_W[0] - x[kX], g_.kp_xy, T(0), g_.kd_xy, T(0), dt);
      const T roll_w = -pid(kYLoop, r.pos_W[1] - x[kY], g_.kp_xy, T(0), g_.kd_xy, T(0), dt);
      const T c = std::cos(x[kPsi]), s = std::sin(x[kPsi]);
      phi_ref = clamp(roll_w * c + pitch_w * s, -g_.tilt_limit_rad, g_.tilt_limit_rad);
      theta_ref = clamp(-roll_w * s + pitch_w * c, -g_.tilt_limit_rad, g_.tilt_limit_rad);
    }
    out.phi_ref_rad = phi_ref;
    out.theta_ref_rad = theta_ref;
    const T rl = g_.rate_limit_radps;
    const T p_ref = clamp(g_.k_angle_per_s * (phi_ref - x[kPhi]), -rl, rl);
    const T q_ref = clamp(g_.k_angle_per_s * (theta_ref - x[kTheta]), -rl, rl);
    const T tm = g_.torque_max_Nm;
    out.u[kU2] = clamp(
        pid(kPLoop, p_ref - x[kPhiDot], g_.kp_rate, g_.ki_rate, g_.kd_rate, g_.int_limit_rate, dt),
        -tm, tm);
    out.u[kU3] = clamp(pid(kQLoop, q_ref - x[kThetaDot], g_.kp_rate, g_.ki_rate, g_.kd_rate,
                           g_.int_limit_rate, dt),
                       -tm, tm);
    bool finite = true;
    for (int i = 0; i < kInputSize; ++i) finite = finite && std::isfinite(out.u[i]);
    if (!finite) {  // a NaN never leaves the controller
      out.u[kU1] = clamp(g_.u1_offset_N, g_.u1_min_N, g_.u1_max_N);
      out.u[kU2] = out.u[kU3] = out.u[kU4] = T(0);
      out.phi_ref_rad = out.theta_ref_rad = T(0);
      reset();
    }
    return out;
  }

 private:
  enum Loop : int { kZLoop, kYawLoop, kXLoop, kYLoop, kPLoop, kQLoop, kLoops };

  static T clamp(T v, T lo, T hi) { return v < lo ? lo : (v > hi ? hi : v); }
  static T wrap(T a) {
    const T pi = T(3.14159265358979323846);
    if (!std::isfinite(a)) return a;
    a = std::fmod(a + pi, T(2) * pi);
    if (a < T(0)) a += T(2) * pi;
    return a - pi;
  }
  // kp e + ki int(e) + kd de/dt of loop i's error e (dt 0: integral and derivative held).
  T pid(int i, T e, T kp, T ki, T kd, T int_limit, T dt) {
    T d = T(0);
    if (dt > T(0)) {
      int_[i] = clamp(int_[i] + e * dt, -int_limit, int_limit);
      d = (e - prev_[i]) / dt;
    }
    prev_[i] = e;
    return kp * e + ki * int_[i] + kd * d;
  }

  Gains g_;
  T prev_[kLoops]{};  // previous errors
  T int_[kLoops]{};   // integrals
};

}  // namespace nmpcm::core
