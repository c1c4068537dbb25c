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
  double rise_time_s =
      std::numeric_limits<double>::quiet_NaN();  // [s] 10 % -> 90 % of the step; NaN = never reached 90 %
  double iae = 0.0;                              // [m s]     int |e| dt
  double ise = 0.0;                              // [m^2 s]   int e^2 dt
  double itae = 0.0;                             // [m s^2]   int (t - t_step) |e| dt
  double itse = 0.0;                             // [m^2 s^2] int (t - t_step) e^2 dt
  double final_error = 0.0;                      // [m] |e| at the last sample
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
  double ref_pos_W_m[3] = {};  // [m] position reference in effect at t_s
  double u[4] = {};            // [N, N m x3] commanded inputs (MotorCommand.u)
  bool armed = false;          // the command was produced armed (counts for u_max and violations)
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

// Nearest-rank percentile (p in [0, 100]) of the values; NaN for an empty set.
double percentile(std::vector<double> values, double p);

}  // namespace nmpcm::metrics
