// Cascaded PID for the paper's quadrotor (DESIGN.md), usable alone and as the
// reference source of the NMPC-PID layout.
//
// Structure (the paper's):
//   altitude:  z error -> vertical acceleration (PID, derivative on measured vz)
//              -> U1 = m (g + a_z) / (cos phi cos theta)  (hover feed-forward + tilt compensation)
//   position:  x/y error -> world acceleration (PID, derivative on measured velocity)
//              -> rotated by yaw into roll/pitch references (small-angle inversion of the
//              model's translational equations), clamped to max_tilt_rad
//   attitude:  roll/pitch error -> angular acceleration (PID, derivative on measured rates)
//              -> torque = inertia * acceleration (+ gyroscopic feed-forward cancelled)
//   yaw:       wrapped yaw error -> yaw torque, same form.
// A smooth reference (RefPoint::smooth) adds feed-forward: the reference velocity in every
// derivative term (kd (v_ref - v)), the reference acceleration to the commanded one (x, y
// and z), and the reference yaw rate in the yaw loop's derivative term. A raw setpoint runs
// the loops exactly as above.
// Every output is clamped to the NMPC's input bounds (U1 in [17.5, 25] N, |U2..U4| <= 0.1 N m).
// Anti-windup: an integrator only integrates while its loop's output is not saturated in
// the direction the error pushes (conditional integration), and is clamped to a limit.
// No heap, no exceptions; all state in the object.
#pragma once

#include <cmath>

#include "nmpcm/core/quad_params.hpp"
#include "nmpcm/core/ref_point.hpp"

namespace nmpcm::core {

/// Cascaded position/altitude/attitude PID; scalar type T (float on the MCU).
template <typename T>
class CascadedPid {
 public:
  /// Gains and limits. Loop gains are in acceleration units (m/s^2 per m, rad/s^2 per rad),
  /// so they do not change with mass or inertia; the model parameters convert to U.
  struct Gains {
    // Altitude loop: a_z = kp_z e_z + ki_z int(e_z) - kd_z vz.
    T kp_z;         // [1/s^2]
    T ki_z;         // [1/s^3]
    T kd_z;         // [1/s]
    T z_int_limit;  // [m s] clamp of the integral
    // Horizontal position loop, world frame.
    T kp_xy;              // [1/s^2]
    T ki_xy;              // [1/s^3]
    T kd_xy;              // [1/s]
    T xy_int_limit;       // [m s]
    T max_accel_xy;       // [m/s^2] clamp of the commanded horizontal acceleration
    T max_tilt_rad;       // [rad] clamp of the roll/pitch references of the feedback (per axis)
    T max_traj_tilt_rad;  // [rad] clamp of the total tilt with a reference's acceleration fed
                          // forward (norm of roll and pitch)
    // Roll/pitch loop.
    T kp_att;         // [1/s^2]
    T ki_att;         // [1/s^3]
    T kd_att;         // [1/s]
    T att_int_limit;  // [rad s]
    // Yaw loop.
    T kp_yaw;         // [1/s^2]
    T ki_yaw;         // [1/s^3]
    T kd_yaw;         // [1/s]
    T yaw_int_limit;  // [rad s]
    // Braking limit of the yaw loop [rad/s^2]: beyond the linear zone the yaw error the loop
    // acts on is reduced so the rate it settles at, kp_yaw / kd_yaw |e|, stays on the
    // braking profile sqrt(2 a |e|) (the torque bound allows 0.1 N m / izz = 0.95 rad/s^2;
    // 0.35 leaves the NMPC-PID, which tracks this loop's yaw reference, room: 3 rad steps
    // settle in 3.5-3.9 s with 1 % overshoot, TrajectoryTracking tests); <= 0: none.
    T yaw_a_brake_radps2;
    // Model and bounds (QuadParams by default; mass may be reconfigured at run time).
    T mass_kg;
    T gravity_mps2;
    T ixx_kgm2, iyy_kgm2, izz_kgm2;
    T u1_min_N, u1_max_N;
    T torque_max_Nm;
  };

  /// What one update produced: U1..U4 (clamped) and the attitude references used.
  struct Output {
    T u[kInputSize];  // [N, N m, N m, N m]
    T phi_ref_rad;    // roll reference the attitude loop tracked
    T theta_ref_rad;  // pitch reference the attitude loop tracked
    T psi_ref_rad;    // yaw reference the yaw loop tracked: the yaw plus its braked error
  };

  /// Gains tuned on the paper's step (0, 0, 0.15) -> (5, 5, 5) m on the paper's model
  /// (tests/core/test_pid.cpp checks settling, overshoot and that it does not oscillate).
  static Gains default_gains(const QuadParams& p = QuadParams{}) {
    Gains g{};
    g.kp_z = T(1.2);
    g.ki_z = T(0.15);
    g.kd_z = T(1.8);
    g.z_int_limit = T(2.0);
    g.kp_xy = T(0.30);
    g.ki_xy = T(0.0);
    g.kd_xy = T(0.85);
    g.xy_int_limit = T(2.0);
    g.max_accel_xy = T(2.5);
    g.max_tilt_rad = T(0.3);
    g.max_traj_tilt_rad = T(0.5);  // U1 = m g / cos(0.5) = 23.6 N, inside the 25 N bound
    g.kp_att = T(16.0);
    g.ki_att = T(0.5);
    g.kd_att = T(6.0);
    g.att_int_limit = T(0.2);
    g.kp_yaw = T(4.0);
    g.ki_yaw = T(0.1);
    g.kd_yaw = T(3.0);
    g.yaw_int_limit = T(0.2);
    g.yaw_a_brake_radps2 = T(0.35);
    g.mass_kg = static_cast<T>(p.mass_kg);
    g.gravity_mps2 = static_cast<T>(p.gravity_mps2);
    g.ixx_kgm2 = static_cast<T>(p.ixx_kgm2);
    g.iyy_kgm2 = static_cast<T>(p.iyy_kgm2);
    g.izz_kgm2 = static_cast<T>(p.izz_kgm2);
    g.u1_min_N = static_cast<T>(p.u1_min_N);
    g.u1_max_N = static_cast<T>(p.u1_max_N);
    g.torque_max_Nm = static_cast<T>(p.torque_max_Nm);
    return g;
  }

  /// Default gains for the paper's parameters.
  CascadedPid() : gains_(default_gains()) {}
  /// Given gains.
  explicit CascadedPid(const Gains& gains) : gains_(gains) {}

  /// Replaces the gains (integrators kept; call reset() to clear them).
  void set_gains(const Gains& gains) { gains_ = gains; }
  /// Current gains.
  const Gains& gains() const { return gains_; }

  /// Offset-free feed-forward: the estimated external acceleration [m/s^2, world] (disturbance
  /// force / mass) the loops cancel: subtracted from the commanded world acceleration (after
  /// the position loop's clamp, before the tilt clamp) and from the altitude loop's. Kept by
  /// reset(); zero by default.
  void set_disturbance_accel(const T accel_W_mps2[3]) {
    for (int i = 0; i < 3; ++i) disturbance_accel_W_[i] = accel_W_mps2[i];
  }

  /// Clears every integrator.
  void reset() {
    int_z_ = T(0);
    int_x_ = T(0);
    int_y_ = T(0);
    int_phi_ = T(0);
    int_theta_ = T(0);
    int_psi_ = T(0);
    prev_acc_n_ = 0;
  }

  /// Position mode: x[12] state, pos_ref_W_m[3] setpoint, yaw_ref_rad, dt_s since the
  /// last update (<= 0 or non-finite: integrators frozen).
  Output update_position(const T x[kStateSize], const T pos_ref_W_m[3], T yaw_ref_rad, T dt_s) {
    return position_loop(x, pos_ref_W_m, yaw_ref_rad, nullptr, dt_s);
  }

  /// Attitude mode: altitude setpoint z_ref_m, roll/pitch/yaw references [rad].
  Output update_attitude(const T x[kStateSize], T z_ref_m, T roll_ref_rad, T pitch_ref_rad,
                         T yaw_ref_rad, T dt_s) {
    tilt_clamped_ = false;
    return attitude_loop(x, z_ref_m, roll_ref_rad, pitch_ref_rad, yaw_ref_rad, nullptr, dt_s);
  }

  /// One reference sample: attitude or position mode as r says; r.smooth adds the
  /// feed-forward of velocity, acceleration and yaw rate.
  Output update(const T x[kStateSize], const RefPoint<T>& r, T dt_s) {
    const RefPoint<T>* ff = r.smooth ? &r : nullptr;
    if (r.attitude) {
      tilt_clamped_ = false;
      return attitude_loop(x, r.pos_W[2], r.att[0], r.att[1], r.yaw, ff, dt_s);
    }
    return position_loop(x, r.pos_W, r.yaw, ff, dt_s);
  }

  /// Whether the last update's roll/pitch references sat at a tilt clamp (position mode).
  bool tilt_clamped() const { return tilt_clamped_; }

  /// Wraps an angle to [-pi, pi].
  static T wrap_pi(T a) {
    const T pi = T(3.14159265358979323846);
    if (!std::isfinite(a)) return a;
    a = std::fmod(a + pi, T(2) * pi);
    if (a < T(0)) a += T(2) * pi;
    return a - pi;
  }

 private:
  Output position_loop(const T x[kStateSize], const T pos_ref_W_m[3], T yaw_ref_rad,
                       const RefPoint<T>* ff, T dt_s) {
    const Gains& g = gains_;
    const T dt = valid_dt(dt_s);
    // Horizontal: world acceleration request.
    const T ex = pos_ref_W_m[0] - x[kX];
    const T ey = pos_ref_W_m[1] - x[kY];
    T ax, ay;
    if (ff == nullptr) {
      ax = g.kp_xy * ex + g.ki_xy * int_x_ - g.kd_xy * x[kVx];
      ay = g.kp_xy * ey + g.ki_xy * int_y_ - g.kd_xy * x[kVy];
    } else {
      ax = g.kp_xy * ex + g.ki_xy * int_x_ + g.kd_xy * (ff->vel_W[0] - x[kVx]);
      ay = g.kp_xy * ey + g.ki_xy * int_y_ + g.kd_xy * (ff->vel_W[1] - x[kVy]);
    }
    const bool sat_x = std::fabs(ax) > g.max_accel_xy;
    const bool sat_y = std::fabs(ay) > g.max_accel_xy;
    ax = clamp(ax, -g.max_accel_xy, g.max_accel_xy);
    ay = clamp(ay, -g.max_accel_xy, g.max_accel_xy);
    integrate(&int_x_, ex, dt, sat_x && (ex * ax > T(0)), g.xy_int_limit);
    integrate(&int_y_, ey, dt, sat_y && (ey * ay > T(0)), g.xy_int_limit);
    ax -= disturbance_accel_W_[0];
    ay -= disturbance_accel_W_[1];
    // Small-angle inversion of m xdd = (s_psi s_phi + c_psi s_theta c_phi) U1 and
    // m ydd = (s_psi s_theta c_phi - c_psi s_phi) U1 with U1 ~ m g.
    const T cpsi = std::cos(x[kPsi]);
    const T spsi = std::sin(x[kPsi]);
    T theta_ref = clamp((cpsi * ax + spsi * ay) / g.gravity_mps2, -g.max_tilt_rad, g.max_tilt_rad);
    T phi_ref = clamp((spsi * ax - cpsi * ay) / g.gravity_mps2, -g.max_tilt_rad, g.max_tilt_rad);
    tilt_clamped_ = std::fabs(theta_ref) >= g.max_tilt_rad || std::fabs(phi_ref) >= g.max_tilt_rad;
    if (ff != nullptr) {
      // The reference's own acceleration, added after both clamps: a trajectory that needs
      // more than the feedback's clamps is flown by its feed-forward (up to max_traj_tilt_rad
      // of total tilt, the direction kept) instead of being cut to them and left behind.
      theta_ref += (cpsi * ff->acc_W[0] + spsi * ff->acc_W[1]) / g.gravity_mps2;
      phi_ref += (spsi * ff->acc_W[0] - cpsi * ff->acc_W[1]) / g.gravity_mps2;
      const T tilt2 = theta_ref * theta_ref + phi_ref * phi_ref;
      if (tilt2 > g.max_traj_tilt_rad * g.max_traj_tilt_rad) {
        const T k = g.max_traj_tilt_rad / std::sqrt(tilt2);
        theta_ref *= k;
        phi_ref *= k;
        tilt_clamped_ = true;
      }
      // The reference's jerk (its acceleration differenced over the ticks) gives the roll and
      // pitch references' rates, fed forward in the attitude loop: without them the attitude
      // loop's lag leaves an acceleration error the slow position loop cannot take out.
      // The jerk differenced once more (snap) gives their angular accelerations.
      T j[2] = {T(0), T(0)}, sn[2] = {T(0), T(0)};
      if (prev_acc_n_ > 0 && dt > T(0)) {
        for (int i = 0; i < 2; ++i) j[i] = (ff->acc_W[i] - prev_acc_[i]) / dt;
        if (prev_acc_n_ > 1)
          for (int i = 0; i < 2; ++i) sn[i] = (j[i] - prev_jerk_[i]) / dt;
      }
      for (int i = 0; i < 2; ++i) {
        prev_acc_[i] = ff->acc_W[i];
        prev_jerk_[i] = j[i];
      }
      prev_acc_n_ = prev_acc_n_ < 2 ? prev_acc_n_ + 1 : 2;
      // The references are the acceleration rotated by the yaw: while the yaw turns, that
      // rotation moves them too (psi' times the acceleration rotated by 90 deg). Without it
      // the attitude loop trailed them through a yaw turn (a circle turning yaw by pi: pid
      // 0.35 m RMSE, 4.5 cm without the turn).
      const T psid = ff->yaw_rate;
      const T a0 = ff->acc_W[0], a1 = ff->acc_W[1];
      rate_ff_[0] = (spsi * j[0] - cpsi * j[1] + psid * (cpsi * a0 + spsi * a1)) / g.gravity_mps2;
      rate_ff_[1] = (cpsi * j[0] + spsi * j[1] + psid * (cpsi * a1 - spsi * a0)) / g.gravity_mps2;
      ang_acc_ff_[0] = (spsi * sn[0] - cpsi * sn[1]) / g.gravity_mps2;
      ang_acc_ff_[1] = (cpsi * sn[0] + spsi * sn[1]) / g.gravity_mps2;
    }
    return attitude_loop(x, pos_ref_W_m[2], phi_ref, theta_ref, yaw_ref_rad, ff, dt_s);
  }

  Output attitude_loop(const T x[kStateSize], T z_ref_m, T roll_ref_rad, T pitch_ref_rad,
                       T yaw_ref_rad, const RefPoint<T>* ff, T dt_s) {
    const Gains& g = gains_;
    const T dt = valid_dt(dt_s);
    Output out{};
    out.phi_ref_rad = roll_ref_rad;
    out.theta_ref_rad = pitch_ref_rad;

    // Altitude -> thrust with hover feed-forward and tilt compensation.
    const T ez = z_ref_m - x[kZ];
    const T az = (ff == nullptr ? g.kp_z * ez + g.ki_z * int_z_ - g.kd_z * x[kVz]
                                : g.kp_z * ez + g.ki_z * int_z_ + g.kd_z * (ff->vel_W[2] - x[kVz]) +
                                      ff->acc_W[2]) -
                 disturbance_accel_W_[2];
    T tilt = std::cos(x[kPhi]) * std::cos(x[kTheta]);
    tilt = clamp(tilt, T(0.5), T(1));  // beyond 60 deg of tilt thrust cannot hold altitude
    const T u1_raw = g.mass_kg * (g.gravity_mps2 + az) / tilt;
    out.u[kU1] = clamp(u1_raw, g.u1_min_N, g.u1_max_N);
    integrate(&int_z_, ez, dt, saturated_along(u1_raw, g.u1_min_N, g.u1_max_N, ez), g.z_int_limit);

    // Attitude -> torques. Gyroscopic coupling of the model is cancelled so each axis
    // is a double integrator.
    const T phid = x[kPhiDot], thetad = x[kThetaDot], psid = x[kPsiDot];
    const T e_phi = roll_ref_rad - x[kPhi];
    const T e_theta = pitch_ref_rad - x[kTheta];
    const T e_psi = braked_yaw_error(wrap_pi(yaw_ref_rad - x[kPsi]));
    out.psi_ref_rad = x[kPsi] + e_psi;
    // Roll/pitch reference rates: fed forward only along a smooth position reference.
    const bool rff = ff != nullptr && !ff->attitude;
    const T u2_raw = rff ? g.ixx_kgm2 * (g.kp_att * e_phi + g.ki_att * int_phi_ +
                                         g.kd_att * (rate_ff_[0] - phid) + ang_acc_ff_[0]) -
                               thetad * psid * (g.iyy_kgm2 - g.izz_kgm2)
                         : g.ixx_kgm2 * (g.kp_att * e_phi + g.ki_att * int_phi_ - g.kd_att * phid) -
                               thetad * psid * (g.iyy_kgm2 - g.izz_kgm2);
    const T u3_raw =
        rff ? g.iyy_kgm2 * (g.kp_att * e_theta + g.ki_att * int_theta_ +
                            g.kd_att * (rate_ff_[1] - thetad) + ang_acc_ff_[1]) -
                  psid * phid * (g.izz_kgm2 - g.ixx_kgm2)
            : g.iyy_kgm2 * (g.kp_att * e_theta + g.ki_att * int_theta_ - g.kd_att * thetad) -
                  psid * phid * (g.izz_kgm2 - g.ixx_kgm2);
    const T u4_raw = ff == nullptr
                         ? g.izz_kgm2 * (g.kp_yaw * e_psi + g.ki_yaw * int_psi_ - g.kd_yaw * psid) -
                               phid * thetad * (g.ixx_kgm2 - g.iyy_kgm2)
                         : g.izz_kgm2 * (g.kp_yaw * e_psi + g.ki_yaw * int_psi_ +
                                         g.kd_yaw * (ff->yaw_rate - psid)) -
                               phid * thetad * (g.ixx_kgm2 - g.iyy_kgm2);
    const T tm = g.torque_max_Nm;
    out.u[kU2] = clamp(u2_raw, -tm, tm);
    out.u[kU3] = clamp(u3_raw, -tm, tm);
    out.u[kU4] = clamp(u4_raw, -tm, tm);
    integrate(&int_phi_, e_phi, dt, saturated_along(u2_raw, -tm, tm, e_phi), g.att_int_limit);
    integrate(&int_theta_, e_theta, dt, saturated_along(u3_raw, -tm, tm, e_theta), g.att_int_limit);
    integrate(&int_psi_, e_psi, dt, saturated_along(u4_raw, -tm, tm, e_psi), g.yaw_int_limit);

    // A NaN must never leave the controller: fall back to hover thrust, no torque.
    bool finite = true;
    for (int i = 0; i < kInputSize; ++i) finite = finite && std::isfinite(out.u[i]);
    finite = finite && std::isfinite(out.phi_ref_rad) && std::isfinite(out.theta_ref_rad);
    if (!finite) {
      out.u[kU1] = clamp(g.mass_kg * g.gravity_mps2, g.u1_min_N, g.u1_max_N);
      out.u[kU2] = out.u[kU3] = out.u[kU4] = T(0);
      out.phi_ref_rad = out.theta_ref_rad = T(0);
      out.psi_ref_rad = std::isfinite(x[kPsi]) ? x[kPsi] : T(0);
      reset();
    }
    return out;
  }

  // The yaw error on the braking profile (Gains::yaw_a_brake_radps2): unchanged within the
  // linear zone |e| <= 2 a (kd / kp)^2 (0.39 rad with the defaults), beyond it
  // (kd / kp) sqrt(2 a |e|), continuous at the zone's edge. Without it a 3 rad step asks
  // for 4 rad/s, which the torque bound cannot stop in time (15 % overshoot).
  T braked_yaw_error(T e) const {
    const Gains& g = gains_;
    if (!(g.yaw_a_brake_radps2 > T(0)) || !(g.kp_yaw > T(0)) || !(g.kd_yaw > T(0))) return e;
    const T tau = g.kd_yaw / g.kp_yaw;
    const T ae = std::fabs(e);
    if (ae <= T(2) * g.yaw_a_brake_radps2 * tau * tau) return e;
    const T eb = tau * std::sqrt(T(2) * g.yaw_a_brake_radps2 * ae);
    return e > T(0) ? eb : -eb;
  }

  static T clamp(T v, T lo, T hi) { return v < lo ? lo : (v > hi ? hi : v); }
  static T valid_dt(T dt_s) { return (std::isfinite(dt_s) && dt_s > T(0)) ? dt_s : T(0); }
  // True when the raw output is beyond a bound and the error pushes it further out.
  static bool saturated_along(T raw, T lo, T hi, T err) {
    return (raw > hi && err > T(0)) || (raw < lo && err < T(0));
  }
  static void integrate(T* acc, T err, T dt, bool hold, T limit) {
    if (hold || dt <= T(0) || !std::isfinite(err)) return;
    *acc = clamp(*acc + err * dt, -limit, limit);
  }

  Gains gains_;
  T int_z_{0}, int_x_{0}, int_y_{0};          // [m s]
  T int_phi_{0}, int_theta_{0}, int_psi_{0};  // [rad s]
  T disturbance_accel_W_[3] = {};             // [m/s^2, world] set_disturbance_accel()
  T prev_acc_[2]{};                           // [m/s^2] last smooth reference's x/y acceleration
  T prev_jerk_[2]{};                          // [m/s^3] its difference quotient
  T rate_ff_[2]{};                            // [rad/s] roll/pitch reference rates fed forward
  T ang_acc_ff_[2]{};                         // [rad/s^2] and their angular accelerations
  int prev_acc_n_ = 0;                        // how many of prev_acc_, prev_jerk_ are valid
  bool tilt_clamped_ = false;                 // tilt_clamped()
};

}  // namespace nmpcm::core
