// Offset-free control: an estimated external acceleration d = F_ext / m [m/s^2, world ENU]
// (wind, gusts, model error in thrust or mass) that every controller cancels.
//
// - DisturbanceObserver<T>: the first-order disturbance observer on the velocity equation
//   that the truth estimator mode uses (the EKF mode estimates d as filter states, ekf.hpp):
//     d_raw = (v_k - v_{k-1}) / dt - a_model,   a_model = R(euler_mid) e_z U1 / m - g e_z
//     d    <- d + dt / (tau + dt) (d_raw - d)   (low pass, time constant tau)
//   with euler_mid the mean of the two samples' angles and U1 the thrust applied in between.
//   When d is not observable (on the ground, thrust off, a bad dt, non-finite data) it is
//   held; it is always clamped to +-limit per axis.
// - offset_free_full_state_reference(): the attitude and thrust references of the full-state
//   layout that hold a commanded acceleration against d (differential flatness of the
//   thrust vector), so that the NMPC's steady state in the disturbed model is at the
//   reference instead of a compromise between position and attitude weights.
// No heap, any scalar type.
#pragma once

#include <cmath>

#include "nmpcm/core/full_state_reference.hpp"
#include "nmpcm/core/quad_params.hpp"

namespace nmpcm::core {

/// Thrust vector -> ZYX roll, pitch and total thrust at yaw psi (accel_W: the world
/// acceleration the thrust must give, disturbance already taken out): the model's
/// differential flatness, flat_attitude_thrust() of full_state_reference.hpp.
template <typename T>
void thrust_attitude(const T accel_W[3], T gravity, T mass, T psi, T* phi, T* theta, T* u1_N) {
  T att[2];
  flat_attitude_thrust(accel_W, psi, mass, gravity, att, u1_N);
  *phi = att[0];
  *theta = att[1];
}

/// Offset-free references of the full-state layout: given y (16) and yN (12) from
/// full_state_reference(), replaces roll, pitch (position mode only: attitude mode keeps
/// the sticks) and U1 by those that hold the reference's world acceleration accel_ref_W
/// (3, zero for a setpoint) against the estimated disturbance d (3).
template <typename T>
void offset_free_full_state_reference(const T accel_ref_W[3], const T d_W[3], T gravity, T mass,
                                      bool attitude, T y[16], T yN[12]) {
  T a[3];
  for (int i = 0; i < 3; ++i) a[i] = accel_ref_W[i] - d_W[i];
  T phi = T(0), theta = T(0), u1 = T(0);
  thrust_attitude(a, gravity, mass, y[kPsi], &phi, &theta, &u1);
  if (!attitude) {
    y[kPhi] = phi;
    y[kTheta] = theta;
    yN[kPhi] = phi;
    yN[kTheta] = theta;
  }
  y[12 + kU1] = u1;
}

/// Settings of the observer.
template <typename T>
struct DisturbanceObserverSettings {
  T tau_s;          // [s] low-pass time constant of the estimate
  T limit_mps2;     // [m/s^2] |d| per axis is clamped to this
  T min_height_m;   // [m] below: on the ground (ground reaction), held
  T min_thrust_N;   // [N] below: thrust off or idling, held
  T max_dt_s;       // [s] a larger sample gap is not differentiated (held)
  T max_speed_mps;  // [m/s] sanity bound of |v| per axis (larger: held)
};

template <typename T>
constexpr DisturbanceObserverSettings<T> disturbance_observer_defaults() {
  // tau 0.15 s: a 1 s gust is seen within its first quarter, and the 20 ms motor lag
  // (a step of U1 shows as a transient of d) is filtered by a factor of 7.
  return DisturbanceObserverSettings<T>{T(0.15), T(5), T(0.05), T(5), T(0.1), T(50)};
}

/// First-order disturbance observer on the translational velocity equation (see the top).
template <typename T>
class DisturbanceObserver {
 public:
  DisturbanceObserver() : s_(disturbance_observer_defaults<T>()) {}

  void set_settings(const DisturbanceObserverSettings<T>& s) { s_ = s; }
  /// Forgets the estimate and the last sample.
  void reset() {
    have_last_ = false;
    for (T& v : d_) v = T(0);
  }

  /// One sample: x (12, the state layout of quad_params.hpp) at dt_s after the previous
  /// sample, u1_applied_N the thrust applied between them, mass and gravity of the model.
  /// Returns true if the estimate was updated, false if it was held.
  bool update(const T x[12], T dt_s, T u1_applied_N, T mass_kg, T gravity) {
    bool finite = std::isfinite(dt_s) && std::isfinite(u1_applied_N);
    for (int i = 0; i < 12; ++i) finite = finite && std::isfinite(x[i]);
    if (!finite) return false;  // held; the last sample kept
    bool ok = have_last_ && dt_s > T(0) && dt_s <= s_.max_dt_s && mass_kg > T(0);
    ok = ok && x[kZ] > s_.min_height_m && last_[kZ] > s_.min_height_m;
    ok = ok && u1_applied_N > s_.min_thrust_N;
    for (int i = 0; i < 3; ++i) ok = ok && std::fabs(x[kVx + i]) < s_.max_speed_mps;
    if (ok) {
      // Thrust direction at the mean attitude of the interval.
      const T ph = T(0.5) * (x[kPhi] + last_[kPhi]);
      const T th = T(0.5) * (x[kTheta] + last_[kTheta]);
      T dpsi = x[kPsi] - last_[kPsi];  // the shorter way round
      if (dpsi > kPiT) dpsi -= T(2) * kPiT;
      if (dpsi < -kPiT) dpsi += T(2) * kPiT;
      const T ps = last_[kPsi] + T(0.5) * dpsi;
      const T sph = std::sin(ph), cph = std::cos(ph);
      const T sth = std::sin(th), cth = std::cos(th);
      const T sps = std::sin(ps), cps = std::cos(ps);
      const T a = u1_applied_N / mass_kg;
      const T model[3] = {(sps * sph + cps * sth * cph) * a, (sps * sth * cph - cps * sph) * a,
                          cth * cph * a - gravity};
      const T k = dt_s / (s_.tau_s + dt_s);
      for (int i = 0; i < 3; ++i) {
        const T raw = (x[kVx + i] - last_[kVx + i]) / dt_s - model[i];
        d_[i] = clamp(d_[i] + k * (raw - d_[i]), s_.limit_mps2);
      }
    }
    for (int i = 0; i < 12; ++i) last_[i] = x[i];
    have_last_ = true;
    return ok;
  }

  /// The estimate d [m/s^2, world] (3).
  const T* accel() const { return d_; }

 private:
  static constexpr T kPiT = T(3.14159265358979323846);
  static T clamp(T v, T lim) { return v > lim ? lim : (v < -lim ? -lim : v); }

  DisturbanceObserverSettings<T> s_;
  bool have_last_ = false;
  T last_[12] = {};  // the previous sample's state
  T d_[3] = {};      // [m/s^2, world]
};

}  // namespace nmpcm::core
