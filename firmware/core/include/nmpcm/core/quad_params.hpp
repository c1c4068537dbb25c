// The paper's quadrotor (DESIGN.md), one definition for controller, mixer and
// simulator. SI units; body frame FLU, world frame ENU.
#pragma once

namespace nmpcm::core {

struct QuadParams {
  double mass_kg = 2.11;
  double gravity_mps2 = 9.8;
  double arm_m = 0.159;  // centre to each rotor axis
  double ixx_kgm2 = 0.0785;
  double iyy_kgm2 = 0.0785;
  double izz_kgm2 = 0.105;
  double kt_N_per_radps2 = 2.5e-4;   // rotor thrust = kt w^2
  double kd_Nm_per_radps2 = 7.5e-5;  // rotor drag torque = kd w^2
  // Input bounds of the NMPC (DESIGN.md).
  double u1_min_N = 17.5;
  double u1_max_N = 25.0;
  double torque_max_Nm = 0.1;  // |U2|, |U3|, |U4|
};

// X layout. Rotor i sits at (kRotorX[i], kRotorY[i]) * arm_m / sqrt(2) in the
// body frame and adds kRotorYaw[i] * kd w^2 of yaw torque (+z):
//   rotor 0 front-right, 1 rear-left  (yaw +1: the pair that spins clockwise seen from above)
//   rotor 2 front-left,  3 rear-right (yaw -1)
// Roll torque  = sum  y_i * kt w_i^2,  pitch torque = sum -x_i * kt w_i^2.
inline constexpr int kRotorCount = 4;
inline constexpr double kRotorX[kRotorCount] = {+1.0, -1.0, +1.0, -1.0};
inline constexpr double kRotorY[kRotorCount] = {-1.0, +1.0, +1.0, -1.0};
inline constexpr double kRotorYaw[kRotorCount] = {+1.0, +1.0, -1.0, -1.0};

// State vector indices (12): [x y z phi theta psi vx vy vz phid thetad psid].
enum StateIndex : int {
  kX = 0,
  kY,
  kZ,
  kPhi,
  kTheta,
  kPsi,
  kVx,
  kVy,
  kVz,
  kPhiDot,
  kThetaDot,
  kPsiDot,
  kStateSize
};
// Input indices (4): U1 total thrust [N], U2..U4 roll/pitch/yaw torque [N m].
enum InputIndex : int { kU1 = 0, kU2, kU3, kU4, kInputSize };

}  // namespace nmpcm::core
