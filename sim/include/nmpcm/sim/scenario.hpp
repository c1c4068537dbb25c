// Scenarios: one run's plant, sensors, disturbances, faults and reference,
// loaded from a JSON data file (format in docs/scenarios.md). Host only.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "nmpcm/protocol/messages.hpp"

namespace nmpcm::sim {

// Thrown by load_scenario() for a missing or malformed file; what() names the
// file and the offending key (e.g. "sensors.imu.rate_hz").
class ScenarioError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// What the rig puts into SensorFrame.ref_* for one instant.
struct ReferenceSample {
  protocol::RefMode mode = protocol::RefMode::kPosition;
  double pos_W_m[3] = {0, 0, 0};  // position setpoint (attitude mode: z = altitude, x/y unused)
  double yaw_rad = 0;             // yaw setpoint
  double att_rad[2] = {0, 0};     // roll, pitch references (attitude mode only)
};

// One key point of a piecewise reference (waypoints or attitude sticks).
struct ReferencePoint {
  double t_s = 0;                 // time the point becomes active (or is reached, linear)
  double pos_W_m[3] = {0, 0, 0};  // waypoints: position; attitude: pos_W_m[2] = altitude
  double yaw_rad = 0;
  double att_rad[2] = {0, 0};  // attitude sticks: roll, pitch
  // kPolynomial only: the derivatives at the point (default 0: at rest there).
  double vel_W_mps[3] = {0, 0, 0};
  double acc_W_mps2[3] = {0, 0, 0};
  double yaw_rate_radps = 0;
};

// The reference as a function of time.
struct Reference {
  enum class Type : uint8_t { kStep, kWaypoints, kFigure8, kAttitude, kHelix, kPolynomial };
  Type type = Type::kStep;
  // kStep: before at_s the initial position/yaw of the scenario, from at_s on position/yaw.
  double at_s = 0;
  double position_W_m[3] = {0, 0, 1};
  double yaw_rad = 0;
  // kWaypoints / kAttitude: points sorted by t_s; linear = interpolate, else hold.
  // kPolynomial: points sorted by t_s; between two, per axis (x, y, z, yaw) the quintic that
  // takes the position, velocity and acceleration of both (quintic_hermite).
  std::vector<ReferencePoint> points;
  bool linear = false;
  // kFigure8: x = cx + ax sin(w t'), y = cy + ay sin(2 w t'), t' = t - start_s, w = 2 pi /
  // period_s.
  double center_W_m[3] = {0, 0, 1};
  double amplitude_m[2] = {1, 1};
  double period_s = 10;
  double start_s = 0;
  // kHelix (also center_W_m, period_s, start_s): x = cx + r cos(w t'), y = cy + r sin(w t'),
  // z = cz + climb t'; yaw from yaw_rad to yaw_end_rad over yaw_turn_s (half-cosine).
  double radius_m = 1;
  double climb_mps = 0;
  double yaw_end_rad = 0;
  double yaw_turn_s = 10;
};

// IMU: specific force and angular rate in the body frame.
struct ImuSettings {
  bool enabled = true;
  double rate_hz = 500;
  double delay_s = 0;
  double accel_noise_density =
      0;  // [m/s^2/sqrt(Hz)] white noise; per-sample std = density * sqrt(rate_hz)
  double gyro_noise_density = 0;          // [rad/s/sqrt(Hz)]
  double accel_bias_rw = 0;               // [m/s^3/sqrt(Hz)] bias random walk
  double gyro_bias_rw = 0;                // [rad/s^2/sqrt(Hz)]
  double accel_bias_init[3] = {0, 0, 0};  // [m/s^2] bias at t = 0
  double gyro_bias_init[3] = {0, 0, 0};   // [rad/s]
};

// Optical flow (MTF-02-like): gyro-compensated body x/y ground velocity / range.
struct FlowSettings {
  bool enabled = true;
  double rate_hz = 100;
  double delay_s = 0;
  double noise_radps = 0;     // [rad/s] white noise std per sample
  double min_range_m = 0.02;  // flow invalid below (no focus) or above the range limits
  double max_range_m = 8.0;
};

// Downward range finder along body -z.
struct RangeSettings {
  bool enabled = true;
  double rate_hz = 100;
  double delay_s = 0;
  double noise_m = 0;   // [m] white noise std per sample
  double min_m = 0.02;  // invalid outside [min_m, max_m]
  double max_m = 8.0;
  double max_tilt_rad = 1.0;  // invalid when the beam is tilted further than this from vertical
};

// Ground-truth state (state-feedback mode).
struct TruthSettings {
  bool enabled = true;
  double rate_hz = 50;
  double delay_s = 0;
};

struct SensorSettings {
  ImuSettings imu;
  FlowSettings flow;
  RangeSettings range;
  TruthSettings truth;
};

// Motor model: first-order lag on rotor speed plus saturation.
struct MotorSettings {
  double time_constant_s = 0;  // 0 = ideal (the paper's plugin): speed = command
  double min_radps = 0;
  double max_radps = 1000;
};

// A force acting on the body's centre of mass for a while (world frame).
struct Gust {
  double t_s = 0;
  double duration_s = 0;
  double force_W_N[3] = {0, 0, 0};
};

struct Disturbances {
  double wind_W_N[3] = {0, 0, 0};  // constant force on the centre of mass, world frame
  std::vector<Gust> gusts;
  double mass_scale =
      1;  // plant mass = QuadParams mass * mass_scale (controller keeps the nominal)
  double inertia_scale = 1;   // plant inertia = QuadParams inertia * inertia_scale
  int weak_rotor_index = -1;  // -1 none; else this rotor's thrust and drag are scaled from t = 0
  double weak_rotor_thrust_scale = 1;
};

// Which sensor a fault hits.
enum class FaultTarget : uint8_t { kImu, kAccel, kGyro, kFlow, kRange, kTruth, kRotor };

enum class FaultKind : uint8_t {
  kStuck,       // the sensor repeats the last value it gave before the fault
  kDropout,     // no samples (valid bit cleared)
  kBiasStep,    // constant offset added to every component (value)
  kNan,         // samples become NaN with probability `probability` (seeded)
  kInf,         // samples become +Inf with probability `probability` (seeded)
  kThrustLoss,  // rotor `rotor` keeps value * its thrust (value 0 = rotor lost)
};

// One scheduled fault, active on [start_s, start_s + duration_s) (duration < 0: to the end).
struct Fault {
  FaultTarget target = FaultTarget::kImu;
  FaultKind kind = FaultKind::kDropout;
  double start_s = 0;
  double duration_s = -1;
  double value = 0;        // bias step amount (SI of the sensor) or thrust scale
  double probability = 1;  // kNan / kInf: chance per sample
  int rotor = 0;           // kThrustLoss: rotor index

  // True when the fault acts at time t_s.
  bool active(double t_s) const {
    return t_s >= start_s && (duration_s < 0 || t_s < start_s + duration_s);
  }
};

// The time window the report's error figures are taken over (docs/rig.md,
// "Metrics"); NaN = the default (from the first reference change, or 1 s, to the end).
struct ScoringWindow {
  double start_s = std::numeric_limits<double>::quiet_NaN();  // [s] in [0, duration_s)
  double end_s = std::numeric_limits<double>::quiet_NaN();    // [s] in (start_s, duration_s]
};

// One complete run description.
struct Scenario {
  std::string name;
  std::string description;
  std::string source_path;  // file it was loaded from
  std::string source_json;  // the file's JSON, normalised (for the run manifest)
  double duration_s = 10;
  double physics_dt_s = 0.001;
  double control_period_s = 0.02;
  double initial_state[12] = {0, 0, 0.15, 0, 0, 0,
                              0, 0, 0,    0, 0, 0};  // state layout of quad_params.hpp
  Reference reference;
  SensorSettings sensors;
  protocol::Estimator estimator = protocol::Estimator::kTruth;
  MotorSettings motor;
  Disturbances disturbances;
  std::vector<Fault> faults;
  ScoringWindow scoring;
  uint64_t seed = 1;  // default run seed (the rig's --seed overrides)

  // The reference at time t_s (what goes into SensorFrame.ref_*).
  ReferenceSample reference_at(double t_s) const;
};

// Coefficients c[0..5] (value = sum c[k] tau^k, tau in [0, h]) of the quintic that has
// value p0, slope v0, curvature a0 at tau = 0 and p1, v1, a1 at tau = h (h > 0). With zero
// slopes and curvatures at both ends: the minimum-jerk rest-to-rest move.
void quintic_hermite(double p0, double v0, double a0, double p1, double v1, double a1, double h,
                     double c[6]);

// Where scenario files are looked up: $NMPCM_SCENARIO_DIR if set, else the
// source tree's sim/scenarios (compiled in).
std::string scenario_dir();

// Loads a scenario by name (scenario_dir()/<name>.json) or by path (anything
// containing '/' or ending in .json). Throws ScenarioError naming the key.
Scenario load_scenario(const std::string& name_or_path);

// Parses a scenario from JSON text; `origin` names it in error messages.
Scenario parse_scenario(const std::string& json_text, const std::string& origin);

// Names (without .json) of every scenario in scenario_dir(), sorted.
std::vector<std::string> list_scenarios();

// The position reference as a polyline, for drawing (render_trajectory's
// ref_path): sampled every step_s over [0, duration_s] (a step: the initial
// position, then the target; waypoints: their positions, interpolated or held).
// Empty for attitude references, which have no position path.
std::vector<std::array<double, 3>> reference_path(const Scenario& s, double step_s = 0.05);

}  // namespace nmpcm::sim
