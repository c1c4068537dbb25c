// Sensor models, kept apart from the physics truth: IMU, optical flow, range
// finder and ground truth, each with its own rate, delay, noise, seed and
// faults. Same seed and same truth sequence -> bit-identical samples. Host only.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "nmpcm/protocol/messages.hpp"
#include "nmpcm/sim/quad_plant.hpp"
#include "nmpcm/sim/scenario.hpp"

namespace nmpcm::sim {

// Counters of what the sensor models produced and what faults did.
struct SensorStats {
  uint64_t imu_samples = 0, flow_samples = 0, range_samples = 0, truth_samples = 0;
  uint64_t flow_invalid = 0, range_invalid = 0;  // out of range / tilt
  uint64_t faulted_samples = 0;                  // samples altered or dropped by a fault
};

class SensorSuite {
 public:
  // run_seed: one seed per sensor is derived from it (imu, flow, range, faults).
  SensorSuite(const SensorSettings& settings, uint64_t run_seed, std::vector<Fault> faults = {});
  ~SensorSuite();

  // Feeds the truth at time t_s; call every physics step so each sensor
  // samples at its own rate (sample instants k / rate_hz) and delays are exact.
  void observe(const PlantTruth& truth);
  // observe(truth) at t_s, then fills the IMU/flow/range/truth fields of out
  // and sets out->valid bits; sim_time_us = t_s. IMU, flow and range: the mean
  // of the valid samples delivered since the previous frame (sample time +
  // delay <= t_s; a 500 Hz IMU in a 50 Hz frame stream: the mean of 10, so the
  // frame's white noise is the sample's / sqrt(10)); a dropped or out-of-range
  // sample is left out, and so is a non-finite value (NaN / Inf fault) unless
  // no finite one is left. Truth: the newest sample delivered. A group's bit is clear when
  // it is disabled, has no valid sample since the previous frame (none yet,
  // invalid, dropped). ref_* and sensor_seq are left alone. Returns true if any
  // bit is set. A sample is handed out once: no stale repeats (a 20 Hz sensor
  // in a 50 Hz frame stream is valid in every second or third frame). The
  // fields of a group whose bit is clear are left as they were.
  bool sample(double t_s, const PlantTruth& truth, protocol::SensorFrame* out);
  // Adds a fault at run time (sensor targets; rotor faults go to QuadPlant).
  void add_fault(const Fault& fault);
  // Back to t = 0 with the same seeds (bit-identical replay).
  void reset();
  const SensorStats& stats() const;
  const SensorSettings& settings() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Mean age [s] of a sensor's reading in the frames of a stream every frame_period_s (at
// t = j frame_period_s, as the rig samples): a frame carries the mean of the samples
// delivered since the previous one (instants k / rate_hz, each delay_s late), so its reading
// is delay_s plus how much older the mean of their instants is than the frame (100 Hz, 10 ms
// late, 20 ms frames: 15 ms; 15 ms late: 25 ms, the newest sample then 20 ms old). The mean
// over 1000 frames after the first delivery, frames without a sample left out. physics_dt_s
// > 0: a sample reads the truth of the first physics step at or after its instant (observe()),
// so a rate out of step with the physics reads up to one step younger.
double reading_age_s(double rate_hz, double delay_s, double frame_period_s,
                     double physics_dt_s = 0);

// Config's EKF delays for a scenario (Config.sensor_delays_valid, flow_delay_s,
// range_delay_s): the flow's and the range's reading_age_s at the control period with the
// EKF estimator; with the truth estimator none (valid 0: the truth state is used as it
// comes, whatever the truth sensor's delay).
void set_config_sensor_delays(const Scenario& sc, protocol::Config* cfg);

// Seed of sensor stream `stream` (0 imu, 1 flow, 2 range, 3 truth, 4 faults) from a run seed.
uint64_t derive_seed(uint64_t run_seed, uint32_t stream);

}  // namespace nmpcm::sim
