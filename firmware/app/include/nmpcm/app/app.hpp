// The NMPCM firmware application: link handling (Hello, Ping, Config, Status),
// the control tick on each SensorFrame (estimate -> reference -> controller ->
// mixer -> MotorCommand) and the failsafe, over a Board. Portable: no heap, no
// exceptions, float. One static instance per real board; the host board may
// construct several (EmulatedMcu owns one each).
//
// Determinism: given the same received bytes and the same Board::now_us()
// values, the App produces the same motor outputs and the same bytes, except
// the fields that report Board::cycles() (MotorCommand.solve_cycles/solve_us,
// Status.loop_overruns): cycles never feed a control decision.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nmpcm/app/board.hpp"
#include "nmpcm/app/ekf.hpp"
#include "nmpcm/core/disturbance.hpp"
#include "nmpcm/core/mixer.hpp"
#include "nmpcm/core/nmpc.hpp"
#include "nmpcm/core/paper_pid.hpp"
#include "nmpcm/core/pid.hpp"
#include "nmpcm/core/ref_point.hpp"
#include "nmpcm/core/trajectory.hpp"
#include "nmpcm/protocol/codec.hpp"
#include "nmpcm/protocol/messages.hpp"

#ifndef NMPCM_MAX_HORIZON
#define NMPCM_MAX_HORIZON 20
#endif
#ifndef NMPCM_TRAJ_MAX_SEGMENTS
#define NMPCM_TRAJ_MAX_SEGMENTS 32
#endif
#ifndef NMPCM_INTEGRATOR_STEPS
#define NMPCM_INTEGRATOR_STEPS 5
#endif

namespace nmpcm::app {

/// Compile-time sizes of the firmware's NMPC.
inline constexpr int kMaxHorizon = NMPCM_MAX_HORIZON;
inline constexpr int kIntegratorSteps = NMPCM_INTEGRATOR_STEPS;
static_assert(kMaxHorizon >= 1 && kMaxHorizon <= 255, "horizon is a uint8_t on the wire");
static_assert(kIntegratorSteps >= 1 && kIntegratorSteps <= 9, "integrator steps 1..9");
/// Segments of the uploaded trajectory's table (104 B each in float: 32 = 3.3 kB of RAM).
inline constexpr int kMaxTrajSegments = NMPCM_TRAJ_MAX_SEGMENTS;
static_assert(kMaxTrajSegments >= 1 && kMaxTrajSegments < 255, "segment index is a uint8_t");

/// Defaults and limits (docs/firmware.md explains the choices).
inline constexpr int kDefaultHorizon = 10;
inline constexpr float kDefaultTsS = 0.02f;  // [s] control period = shooting interval
inline constexpr float kMinTsS = 0.001f;     // [s] Config.ts_s accepted range (1 kHz control)
inline constexpr float kMaxTsS = 0.1f;       // [s]
inline constexpr uint16_t kDefaultSensorTimeoutMs = 50;
inline constexpr uint16_t kMaxSensorTimeoutMs = 2000;
inline constexpr uint64_t kStatusPeriodUs = 100000;  // [us] Status at 10 Hz of MCU time
inline constexpr int kSolverFailureStreak = 5;       // consecutive failed solves -> failsafe
inline constexpr float kMaxWeight = 1.0e6f;          // Config.stage_weights accepted range [0, max]
// [s] Config.flow_delay_s / range_delay_s accepted range [0, max]: what the EKF's history of
// predictions holds at every control rate (Ekf::kMaxDelay_s, 90 ms).
inline constexpr float kMaxSensorDelayS = Ekf<float>::kMaxDelay_s;
// [rad] the full-state NMPC's soft |roll|, |pitch| bound (per axis; the core's default is
// 0.5 rad). A 6 N gust needs 0.29 rad; more tilt at the gust's end is more than the 0.1 N m
// torques take back before the drone overshoots (0.5 rad: 2.7 m, 0.4 rad: 1.7 m at 45 deg;
// docs/controller.md, "Gusts at the bounds"). The nominal figures never reach it.
inline constexpr float kFullStateMaxTiltRad = 0.3f;
// [s] the motors' time constant the full-state NMPC compensates (docs/controller.md, "Motor
// lag"): the rig's default (20 ms), which the paper's model (inputs act at once) lacks. The
// App starts each plan from the state predicted this far ahead under the inputs already sent.
inline constexpr float kFullStateMotorLagS = 0.02f;
// [-] the full-state NMPC's model inertia over the paper's (the flight envelope flies
// 0.8-1.25, sim/campaigns/envelope-random.json). A model that overrates the torques'
// authority brakes too late and swings from bound to bound; one that underrates it is only
// slower, and slower at a gust's onset and end: 1.15 passes the envelope as 1.25 does at
// 1.4 cm less of a 6 N gust's deviation and 0.14 s less to return (docs/controller.md,
// "Motor lag").
inline constexpr float kFullStateInertiaScale = 1.15f;

/// The configuration in force (set by Config; defaults at boot).
struct AppConfig {
  protocol::ControllerKind controller = protocol::ControllerKind::kPid;
  protocol::Estimator estimator = protocol::Estimator::kTruth;
  int horizon = kDefaultHorizon;                         // [-] NMPC N
  float ts_s = kDefaultTsS;                              // [s]
  float mass_kg = 2.11f;                                 // [kg] controller model mass
  uint16_t sensor_timeout_ms = kDefaultSensorTimeoutMs;  // [ms]
  bool weights_valid = false;                            // stage_weights replace the layout's W
  float stage_weights[16] = {};                          // diag W (first ny used)
  protocol::PidGains pid_gains = protocol::PidGains::kTuned;  // the PID's gain set
  // The EKF's flow and range delays (Config.sensor_delays_valid; else Ekf::default_noise's).
  float flow_delay_s = Ekf<float>::default_noise().flow_delay_s;    // [s]
  float range_delay_s = Ekf<float>::default_noise().range_delay_s;  // [s]
};

/// Counters reported in Status (and a few more for tests / logs).
struct AppCounters {
  uint32_t frames_ok = 0;         // frames decoded (any type)
  uint32_t crc_errors = 0;        // frames dropped for a bad CRC
  uint32_t decode_errors = 0;     // frames dropped for any other reason (incl. bad payloads)
  uint32_t loop_overruns = 0;     // ticks whose solve took longer than ts_s (cycle counter)
  uint32_t solver_failures = 0;   // ticks with a non-optimal solver status
  uint32_t sensor_timeouts = 0;   // sensor timeouts seen
  uint32_t nonfinite_inputs = 0;  // SensorFrames or Configs carrying NaN/Inf
  uint32_t tx_shortfalls = 0;     // frames the board's write() did not fully accept
  uint32_t control_ticks = 0;     // SensorFrames answered
  uint32_t trajectory_fallbacks =
      0;  // kTrajectory frames flown on their setpoint: no trajectory held
};

/// The MCU program. Construct over a Board, call boot() once, then poll() from the
/// main loop (or on_bytes() + service() from a push-style board).
class App {
 public:
  /// Binds to board; does nothing else until boot().
  explicit App(Board& board);

  /// Reset state: defaults, disarmed, no failsafe, motors to the safe command.
  void boot();
  /// Reads every pending byte from the board, handles the frames, then service().
  void poll();
  /// Handles received bytes (frames are processed as they complete).
  void on_bytes(const uint8_t* data, size_t n);
  /// Time-driven work at board.now_us(): sensor-timeout failsafe, periodic Status.
  void service();
  /// MCU time [us] at which service() must run next for the sensor-timeout failsafe to
  /// latch on time: last valid SensorFrame + timeout - the board's service bound
  /// (BoardInfo::service_bound_us, at most half the timeout). UINT64_MAX when not armed.
  /// A board that can sleep until a time wakes by then; one that polls ignores it.
  uint64_t next_deadline_us() const;

  /// True when armed (and not in failsafe).
  bool armed() const { return armed_ && failsafe_ == protocol::FailsafeReason::kNone; }
  /// Latched failsafe reason (kNone when clear).
  protocol::FailsafeReason failsafe() const { return failsafe_; }
  /// MCU time [us] the latched failsafe set the motors to the safe command (0: none).
  uint64_t failsafe_time_us() const {
    return failsafe_ == protocol::FailsafeReason::kNone
               ? 0u
               : last_valid_sensor_us_ + failsafe_after_us_;
  }
  /// MCU time [us] the sensor timeout counts from (last valid SensorFrame or arming);
  /// frozen while a failsafe is latched.
  uint64_t last_valid_sensor_us() const { return last_valid_sensor_us_; }
  /// Configuration in force.
  const AppConfig& config() const { return config_; }
  /// The raw-sensor estimator (its noise model carries Config's delays).
  const Ekf<float>& ekf() const { return ekf_; }
  /// Counters.
  const AppCounters& counters() const { return counters_; }
  /// The last state estimate used by the controller (12, state layout).
  const float* state_estimate() const { return x_est_; }
  /// The disturbance estimate the controllers cancel, d = F_ext / m [m/s^2, world] (3): the
  /// EKF's disturbance states or, in the truth mode, the observer of core/disturbance.hpp.
  const float* disturbance_accel() const { return dist_accel_W_; }
  /// The last rotor command applied to the board [rad/s].
  const float* last_rotor_radps() const { return rotor_radps_; }

  /// The table of the uploaded trajectory; flown by kTrajectory frames when
  /// trajectory_active_id() != 0.
  using Trajectory = core::Trajectory<float, kMaxTrajSegments>;
  const Trajectory& trajectory() const { return traj_; }
  /// Id of the trajectory in force (complete and CRC-checked); 0: none.
  uint32_t trajectory_active_id() const { return traj_active_id_; }
  /// SensorFrame.sim_time_us at which the trajectory's clock is 0.
  uint64_t trajectory_t0_us() const { return traj_t0_us_; }
  /// The reference the controllers track over the horizon for frame m: out[k] at the frame's
  /// sim_time_us + k Ts, k = 0..n-1 (Ts = the NMPC's shooting interval, in whole us: the
  /// control period, or 5 periods in the full-state layout; the full-state NMPC's stages
  /// start kFullStateMotorLagS later, where its plan starts). A kTrajectory
  /// frame evaluates the uploaded trajectory (without one: its setpoint, counted in
  /// trajectory_fallbacks); any other frame gives its setpoint at every stage (derivatives
  /// zero, smooth false), so out[0] is the frame's setpoint as before trajectories.
  void reference_preview(const protocol::SensorFrame& m, int n, core::RefPoint<float>* out);

 private:
  void handle_frame(const protocol::FrameView& f);
  void handle_hello(const protocol::Hello& m);
  void handle_ping(const protocol::Ping& m, uint64_t rx_us);
  void handle_config(const protocol::Config& m);
  void handle_sensor(const protocol::SensorFrame& m, uint64_t rx_us);
  protocol::ConfigRefusal validate(const protocol::Config& m) const;
  // Trajectory upload (docs/protocol.md, "Trajectories"): each message answered by a
  // TrajectoryAck; a refusal drops the upload under way.
  void handle_trajectory_begin(const protocol::TrajectoryBegin& m);
  void handle_trajectory_segment(const protocol::TrajectorySegment& m, const uint8_t* payload,
                                 size_t payload_len);
  protocol::TrajectoryRefusal accept_segment(const protocol::TrajectorySegment& m,
                                             const uint8_t* payload, size_t payload_len);
  void send_trajectory_ack(uint32_t id, uint8_t index, protocol::TrajectoryRefusal why);
  // m.loop_offset finite (else counted in nonfinite_inputs), within kMaxLoopOffset* and
  // zero without a loop.
  bool loop_offset_ok(const protocol::TrajectoryBegin& m);
  void apply(const protocol::Config& m);
  void reconfigure_controllers();
  void configure_ekf_delays();  // config_'s flow / range delays into the EKF's noise model
  void latch_failsafe(protocol::FailsafeReason why);
  void safe_motors();
  void send_status(uint64_t now_us);
  // Latches kSensorTimeout when armed and now_us >= next_deadline_us(): no valid
  // SensorFrame for the timeout less the board's service bound.
  void check_sensor_timeout(uint64_t now_us);
  // True if every field of m the App uses (the groups marked valid, the references) is finite.
  bool sensor_finite(const protocol::SensorFrame& m) const;
  // Updates x_est_ from m (truth copy or EKF); false if m lacks what the estimator needs.
  bool estimate(const protocol::SensorFrame& m, float dt_s);
  // Offset-free control (docs/controller.md, "Disturbance estimate"): updates
  // dist_accel_W_ after estimate() from the EKF's disturbance states or the truth mode's
  // observer; held while not observable (disarmed, on the ground, thrust off).
  void update_disturbance(const protocol::SensorFrame& m, float dt_s);
  // Hands dist_accel_W_ to the PID's feed-forward and the NMPC's prediction model.
  void feed_disturbance();
  // Clears the estimate and the observer (arming, estimator change).
  void reset_disturbance();
  // True if u (4) sits at an input bound, or the PID's tilt references at their clamp:
  // reported as kFlagSaturated with the mixer's clipping.
  bool command_saturated(const float u[4]) const;
  // Refreshes the counters mirrored from the decoder's statistics.
  void sync_decoder_counters();
  template <class Msg>
  void send(const Msg& msg);
  // The reference the controllers track this tick, stage k (0..horizon) at the frame's
  // time + k Ts: the preview, one stage at a time (an array of kMaxHorizon + 1 RefPoints,
  // 1.2 kB, would not fit the 96 kB image: docs/performance.md, "Footprint").
  core::RefPoint<float> reference_stage(const protocol::SensorFrame& m, int k);
  // True when frame m asks for the trajectory and one is in force.
  bool trajectory_in_force(const protocol::SensorFrame& m) const;
  // reference_preview as an indexable preview (preview[k]) for the core's functions, with
  // stage 0 evaluated once a tick (r0).
  struct Preview {
    App* app;
    const protocol::SensorFrame* frame;
    const core::RefPoint<float>* r0;
    core::RefPoint<float> operator[](int k) const {
      return k == 0 ? *r0 : app->reference_stage(*frame, k);
    }
  };
  // The preview with the disturbance taken out of every stage's acceleration (the thrust
  // must give a - d): what the full-state NMPC's per-stage references are made from.
  struct OffsetFreePreview {
    const Preview* preview;
    const float* d_W;
    core::RefPoint<float> operator[](int k) const {
      core::RefPoint<float> r = (*preview)[k];
      for (int i = 0; i < 3; ++i) r.acc_W[i] -= d_W[i];
      return r;
    }
  };
  // The full-state NMPC's lag compensation: advances u_motor_ over the tick (hover when not
  // primed) and predicts x_est_ kFullStateMotorLagS ahead under the inputs in flight (x_out).
  void predict_over_motor_lag(float x_out[12]);
  // Runs the selected controller on x_est_; fills u[4]; returns the solver status.
  protocol::SolverStatus run_controller(const protocol::SensorFrame& m, float u[4],
                                        uint16_t* qp_iterations, bool* fallback);

  Board& board_;
  BoardInfo info_{};
  protocol::Decoder decoder_{};
  uint8_t tx_buf_[protocol::kMaxFrameBytes]{};
  uint16_t tx_seq_ = 0;

  AppConfig config_{};
  AppCounters counters_{};
  // The small members side by side (no padding between them: the M7 image's RAM is tight).
  bool armed_ = false;
  bool disarmed_since_failsafe_ = true;
  protocol::FailsafeReason failsafe_ = protocol::FailsafeReason::kNone;
  bool have_last_sensor_time_ = false;
  bool controller_primed_ = false;  // NMPC trajectory initialised (reset on arm / reconfigure)
  bool nmpc_prepared_ = false;      // prepare() ran after the last command was sent
  int solver_failure_streak_ = 0;
  uint32_t unexpected_frames_ = 0;  // valid frames of a host-bound type (counted as decode errors)
  // [us] the latch's MCU time - last_valid_sensor_us_ (both frozen while latched): 32 bits
  // where a time would take 64 (the timeout latches within 2 s of the last valid frame).
  uint32_t failsafe_after_us_ = 0;
  uint64_t last_valid_sensor_us_ = 0;  // [us, MCU] the sensor timeout counts from here
  uint64_t next_status_us_ = 0;
  uint64_t last_sensor_sim_us_ = 0;
  float u_last_[4]{};       // [N, N m] U of the last command applied
  float u_motor_[4]{};      // [N, N m] U the motors deliver now: u_last_ through the lag
  float tick_dt_s_ = 0.0f;  // [s] sample time since the previous valid SensorFrame

  float x_est_[12]{};
  float dist_accel_W_[3]{};        // [m/s^2, world] disturbance estimate (update_disturbance())
  bool pid_tilt_clamped_ = false;  // the PID's roll/pitch references of this tick at a clamp
  float rotor_radps_[4]{};

  // The uploaded trajectory and the upload under way.
  Trajectory traj_{};
  core::TrajCursor traj_cursor_{};   // of reference_stage's last evaluation of a stage k >= 1
  core::TrajCursor traj_cursor0_{};  // of stage 0's: it moves with the clock, never rewinds
  uint64_t traj_t0_us_ = 0;          // [us] sim time of the trajectory clock's 0 (in force)
  uint64_t upload_t0_us_ = 0;        // [us] the same, of the upload under way
  uint32_t traj_active_id_ = 0;      // in force; 0 = none
  uint32_t upload_id_ = 0;           // under way; 0 = none
  uint32_t upload_crc_ = 0;          // CRC-32C of the segments' payloads received so far
  uint32_t upload_expected_crc_ = 0;
  uint8_t upload_count_ = 0;  // segments announced by the TrajectoryBegin
  uint8_t upload_loop_ = protocol::kNoLoop;
  core::CascadedPid<float> pid_{};
  core::PaperPid<float> paper_pid_{};  // Config.pid_gains = kPaper
  core::Mixer<float> mixer_{};
  Ekf<float> ekf_{};
  core::DisturbanceObserver<float> dist_obs_{};  // the truth mode's disturbance estimate
  using Nmpc = core::Nmpc<float, kMaxHorizon, kIntegratorSteps>;
  Nmpc nmpc_{};
};

/// The firmware's build id (git describe), NUL-terminated; defined in build_id.cpp.
extern const char kBuildId[];

}  // namespace nmpcm::app
