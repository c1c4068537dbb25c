// One instant of a reference: what a controller is asked to track at one time (one NMPC
// stage, or the PID's present tick). The firmware fills a preview of these, one per stage
// of the horizon (stage k at t + k Ts), from the trajectory it was given (or, without one,
// from the frame's setpoint: derivatives zero, `smooth` false); the controllers read it.
// No heap, any scalar type.
#pragma once

namespace nmpcm::core {

/// A reference sample. Position mode: pos/vel/acc/yaw/yaw_rate. Attitude mode (sticks):
/// att = roll, pitch references, pos[2] = altitude, yaw; x/y unused.
template <typename T>
struct RefPoint {
  T pos_W[3];  // [m] world (ENU)
  T vel_W[3];  // [m/s] time derivative of pos_W
  T acc_W[3];  // [m/s^2] second derivative of pos_W
  T yaw;       // [rad] (not wrapped: continuous along a trajectory)
  T yaw_rate;  // [rad/s]
  T att[2];    // [rad] roll, pitch (attitude mode only)
  // true: a smooth trajectory whose derivatives are meaningful (feed them forward);
  // false: a raw setpoint (a step): derivatives are zero and the controllers keep their
  // guidance for steps.
  bool smooth;
  bool attitude;  // attitude (stick) mode
};

/// A setpoint as a RefPoint (derivatives zero, not smooth).
template <typename T>
constexpr RefPoint<T> setpoint_ref(const T pos_W[3], T yaw, bool attitude, const T* att) {
  RefPoint<T> r{};
  for (int i = 0; i < 3; ++i) r.pos_W[i] = pos_W[i];
  r.yaw = yaw;
  r.attitude = attitude;
  if (attitude && att != nullptr) {
    r.att[0] = att[0];
    r.att[1] = att[1];
  }
  return r;
}

}  // namespace nmpcm::core
