// Extended Kalman filter for the raw-sensor mode: fuses the IMU (propagation
// with specific force and angular rate), gyro-compensated optical flow and the
// downward range finder into the 12-state estimate the controllers need.
//
// Filter state (12): [p_W(3) m, v_W(3) m/s, euler(3) rad (ZYX: phi theta psi), b_g(3) rad/s]
//   p_dot   = v
//   v_dot   = R(euler) f_B - g e_z        (f_B: accelerometer specific force, body FLU)
//   eul_dot = E(euler) (w_B - b_g)        (w_B: gyro, E: body rates -> ZYX Euler rates)
//   b_g_dot = 0 (random walk)
// Measurements (scalar sequential updates, each with a 5-sigma innovation gate):
//   range  = p_z / (cos phi cos theta)       (flat ground at z = 0, along body -z)
//   flow * range_meas = (R^T v)_x, (R^T v)_y (body-frame ground velocity, messages.def)
// Observability: z, velocity, roll, pitch (through the coupling of tilt into the
// predicted velocity that flow corrects) and the roll/pitch gyro biases. x/y come only
// from integrating velocity (they drift) and yaw only from the gyro (it drifts; there
// is no magnetometer). Accelerometer bias is not estimated. Yaw is dead-reckoned outside
// the covariance (its row and column are held at zero, see condition()): every
// measurement is invariant to a rotation of the world about z, and a yaw variance (it
// grows with the unobservable z gyro bias) only let the linearisation turn flow noise
// into yaw, world-velocity and position jumps (10-50 cm on a 3.7 m/s figure eight).
// Measurement delay: flow and range reach the frame late (the sensor's latency, plus half
// its averaging window in the frame: sim/src/sensors.cpp), and a delayed flow compared with
// the current velocity drags the estimate behind the truth (7.6 cm RMS on a 3.7 m/s figure
// eight with the rig's 10 ms flow latency, 26 cm at 50 ms; test_ekf_flight). A reading is compared
// with the prediction Noise::flow_delay_s (range_delay_s) back instead: predict() keeps a short
// history of the predicted body velocity and slant range (kHistory entries at least
// kHistorySpacing_s apart), the innovation is taken against it interpolated, and the
// correction is applied to the current state (the usual delayed-measurement approximation)
// and to the history alike. The delays are parameters, as in PX4's EKF2 (EKF2_OF_DELAY):
// the host sends its sensors' in Config (the App's set_noise()); the defaults are the rig's
// shipped sensors. Picking them from the data (the innovations of candidate delays, or the
// misfit of 0.2 s differences) did not work: the filter pulls the state onto the delay in
// use, and the differences' misfits differ by 1-2 % between candidates (docs/firmware.md).
// Start: init() may run in flight (armed in the air, moving): z without a range reading
// and the velocity have wide priors (Noise::init_height_m, init_vel_mps), so the first
// range and flow readings set them instead of being gated out. For kAlignFrames frames
// after init() the tilt follows the mean specific force of the frames so far.
// Disturbance states (3, offset-free control): d_W = F_ext / m [m/s^2, world], a random walk
// (Noise::dist_rw_mps2), measured by what the accelerometer feels beyond the applied thrust:
//   z_W = R(euler) (f_B - U1 / m e_z)  =  d_W + accelerometer noise
// (update_disturbance(), once per control tick with the thrust applied over it). The
// pseudo-measurement reads only d, and d does not enter the propagation (the IMU already
// carries the external force into v), so d's covariance block stays decoupled from the 12
// others: it is kept as its own diagonal (3 variances), which is the same filter at a
// fraction of a 15 x 15 update. Not observable (on the ground, thrust off, no IMU): held, its
// variance growing to a bound; the estimate is clamped to +-Noise::dist_limit_mps2 per axis.
// The pseudo-measurement's noise is estimated from its tick-to-tick differences, never below
// Noise::accel_mps2: a noisier IMU slows the estimate instead of shaking it.
// Fixed size, no heap; float on the MCU (double in some tests).
#pragma once

#include <cmath>
#include <cstdint>

namespace nmpcm::app {

/// Why an EKF call did or did not change the estimate.
enum class EkfStatus : uint8_t {
  kOk = 0,
  kNotInitialized = 1,  // predict/update before init()
  kNonFinite = 2,       // an input was NaN/Inf: ignored
  kOutOfRange = 3,      // measurement outside its valid geometry (too close, too tilted, dt bad)
  kRejected = 4,        // innovation beyond the gate: treated as an outlier
};

/// The filter; T = float on the MCU.
template <typename T>
class Ekf {
 public:
  /// Largest IMU sample predict() accepts per axis (far beyond any MEMS IMU's range:
  /// +-16 g, +-2000 deg/s); larger ones are kOutOfRange.
  static constexpr T kMaxAccelMps2 = T(1000);
  static constexpr T kMaxGyroRadps = T(100);

  static constexpr int kN = 12;  // error-state size
  enum Index : int { kPx = 0, kPy, kPz, kVx, kVy, kVz, kPhi, kTheta, kPsi, kBgx, kBgy, kBgz };

  /// Delayed measurements (see the top): the history of predictions, kHistory entries at
  /// least kHistorySpacing_s apart (0.1 s back at a 1 kHz control rate, 0.4 s at 50 Hz).
  static constexpr int kHistory = 20;
  static constexpr T kHistorySpacing_s = T(0.005);
  /// Longest flow or range delay the history holds at every predict() rate once full: the
  /// head is the current prediction, and each older entry holds the prediction just before
  /// the next newer append, so the oldest is at least (kHistory - 2) spacings plus one
  /// predict() step back (90 ms; 0.38 s at 50 Hz, where every predict() appends). A longer
  /// delay would be compared with the oldest entry (Config refuses it: kMaxSensorDelayS).
  static constexpr T kMaxDelay_s = T(kHistory - 2) * kHistorySpacing_s;
  /// After init(), the next kAlignFrames predict() calls move roll and pitch to the tilt of
  /// the mean specific force of the frames so far (init() takes one frame's: the rig's first
  /// frame holds one IMU sample, at 20x the shipped noise 0.18 rad off, and the controllers
  /// flew that tilt until the flow corrected it: 0.8 m hover RMS for the PID).
  static constexpr int kAlignFrames = 10;
  /// Time constant of the disturbance measurement's noise estimate.
  static constexpr T kDistNoiseTau_s = T(2);

  /// Noise densities and initial uncertainties (1 sigma).
  struct Noise {
    T accel_mps2;       // [m/s^2] accelerometer white noise per sample interval
    T gyro_radps;       // [rad/s] gyro white noise
    T gyro_bias_rw;     // [rad/s/sqrt(s)] gyro bias random walk
    T flow_radps;       // [rad/s] optical flow noise
    T flow_vel_mps;     // [m/s] extra velocity noise of flow (texture, vibration)
    T range_m;          // [m] range noise
    T init_pos_m;       // [m]
    T init_height_m;    // [m] z without a range reading at init(): unknown until the first
    T init_vel_mps;     // [m/s] wide: init() may run in flight, moving
    T init_att_rad;     // [rad]
    T init_bias_radps;  // [rad/s]
    T gate_sigma;       // innovation gate in standard deviations
    T dist_rw_mps2;     // [m/s^2/sqrt(s)] random walk of the disturbance acceleration
    T init_dist_mps2;   // [m/s^2] initial uncertainty of the disturbance
    T dist_limit_mps2;  // [m/s^2] bound of |d| per axis
    T flow_delay_s;   // [s] age of a flow reading in its frame: the prediction it is compared with
    T range_delay_s;  // [s] the same for the range (0: compared with the current prediction)
                      // (both 0..kMaxDelay_s; the App sets them from Config)
  };

  /// Defaults matching the rig's sensor models at about their noise levels.
  static Noise default_noise() {
    Noise n{};
    n.accel_mps2 = T(0.35);
    // Above the rig's gyro at every level (0.0035 rad/s per averaged frame as shipped, 0.071 at
    // 20x): with 0.02 the attitude leant on the gyro and corrected an error from the flow
    // slowly; 0.1 lowered the closed-loop errors at 20x (the PID's hover 21 -> 13 cm) and
    // left 1x within 0.3 cm (docs/firmware.md, "Noise and delay envelope").
    n.gyro_radps = T(0.1);
    n.gyro_bias_rw = T(0.002);
    n.flow_radps = T(0.05);
    n.flow_vel_mps = T(0.05);
    n.range_m = T(0.02);
    n.init_pos_m = T(0.1);
    n.init_height_m = T(10);
    n.init_vel_mps = T(5);
    n.init_att_rad = T(0.1);
    n.init_bias_radps = T(0.02);
    n.gate_sigma = T(5);
    // 0.25 m/s^2/sqrt(s) against the 0.35 m/s^2 accelerometer noise at 50 Hz: a time
    // constant of about 0.2 s, as the truth mode's observer (core/disturbance.hpp).
    n.dist_rw_mps2 = T(0.25);
    n.init_dist_mps2 = T(1);
    n.dist_limit_mps2 = T(5);
    // What a Config without delays leaves (sensor_delays_valid = 0; the rig sends each
    // reading's age). The shipped flow: 10 ms latency, and the mean of the two 100 Hz samples
    // in a 20 ms frame is 5 ms older than the newest (docs/simulator.md). The range: compared
    // with the current prediction (its 15 ms changes the rig's flights by 1 mm at most).
    n.flow_delay_s = T(0.015);
    n.range_delay_s = T(0);
    return n;
  }

  Ekf() : noise_(default_noise()) {}

  /// Replaces the noise model (takes effect at the next call).
  void set_noise(const Noise& n) { noise_ = n; }
  const Noise& noise() const { return noise_; }
  /// Forgets everything; the next init() starts over.
  void reset() {
    initialized_ = false;
    rejected_ = 0;
    for (int i = 0; i < kN; ++i) s_[i] = T(0);
    for (int i = 0; i < 3; ++i) gyro_last_[i] = T(0);
    for (int i = 0; i < 3; ++i) {
      d_[i] = T(0);
      Pd_[i] = T(0);
    }
    dist_var_ = T(0);
    dist_have_prev_ = false;
    align_left_ = 0;
    hist_n_ = 0;
    hist_head_ = 0;
    time_s_ = T(0);
    hist_append_t_ = T(0);
  }
  /// True after init().
  bool initialized() const { return initialized_; }
  /// Measurements rejected by the gate so far.
  uint32_t rejected() const { return rejected_; }

  /// Starts: roll/pitch from the specific force's direction in accel_B (gravity at rest, the
  /// thrust axis in flight), yaw 0 and x = y = 0 (they define the filter's world frame),
  /// z from the range (if range_valid; else unknown: init_height_m), velocity 0 with the
  /// wide init_vel_mps prior, zero bias.
  EkfStatus init(const T accel_B[3], T range_m, bool range_valid) {
    if (!finite3(accel_B)) return EkfStatus::kNonFinite;
    for (int i = 0; i < 3; ++i) {
      if (std::fabs(accel_B[i]) > kMaxAccelMps2) return EkfStatus::kOutOfRange;
    }
    reset();
    const T ax = accel_B[0], ay = accel_B[1], az = accel_B[2];
    const T norm = std::sqrt(ax * ax + ay * ay + az * az);
    if (norm > T(1)) (void)tilt_of(accel_B, &s_[kPhi], &s_[kTheta]);
    for (int i = 0; i < 3; ++i) align_sum_[i] = accel_B[i];
    align_tilt_[0] = s_[kPhi];
    align_tilt_[1] = s_[kTheta];
    const bool height_known = range_valid && std::isfinite(range_m) && range_m > T(0);
    if (height_known) s_[kPz] = range_m * std::cos(s_[kPhi]) * std::cos(s_[kTheta]);
    for (int i = 0; i < kN; ++i)
      for (int j = 0; j < kN; ++j) P_[i][j] = T(0);
    for (int i = 0; i < 3; ++i) {
      P_[kPx + i][kPx + i] = sq(i == 2 && !height_known ? noise_.init_height_m : noise_.init_pos_m);
      P_[kVx + i][kVx + i] = sq(noise_.init_vel_mps);
      P_[kPhi + i][kPhi + i] = sq(noise_.init_att_rad);
      P_[kBgx + i][kBgx + i] = sq(noise_.init_bias_radps);
      Pd_[i] = sq(noise_.init_dist_mps2);
    }
    condition();  // yaw out of the covariance from the start
    dist_var_ = sq(noise_.accel_mps2);
    align_left_ = kAlignFrames;
    initialized_ = true;
    push_history();
    return EkfStatus::kOk;
  }

  /// Propagates over dt_s with the IMU sample (specific force, angular rate, body frame).
  EkfStatus predict(const T accel_B[3], const T gyro_B[3], T dt_s) {
    if (!initialized_) return EkfStatus::kNotInitialized;
    if (!finite3(accel_B) || !finite3(gyro_B) || !std::isfinite(dt_s)) {
      return EkfStatus::kNonFinite;
    }
    if (dt_s <= T(0) || dt_s > T(0.5)) return EkfStatus::kOutOfRange;
    // A sample no IMU can produce (fuzz_app: accel = FLT_MAX gave v ~ 1e36 m/s, finite, so
    // no failsafe, and the controller flew on it): ignored like a bad dt.
    for (int i = 0; i < 3; ++i) {
      if (std::fabs(accel_B[i]) > kMaxAccelMps2 || std::fabs(gyro_B[i]) > kMaxGyroRadps) {
        return EkfStatus::kOutOfRange;
      }
    }
    for (int i = 0; i < 3; ++i) gyro_last_[i] = gyro_B[i];
    const T g = T(9.8);
    T R[3][3], dR[3][3][3];
    rotation(s_[kPhi], s_[kTheta], s_[kPsi], R, dR);
    const T w[3] = {gyro_B[0] - s_[kBgx], gyro_B[1] - s_[kBgy], gyro_B[2] - s_[kBgz]};
    T E[3][3];
    euler_rate_matrix(s_[kPhi], s_[kTheta], E);

    // Continuous Jacobian A (only the non-zero blocks are filled).
    T A[kN][kN] = {};
    for (int i = 0; i < 3; ++i) A[kPx + i][kVx + i] = T(1);
    for (int j = 0; j < 3; ++j) {  // d(R f)/d euler_j
      for (int i = 0; i < 3; ++i) {
        T acc = T(0);
        for (int k = 0; k < 3; ++k) acc += dR[j][i][k] * accel_B[k];
        A[kVx + i][kPhi + j] = acc;
      }
    }
    const T sphi = std::sin(s_[kPhi]), cphi = std::cos(s_[kPhi]);
    const T cth = std::cos(s_[kTheta]), sth = std::sin(s_[kTheta]);
    const T a_term = w[1] * sphi + w[2] * cphi;  // q sphi + r cphi
    const T b_term = w[1] * cphi - w[2] * sphi;  // q cphi - r sphi
    const T tth = sth / cth;
    A[kPhi][kPhi] = b_term * tth;
    A[kPhi][kTheta] = a_term / (cth * cth);
    A[kTheta][kPhi] = -a_term;
    A[kPsi][kPhi] = b_term / cth;
    A[kPsi][kTheta] = a_term * sth / (cth * cth);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) A[kPhi + i][kBgx + j] = -E[i][j];

    // State propagation (explicit Euler: the IMU rate is well above the dynamics).
    T f_W[3];
    for (int i = 0; i < 3; ++i)
      f_W[i] = R[i][0] * accel_B[0] + R[i][1] * accel_B[1] + R[i][2] * accel_B[2];
    f_W[2] -= g;
    T eul_dot[3];
    for (int i = 0; i < 3; ++i) eul_dot[i] = E[i][0] * w[0] + E[i][1] * w[1] + E[i][2] * w[2];
    for (int i = 0; i < 3; ++i) {
      s_[kPx + i] += dt_s * s_[kVx + i] + T(0.5) * dt_s * dt_s * f_W[i];
      s_[kVx + i] += dt_s * f_W[i];
      s_[kPhi + i] += dt_s * eul_dot[i];
    }
    constrain_angles();

    // P <- F P F' + Q with F = I + A dt.
    T F[kN][kN];
    for (int i = 0; i < kN; ++i)
      for (int j = 0; j < kN; ++j) F[i][j] = (i == j ? T(1) : T(0)) + A[i][j] * dt_s;
    T FP[kN][kN];
    for (int i = 0; i < kN; ++i)
      for (int j = 0; j < kN; ++j) {
        T acc = T(0);
        for (int k = 0; k < kN; ++k) acc += F[i][k] * P_[k][j];
        FP[i][j] = acc;
      }
    for (int i = 0; i < kN; ++i)
      for (int j = 0; j < kN; ++j) {
        T acc = T(0);
        for (int k = 0; k < kN; ++k) acc += FP[i][k] * F[j][k];
        P_[i][j] = acc;
      }
    // Process noise: accel noise into velocity (isotropic, so R Q R' = Q), gyro noise
    // through E into the Euler angles, bias random walk.
    const T qa = sq(noise_.accel_mps2) * dt_s;
    const T qg = sq(noise_.gyro_radps) * dt_s;
    const T qb = sq(noise_.gyro_bias_rw) * dt_s;
    for (int i = 0; i < 3; ++i) {
      P_[kVx + i][kVx + i] += qa;
      P_[kPx + i][kPx + i] += qa * dt_s * dt_s * T(0.25);
      P_[kBgx + i][kBgx + i] += qb;
      for (int j = 0; j < 3; ++j) {
        T acc = T(0);
        for (int k = 0; k < 3; ++k) acc += E[i][k] * E[j][k];
        P_[kPhi + i][kPhi + j] += qg * acc;
      }
    }
    condition();
    time_s_ += dt_s;
    if (align_left_ > 0) {
      --align_left_;
      align_tilt(accel_B);
    }
    push_history();
    return EkfStatus::kOk;
  }

  /// Fuses one range reading [m] (along body -z to flat ground at z = 0).
  EkfStatus update_range(T range_m) {
    if (!initialized_) return EkfStatus::kNotInitialized;
    if (!std::isfinite(range_m)) return EkfStatus::kNonFinite;
    const T cphi = std::cos(s_[kPhi]), sphi = std::sin(s_[kPhi]);
    const T cth = std::cos(s_[kTheta]), sth = std::sin(s_[kTheta]);
    const T c = cphi * cth;
    if (range_m <= T(0.01) || range_m > T(40) || c < T(0.7)) return EkfStatus::kOutOfRange;
    T H[kN] = {};
    H[kPz] = T(1) / c;
    H[kPhi] = s_[kPz] * sphi / (cphi * c);
    H[kTheta] = s_[kPz] * sth / (cth * c);
    const T r = sq(noise_.range_m);
    T before[3];
    predictions(before);
    const EkfStatus st = scalar_update(H, range_m - delayed(noise_.range_delay_s, 2), r);
    shift_history(before);
    return st;
  }

  /// Fuses gyro-compensated flow [rad/s] (body x/y ground velocity / range) using the
  /// measured range_m to turn it into a body-frame velocity.
  EkfStatus update_flow(const T flow_B_radps[2], T range_m) {
    if (!initialized_) return EkfStatus::kNotInitialized;
    if (!std::isfinite(flow_B_radps[0]) || !std::isfinite(flow_B_radps[1]) ||
        !std::isfinite(range_m)) {
      return EkfStatus::kNonFinite;
    }
    if (range_m < T(0.05) || range_m > T(40)) return EkfStatus::kOutOfRange;
    const T r = sq(noise_.flow_radps * range_m) + sq(noise_.flow_vel_mps);
    const T meas[2] = {flow_B_radps[0] * range_m, flow_B_radps[1] * range_m};
    T before[3];
    predictions(before);
    EkfStatus result = EkfStatus::kOk;
    for (int axis = 0; axis < 2; ++axis) {
      T R[3][3], dR[3][3][3];
      rotation(s_[kPhi], s_[kTheta], s_[kPsi], R, dR);
      T H[kN] = {};
      for (int k = 0; k < 3; ++k) H[kVx + k] = R[k][axis];  // (R^T v)_axis = sum_k R[k][axis] v_k
      for (int j = 0; j < 3; ++j) {
        T acc = T(0);
        for (int k = 0; k < 3; ++k) acc += dR[j][k][axis] * s_[kVx + k];
        H[kPhi + j] = acc;
      }
      // The innovation against the prediction delay back, moved by this frame's earlier
      // corrections (the history is shifted once, after both axes).
      T now[3] = {before[0], before[1], before[2]};
      if (axis > 0) predictions(now);
      const T moved = now[axis] - before[axis];
      const T innovation = meas[axis] - (delayed(noise_.flow_delay_s, axis) + moved);
      const EkfStatus st = scalar_update(H, innovation, r);
      if (st != EkfStatus::kOk) result = st;
    }
    shift_history(before);
    return result;
  }

  /// The disturbance states over dt_s (a control tick): accel_B the tick's accelerometer
  /// sample, u1_applied_N the thrust applied over the tick, mass_kg the model's mass;
  /// observable false (on the ground, thrust off): the estimate is held (variance grows).
  EkfStatus update_disturbance(const T accel_B[3], T u1_applied_N, T mass_kg, T dt_s,
                               bool observable) {
    if (!initialized_) return EkfStatus::kNotInitialized;
    if (!std::isfinite(dt_s) || dt_s <= T(0) || dt_s > T(0.5)) return EkfStatus::kOutOfRange;
    const T var_max = sq(noise_.dist_limit_mps2);
    for (int i = 0; i < 3; ++i) {
      Pd_[i] += sq(noise_.dist_rw_mps2) * dt_s;
      if (Pd_[i] > var_max) Pd_[i] = var_max;
    }
    if (!observable) {
      dist_have_prev_ = false;
      return EkfStatus::kOutOfRange;
    }
    if (!finite3(accel_B) || !std::isfinite(u1_applied_N) || !std::isfinite(mass_kg)) {
      return EkfStatus::kNonFinite;
    }
    if (!(mass_kg > T(0))) return EkfStatus::kOutOfRange;
    T R[3][3], dR[3][3][3];
    rotation(s_[kPhi], s_[kTheta], s_[kPsi], R, dR);
    const T excess_B[3] = {accel_B[0], accel_B[1], accel_B[2] - u1_applied_N / mass_kg};
    T z[3];
    for (int i = 0; i < 3; ++i)
      z[i] = R[i][0] * excess_B[0] + R[i][1] * excess_B[1] + R[i][2] * excess_B[2];
    // The measurement's noise, from the tick-to-tick differences (white noise of variance r
    // gives differences of variance 2 r; a force step is one difference, clipped), pooled over
    // the axes, never below Noise::accel_mps2: a noisier IMU makes the estimate slower
    // instead of noisier.
    if (dist_have_prev_) {
      const T clip = T(25) * dist_var_;
      T e2 = T(0);
      for (int i = 0; i < 3; ++i) {
        const T half = T(0.5) * sq(z[i] - dist_prev_z_[i]);
        e2 += (half < clip ? half : clip) / T(3);
      }
      const T a = dt_s < kDistNoiseTau_s ? dt_s / kDistNoiseTau_s : T(1);
      dist_var_ += a * (e2 - dist_var_);
      if (dist_var_ < sq(noise_.accel_mps2)) dist_var_ = sq(noise_.accel_mps2);
    }
    for (int i = 0; i < 3; ++i) dist_prev_z_[i] = z[i];
    dist_have_prev_ = true;
    const T r = dist_var_;
    for (int i = 0; i < 3; ++i) {
      const T innovation = z[i] - d_[i];
      // No innovation gate: a gust is a step the estimate must follow, not an outlier
      // (predict() already refuses accelerometer samples no IMU can produce).
      const T S = Pd_[i] + r;
      const T K = Pd_[i] / S;
      d_[i] += K * innovation;
      Pd_[i] -= K * Pd_[i];
      if (Pd_[i] < T(1e-9)) Pd_[i] = T(1e-9);
      const T lim = noise_.dist_limit_mps2;
      d_[i] = d_[i] > lim ? lim : (d_[i] < -lim ? -lim : d_[i]);
    }
    return EkfStatus::kOk;
  }

  /// The disturbance estimate d_W = F_ext / m [m/s^2, world] (3) and its variances (3).
  const T* disturbance_accel() const { return d_; }
  const T* disturbance_variance() const { return Pd_; }
  /// The noise [m/s^2, 1 sigma] the disturbance update now assumes for its measurement.
  T disturbance_noise_mps2() const { return std::sqrt(dist_var_); }

  /// The controllers' 12-state: [x y z phi theta psi vx vy vz phid thetad psid]; Euler
  /// rates from the last gyro sample minus the bias estimate.
  void state12(T x[12]) const {
    for (int i = 0; i < 3; ++i) {
      x[i] = s_[kPx + i];
      x[3 + i] = s_[kPhi + i];
      x[6 + i] = s_[kVx + i];
    }
    T E[3][3];
    euler_rate_matrix(s_[kPhi], s_[kTheta], E);
    const T w[3] = {gyro_last_[0] - s_[kBgx], gyro_last_[1] - s_[kBgy], gyro_last_[2] - s_[kBgz]};
    for (int i = 0; i < 3; ++i) x[9 + i] = E[i][0] * w[0] + E[i][1] * w[1] + E[i][2] * w[2];
  }

  /// Filter state (12) and covariance (12 x 12, row-major).
  const T* state() const { return s_; }
  const T* covariance() const { return &P_[0][0]; }

 private:
  static T sq(T v) { return v * v; }
  static bool finite3(const T* v) {
    return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
  }

  // R = Rz(psi) Ry(theta) Rx(phi) (body -> world) and dR[j] = dR/d euler_j.
  static void rotation(T phi, T theta, T psi, T R[3][3], T dR[3][3][3]) {
    const T sf = std::sin(phi), cf = std::cos(phi);
    const T st = std::sin(theta), ct = std::cos(theta);
    const T sp = std::sin(psi), cp = std::cos(psi);
    const T Rx[3][3] = {{T(1), T(0), T(0)}, {T(0), cf, -sf}, {T(0), sf, cf}};
    const T Ry[3][3] = {{ct, T(0), st}, {T(0), T(1), T(0)}, {-st, T(0), ct}};
    const T Rz[3][3] = {{cp, -sp, T(0)}, {sp, cp, T(0)}, {T(0), T(0), T(1)}};
    const T dRx[3][3] = {{T(0), T(0), T(0)}, {T(0), -sf, -cf}, {T(0), cf, -sf}};
    const T dRy[3][3] = {{-st, T(0), ct}, {T(0), T(0), T(0)}, {-ct, T(0), -st}};
    const T dRz[3][3] = {{-sp, -cp, T(0)}, {cp, -sp, T(0)}, {T(0), T(0), T(0)}};
    T tmp[3][3];
    mul3(Ry, Rx, tmp);
    mul3(Rz, tmp, R);
    T a[3][3];
    mul3(Ry, dRx, a);
    mul3(Rz, a, dR[0]);
    mul3(dRy, Rx, a);
    mul3(Rz, a, dR[1]);
    mul3(dRz, tmp, dR[2]);
  }
  static void mul3(const T a[3][3], const T b[3][3], T out[3][3]) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        out[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
  }
  // Body rates -> ZYX Euler rates.
  static void euler_rate_matrix(T phi, T theta, T E[3][3]) {
    const T sf = std::sin(phi), cf = std::cos(phi);
    const T ct = std::cos(theta), tt = std::tan(theta);
    E[0][0] = T(1);
    E[0][1] = sf * tt;
    E[0][2] = cf * tt;
    E[1][0] = T(0);
    E[1][1] = cf;
    E[1][2] = -sf;
    E[2][0] = T(0);
    E[2][1] = sf / ct;
    E[2][2] = cf / ct;
  }

  EkfStatus scalar_update(const T H[kN], T innovation, T r) {
    T PH[kN];
    for (int i = 0; i < kN; ++i) {
      T acc = T(0);
      for (int k = 0; k < kN; ++k) acc += P_[i][k] * H[k];
      PH[i] = acc;
    }
    T S = r;
    for (int i = 0; i < kN; ++i) S += H[i] * PH[i];
    if (!std::isfinite(S) || S <= T(0) || !std::isfinite(innovation)) return EkfStatus::kNonFinite;
    if (innovation * innovation > sq(noise_.gate_sigma) * S) {
      ++rejected_;
      return EkfStatus::kRejected;
    }
    for (int i = 0; i < kN; ++i) s_[i] += PH[i] / S * innovation;
    // P <- P - K H P with K = PH / S (P symmetric, so H P = PH').
    for (int i = 0; i < kN; ++i)
      for (int j = 0; j < kN; ++j) P_[i][j] -= PH[i] * PH[j] / S;
    constrain_angles();
    condition();
    return EkfStatus::kOk;
  }

  // Roll and pitch from the direction of the mean specific force of the frames since init()
  // (init()'s rule on more than one frame): the state moves by the change of that tilt, its
  // covariance stays (a common acceleration, e.g. a wind's, is in every frame alike, so the
  // mean is no surer of the tilt than one frame: the flow corrects it as before).
  void align_tilt(const T accel_B[3]) {
    for (int i = 0; i < 3; ++i) align_sum_[i] += accel_B[i];
    T phi, theta;
    if (!tilt_of(align_sum_, &phi, &theta)) return;
    s_[kPhi] += phi - align_tilt_[0];
    s_[kTheta] += theta - align_tilt_[1];
    align_tilt_[0] = phi;
    align_tilt_[1] = theta;
    constrain_angles();
  }
  // Roll and pitch of a specific force f_B = R^T (0, 0, |f|); false if |f| is too small.
  static bool tilt_of(const T f[3], T* phi, T* theta) {
    const T norm = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    if (!(norm > T(1e-3))) return false;
    *phi = std::atan2(f[1], f[2]);
    *theta = std::atan2(-f[0], std::sqrt(f[1] * f[1] + f[2] * f[2]));
    return true;
  }

  // Predicted measurements of the current state: body-frame velocity (R^T v)_x, (R^T v)_y
  // (columns 0 and 1 of R = Rz Ry Rx) and the slant range p_z / (cos phi cos theta).
  void predictions(T p[3]) const {
    const T sf = std::sin(s_[kPhi]), cf = std::cos(s_[kPhi]);
    const T st = std::sin(s_[kTheta]), ct = std::cos(s_[kTheta]);
    const T sp = std::sin(s_[kPsi]), cp = std::cos(s_[kPsi]);
    const T vx = s_[kVx], vy = s_[kVy], vz = s_[kVz];
    p[0] = cp * ct * vx + sp * ct * vy - st * vz;
    p[1] = (cp * st * sf - sp * cf) * vx + (sp * st * sf + cp * cf) * vy + ct * sf * vz;
    const T c = cf * ct;
    p[2] = s_[kPz] / (c > T(0.1) ? c : T(0.1));
  }
  // Appends the current predictions to the history (at most one entry per
  // kHistorySpacing_s: the newest is overwritten in between).
  void push_history() {
    const bool append = hist_n_ == 0 || time_s_ - hist_append_t_ >= kHistorySpacing_s - T(1e-6);
    if (append) {
      hist_head_ = (hist_head_ + 1) % kHistory;
      if (hist_n_ < kHistory) ++hist_n_;
      hist_append_t_ = time_s_;
    }
    hist_t_[hist_head_] = time_s_;
    predictions(hist_[hist_head_]);
  }
  // Quantity q (0, 1 body velocity x/y, 2 range) predicted at time t, interpolated
  // linearly in the history (the oldest entry before it, the newest after it).
  T predicted_at(T t, int q) const {
    int newer = hist_head_;
    if (t >= hist_t_[newer]) return hist_[newer][q];
    for (int k = 1; k < hist_n_; ++k) {
      const int older = (hist_head_ - k + kHistory) % kHistory;
      if (hist_t_[older] <= t) {
        const T span = hist_t_[newer] - hist_t_[older];
        const T w = span > T(0) ? (t - hist_t_[older]) / span : T(1);
        return hist_[older][q] + w * (hist_[newer][q] - hist_[older][q]);
      }
      newer = older;
    }
    return hist_[newer][q];
  }
  // Quantity q predicted lag_s ago.
  T delayed(T lag_s, int q) const { return predicted_at(time_s_ - lag_s, q); }
  // Moves the whole history by what the last updates changed in the current predictions
  // (before: body velocity x/y and range before them).
  void shift_history(const T before[3]) {
    T delta[3];
    predictions(delta);
    for (int q = 0; q < 3; ++q) delta[q] -= before[q];
    for (int k = 0; k < hist_n_; ++k) {
      const int i = (hist_head_ - k + kHistory) % kHistory;
      for (int q = 0; q < 3; ++q) hist_[i][q] += delta[q];
    }
  }
  // Keeps roll/pitch away from the Euler singularity and yaw wrapped.
  void constrain_angles() {
    const T lim = T(1.3);
    if (s_[kPhi] > lim) s_[kPhi] = lim;
    if (s_[kPhi] < -lim) s_[kPhi] = -lim;
    if (s_[kTheta] > lim) s_[kTheta] = lim;
    if (s_[kTheta] < -lim) s_[kTheta] = -lim;
    const T pi = T(3.14159265358979323846);
    if (s_[kPsi] > pi) s_[kPsi] -= T(2) * pi;
    if (s_[kPsi] < -pi) s_[kPsi] += T(2) * pi;
  }
  // Symmetrises P and bounds its diagonal: float round-off must not make it indefinite,
  // and the unobservable x/y variances must not grow without bound.
  void condition() {
    // Yaw is dead-reckoned from the gyro, outside the covariance: flow, range and the IMU
    // are invariant to a rotation of the world about z, so no measurement sees it, and its
    // variance (growing with the unobservable z gyro bias) would only let the linearisation
    // turn flow noise into jumps of the world velocity and position.
    for (int i = 0; i < kN; ++i) {
      P_[kPsi][i] = T(0);
      P_[i][kPsi] = T(0);
    }
    for (int i = 0; i < kN; ++i) {
      for (int j = i + 1; j < kN; ++j) {
        const T m = T(0.5) * (P_[i][j] + P_[j][i]);
        P_[i][j] = m;
        P_[j][i] = m;
      }
      if (i != kPsi && P_[i][i] < T(1e-9)) P_[i][i] = T(1e-9);
      if (P_[i][i] > T(1e4)) P_[i][i] = T(1e4);
    }
  }

  Noise noise_;
  bool initialized_ = false;
  uint32_t rejected_ = 0;
  T s_[kN] = {};           // filter state, Index order
  T P_[kN][kN] = {};       // covariance
  T gyro_last_[3] = {};    // [rad/s] last gyro sample (for the Euler-rate output)
  T d_[3] = {};            // [m/s^2, world] disturbance acceleration estimate
  T Pd_[3] = {};           // [(m/s^2)^2] its variances (decoupled block, see the top)
  T time_s_ = T(0);        // [s] since init()
  T dist_var_ = T(0);      // [(m/s^2)^2] noise of the disturbance measurement (estimated)
  T dist_prev_z_[3] = {};  // the previous tick's measurement
  bool dist_have_prev_ = false;
  int align_left_ = 0;        // frames of the accelerometer tilt alignment still to come
  T align_sum_[3] = {};       // [m/s^2] sum of their specific forces
  T align_tilt_[2] = {};      // [rad] roll, pitch of that sum at the previous frame
  T hist_[kHistory][3] = {};  // predicted body velocity x, y [m/s] and slant range [m]
  T hist_t_[kHistory] = {};   // [s] their times
  T hist_append_t_ = T(0);    // [s] when the newest entry was appended
  int hist_n_ = 0, hist_head_ = 0;
};

}  // namespace nmpcm::app
