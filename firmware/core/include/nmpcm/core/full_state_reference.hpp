// References of the full-state NMPC layout (CostLayout::kFullState) for a position setpoint,
// shared by the firmware (firmware/app), the host's IPOPT baseline (host/rig) and the tests,
// so that all of them pose the same OCP.
//
// A raw step (the setpoint, at rest) asks a 0.2 s horizon for an 8.6 m move it cannot plan:
// the NMPC either crawls (small position weight) or overshoots (large one). Instead the
// reference is a guidance law on the position error e = p_set - p (docs/controller.md,
// "Full-state weights"):
//   position  p + e * min(1, carrot / |e|)        (a carrot at most `carrot_m` ahead)
//   velocity  e / |e| * min(v_max, k_v |e|, sqrt(2 a_brake |e|))   (toward the setpoint,
//             slowing down linearly near it; a_brake <= 0: no braking-distance limit)
//   attitude  roll/pitch 0, yaw psi_ref; rates 0; U1 hover thrust, torques 0.
// Every stage and the terminal get the same values. No heap, any scalar type.
#pragma once

#include <cmath>

#include "nmpcm/core/quad_params.hpp"

namespace nmpcm::core {

/// Parameters of the full-state reference (defaults: full_state_guidance_defaults()).
template <typename T>
struct FullStateGuidance {
  T carrot_m;      // [m] largest position-reference distance from the current position
  T v_max_mps;     // [m/s] largest velocity reference
  T k_v_per_s;     // [1/s] velocity reference per metre of error near the setpoint
  T a_brake_mps2;  // [m/s^2] braking-distance limit sqrt(2 a |e|); <= 0: none
};

/// The defaults the full-state weights are tuned with (Nmpc::default_weights).
template <typename T>
constexpr FullStateGuidance<T> full_state_guidance_defaults() {
  return FullStateGuidance<T>{T(0.25), T(3.5), T(0.9), T(0)};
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
  y[12 + kU1] = hover_thrust_N;
  for (int i = 0; i < 12; ++i) yN[i] = y[i];
}

}  // namespace nmpcm::core
