// Sensor models. Each sensor samples the truth at its own instants k / rate_hz,
// adds its noise and faults, and delivers the sample delay_s later. A frame carries
// the mean of the IMU, flow and range samples delivered since the previous frame
// (as a flight controller's driver averages a fast IMU), the newest truth sample.
#include "nmpcm/sim/sensors.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <random>

namespace nmpcm::sim {
namespace {

constexpr double kTimeEps_s = 1e-9;  // physics time accumulates rounding; sample instants are exact

enum Stream : uint32_t { kStreamImu = 0, kStreamFlow, kStreamRange, kStreamTruth, kStreamFaults };

// One measurement on its way to the frame.
struct Sample {
  double t_sample_s = 0;
  double t_deliver_s = 0;
  bool valid = false;  // false: dropped or out of range
  double v[12] = {};
};

// Sampling clock + delay line of one sensor. Delivered samples are accumulated until
// the next frame: the frame carries their mean (averaged) or the newest one (truth).
struct Channel {
  double rate_hz = 1, delay_s = 0;
  bool enabled = true;
  bool average = true;  // false: the newest sample (the truth state is not averaged)
  int width = 12;       // values per sample
  int64_t next_k = 0;
  std::deque<Sample> in_flight;
  int n_valid = 0;        // valid samples delivered since the last frame
  double sum[12] = {};    // per value: the sum of their finite values (the newest: !average)
  int n_finite[12] = {};  // per value: how many were finite
  double bad[12] = {};    // per value: the last non-finite one (a NaN / Inf fault)

  bool due(double t_s) const {
    return enabled && static_cast<double>(next_k) / rate_hz <= t_s + kTimeEps_s;
  }
  double next_time() const { return static_cast<double>(next_k) / rate_hz; }
  void deliver(double t_s) {
    while (!in_flight.empty() && in_flight.front().t_deliver_s <= t_s + kTimeEps_s) {
      const Sample& s = in_flight.front();
      if (s.valid) {
        if (!average) clear();
        for (int k = 0; k < width; ++k) {
          // A non-finite value (a NaN / Inf fault) is left out of the mean, as a driver
          // discards a corrupt sample; only a frame with no finite value carries it.
          if (std::isfinite(s.v[k])) {
            sum[k] += s.v[k];
            ++n_finite[k];
          } else {
            bad[k] = s.v[k];
          }
        }
        ++n_valid;
      }
      in_flight.pop_front();
    }
  }
  // Hands out the mean of the valid samples delivered since the last call; false if none.
  bool take(float* out, int n, int first = 0) const {
    if (n_valid == 0) return false;
    for (int k = first; k < first + n; ++k) {
      out[k - first] = static_cast<float>(n_finite[k] > 0 ? sum[k] / n_finite[k] : bad[k]);
    }
    return true;
  }
  void clear() {
    n_valid = 0;
    for (int k = 0; k < 12; ++k) {
      sum[k] = 0;
      n_finite[k] = 0;
    }
  }
};

bool hits(FaultTarget f, FaultTarget channel_target, int component_group) {
  // component_group: for the IMU, 0 = accel, 1 = gyro; otherwise unused.
  if (f == channel_target) return true;
  if (channel_target == FaultTarget::kImu)
    return (f == FaultTarget::kAccel && component_group == 0) ||
           (f == FaultTarget::kGyro && component_group == 1);
  return false;
}

}  // namespace

double reading_age_s(double rate_hz, double delay_s, double frame_period_s, double physics_dt_s) {
  if (!(rate_hz > 0) || !(frame_period_s > 0) || !(delay_s >= 0)) return delay_s;
  // The delivery rule of Channel::deliver: sample k is in the first frame at or after
  // k / rate_hz + delay_s (within kTimeEps_s).
  auto delivered_by = [&](int64_t k, double t_s) {
    return static_cast<double>(k) / rate_hz + delay_s <= t_s + kTimeEps_s;
  };
  // When sample k reads the truth: its instant, or the physics step at or after it.
  auto read_at = [&](int64_t k) {
    const double t = static_cast<double>(k) / rate_hz;
    if (!(physics_dt_s > 0)) return t;
    return std::ceil(t / physics_dt_s - kTimeEps_s / physics_dt_s) * physics_dt_s;
  };
  const int64_t j0 =
      static_cast<int64_t>(std::ceil((delay_s + 1.0 / rate_hz) / frame_period_s)) + 1;
  int64_t k = 0;
  while (delivered_by(k, static_cast<double>(j0 - 1) * frame_period_s)) ++k;
  double sum_s = 0;
  int frames = 0;
  for (int64_t j = j0; j < j0 + 1000; ++j) {
    const double t_frame_s = static_cast<double>(j) * frame_period_s;
    double ages_s = 0;
    int n = 0;
    for (; delivered_by(k, t_frame_s); ++k, ++n) {
      ages_s += t_frame_s - read_at(k);
    }
    if (n > 0) {
      sum_s += ages_s / n;
      ++frames;
    }
  }
  return frames > 0 ? sum_s / frames : delay_s;
}

void set_config_sensor_delays(const Scenario& sc, protocol::Config* cfg) {
  const bool ekf = sc.estimator == protocol::Estimator::kEkf;
  cfg->sensor_delays_valid = ekf ? 1 : 0;
  cfg->flow_delay_s =
      ekf ? static_cast<float>(reading_age_s(sc.sensors.flow.rate_hz, sc.sensors.flow.delay_s,
                                             sc.control_period_s, sc.physics_dt_s))
          : 0.0f;
  cfg->range_delay_s =
      ekf ? static_cast<float>(reading_age_s(sc.sensors.range.rate_hz, sc.sensors.range.delay_s,
                                             sc.control_period_s, sc.physics_dt_s))
          : 0.0f;
}

uint64_t derive_seed(uint64_t run_seed, uint32_t stream) {
  // splitmix64 of (seed, stream): independent, reproducible streams.
  uint64_t z = run_seed + 0x9E3779B97F4A7C15ull * (static_cast<uint64_t>(stream) + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

struct SensorSuite::Impl {
  SensorSettings cfg;
  uint64_t seed = 0;
  std::vector<Fault> faults;
  std::mt19937_64 rng_imu, rng_flow, rng_range, rng_faults;
  // One distribution per stream: std::normal_distribution caches its second
  // variate, so a shared one would couple the streams (changing the flow noise
  // would change the IMU samples).
  std::normal_distribution<double> normal_imu{0.0, 1.0}, normal_flow{0.0, 1.0},
      normal_range{0.0, 1.0};
  std::uniform_real_distribution<double> uniform{0.0, 1.0};
  Channel imu, flow, range, truth;
  double accel_bias[3] = {}, gyro_bias[3] = {};
  // Last clean value per channel before a stuck fault began.
  double stuck_imu[6] = {}, stuck_flow[2] = {}, stuck_range = 0, stuck_truth[12] = {};
  SensorStats stats;

  void init() {
    rng_imu.seed(derive_seed(seed, kStreamImu));
    rng_flow.seed(derive_seed(seed, kStreamFlow));
    rng_range.seed(derive_seed(seed, kStreamRange));
    rng_faults.seed(derive_seed(seed, kStreamFaults));
    normal_imu.reset();
    normal_flow.reset();
    normal_range.reset();
    uniform.reset();
    auto setup = [](Channel& c, bool en, double rate, double delay, int width, bool average) {
      c = Channel();
      c.enabled = en;
      c.rate_hz = rate;
      c.delay_s = delay;
      c.width = width;
      c.average = average;
    };
    setup(imu, cfg.imu.enabled, cfg.imu.rate_hz, cfg.imu.delay_s, 6, true);
    setup(flow, cfg.flow.enabled, cfg.flow.rate_hz, cfg.flow.delay_s, 2, true);
    setup(range, cfg.range.enabled, cfg.range.rate_hz, cfg.range.delay_s, 1, true);
    setup(truth, cfg.truth.enabled, cfg.truth.rate_hz, cfg.truth.delay_s, 12, false);
    for (int k = 0; k < 3; ++k) {
      accel_bias[k] = cfg.imu.accel_bias_init[k];
      gyro_bias[k] = cfg.imu.gyro_bias_init[k];
    }
    stats = SensorStats();
  }

  // Applies the active faults of one component group to v[0..n) at time t.
  // Returns false if the sample is dropped. `stuck` holds the last good value.
  bool apply_faults(FaultTarget target, int group, double t, double* v, int n, double* stuck) {
    bool keep = true, altered = false, stuck_now = false;
    for (const Fault& f : faults) {
      if (!hits(f.target, target, group) || !f.active(t)) continue;
      switch (f.kind) {
        case FaultKind::kStuck:
          stuck_now = true;
          break;
        case FaultKind::kDropout:
          keep = false;
          break;
        case FaultKind::kBiasStep:
          for (int k = 0; k < n; ++k) v[k] += f.value;
          altered = true;
          break;
        case FaultKind::kNan:
        case FaultKind::kInf:
          // Drawn for every sample, hit or not, so the fault stream does not
          // depend on the noise streams.
          if (uniform(rng_faults) < f.probability) {
            const double bad = f.kind == FaultKind::kNan ? std::numeric_limits<double>::quiet_NaN()
                                                         : std::numeric_limits<double>::infinity();
            for (int k = 0; k < n; ++k) v[k] = bad;
            altered = true;
          }
          break;
        case FaultKind::kThrustLoss:
          break;
      }
    }
    if (stuck_now) {
      for (int k = 0; k < n; ++k) v[k] = stuck[k];
      altered = true;
    } else {
      for (int k = 0; k < n; ++k) stuck[k] = v[k];
    }
    if (altered || !keep) ++stats.faulted_samples;
    return keep;
  }

  void sample_imu(double t, const PlantTruth& tr) {
    const double dt = 1.0 / cfg.imu.rate_hz;
    const double sa = cfg.imu.accel_noise_density * std::sqrt(cfg.imu.rate_hz);
    const double sg = cfg.imu.gyro_noise_density * std::sqrt(cfg.imu.rate_hz);
    const double ba = cfg.imu.accel_bias_rw * std::sqrt(dt);
    const double bg = cfg.imu.gyro_bias_rw * std::sqrt(dt);
    Sample s;
    s.t_sample_s = t;
    s.t_deliver_s = t + imu.delay_s;
    // Fixed draw order (bias walk, then noise; accel, then gyro) for determinism.
    for (int k = 0; k < 3; ++k) accel_bias[k] += ba * normal_imu(rng_imu);
    for (int k = 0; k < 3; ++k) gyro_bias[k] += bg * normal_imu(rng_imu);
    for (int k = 0; k < 3; ++k)
      s.v[k] = tr.specific_force_B_mps2[k] + accel_bias[k] + sa * normal_imu(rng_imu);
    for (int k = 0; k < 3; ++k)
      s.v[3 + k] = tr.omega_B_radps[k] + gyro_bias[k] + sg * normal_imu(rng_imu);
    const bool keep_a = apply_faults(FaultTarget::kImu, 0, t, s.v, 3, stuck_imu);
    const bool keep_g = apply_faults(FaultTarget::kImu, 1, t, s.v + 3, 3, stuck_imu + 3);
    s.valid = keep_a && keep_g;
    imu.in_flight.push_back(s);
    ++stats.imu_samples;
  }

  // Distance along body -z to the ground plane z = 0, or a negative value when
  // the beam misses it (upside down, or tilted beyond max_tilt).
  static double beam_range_m(const PlantTruth& tr, double max_tilt_rad) {
    const double cos_tilt = tr.R_WB[8];  // body z axis . world z
    if (cos_tilt < std::cos(max_tilt_rad) || cos_tilt <= 0 || tr.x[2] <= 0) return -1;
    return tr.x[2] / cos_tilt;
  }

  void sample_range(double t, const PlantTruth& tr) {
    Sample s;
    s.t_sample_s = t;
    s.t_deliver_s = t + range.delay_s;
    const double h = beam_range_m(tr, cfg.range.max_tilt_rad);
    const double noise = cfg.range.noise_m * normal_range(rng_range);  // drawn always: fixed stream
    const bool in_range = h >= cfg.range.min_m && h <= cfg.range.max_m;
    s.v[0] = h + noise;
    if (!in_range) ++stats.range_invalid;
    const bool keep = apply_faults(FaultTarget::kRange, 0, t, s.v, 1, &stuck_range);
    s.valid = in_range && keep;
    range.in_flight.push_back(s);
    ++stats.range_samples;
  }

  void sample_flow(double t, const PlantTruth& tr) {
    Sample s;
    s.t_sample_s = t;
    s.t_deliver_s = t + flow.delay_s;
    const double h = beam_range_m(tr, cfg.range.max_tilt_rad);
    const double n0 = cfg.flow.noise_radps * normal_flow(rng_flow);
    const double n1 = cfg.flow.noise_radps * normal_flow(rng_flow);
    const bool in_range = h >= cfg.flow.min_range_m && h <= cfg.flow.max_range_m;
    // Gyro-compensated flow: the translational part only, body x/y velocity over range.
    s.v[0] = in_range ? tr.vel_B_mps[0] / h + n0 : 0;
    s.v[1] = in_range ? tr.vel_B_mps[1] / h + n1 : 0;
    if (!in_range) ++stats.flow_invalid;
    const bool keep = apply_faults(FaultTarget::kFlow, 0, t, s.v, 2, stuck_flow);
    s.valid = in_range && keep;
    flow.in_flight.push_back(s);
    ++stats.flow_samples;
  }

  void sample_truth(double t, const PlantTruth& tr) {
    Sample s;
    s.t_sample_s = t;
    s.t_deliver_s = t + truth.delay_s;
    for (int k = 0; k < 12; ++k) s.v[k] = tr.x[k];
    s.valid = apply_faults(FaultTarget::kTruth, 0, t, s.v, 12, stuck_truth);
    truth.in_flight.push_back(s);
    ++stats.truth_samples;
  }

  void observe(const PlantTruth& tr) {
    const double t = tr.t_s;
    // Every sample instant up to now uses the newest truth (the caller steps
    // the physics at least as fast as the fastest sensor).
    while (imu.due(t)) {
      sample_imu(imu.next_time(), tr);
      ++imu.next_k;
    }
    while (flow.due(t)) {
      sample_flow(flow.next_time(), tr);
      ++flow.next_k;
    }
    while (range.due(t)) {
      sample_range(range.next_time(), tr);
      ++range.next_k;
    }
    while (truth.due(t)) {
      sample_truth(truth.next_time(), tr);
      ++truth.next_k;
    }
    for (Channel* c : {&imu, &flow, &range, &truth}) c->deliver(t);
  }
};

SensorSuite::SensorSuite(const SensorSettings& settings, uint64_t run_seed,
                         std::vector<Fault> faults)
    : impl_(std::make_unique<Impl>()) {
  impl_->cfg = settings;
  impl_->seed = run_seed;
  for (const Fault& f : faults)
    if (f.target != FaultTarget::kRotor) impl_->faults.push_back(f);
  impl_->init();
}

SensorSuite::~SensorSuite() = default;

void SensorSuite::observe(const PlantTruth& truth) {
  impl_->observe(truth);
}

bool SensorSuite::sample(double t_s, const PlantTruth& truth, protocol::SensorFrame* out) {
  Impl& s = *impl_;
  PlantTruth tr = truth;
  tr.t_s = t_s;
  s.observe(tr);
  out->sim_time_us = static_cast<uint64_t>(std::llround(t_s * 1e6));
  out->valid = 0;
  if (s.imu.take(out->accel_B_mps2, 3) && s.imu.take(out->gyro_B_radps, 3, 3)) {
    out->valid |= protocol::kValidImu;
  }
  if (s.flow.take(out->flow_B_radps, 2)) out->valid |= protocol::kValidFlow;
  if (s.range.take(&out->range_m, 1)) out->valid |= protocol::kValidRange;
  if (s.truth.take(out->truth_state, 12)) out->valid |= protocol::kValidTruth;
  for (Channel* c : {&s.imu, &s.flow, &s.range, &s.truth}) c->clear();
  return out->valid != 0;
}

void SensorSuite::add_fault(const Fault& fault) {
  if (fault.target != FaultTarget::kRotor) impl_->faults.push_back(fault);
}

void SensorSuite::reset() {
  impl_->init();
}

const SensorStats& SensorSuite::stats() const {
  return impl_->stats;
}

const SensorSettings& SensorSuite::settings() const {
  return impl_->cfg;
}

}  // namespace nmpcm::sim
