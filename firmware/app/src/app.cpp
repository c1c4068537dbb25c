// The NMPCM firmware application (see app.hpp and docs/firmware.md).
#include "nmpcm/app/app.hpp"

#include <cmath>
#include <cstring>
#include <initializer_list>

#include "nmpcm/core/full_state_reference.hpp"
#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/quad_model.hpp"

namespace nmpcm::app {

namespace {

using protocol::ConfigRefusal;
using protocol::ControllerKind;
using protocol::Estimator;
using protocol::FailsafeReason;
using protocol::SolverStatus;

// The core's solver status goes on the wire as protocol::SolverStatus, value for value
// (nmpc_step's cast); the protocol's extra kNotRun comes after the core's values.
template <core::SolverStatus kCore, SolverStatus kWire>
constexpr bool same_status() {
  return static_cast<uint8_t>(kCore) == static_cast<uint8_t>(kWire);
}
static_assert(same_status<core::SolverStatus::kOptimal, SolverStatus::kOptimal>(), "status");
static_assert(same_status<core::SolverStatus::kMaxIterations, SolverStatus::kMaxIterations>(),
              "status");
static_assert(same_status<core::SolverStatus::kInfeasible, SolverStatus::kInfeasible>(), "status");
static_assert(same_status<core::SolverStatus::kNanDetected, SolverStatus::kNanDetected>(),
              "status");
static_assert(static_cast<uint8_t>(SolverStatus::kNotRun) >
                  static_cast<uint8_t>(core::SolverStatus::kNanDetected),
              "kNotRun is the protocol's own value, after every core status");

// Accepted controller model mass [kg] (Config.mass_kg, 0 = keep).
constexpr float kMinMassKg = 0.5f;
constexpr float kMaxMassKg = 5.0f;

bool is_nmpc(ControllerKind k) {
  return k == ControllerKind::kNmpcPid || k == ControllerKind::kNmpcFull;
}

// Elapsed cycles -> us at cpu_hz (0 Hz: unknown, 0 us).
uint32_t cycles_to_us(uint32_t cycles, uint32_t cpu_hz) {
  if (cpu_hz == 0) return 0;
  const uint64_t us = static_cast<uint64_t>(cycles) * 1000000u / cpu_hz;
  return us > UINT32_MAX ? UINT32_MAX : static_cast<uint32_t>(us);
}

}  // namespace

App::App(Board& board) : board_(board) {}

void App::boot() {
  info_ = board_.info();
  decoder_.reset();
  tx_seq_ = 0;
  config_ = AppConfig{};
  counters_ = AppCounters{};
  armed_ = false;
  disarmed_since_failsafe_ = true;
  failsafe_ = FailsafeReason::kNone;
  const uint64_t now = board_.now_us();
  last_valid_sensor_us_ = now;
  failsafe_after_us_ = 0;
  next_status_us_ = now + kStatusPeriodUs;
  solver_failure_streak_ = 0;
  have_last_sensor_time_ = false;
  last_sensor_sim_us_ = 0;
  controller_primed_ = false;
  nmpc_prepared_ = false;
  unexpected_frames_ = 0;
  traj_.clear();
  traj_cursor_ = core::TrajCursor{};
  traj_cursor0_ = core::TrajCursor{};
  traj_active_id_ = 0;
  upload_id_ = 0;
  for (float& v : x_est_) v = 0.0f;
  for (float& v : u_last_) v = 0.0f;
  for (float& v : u_motor_) v = 0.0f;
  pid_.reset();
  paper_pid_.reset();
  ekf_.reset();
  configure_ekf_delays();
  reset_disturbance();
  reconfigure_controllers();
  safe_motors();
  board_.set_led(false);
}

void App::poll() {
  uint8_t buf[64];
  // Bounded: a flooding link cannot starve the time-driven work below.
  for (int chunk = 0; chunk < 64; ++chunk) {
    const size_t n = board_.read(buf, sizeof(buf));
    if (n == 0) break;
    on_bytes(buf, n);
  }
  service();
}

void App::on_bytes(const uint8_t* data, size_t n) {
  decoder_.feed(data, n, [this](const protocol::FrameView& f) { handle_frame(f); });
  sync_decoder_counters();
}

void App::sync_decoder_counters() {
  const protocol::DecoderStats& st = decoder_.stats();
  counters_.frames_ok = st.frames_ok;
  counters_.crc_errors = st.dropped_for(protocol::DropReason::kBadCrc);
  counters_.decode_errors = st.dropped_total() - counters_.crc_errors + unexpected_frames_;
}

void App::service() {
  const uint64_t now = board_.now_us();
  check_sensor_timeout(now);
  if (now >= next_status_us_) {
    send_status(now);
    next_status_us_ += kStatusPeriodUs;
    if (next_status_us_ <= now) next_status_us_ = now + kStatusPeriodUs;  // after a long stall
  }
}

uint64_t App::next_deadline_us() const {
  if (!armed()) return UINT64_MAX;
  // The timeout T is the bound by which the motors must be safe. The board runs service()
  // at most service_bound_us late (BoardInfo), so the App latches that much before T: at
  // a pass at or after last + T - bound, which comes no later than last + T. The margin is
  // capped at T / 2 so that a board's bound can never turn the timeout into nothing.
  const uint64_t timeout_us = static_cast<uint64_t>(config_.sensor_timeout_ms) * 1000u;
  uint64_t margin_us = info_.service_bound_us;
  if (margin_us > timeout_us / 2u) margin_us = timeout_us / 2u;
  return last_valid_sensor_us_ + (timeout_us - margin_us);
}

void App::check_sensor_timeout(uint64_t now_us) {
  if (!armed()) return;
  if (now_us >= next_deadline_us()) {
    ++counters_.sensor_timeouts;
    latch_failsafe(FailsafeReason::kSensorTimeout);
  }
}

void App::handle_frame(const protocol::FrameView& f) {
  const uint64_t rx_us = board_.now_us();
  switch (f.type) {
    case protocol::MsgType::kHello: {
      protocol::Hello m{};
      if (protocol::decode_payload(f, &m)) handle_hello(m);
      return;
    }
    case protocol::MsgType::kPing: {
      protocol::Ping m{};
      if (protocol::decode_payload(f, &m)) handle_ping(m, rx_us);
      return;
    }
    case protocol::MsgType::kConfig: {
      protocol::Config m{};
      if (protocol::decode_payload(f, &m)) handle_config(m);
      return;
    }
    case protocol::MsgType::kSensorFrame: {
      protocol::SensorFrame m{};
      if (protocol::decode_payload(f, &m)) handle_sensor(m, rx_us);
      return;
    }
    case protocol::MsgType::kTrajectoryBegin: {
      protocol::TrajectoryBegin m{};
      if (protocol::decode_payload(f, &m)) handle_trajectory_begin(m);
      return;
    }
    case protocol::MsgType::kTrajectorySegment: {
      protocol::TrajectorySegment m{};
      if (protocol::decode_payload(f, &m)) handle_trajectory_segment(m, f.payload, f.payload_len);
      return;
    }
    case protocol::MsgType::kLog:
      return;  // host text: nothing to do
    default:
      // A frame only the MCU sends (HelloAck, MotorCommand, ...): well formed, but not for us.
      ++unexpected_frames_;
      return;
  }
}

void App::handle_hello(const protocol::Hello& m) {
  // Answered whatever the host's schema: the host compares and refuses a mismatch.
  protocol::HelloAck a{};
  a.protocol_version = protocol::kProtocolVersion;
  a.schema_hash = protocol::kSchemaHash;
  a.host_nonce = m.host_nonce;
  const size_t cap = sizeof(a.build_id) - 1u;  // always NUL-terminated
  for (size_t i = 0; i < cap && kBuildId[i] != '\0'; ++i) a.build_id[i] = kBuildId[i];
  a.boot_counter = info_.boot_counter;
  a.board = static_cast<uint8_t>(info_.board);
  a.controller = static_cast<uint8_t>(config_.controller);
  a.horizon = static_cast<uint8_t>(config_.horizon);
  a.max_horizon = static_cast<uint8_t>(kMaxHorizon);
  a.integrator_steps = static_cast<uint8_t>(kIntegratorSteps);
  a.scalar_bytes = static_cast<uint8_t>(sizeof(float));
  a.ts_s = config_.ts_s;
  a.capabilities = info_.capabilities | static_cast<uint32_t>(protocol::kCapEkf) |
                   static_cast<uint32_t>(protocol::kCapNmpc);
  a.cpu_hz = info_.cpu_hz;
  send(a);
}

void App::handle_ping(const protocol::Ping& m, uint64_t rx_us) {
  protocol::Pong p{};
  p.ping_id = m.ping_id;
  p.host_tx_us = m.host_tx_us;
  p.mcu_rx_us = rx_us;
  p.mcu_tx_us = board_.now_us();
  send(p);
}

ConfigRefusal App::validate(const protocol::Config& m) const {
  const uint8_t kind = m.controller;
  if (kind > static_cast<uint8_t>(ControllerKind::kHold)) return ConfigRefusal::kBadController;
  // No code of its own for the estimator: an unknown one is a bad controller setup.
  if (m.estimator > static_cast<uint8_t>(Estimator::kEkf)) return ConfigRefusal::kBadController;
  if (m.arm > 1) return ConfigRefusal::kBadController;
  if (m.horizon > kMaxHorizon) return ConfigRefusal::kBadHorizon;
  if (m.sensor_timeout_ms > kMaxSensorTimeoutMs) return ConfigRefusal::kBadTimeout;
  if (!std::isfinite(m.ts_s) || (m.ts_s != 0.0f && (m.ts_s < kMinTsS || m.ts_s > kMaxTsS))) {
    return ConfigRefusal::kBadPeriod;
  }
  // The timeout must span at least two periods, or every tick would be a timeout.
  const float ts = m.ts_s != 0.0f ? m.ts_s : config_.ts_s;
  const uint16_t timeout_ms =
      m.sensor_timeout_ms != 0 ? m.sensor_timeout_ms : config_.sensor_timeout_ms;
  if (static_cast<float>(timeout_ms) < 2000.0f * ts) return ConfigRefusal::kBadTimeout;
  if (!std::isfinite(m.mass_kg) ||
      (m.mass_kg != 0.0f && (m.mass_kg < kMinMassKg || m.mass_kg > kMaxMassKg))) {
    return ConfigRefusal::kBadMass;
  }
  if (m.weights_valid > 1) return ConfigRefusal::kBadWeights;
  if (m.weights_valid == 1) {
    for (float w : m.stage_weights) {
      if (!std::isfinite(w) || w < 0.0f || w > kMaxWeight) return ConfigRefusal::kBadWeights;
    }
  }
  if (m.pid_gains > static_cast<uint8_t>(protocol::PidGains::kPaper)) {
    return ConfigRefusal::kBadPidGains;
  }
  if (m.sensor_delays_valid > 1) return ConfigRefusal::kBadSensorDelay;
  if (m.sensor_delays_valid == 1) {
    for (float d : {m.flow_delay_s, m.range_delay_s}) {
      if (!std::isfinite(d) || d < 0.0f || d > kMaxSensorDelayS) {
        return ConfigRefusal::kBadSensorDelay;
      }
    }
  }
  if (m.arm == 1 && failsafe_ != FailsafeReason::kNone && !disarmed_since_failsafe_) {
    return ConfigRefusal::kRearmNeedsDisarm;
  }
  return ConfigRefusal::kNone;
}

void App::handle_config(const protocol::Config& m) {
  protocol::ConfigAck ack{};
  ack.config_id = m.config_id;
  const ConfigRefusal why = validate(m);
  if (why != ConfigRefusal::kNone) {
    if (!protocol::finite_all(&m.ts_s, 1) || !protocol::finite_all(&m.mass_kg, 1) ||
        (m.weights_valid == 1 && !protocol::finite_all(m.stage_weights, 16)) ||
        (m.sensor_delays_valid == 1 && (!protocol::finite_all(&m.flow_delay_s, 1) ||
                                        !protocol::finite_all(&m.range_delay_s, 1)))) {
      ++counters_.nonfinite_inputs;
    }
    ack.accepted = 0;
    ack.reason = static_cast<uint8_t>(why);
    send(ack);
    return;
  }
  apply(m);
  ack.accepted = 1;
  ack.reason = static_cast<uint8_t>(ConfigRefusal::kNone);
  send(ack);
}

void App::apply(const protocol::Config& m) {
  const ControllerKind kind = static_cast<ControllerKind>(m.controller);
  const Estimator est = static_cast<Estimator>(m.estimator);
  if (est != config_.estimator) {
    ekf_.reset();
    reset_disturbance();
    have_last_sensor_time_ = false;
  }
  config_.controller = kind;
  config_.estimator = est;
  if (m.horizon != 0) config_.horizon = m.horizon;
  if (m.sensor_timeout_ms != 0) config_.sensor_timeout_ms = m.sensor_timeout_ms;
  if (m.ts_s != 0.0f) config_.ts_s = m.ts_s;
  if (m.mass_kg != 0.0f) config_.mass_kg = m.mass_kg;
  config_.weights_valid = m.weights_valid == 1;
  config_.pid_gains = static_cast<protocol::PidGains>(m.pid_gains);
  for (int i = 0; i < 16; ++i)
    config_.stage_weights[i] = config_.weights_valid ? m.stage_weights[i] : 0.0f;
  const Ekf<float>::Noise defaults = Ekf<float>::default_noise();
  config_.flow_delay_s = m.sensor_delays_valid == 1 ? m.flow_delay_s : defaults.flow_delay_s;
  config_.range_delay_s = m.sensor_delays_valid == 1 ? m.range_delay_s : defaults.range_delay_s;
  configure_ekf_delays();
  reconfigure_controllers();

  if (m.arm == 1) {
    if (!armed()) {
      // Fresh start: clear a latched failsafe (validate() checked the disarm before it).
      failsafe_ = FailsafeReason::kNone;
      failsafe_after_us_ = 0;
      armed_ = true;
      pid_.reset();
      paper_pid_.reset();
      // The EKF starts over from the next IMU frame (on the ground or in flight): nothing a
      // previous flight or a hostile frame left in it carries into this one.
      ekf_.reset();
      reset_disturbance();
      have_last_sensor_time_ = false;
      solver_failure_streak_ = 0;
      controller_primed_ = false;
      nmpc_prepared_ = false;
      last_valid_sensor_us_ = board_.now_us();  // the sensor timeout counts from arming
      board_.set_led(true);
    }
  } else {
    armed_ = false;
    disarmed_since_failsafe_ = true;
    safe_motors();
    board_.set_led(false);
  }
}

void App::configure_ekf_delays() {
  // The delays change only which past prediction a reading is compared with: the filter
  // keeps its state (a running EKF told new delays goes on from where it is).
  Ekf<float>::Noise n = Ekf<float>::default_noise();
  n.flow_delay_s = config_.flow_delay_s;
  n.range_delay_s = config_.range_delay_s;
  ekf_.set_noise(n);
}

void App::reconfigure_controllers() {
  core::QuadParams qp{};
  qp.mass_kg = static_cast<double>(config_.mass_kg);
  pid_.set_gains(core::CascadedPid<float>::default_gains(qp));
  const core::CostLayout layout = config_.controller == ControllerKind::kNmpcPid
                                      ? core::CostLayout::kPaper
                                      : core::CostLayout::kFullState;
  Nmpc::Settings s = Nmpc::default_settings(layout);
  s.horizon = config_.horizon;
  s.ts_s = config_.ts_s;
  if (layout == core::CostLayout::kFullState) {
    s.ts_s = config_.ts_s * static_cast<float>(core::kFullStateIntervalPeriods);  // 1 s horizon
    // Gusts: no more tilt than the 0.1 N m torques take back in time when a gust ends
    // (kFullStateMaxTiltRad).
    for (int j = 0; j < s.num_soft; ++j) {
      if (s.soft[j].state == core::kPhi || s.soft[j].state == core::kTheta) {
        s.soft[j].lower = -kFullStateMaxTiltRad;
        s.soft[j].upper = kFullStateMaxTiltRad;
      }
    }
  }
  s.model.mass_kg = config_.mass_kg;
  if (layout == core::CostLayout::kFullState) {
    s.model.ixx_kgm2 *= kFullStateInertiaScale;
    s.model.iyy_kgm2 *= kFullStateInertiaScale;
    s.model.izz_kgm2 *= kFullStateInertiaScale;
  }
  if (config_.weights_valid) {
    Nmpc::default_weights(layout, s.W, s.WN);  // WN stays the layout's
    for (int i = 0; i < Nmpc::ny(layout); ++i) s.W[i] = config_.stage_weights[i];
    s.use_custom_weights = true;
  }
  // validate() keeps every field inside what configure() accepts; if it still refused,
  // the previous configuration stays and the controller runs on it.
  (void)nmpc_.configure(s);
  controller_primed_ = false;
  nmpc_prepared_ = false;
}

void App::latch_failsafe(FailsafeReason why) {
  const bool first = failsafe_ == FailsafeReason::kNone;
  if (first) failsafe_ = why;
  disarmed_since_failsafe_ = false;
  safe_motors();
  // The latch's MCU time, once the motors have the safe command (reported in Status).
  if (first) {
    const uint64_t now = board_.now_us();
    const uint64_t after = now > last_valid_sensor_us_ ? now - last_valid_sensor_us_ : 0u;
    failsafe_after_us_ = after > UINT32_MAX ? UINT32_MAX : static_cast<uint32_t>(after);
  }
  board_.set_led(false);
}

void App::safe_motors() {
  for (float& w : rotor_radps_) w = 0.0f;
  for (float& u : u_last_) u = 0.0f;
  board_.set_motors(rotor_radps_);
}

void App::send_status(uint64_t now_us) {
  protocol::Status s{};
  s.uptime_us = now_us;
  s.boot_counter = info_.boot_counter;
  s.armed = armed() ? 1 : 0;
  s.failsafe = static_cast<uint8_t>(failsafe_);
  s.controller = static_cast<uint8_t>(config_.controller);
  s.frames_ok = counters_.frames_ok;
  s.crc_errors = counters_.crc_errors;
  s.decode_errors = counters_.decode_errors;
  s.loop_overruns = counters_.loop_overruns;
  s.solver_failures = counters_.solver_failures;
  s.sensor_timeouts = counters_.sensor_timeouts;
  s.stack_free_bytes = board_.stack_free_bytes();
  s.last_sensor_us = last_valid_sensor_us_;
  s.failsafe_us = failsafe_time_us();
  send(s);
}

template <class Msg>
void App::send(const Msg& msg) {
  const size_t n = protocol::encode_frame(msg, tx_seq_, tx_buf_, sizeof(tx_buf_));
  ++tx_seq_;
  if (n == 0) return;
  if (board_.write(tx_buf_, n) != n) ++counters_.tx_shortfalls;
}

bool App::sensor_finite(const protocol::SensorFrame& m) const {
  using protocol::finite_all;
  bool ok =
      finite_all(m.ref_pos_W_m, 3) && finite_all(&m.ref_yaw_rad, 1) && finite_all(m.ref_att_rad, 2);
  if ((m.valid & protocol::kValidImu) != 0) {
    ok = ok && finite_all(m.accel_B_mps2, 3) && finite_all(m.gyro_B_radps, 3);
  }
  if ((m.valid & protocol::kValidFlow) != 0) ok = ok && finite_all(m.flow_B_radps, 2);
  if ((m.valid & protocol::kValidRange) != 0) ok = ok && finite_all(&m.range_m, 1);
  if ((m.valid & protocol::kValidTruth) != 0) ok = ok && finite_all(m.truth_state, 12);
  return ok;
}

bool App::estimate(const protocol::SensorFrame& m, float dt_s) {
  if (config_.estimator == Estimator::kTruth) {
    if ((m.valid & protocol::kValidTruth) == 0) return false;
    for (int i = 0; i < 12; ++i) x_est_[i] = m.truth_state[i];
    return true;
  }
  if ((m.valid & protocol::kValidImu) == 0) return false;
  const bool range_ok = (m.valid & protocol::kValidRange) != 0;
  if (!ekf_.initialized()) {
    if (ekf_.init(m.accel_B_mps2, m.range_m, range_ok) != EkfStatus::kOk) return false;
  } else {
    (void)ekf_.predict(m.accel_B_mps2, m.gyro_B_radps, dt_s);
  }
  if (range_ok) (void)ekf_.update_range(m.range_m);
  if (range_ok && (m.valid & protocol::kValidFlow) != 0) {
    (void)ekf_.update_flow(m.flow_B_radps, m.range_m);
  }
  float x[12];
  ekf_.state12(x);
  // The EKF's Euler rates use the raw gyro sample of this frame.
  if (!protocol::finite_all(x, 12)) return false;
  for (int i = 0; i < 12; ++i) x_est_[i] = x[i];
  return true;
}

void App::handle_sensor(const protocol::SensorFrame& m, uint64_t rx_us) {
  check_sensor_timeout(rx_us);
  ++counters_.control_ticks;

  protocol::MotorCommand cmd{};
  cmd.sensor_seq = m.sensor_seq;
  cmd.t_rx_us = rx_us;
  cmd.controller = static_cast<uint8_t>(config_.controller);
  cmd.solver_status = static_cast<uint8_t>(SolverStatus::kNotRun);

  // dt from the frames' own sample times (the NMPC assumes ts_s; the PID integrates dt).
  float dt_s = config_.ts_s;
  if (have_last_sensor_time_ && m.sim_time_us > last_sensor_sim_us_) {
    dt_s = static_cast<float>(m.sim_time_us - last_sensor_sim_us_) * 1e-6f;
  } else if (have_last_sensor_time_) {
    dt_s = 0.0f;  // repeated or reordered sample: no integration
  }

  tick_dt_s_ = have_last_sensor_time_ ? dt_s : 0.0f;  // first sample: integrators frozen
  bool valid = false;
  if (!sensor_finite(m)) {
    ++counters_.nonfinite_inputs;
    if (armed()) latch_failsafe(FailsafeReason::kNonFinite);
  } else if (estimate(m, dt_s)) {
    valid = true;
    update_disturbance(m, tick_dt_s_);
    // Frozen while a failsafe is latched: Status then reports the frame the latch followed.
    if (failsafe_ == FailsafeReason::kNone) last_valid_sensor_us_ = rx_us;
    have_last_sensor_time_ = true;
    last_sensor_sim_us_ = m.sim_time_us;
  }

  cmd.t_solve_start_us = board_.now_us();
  uint32_t solve_cycles = 0;
  float u[4] = {0.0f, 0.0f, 0.0f, 0.0f};
  uint16_t flags = 0;
  if (armed() && valid && config_.controller != ControllerKind::kHold) {
    const uint32_t c0 = board_.cycles();
    uint16_t qp_iterations = 0;
    bool fallback = false;
    const SolverStatus st = run_controller(m, u, &qp_iterations, &fallback);
    float rotor[4];
    uint8_t sat_mask = 0;
    const core::MixStatus ms = mixer_.mix(u, rotor, &sat_mask);
    solve_cycles = board_.cycles() - c0;
    cmd.qp_iterations = qp_iterations;
    cmd.solver_status = static_cast<uint8_t>(st);
    if (fallback) flags = static_cast<uint16_t>(flags | protocol::kFlagFallback);
    if (ms == core::MixStatus::kNonFinite || !protocol::finite_all(rotor, 4)) {
      ++counters_.nonfinite_inputs;
      latch_failsafe(FailsafeReason::kNonFinite);
    } else if (armed()) {  // run_controller() may have latched the solver-failure failsafe
      if (ms == core::MixStatus::kSaturated || command_saturated(u)) {
        flags = static_cast<uint16_t>(flags | protocol::kFlagSaturated);
      }
      for (int i = 0; i < 4; ++i) {
        rotor_radps_[i] = rotor[i];
        u_last_[i] = u[i];
      }
      board_.set_motors(rotor_radps_);
    }
  } else if (armed() && !valid) {
    // A finite frame without the data the estimator needs: hold the last command until
    // the sensor timeout decides.
    for (int i = 0; i < 4; ++i) u[i] = u_last_[i];
  } else if (!armed() || config_.controller == ControllerKind::kHold) {
    // Disarmed, in failsafe, or the host drives the plant: the safe command.
    if (rotor_radps_[0] != 0.0f || rotor_radps_[1] != 0.0f || rotor_radps_[2] != 0.0f ||
        rotor_radps_[3] != 0.0f) {
      safe_motors();
    }
  }
  cmd.t_solve_end_us = board_.now_us();
  cmd.solve_cycles = solve_cycles;
  cmd.solve_us = cycles_to_us(solve_cycles, info_.cpu_hz);
  if (cmd.solve_us > static_cast<uint32_t>(config_.ts_s * 1e6f)) ++counters_.loop_overruns;
  for (int i = 0; i < 4; ++i) {
    cmd.rotor_radps[i] = rotor_radps_[i];
    cmd.u[i] = armed() ? u[i] : 0.0f;
  }
  if (armed()) flags = static_cast<uint16_t>(flags | protocol::kFlagArmed);
  if (failsafe_ != FailsafeReason::kNone) {
    flags = static_cast<uint16_t>(flags | protocol::kFlagFailsafe);
  }
  if (config_.estimator == Estimator::kEkf) {
    flags = static_cast<uint16_t>(flags | protocol::kFlagEstimatorEkf);
  }
  cmd.flags = flags;
  cmd.t_tx_us = board_.now_us();
  send(cmd);

  // RTI preparation for the next tick, after the command left: only feedback() sits
  // between a SensorFrame and its MotorCommand.
  if (armed() && is_nmpc(config_.controller) && controller_primed_) {
    nmpc_.prepare();
    nmpc_prepared_ = true;
  }
}

SolverStatus App::run_controller(const protocol::SensorFrame& m, float u[4],
                                 uint16_t* qp_iterations, bool* fallback) {
  *qp_iterations = 0;
  *fallback = false;
  const float* x = x_est_;
  const int n = nmpc_.settings().horizon;
  const core::RefPoint<float> r0 = reference_stage(m, 0);
  const Preview preview{this, &m, &r0};
  // The PID runs on every tick: it is the kPid command, the NMPC-PID's reference source
  // and the fallback when a solve fails. It tracks the present reference (stage 0), with
  // feed-forward when the preview is smooth.
  const float dt = tick_dt_s_;
  feed_disturbance();
  core::CascadedPid<float>::Output pid{};
  if (config_.pid_gains == protocol::PidGains::kPaper) {
    const core::PaperPid<float>::Output o = paper_pid_.update(x, r0, dt);
    for (int i = 0; i < 4; ++i) pid.u[i] = o.u[i];
    pid.phi_ref_rad = o.phi_ref_rad;
    pid.theta_ref_rad = o.theta_ref_rad;
  } else {
    pid = pid_.update(x, r0, dt);
  }
  for (int i = 0; i < 4; ++i) u[i] = pid.u[i];
  if (config_.pid_gains == protocol::PidGains::kPaper) {
    const float tilt = pid_.gains().max_tilt_rad;
    pid_tilt_clamped_ = std::fabs(pid.phi_ref_rad) >= tilt || std::fabs(pid.theta_ref_rad) >= tilt;
  } else {
    pid_tilt_clamped_ = pid_.tilt_clamped();
  }
  if (config_.controller == ControllerKind::kPid) return SolverStatus::kNotRun;

  // The full-state NMPC plans from the state the motors' lag will have brought (its
  // references are kFullStateMotorLagS ahead too: reference_stage()).
  float x_lead[12];
  if (config_.controller == ControllerKind::kNmpcFull) {
    predict_over_motor_lag(x_lead);
    x = x_lead;
  }
  // Yaw reference unwrapped next to the current yaw, so the NMPC never turns the long way.
  const float psi_ref = core::yaw_near(x[core::kPsi], r0.yaw);
  float y[Nmpc::kMaxNy] = {};
  float yN[Nmpc::kMaxNyN] = {};
  const float hover = config_.mass_kg * 9.8f;
  bool per_stage = false;
  if (config_.controller == ControllerKind::kNmpcPid) {
    // Paper layout y = [z phi theta psi U1 U2 U3 U4]: attitude and input references from the PID.
    y[0] = r0.pos_W[2];
    y[1] = pid.phi_ref_rad;
    y[2] = pid.theta_ref_rad;
    // Yaw: the tuned PID's reference on its braking profile (the raw setpoint makes the
    // 0.2 s horizon turn a 3 rad step faster than the torque bound can stop: 31 % overshoot).
    y[3] = config_.pid_gains == protocol::PidGains::kPaper ? psi_ref : pid.psi_ref_rad;
    for (int i = 0; i < 4; ++i) y[4 + i] = pid.u[i];
    for (int i = 0; i < 4; ++i) yN[i] = y[i];
  } else if (r0.smooth && !r0.attitude) {
    // Full state, smooth trajectory: every stage its own reference (flatness).
    per_stage = true;
  } else {
    // Full state y = [x(12) u(4)]: the guidance law of core/full_state_reference.hpp toward
    // the setpoint (carrot position, velocity toward it), hover thrust (attitude mode: x/y
    // held where they are, roll/pitch from the sticks).
    core::full_state_reference(x, r0.pos_W, psi_ref, hover,
                               core::full_state_guidance_defaults<float>(), r0.attitude, r0.att, y,
                               yN);
    // Offset-free: the attitude and thrust that hold the reference against the disturbance.
    const float no_accel_ref[3] = {0.0f, 0.0f, 0.0f};
    core::offset_free_full_state_reference(no_accel_ref, dist_accel_W_, 9.8f, config_.mass_kg,
                                           r0.attitude, y, yN);
    // Yaw: at most what the yaw-rate reference covers over the horizon ahead of the yaw. The
    // 1 s plan's terminal attitude weight otherwise asks for the whole step by its end, faster
    // than the yaw torque can stop (3 rad steps: 12 % overshoot); the yaw-rate guidance
    // (full_state_reference.hpp) sets the pace.
    const float lead = y[core::kPsi] - x[core::kPsi];
    const float horizon_s = static_cast<float>(n) * nmpc_.settings().ts_s;
    const float max_lead = std::fabs(y[core::kPsiDot]) * horizon_s;
    if (max_lead > 0.0f && std::fabs(lead) > max_lead)
      y[core::kPsi] = yN[core::kPsi] = x[core::kPsi] + (lead > 0.0f ? max_lead : -max_lead);
  }
  if (!controller_primed_) {
    float u0[4] = {hover, 0.0f, 0.0f, 0.0f};
    nmpc_.reset_trajectory(x, u0);
    controller_primed_ = true;
    nmpc_prepared_ = false;
  }
  if (per_stage) {
    // Offset-free: every stage's thrust and attitude hold its acceleration against the
    // disturbance (the prediction model adds it: docs/controller.md, "Disturbance estimate").
    const OffsetFreePreview stages{&preview, dist_accel_W_};
    core::full_state_preview_reference(
        x, stages, n, nmpc_.settings().ts_s, config_.mass_kg, 9.8f,
        core::full_state_guidance_defaults<float>(),
        [this](int k, const float* yk) { nmpc_.set_reference(k, yk); });
  } else {
    nmpc_.set_reference_constant(y, yN);
  }
  float u_nmpc[4];
  const core::SolverStatus cs = nmpc_.feedback(x, u_nmpc);
  nmpc_prepared_ = false;
  const int it = nmpc_.qp_iterations();
  *qp_iterations = static_cast<uint16_t>(it < 0 ? 0 : (it > 65535 ? 65535 : it));
  const SolverStatus st = static_cast<SolverStatus>(static_cast<uint8_t>(cs));
  if (st != SolverStatus::kOptimal) ++counters_.solver_failures;
  const bool failed = st == SolverStatus::kInfeasible || st == SolverStatus::kNanDetected ||
                      !protocol::finite_all(u_nmpc, 4);
  if (failed) {
    // The PID's command this tick; a streak of failures latches the failsafe. The NMPC's
    // iterate is not trusted after a failure: the next tick restarts it from the estimate
    // (cold start, no warm active set) instead of shifting it.
    *fallback = true;
    controller_primed_ = false;
    if (++solver_failure_streak_ >= kSolverFailureStreak) {
      latch_failsafe(FailsafeReason::kSolverFailures);
    }
    return st == SolverStatus::kOptimal ? SolverStatus::kNanDetected : st;
  }
  solver_failure_streak_ = 0;
  for (int i = 0; i < 4; ++i) u[i] = u_nmpc[i];
  return st;
}

void App::predict_over_motor_lag(float x_out[12]) {
  // First-order lag of time constant tau on the commands (the rig's motors: on the rotor
  // speeds; to first order the same on U). Over a tick, U_motor moves towards the command
  // in force by 1 - e^(-dt / tau).
  constexpr float tau = kFullStateMotorLagS;
  if (!controller_primed_) {
    // Arming or a restart: the rotors at hover, as the NMPC's own first plan assumes.
    u_motor_[0] = config_.mass_kg * 9.8f;
    u_motor_[1] = u_motor_[2] = u_motor_[3] = 0.0f;
  } else {
    const float a = std::exp(-tick_dt_s_ / tau);
    for (int i = 0; i < 4; ++i) u_motor_[i] = u_last_[i] + (u_motor_[i] - u_last_[i]) * a;
  }
  const float* u_cmd = controller_primed_ ? u_last_ : u_motor_;
  // Over the next tau, U_motor continues towards the command in force (the new one acts,
  // to first order, tau later: what the plan starts from). Its mean over [0, tau] is
  // u_cmd + (u_motor - u_cmd) (1 - 1/e); one RK4 step of the model under that mean.
  constexpr float kMeanDecay = 0.63212056f;  // 1 - e^-1
  float u_mean[4];
  for (int i = 0; i < 4; ++i) u_mean[i] = u_cmd[i] + (u_motor_[i] - u_cmd[i]) * kMeanDecay;
  core::Rk4<core::QuadModel<float>, 1>::integrate(nmpc_.model(), x_est_, u_mean, tau, x_out);
}

// Offset-free control: the disturbance estimate (docs/controller.md, "Disturbance estimate").

void App::reset_disturbance() {
  dist_obs_.reset();
  for (float& d : dist_accel_W_) d = 0.0f;
}

void App::update_disturbance(const protocol::SensorFrame& m, float dt_s) {
  // Held (not observable) while disarmed or with the thrust off: the ground's reaction or
  // the idle rotors would read as a force. Below 5 cm, on the ground, likewise.
  const float u1 = u_last_[0];
  const bool flying = armed() && u1 > 0.5f * config_.mass_kg * 9.8f;
  if (config_.estimator == Estimator::kEkf) {
    const bool range_ok = (m.valid & protocol::kValidRange) != 0 && m.range_m > 0.05f;
    const bool imu_ok = (m.valid & protocol::kValidImu) != 0;
    const bool observable = flying && imu_ok && range_ok && x_est_[core::kZ] > 0.05f;
    (void)ekf_.update_disturbance(m.accel_B_mps2, u1, config_.mass_kg, dt_s, observable);
    for (int i = 0; i < 3; ++i) dist_accel_W_[i] = ekf_.disturbance_accel()[i];
    return;
  }
  // Truth: the observer differentiates the velocity (it holds itself on the ground, at low
  // thrust and on a bad dt); it sees every sample so the next difference is over one tick.
  (void)dist_obs_.update(x_est_, dt_s, flying ? u1 : 0.0f, config_.mass_kg, 9.8f);
  for (int i = 0; i < 3; ++i) dist_accel_W_[i] = dist_obs_.accel()[i];
}

void App::feed_disturbance() {
  pid_.set_disturbance_accel(dist_accel_W_);
  nmpc_.set_disturbance_accel(dist_accel_W_);
}

bool App::command_saturated(const float u[4]) const {
  const core::QuadModel<float>::Params& p = nmpc_.model().params();
  if (u[0] <= p.u1_min_N || u[0] >= p.u1_max_N) return true;
  for (int i = 1; i < 4; ++i) {
    if (std::fabs(u[i]) >= p.torque_max_Nm) return true;
  }
  if (config_.controller != ControllerKind::kNmpcFull) {
    // The PID's position loop at a tilt clamp (the PID alone and the NMPC-PID's references).
    if (pid_tilt_clamped_) return true;
  }
  return false;
}

// ---- Trajectories: the upload and the reference preview -------------------------------

bool App::trajectory_in_force(const protocol::SensorFrame& m) const {
  return m.ref_mode == static_cast<uint8_t>(protocol::RefMode::kTrajectory) &&
         traj_active_id_ != 0 && !traj_.empty();
}

core::RefPoint<float> App::reference_stage(const protocol::SensorFrame& m, int k) {
  if (trajectory_in_force(m)) {
    // The trajectory clock in whole us: the segment boundaries are exact, and the stage
    // times are the host's t + k Ts to the microsecond (Ts the NMPC's shooting interval).
    // The full-state NMPC plans from the state kFullStateMotorLagS ahead
    // (predict_over_motor_lag()): its stages are that much later.
    const int64_t lead_us = config_.controller == ControllerKind::kNmpcFull
                                ? static_cast<int64_t>(kFullStateMotorLagS * 1e6f + 0.5f)
                                : 0;
    const int64_t t0 =
        (m.sim_time_us >= traj_t0_us_ ? static_cast<int64_t>(m.sim_time_us - traj_t0_us_)
                                      : -static_cast<int64_t>(traj_t0_us_ - m.sim_time_us)) +
        lead_us;
    // Stage k of the full-state NMPC is k of its shooting intervals ahead; the PID and the
    // paper layout read stage 0 only (their interval is the control period).
    const float ts =
        config_.controller == ControllerKind::kNmpcFull ? nmpc_.settings().ts_s : config_.ts_s;
    const int64_t ts_us = static_cast<int64_t>(ts * 1e6f + 0.5f);
    // Stage 0 from its own cursor (the clock only moves on: no search from the first
    // segment each tick); the later stages walk on from where stage 0 found its segment.
    if (k == 0) {
      const core::RefPoint<float> r = traj_.at(t0, &traj_cursor0_);
      traj_cursor_ = traj_cursor0_;
      return r;
    }
    return traj_.at(t0 + k * ts_us, &traj_cursor_);
  }
  // A kTrajectory frame without a trajectory in force flies its setpoint, counted once a
  // tick (stage 0: every controller reads it once; only a smooth stage 0, which needs a
  // trajectory in force, makes the full-state NMPC read it again).
  if (k == 0 && m.ref_mode == static_cast<uint8_t>(protocol::RefMode::kTrajectory)) {
    ++counters_.trajectory_fallbacks;
  }
  const bool attitude = m.ref_mode == static_cast<uint8_t>(protocol::RefMode::kAttitude);
  return core::setpoint_ref(m.ref_pos_W_m, m.ref_yaw_rad, attitude, m.ref_att_rad);
}

void App::reference_preview(const protocol::SensorFrame& m, int n, core::RefPoint<float>* out) {
  for (int k = 0; k < n; ++k) out[k] = reference_stage(m, k);
}

void App::send_trajectory_ack(uint32_t id, uint8_t index, protocol::TrajectoryRefusal why) {
  protocol::TrajectoryAck a{};
  a.trajectory_id = id;
  a.index = index;
  a.accepted = why == protocol::TrajectoryRefusal::kNone ? 1 : 0;
  a.reason = static_cast<uint8_t>(why);
  a.received = static_cast<uint8_t>(traj_.size());
  a.capacity = static_cast<uint8_t>(kMaxTrajSegments);
  a.active_id = traj_active_id_;
  send(a);
}

void App::handle_trajectory_begin(const protocol::TrajectoryBegin& m) {
  using protocol::TrajectoryRefusal;
  // Armed (a latched failsafe too, until the disarm): the trajectory being flown stays.
  if (armed_) {
    send_trajectory_ack(m.trajectory_id, protocol::kAckBegin, TrajectoryRefusal::kArmed);
    return;
  }
  // Whatever the answer, the table is rewritten from here: the old trajectory is gone.
  traj_.clear();
  traj_active_id_ = 0;
  upload_id_ = 0;
  TrajectoryRefusal why = TrajectoryRefusal::kNone;
  if (m.segment_count == 0 || m.segment_count > kMaxTrajSegments) {
    why = TrajectoryRefusal::kTooManySegments;
  } else if (m.trajectory_id == 0 ||
             (m.loop_from != protocol::kNoLoop && m.loop_from >= m.segment_count)) {
    why = TrajectoryRefusal::kBadSegment;
  } else if (!loop_offset_ok(m)) {
    why = TrajectoryRefusal::kBadLoopOffset;
  }
  if (why == TrajectoryRefusal::kNone) {
    upload_id_ = m.trajectory_id;
    upload_count_ = m.segment_count;
    upload_loop_ = m.loop_from;
    upload_expected_crc_ = m.segments_crc;
    upload_crc_ = 0;
    upload_t0_us_ = m.t0_us;
    traj_.set_loop_offset(m.loop_offset);  // the table is cleared if the upload fails
  }
  send_trajectory_ack(m.trajectory_id, protocol::kAckBegin, why);
}

bool App::loop_offset_ok(const protocol::TrajectoryBegin& m) {
  if (!protocol::finite_all(m.loop_offset, 4)) {
    ++counters_.nonfinite_inputs;
    return false;
  }
  bool zero = true;
  for (int a = 0; a < 4; ++a) {
    const float bound = a < 3 ? protocol::kMaxLoopOffsetM : protocol::kMaxLoopOffsetRad;
    if (std::fabs(m.loop_offset[a]) > bound) return false;
    zero = zero && m.loop_offset[a] == 0.0f;
  }
  // An offset displaces the laps of a loop: without one it would mean nothing.
  return zero || m.loop_from != protocol::kNoLoop;
}

protocol::TrajectoryRefusal App::accept_segment(const protocol::TrajectorySegment& m,
                                                const uint8_t* payload, size_t payload_len) {
  using protocol::TrajectoryRefusal;
  if (upload_id_ == 0 || m.trajectory_id != upload_id_ || m.index != traj_.size() ||
      m.index >= upload_count_) {
    return TrajectoryRefusal::kBadIndex;
  }
  if (!protocol::finite_all(m.coeff, 24)) {
    ++counters_.nonfinite_inputs;
    return TrajectoryRefusal::kNonFinite;
  }
  const uint8_t known = protocol::kSegmentAttitude | protocol::kSegmentSmooth;
  if (m.duration_us == 0 || (m.flags & static_cast<uint8_t>(~known)) != 0) {
    return TrajectoryRefusal::kBadSegment;
  }
  core::TrajSegment<float> s{};
  s.duration_us = m.duration_us;
  s.flags = m.flags;
  for (int a = 0; a < core::kTrajAxes; ++a) {
    for (int k = 0; k < core::kTrajCoeffs; ++k) s.c[a][k] = m.coeff[a * core::kTrajCoeffs + k];
  }
  if (!traj_.push(s)) return TrajectoryRefusal::kTooManySegments;
  upload_crc_ = protocol::crc32c(payload, payload_len, upload_crc_);
  if (traj_.size() == upload_count_) {
    if (upload_crc_ != upload_expected_crc_) return TrajectoryRefusal::kBadCrc;
    (void)traj_.set_loop(upload_loop_ == protocol::kNoLoop ? Trajectory::kNoLoop
                                                           : static_cast<int>(upload_loop_));
    traj_active_id_ = upload_id_;
    traj_t0_us_ = upload_t0_us_;
    traj_cursor_ = core::TrajCursor{};
    traj_cursor0_ = core::TrajCursor{};
  }
  return TrajectoryRefusal::kNone;
}

void App::handle_trajectory_segment(const protocol::TrajectorySegment& m, const uint8_t* payload,
                                    size_t payload_len) {
  using protocol::TrajectoryRefusal;
  if (armed_) {
    send_trajectory_ack(m.trajectory_id, m.index, TrajectoryRefusal::kArmed);
    return;
  }
  // The segment held last, again (its ack was lost and the host resent the same frame):
  // acknowledged again, nothing added.
  const bool ours =
      m.trajectory_id != 0 && (m.trajectory_id == upload_id_ || m.trajectory_id == traj_active_id_);
  if (ours && traj_.size() > 0 && m.index + 1 == traj_.size()) {
    send_trajectory_ack(m.trajectory_id, m.index, TrajectoryRefusal::kNone);
    return;
  }
  const TrajectoryRefusal why = accept_segment(m, payload, payload_len);
  if (why != TrajectoryRefusal::kNone) {
    traj_.clear();
    traj_active_id_ = 0;
    upload_id_ = 0;
  }
  send_trajectory_ack(m.trajectory_id, m.index, why);
}

}  // namespace nmpcm::app
