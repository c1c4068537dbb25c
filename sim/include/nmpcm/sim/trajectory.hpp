// A scenario's reference as the trajectory the MCU is given (docs/protocol.md,
// "Trajectories"): piecewise polynomials of degree core::kTrajDegree in integer-microsecond
// segments, the upload's messages, and the host's own evaluation of them. Host only.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "nmpcm/core/ref_point.hpp"
#include "nmpcm/core/trajectory.hpp"
#include "nmpcm/protocol/messages.hpp"
#include "nmpcm/sim/scenario.hpp"

namespace nmpcm::sim {

// Largest fit error the conversion accepts for a fitted (figure-eight) segment [m]; the
// sampled maximum of each plan is TrajectoryPlan::max_fit_error_m.
inline constexpr double kTrajectoryFitTolerance_m = 1e-4;

// The segments that reproduce a scenario's reference on the trajectory clock (= sim time).
struct TrajectoryPlan {
  std::vector<protocol::TrajectorySegment> segments;  // trajectory_id 0 until upload_messages
  uint8_t loop_from = protocol::kNoLoop;  // figure eight, helix: the first segment of the period
  // [m, m, m, rad] x, y, z, yaw added per lap (a climbing helix: its climb per lap in z)
  float loop_offset[core::kTrajAxes] = {};
  uint64_t t0_us = 0;          // [us] sim time of the trajectory clock's 0
  double max_fit_error_m = 0;  // [m] largest deviation sampled on the fitted segments
};

// Converts the reference of s: steps and held waypoints/sticks are constant segments,
// linear ones degree 1, polynomial references their own quintics, a figure eight one
// period of quintic Hermite segments (position, velocity, acceleration matched at both
// ends; as many as keep the error within kTrajectoryFitTolerance_m) repeated by the loop,
// a helix its yaw turn fitted and then one lap looped (a climbing one with its climb per lap
// as the loop offset). Throws ScenarioError if more than max_segments are needed or the
// climb per lap is beyond protocol::kMaxLoopOffsetM.
TrajectoryPlan trajectory_plan(const Scenario& s, size_t max_segments = 254);

// The upload of plan under trajectory_id (> 0): the TrajectoryBegin (its CRC over the
// segments' payloads) and the segments, with the id set.
struct TrajectoryUpload {
  protocol::TrajectoryBegin begin{};
  std::vector<protocol::TrajectorySegment> segments;
};
TrajectoryUpload upload_messages(const TrajectoryPlan& plan, uint32_t trajectory_id);

// The host's evaluation of a plan's segments, in double (the MCU evaluates the same
// coefficients in float; core/trajectory.hpp).
class PlanEvaluator {
 public:
  explicit PlanEvaluator(const TrajectoryPlan& plan);
  ~PlanEvaluator();
  // The reference at sim time t_us.
  core::RefPoint<double> at(int64_t t_us);

 private:
  using Table = core::Trajectory<double, 255>;
  std::unique_ptr<Table> table_;
  core::TrajCursor cursor_;
  uint64_t t0_us_ = 0;
};

// Sim time [us] of the first whole microsecond u with u * 1e-6 >= t_s (0 for t_s <= 0): where
// a reference that switches at t_s (a step, a waypoint) switches for the rig, whose tick
// times are whole microseconds.
uint64_t first_us_at_or_after(double t_s);

// Human-readable refusal of a TrajectoryAck.reason.
const char* trajectory_refusal_name(uint8_t reason);

}  // namespace nmpcm::sim
