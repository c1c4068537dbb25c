// References of the full-state NMPC layout (CostLayout::kFullState) for a position setpoint,
// shared by the firmware (firmware/app), the host's IPOPT baseline (host/rig) and the tests,
// so that all of them pose the same OCP.
//
// A raw step (the setpoint, at rest) asks a 0.2 s horizon for an 8.6 m move it cannot plan:
// the NMPC either crawls (small position weight) or overshoots (large one). Instead the
// reference is a guidance law on the position error e = p_set - p (docs/controller.md,
// "Full-state weights"):
//   position  p + e * min(1, carrot / |e|)        (a carrot at most `carrot_m` ahead)
//   velocity  e / |e| * min(v_max, max(v_lin, v_ret), sqrt(2 a_brake |e|))   (toward the
//             setpoint, slowing down near it; a_brake <= 0: no braking-distance limit), with
//             the linear law v_lin = k_v |e|, lowered to k_away |e| as the drone's speed away
//             from the setpoint rises from 0 to v_blend (v_lin = (k_v + clamp(-s / v_blend,
//             0, 1) (k_away - k_v)) |e|, s the speed toward the setpoint), and the return
//             profile v_ret = min(k_near |e|, sqrt(2 a_return |e|)) (linear within
//             2 a_return / k_near^2 of the setpoint, the braking profile of a_return beyond)
//             faded in as s rises from -v_blend to 0: v_lin + clamp(1 + s / v_blend, 0, 1)
//             (v_ret - v_lin). So a drone pushed away (a gust) is asked for no more than
//             k_away |e| (pushing back harder tilts it further, and the tilt left at the
//             gust's end swings it past the setpoint), and one on its way back comes in on
//             v_ret instead of the slow exponential tail of k_v |e|.
//   attitude  roll/pitch 0, yaw psi_ref; roll/pitch rates 0, yaw rate toward psi_ref
//             min(k_yaw |e_psi|, sqrt(2 a_yaw |e_psi|)); U1 hover thrust, torques 0.
// Every stage and the terminal get the same values.
//
// A smooth trajectory (a RefPoint preview with `smooth` set, stage k at t + k Ts) instead
// gives every stage its own reference by differential flatness (full_state_preview_reference):
//   position, velocity  the preview's;
//   thrust              U1 = m |a + g e_z| (the model's z-up world, ZYX Euler angles);
//   roll, pitch         the ZYX angles that point the body z axis along a + g e_z at the
//                       preview's yaw;
//   rates               roll/pitch by finite differences of the stages, yaw rate the
//                       preview's; torques 0.
// Yaw references are unwrapped next to the current yaw (yaw on the circle: a step across
// +-pi takes the short way). No heap, any scalar type.
#pragma once

#include <cmath>

#include "nmpcm/core/quad_params.hpp"
#include "nmpcm/core/ref_point.hpp"

namespace nmpcm::core {

/// Parameters of the full-state reference (defaults: full_state_guidance_defaults()).
template <typename T>
struct FullStateGuidance {
  T carrot_m;      // [m] largest position-reference distance from the current position
  T v_max_mps;     // [m/s] largest velocity reference
  T k_v_per_s;     // [1/s] velocity reference per metre of error near the setpoint
  T a_brake_mps2;  // [m/s^2] braking-distance limit sqrt(2 a |e|); <= 0: none
  // Return profile v_ret = min(k_near |e|, sqrt(2 a_return |e|)), faded in over v_blend of
  // speed toward the setpoint (see the header's comment; a_return <= 0: none).
  T k_near_per_s;   // [1/s] velocity reference per metre of error next to the setpoint
  T a_return_mps2;  // [m/s^2] deceleration the return profile's braking part plans for
  T v_blend_mps;    // [m/s] speed away from the setpoint that fades v_ret out; <= 0: no fade
  // Yaw: a yaw-rate reference toward the yaw setpoint, min(k_yaw |e|, sqrt(2 a |e|)) (the
  // terminal rate weight otherwise makes every 0.2 s plan end at rest: 0.35 rad/s). 0: none.
  T yaw_a_brake_radps2;  // [rad/s^2] braking limit (the torque bound allows 0.95)
  T k_yaw_per_s;         // [1/s] rate reference per radian of yaw error near the setpoint
  // [1/s] pushed away: the linear law's k_v becomes k_away as the drone's speed away from
  // the setpoint rises from 0 to v_blend (k_away = k_v: no change; v_blend <= 0: none).
  T k_away_per_s;
};

/// The defaults the full-state weights are tuned with (Nmpc::default_weights).
template <typename T>
constexpr FullStateGuidance<T> full_state_guidance_defaults() {
  return FullStateGuidance<T>{T(0.25), T(3.5), T(0.9), T(0),   T(1.5),
                              T(0.35), T(0.3), T(0.5), T(1.5), T(0.25)};
}

/// min(k e, sqrt(2 a e)) for e >= 0: linear next to 0, beyond 2 a / k^2 the speed from which
/// a deceleration of a stops within e (the return profile and the yaw-rate guidance).
template <typename T>
T braking_profile(T k, T a, T e) {
  const T r = std::sqrt(T(2) * a * e);
  const T lin = k * e;
  return r > lin ? lin : r;
}

/// Stage reference y = [x(12) u(4)] and terminal reference yN = [x(12)] toward setpoint
/// p_set (3) from state x (12). attitude: x/y guidance off (x/y held where they are),
/// roll/pitch references from att_ref (2) instead of 0.
template <typename T>
void full_state_reference(const T x[12], const T p_set[3], T psi_ref, T hover_thrust_N,
                          const FullStateGuidance<T>& g, bool attitude, const T* att_ref, T y[16],
                          T yN[12]) {
  T e[3];
  for (int i = 0; i < 3; ++i) e[i] = p_set[i] - x[i];
  if (attitude) e[kX] = e[kY] = T(0);
  const T en = std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
  const T carrot = en > g.carrot_m && en > T(0) ? g.carrot_m / en : T(1);
  T v = g.k_v_per_s * en;
  T toward = T(0);  // the drone's speed toward the setpoint, times en
  for (int i = 0; i < 3; ++i) toward += x[kVx + i] * e[i];
  if (toward < T(0) && g.v_blend_mps > T(0)) {
    T w = -toward / (en * g.v_blend_mps);
    w = w > T(1) ? T(1) : w;
    v += w * (g.k_away_per_s - g.k_v_per_s) * en;
  }
  if (g.a_return_mps2 > T(0) && en > T(1e-6)) {
    const T vr = braking_profile(g.k_near_per_s, g.a_return_mps2, en);
    if (vr > v) {
      T w = g.v_blend_mps > T(0) ? T(1) + toward / (en * g.v_blend_mps) : T(1);
      w = w < T(0) ? T(0) : (w > T(1) ? T(1) : w);
      v += w * (vr - v);
    }
  }
  if (v > g.v_max_mps) v = g.v_max_mps;
  if (g.a_brake_mps2 > T(0)) {
    const T vb = std::sqrt(T(2) * g.a_brake_mps2 * en);
    if (vb < v) v = vb;
  }
  const T vs = en > T(1e-6) ? v / en : T(0);
  for (int i = 0; i < 16; ++i) y[i] = T(0);
  for (int i = 0; i < 3; ++i) {
    y[kX + i] = x[kX + i] + carrot * e[i];
    y[kVx + i] = vs * e[i];
  }
  y[kPhi] = attitude ? att_ref[0] : T(0);
  y[kTheta] = attitude ? att_ref[1] : T(0);
  y[kPsi] = psi_ref;
  // Yaw guidance beyond 0.05 rad of yaw error; within it the yaw weight alone, as for the
  // paper step (whose yaw stays within micro-radians of 0: its commands stay bit for bit).
  const T e_psi = psi_ref - x[kPsi];
  const T ae = std::fabs(e_psi);
  if (ae > T(0.05) && g.yaw_a_brake_radps2 > T(0)) {
    const T r = braking_profile(g.k_yaw_per_s, g.yaw_a_brake_radps2, ae);
    y[kPsiDot] = e_psi > T(0) ? r : -r;
  }
  y[12 + kU1] = hover_thrust_N;
  for (int i = 0; i < 12; ++i) yN[i] = y[i];
}

/// Wraps an angle to [-pi, pi] (non-finite: unchanged).
template <typename T>
T wrap_angle(T a) {
  const T pi = T(3.14159265358979323846);
  if (!std::isfinite(a)) return a;
  a = std::fmod(a + pi, T(2) * pi);
  if (a < T(0)) a += T(2) * pi;
  return a - pi;
}

/// The yaw reference next to the current yaw psi: psi + wrap(yaw_ref - psi) (the short way).
template <typename T>
T yaw_near(T psi, T yaw_ref) {
  return psi + wrap_angle(yaw_ref - psi);
}

/// Differential flatness of the model (quad_model.hpp: m v' = R(phi, theta, psi) e_z U1 - m g
/// e_z, R = Rz(psi) Ry(theta) Rx(phi)): the thrust U1 and the roll/pitch that give world
/// acceleration acc_W at yaw psi. att[2] = roll, pitch.
template <typename T>
void flat_attitude_thrust(const T acc_W[3], T psi, T mass_kg, T gravity_mps2, T att[2], T* u1_N) {
  const T f[3] = {acc_W[0], acc_W[1], acc_W[2] + gravity_mps2};
  const T fn = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  *u1_N = mass_kg * fn;
  if (!(fn > T(1e-6)) || !(f[2] > T(0))) {  // free fall or thrust down: keep it level
    att[0] = att[1] = T(0);
    return;
  }
  const T c = std::cos(psi), s = std::sin(psi);
  // Body z axis rotated back by -psi: (sin theta cos phi, -sin phi, cos theta cos phi).
  const T bx = (c * f[0] + s * f[1]) / fn;
  T by = (-s * f[0] + c * f[1]) / fn;
  const T bz = f[2] / fn;
  by = by > T(1) ? T(1) : (by < T(-1) ? T(-1) : by);
  att[0] = std::asin(-by);
  att[1] = std::atan2(bx, bz);
}

/// Per-stage full-state references from a smooth preview (preview[k], k = 0..n, stage k at
/// t + k ts_s: an array of RefPoint<T>, or any object whose operator[](int) gives one; each
/// stage is read once, in order) for the state x (12), guidance g for a drone off the
/// trajectory: calls set(k, y) for every stage k < n with y = [x(12) u(4)] and set(n, yN)
/// with yN = [x(12)] (Nmpc::set_reference's form), one stage at a time so that no N x 16
/// buffer is needed. Yaw unwrapped next to x's yaw at stage 0 and continuous along the preview.
template <typename T, class Preview, class Set>
void full_state_preview_reference(const T x[12], const Preview& preview, int n, T ts_s, T mass_kg,
                                  T gravity_mps2, const FullStateGuidance<T>& g, Set&& set) {
  RefPoint<T> cur = preview[0];
  const T yaw0 = cur.yaw;
  const T psi0 = yaw_near(x[kPsi], yaw0);
  // Off the trajectory the guidance law leads back to it: every stage's velocity gains the
  // guidance's toward the trajectory, k_v e (at most v_max), and farther than the carrot
  // (e.g. at its start) every stage's position moves to within the carrot of the drone.
  T e[3];
  for (int i = 0; i < 3; ++i) e[i] = cur.pos_W[i] - x[i];
  const T en = std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
  T v = g.k_v_per_s * en;
  if (v > g.v_max_mps) v = g.v_max_mps;
  const T vs = en > T(1e-6) ? v / en : T(0);
  const T far = en > g.carrot_m ? (en - g.carrot_m) / en : T(0);
  T shift[3], vcorr[3];
  for (int i = 0; i < 3; ++i) {
    shift[i] = e[i] * far;
    vcorr[i] = e[i] * vs;
  }
  T att[3][2];  // roll/pitch of stages k - 1, k, k + 1 (rolling)
  T u1[3];
  flat_attitude_thrust(cur.acc_W, psi0, mass_kg, gravity_mps2, att[1], &u1[1]);
  att[0][0] = att[1][0];
  att[0][1] = att[1][1];
  T y[16];
  RefPoint<T> next = cur;
  for (int k = 0; k <= n; ++k) {
    if (k < n) {
      next = preview[k + 1];
      const T psi_next = psi0 + (next.yaw - yaw0);
      flat_attitude_thrust(next.acc_W, psi_next, mass_kg, gravity_mps2, att[2], &u1[2]);
    } else {
      att[2][0] = att[1][0];
      att[2][1] = att[1][1];
    }
    for (int i = 0; i < 16; ++i) y[i] = T(0);
    for (int i = 0; i < 3; ++i) {
      y[kX + i] = cur.pos_W[i] - shift[i];
      y[kVx + i] = cur.vel_W[i] + vcorr[i];
    }
    y[kPhi] = att[1][0];
    y[kTheta] = att[1][1];
    y[kPsi] = psi0 + (cur.yaw - yaw0);
    // Central differences inside the preview, one-sided at its ends.
    const T span = (k == 0 || k == n) ? ts_s : T(2) * ts_s;
    y[kPhiDot] = (att[2][0] - att[0][0]) / span;
    y[kThetaDot] = (att[2][1] - att[0][1]) / span;
    y[kPsiDot] = cur.yaw_rate;
    y[12 + kU1] = u1[1];
    set(k, static_cast<const T*>(y));
    for (int j = 0; j < 2; ++j) {
      att[0][j] = att[1][j];
      att[1][j] = att[2][j];
    }
    u1[1] = u1[2];
    cur = next;
  }
}

}  // namespace nmpcm::core
