// Metric definitions of the rig, written once (DESIGN.md "Metrics"). Every
// report, the comparison table and `nmpcm-rig replay --report` go through
// these functions, so a number means the same thing everywhere.
#pragma once

#include <array>
#include <cstddef>
#include <limits>
#include <vector>

namespace nmpcm::metrics {

// Step-response figures of one scalar error signal.
struct StepMetrics {
  double step_size = 0.0;  // [m] |r_final - y(t_step)|; 0 = no step on this signal
  double settling_time_s =
      std::numeric_limits<double>::quiet_NaN();  // [s] from t_step; NaN = never settled
  bool settled = false;                          // the error is inside the band at the last sample
  double overshoot_pct = 0.0;                    // [%] max(0, max_t along(t)) / step_size * 100
  double rise_time_s = std::numeric_limits<double>::quiet_NaN();  // [s] 10 % -> 90 % of the step;
                                                                  // NaN = never reached 90 %
  double iae = 0.0;                                               // [m s]     int |e| dt
  double ise = 0.0;                                               // [m^2 s]   int e^2 dt
  double itae = 0.0;         // [m s^2]   int (t - t_step) |e| dt
  double itse = 0.0;         // [m^2 s^2] int (t - t_step) e^2 dt
  double final_error = 0.0;  // [m] |e| at the last sample
};

// Step response of the samples (t_s[i], err[i], along[i]), i = 0..n-1, t_s increasing:
//  err   = error magnitude |y - r_final| (>= 0),
//  along = signed error along the step direction ((y - r_final) . d, d the unit
//          step direction), positive beyond the target; this gives the overshoot.
// Only samples with t >= t_step_s count; times in the integrals run from t_step_s.
// Settling time: the last time err leaves the band (band_fraction * step_size),
// found by linear interpolation between the last sample outside the band and the
// next one; 0 if err never leaves the band; NaN if the last sample is outside.
// Rise time: from the first time the progress along the step (1 + along / step_size)
// reaches 10 % to the first time it reaches 90 %, both linearly interpolated.
// Integrals use the trapezoidal rule over the samples.
StepMetrics step_response(const double* t_s, const double* err, const double* along, size_t n,
                          double step_size, double t_step_s, double band_fraction = 0.05);

// One control tick as the tracking metrics see it.
struct TrackSample {
  double t_s = 0.0;            // [s] simulation time
  double pos_W_m[3] = {};      // [m] true position
  double ref_pos_W_m[3] = {};  // [m] position reference in effect at t_s (attitude: z = altitude)
  double euler_rad[3] = {};    // [rad] true roll, pitch, yaw
  double ref_yaw_rad = 0.0;    // [rad] yaw reference in effect at t_s
  double ref_att_rad[2] = {};  // [rad] roll, pitch references (attitude references only)
  bool attitude_ref =
      false;           // the reference of this tick is an attitude reference (RefMode::kAttitude)
  double u[4] = {};    // [N, N m x3] commanded inputs (MotorCommand.u)
  bool armed = false;  // the command was produced armed (counts for u_max and violations)
};

// Input bounds used by the constraint check (QuadParams defaults).
struct InputBounds {
  double u1_min_N = 17.5;
  double u1_max_N = 25.0;
  double torque_max_Nm = 0.1;
  double tolerance = 1e-4;  // float round-off on the wire is not a violation
};

// Tracking figures of a run: on the position error norm and per axis.
struct Tracking {
  StepMetrics norm;                 // e(t) = |p(t) - p_ref_final|
  std::array<StepMetrics, 3> axes;  // x, y, z: e_i = |p_i - r_i|
  std::array<double, 4> u_max{};    // max |U_i| over armed ticks
  double t_step_s = 0.0;            // [s] when the final reference took effect
  int input_violations = 0;         // armed ticks with any U_i outside InputBounds
  size_t samples = 0;
};

// Tracking metrics of the step to the final reference: the step starts at the
// first sample from which the reference stays equal to its final value; p0 is
// the position at that sample.
Tracking compute_tracking(const std::vector<TrackSample>& samples,
                          const InputBounds& bounds = InputBounds{});

// True if u violates the bounds (beyond the tolerance).
bool violates(const double u[4], const InputBounds& bounds);

// ---- Scoring: figures for every reference ------------------------------------

// Which figures describe a run (report.json "metric_set"), from its reference alone:
//  kAttitude   any tick carries an attitude reference;
//  kStep       the reference (position, yaw) changes at most once (a step or a hold);
//  kTrajectory it changes more than once (figure eight, waypoints, any moving reference).
enum class MetricSet { kStep, kTrajectory, kAttitude };
const char* metric_set_name(MetricSet set);  // "step", "trajectory", "attitude"
MetricSet classify_reference(const std::vector<TrackSample>& samples);

// Time of the first tick whose reference (position, yaw, roll, pitch or mode)
// differs from the tick before; NaN if it never changes.
double first_reference_change_s(const std::vector<TrackSample>& samples);

// The angle wrapped to [-pi, pi] (an angle error taken on the circle).
double wrap_pi(double angle_rad);

// The scoring window as a scenario asks for it; NaN = the default.
struct WindowRequest {
  double start_s = std::numeric_limits<double>::quiet_NaN();
  double end_s = std::numeric_limits<double>::quiet_NaN();
};

// Default start of the scoring window when the reference never changes [s].
inline constexpr double kDefaultScoringStart_s = 1.0;

// Statistics of an error magnitude |e| over the samples of the window.
// NaN when the window holds no sample.
struct ErrorStats {
  double rmse = std::numeric_limits<double>::quiet_NaN();   // sqrt(mean e^2) over the samples
  double p95 = std::numeric_limits<double>::quiet_NaN();    // nearest-rank 95th percentile of |e|
  double max = std::numeric_limits<double>::quiet_NaN();    // max |e|
  double final = std::numeric_limits<double>::quiet_NaN();  // |e| at the window's last sample
};

// The hover input and the bounds the input figures refer to. Defaults: the paper's
// quadrotor (2.11 kg x 9.8 m/s^2); the rig's report sets both from core::QuadParams.
struct InputModel {
  double hover[4] = {20.678, 0, 0, 0};  // [N, N m x3] u_hover = (m g, 0, 0, 0)
  InputBounds bounds;
};

// The figures of one run on every kind of reference.
struct Scoring {
  MetricSet set = MetricSet::kStep;
  double start_s = 0.0;            // [s] the window's start (inclusive)
  double end_s = 0.0;              // [s] the window's end (inclusive)
  const char* start_source = "";   // "scenario", "first reference change", "default"
  size_t samples = 0;              // ticks in the window
  ErrorStats norm;                 // [m] position error norm (attitude set: |z - z_ref| only)
  std::array<ErrorStats, 3> axes;  // [m] |p_i - r_i|, x y z
  std::array<bool, 3>
      axis_scored{};  // false: the reference does not set that axis (attitude: x, y)
  ErrorStats yaw;     // [rad] wrap_pi(psi - psi_ref) (rmse, max, p95, final)
  std::array<ErrorStats, 3>
      attitude;                      // [rad] roll, pitch, yaw errors (attitude set; NaN otherwise)
  std::array<double, 4> effort{};    // [N s, N m s x3] int |u_i - u_hover_i| dt over armed ticks
  double effort_total = 0.0;         // sum of the four (mixed units; a scalar for ranking)
  std::array<int, 4> bound_ticks{};  // armed ticks with u_i at or beyond a bound (within tolerance)
};

// Scoring of a run. Error figures: over the samples with start_s <= t <= end_s,
// start_s = the request's, else the first reference change, else
// kDefaultScoringStart_s; end_s = the request's, else the last sample. Input figures
// (effort, bound ticks): over every armed tick of the run, each tick's input held
// until the next tick (zero-order hold; the last tick for the previous interval).
Scoring compute_scoring(const std::vector<TrackSample>& samples,
                        const WindowRequest& window = WindowRequest{},
                        const InputModel& model = InputModel{});

// Statistics of the magnitudes |e_i| (i = 0..n-1): RMSE, p95, max, final. NaN for n = 0.
ErrorStats error_stats(const std::vector<double>& e);

// Nearest-rank percentile (p in [0, 100]) of the values; NaN for an empty set.
double percentile(std::vector<double> values, double p);

}  // namespace nmpcm::metrics
