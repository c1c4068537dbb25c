// Motor mixer for the paper's X quadrotor: U1..U4 (thrust, roll/pitch/yaw
// torque) <-> four rotor speeds. Rotor geometry and signs from quad_params.hpp.
//
// Per rotor i (arm offset d = l / sqrt(2), s_i = w_i^2):
//   U1 = kt * sum s_i
//   U2 = kt * d * sum kRotorY[i] s_i       (roll, +x body)
//   U3 = -kt * d * sum kRotorX[i] s_i      (pitch, +y body)
//   U4 = kd * sum kRotorYaw[i] s_i         (yaw, +z body)
// The four sign patterns are mutually orthogonal with squared norm 4, so the
// inverse is the transpose divided by 4: no matrix solve on the target.
//
// Saturation policy: the speed-squared of each rotor is clipped to
// [0, rotor_max^2]. Clipping is honest: the result reports it, and unmix() of
// the clipped speeds gives the U actually produced. No NaN ever leaves mix():
// a non-finite input gives all rotors 0 rad/s (the safe command) and kNonFinite.
#pragma once

#include <cmath>
#include <cstdint>

#include "nmpcm/core/quad_params.hpp"

namespace nmpcm::core {

/// What mix() did.
enum class MixStatus : uint8_t {
  kOk = 0,         // every rotor within [0, rotor_max]
  kSaturated = 1,  // at least one rotor clipped; the produced U differs from the request
  kNonFinite = 2,  // an input was NaN/Inf: rotors set to 0 rad/s
};

/// Maps U <-> rotor speeds for the X layout; templated on the scalar.
template <typename T>
class Mixer {
 public:
  /// Default rotor speed bound [rad/s] shared with the motor model (contracts.md).
  static constexpr double kDefaultRotorMaxRadps = 1000.0;

  /// Geometry and coefficients from params; rotor speeds limited to [0, rotor_max_radps].
  explicit Mixer(const QuadParams& params = QuadParams{},
                 T rotor_max_radps = static_cast<T>(kDefaultRotorMaxRadps))
      : kt_(static_cast<T>(params.kt_N_per_radps2)),
        kd_(static_cast<T>(params.kd_Nm_per_radps2)),
        d_m_(static_cast<T>(params.arm_m / std::sqrt(2.0))),
        rotor_max_radps_(rotor_max_radps) {}

  /// rotor_radps[4] <- U u[4]. Returns kSaturated when a rotor was clipped,
  /// kNonFinite (rotors 0) when u holds NaN/Inf. saturated_mask (optional) gets bit i
  /// set for every clipped rotor i.
  MixStatus mix(const T u[kInputSize], T rotor_radps[kRotorCount],
                uint8_t* saturated_mask = nullptr) const {
    if (saturated_mask != nullptr) *saturated_mask = 0;
    for (int i = 0; i < kInputSize; ++i) {
      if (!std::isfinite(u[i])) {
        for (int r = 0; r < kRotorCount; ++r) rotor_radps[r] = T(0);
        return MixStatus::kNonFinite;
      }
    }
    const T quarter = T(0.25);
    const T thrust_term = u[kU1] / kt_;
    const T roll_term = u[kU2] / (kt_ * d_m_);
    const T pitch_term = -u[kU3] / (kt_ * d_m_);
    const T yaw_term = u[kU4] / kd_;
    const T max_sq = rotor_max_radps_ * rotor_max_radps_;
    MixStatus status = MixStatus::kOk;
    for (int r = 0; r < kRotorCount; ++r) {
      T s = quarter *
            (thrust_term + static_cast<T>(kRotorY[r]) * roll_term +
             static_cast<T>(kRotorX[r]) * pitch_term + static_cast<T>(kRotorYaw[r]) * yaw_term);
      bool clipped = false;
      if (s < T(0)) {
        s = T(0);
        clipped = true;
      } else if (s > max_sq) {
        s = max_sq;
        clipped = true;
      }
      if (clipped) {
        status = MixStatus::kSaturated;
        if (saturated_mask != nullptr) {
          *saturated_mask = static_cast<uint8_t>(*saturated_mask | (1u << r));
        }
      }
      rotor_radps[r] = std::sqrt(s);
    }
    return status;
  }

  /// u[4] <- rotor_radps[4]: the thrust and torques the rotors produce (used by
  /// simulator tests and to report what a saturated command really does).
  void unmix(const T rotor_radps[kRotorCount], T u[kInputSize]) const {
    for (int i = 0; i < kInputSize; ++i) u[i] = T(0);
    for (int r = 0; r < kRotorCount; ++r) {
      const T s = rotor_radps[r] * rotor_radps[r];
      u[kU1] += kt_ * s;
      u[kU2] += kt_ * d_m_ * static_cast<T>(kRotorY[r]) * s;
      u[kU3] -= kt_ * d_m_ * static_cast<T>(kRotorX[r]) * s;
      u[kU4] += kd_ * static_cast<T>(kRotorYaw[r]) * s;
    }
  }

  /// Upper rotor speed bound [rad/s].
  T rotor_max_radps() const { return rotor_max_radps_; }

 private:
  T kt_;               // [N/(rad/s)^2]
  T kd_;               // [N m/(rad/s)^2]
  T d_m_;              // [m] rotor offset along body x and y
  T rotor_max_radps_;  // [rad/s]
};

}  // namespace nmpcm::core
