// One rig session (session.hpp): the scenario's plant and sensors, the log, and
// the tick loop, lockstep here or real time (realtime.cpp). The link's protocol
// (handshake, arming, timeout policy, MCU resets) is the LinkSupervisor's
// (link_supervisor.cpp); what is recorded goes through SessionLog (session_log.cpp).
#include "nmpcm/rig/session.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>

#include "link_supervisor.hpp"
#include "nmpcm/app/app.hpp"
#include "nmpcm/rig/host_controller.hpp"
#include "nmpcm/rig/interrupt.hpp"
#include "nmpcm/rig/kworker_boost.hpp"
#include "nmpcm/rig/realtime.hpp"
#include "nmpcm/rig/report.hpp"
#include "nmpcm/rig/timing.hpp"
#include "nmpcm/sim/quad_plant.hpp"
#include "nmpcm/sim/scenario.hpp"
#include "nmpcm/sim/sensors.hpp"
#include "nmpcm/sim/trajectory.hpp"
#include "session_log.hpp"

namespace nmpcm::rig {

namespace proto = nmpcm::protocol;
using Clock = std::chrono::steady_clock;

namespace {

// What the plant gets at a tick: the MCU's rotors, or the host controller's.
struct PlantCommand {
  double rotor[4] = {};
  double u[4] = {};
  int64_t solve_us = 0;
  int qp_iterations = 0;
  int64_t host_solve_ns = 0;
  bool armed = false;
};

// The session's state; one instance per run_session call.
class Session {
 public:
  explicit Session(const SessionOptions& o) : opt_(o), link_(opt_, log_) {}

  SessionResult run();

 private:
  // Scenario, timing, output folder, link, plant, sensors and log.
  void prepare();
  // Handshake, the manifest, arming, the clock offset.
  void connect();
  // Manifest: every parameter of the session; the first event of the log. Written
  // after the HelloAck (firmware fields), or at a failure without them.
  void write_manifest(bool have_firmware);
  nlohmann::json manifest_json(bool have_firmware) const;

  // The per-tick step of both loops. Tick k's truth and reference, recorded.
  sim::ReferenceSample record_truth(long k);
  // Tick k's SensorFrame (sensors sampled at the truth just recorded), recorded.
  void make_frame(long k, const sim::ReferenceSample& ref, proto::SensorFrame* sf);

  void run_lockstep();
  void lockstep_tick(long k, const sim::ReferenceSample& ref,
                     std::deque<std::pair<long long, PlantCommand>>* pending,
                     long long* step_index);
  PlantCommand plant_command(const proto::MotorCommand& mc, double t,
                             const sim::ReferenceSample& ref);
  nmpcm_lcm::timing_t lockstep_timing(long k, const TickAnswer& a, const PlantCommand& pc,
                                      int64_t delay_us);
  void run_realtime();
  RealtimeIo realtime_io();
  void progress(double sim_time_s, double solve_us, double position_error_m);

  // The end of the log: the reliability event and the session end, written here only.
  void write_end(bool ok, const std::string& error);
  // A SessionError after the log opened: the log says why it ends.
  void end_log_with_error(const std::string& what);

  SessionOptions opt_;
  SessionLog log_;
  LinkSupervisor link_;
  sim::Scenario sc_;
  uint64_t seed_ = 0;
  long steps_per_tick_ = 0;
  long ticks_ = 0;
  int64_t physics_dt_us_ = 0;
  int64_t period_us_ = 0;
  uint16_t sensor_timeout_ms_ = 0;
  std::unique_ptr<HostController> host_ctl_;
  sim::TrajectoryUpload traj_;  // the scenario's reference as uploaded (upload_trajectory)
  double traj_fit_error_m_ = 0;
  std::unique_ptr<sim::QuadPlant> plant_;
  std::unique_ptr<sim::SensorSuite> sensors_;
  sim::PlantTruth truth_;
  std::unique_ptr<RealtimeGuard> rt_guard_;
  SessionResult result_;
  bool manifest_written_ = false;
  Clock::time_point wall_start_;
  Clock::time_point last_progress_;
  int ticks_done_ = 0;
  int interrupted_ = 0;            // the signal that stopped the run, or 0
  nlohmann::json realtime_stats_;  // RealtimeStats of the run (report.json "realtime")
  PollDecision poll_;              // realtime: the poll mode in effect
  nlohmann::json wakeup_;          // realtime: the wake-up sample at the start (or null)
  IdleKeepers keepers_;            // realtime, busy: one SCHED_IDLE spinner per CPU
  BoostDecision boost_;            // realtime: --boost-kworkers in effect
  std::unique_ptr<KworkerBoost> kworker_boost_;  // realtime, boost on: the raised workers
};

// The upload's id from its contents: the same trajectory has the same id in every run (a
// rerun sends the same bytes), and an MCU still flying it after a reconnect is recognised.
// The loop offset is part of it: the same lap climbing at another rate is another trajectory.
uint32_t trajectory_id_of(const sim::TrajectoryPlan& plan) {
  uint32_t crc = sim::upload_messages(plan, 0).begin.segments_crc;
  uint8_t offset[sizeof(plan.loop_offset)];
  std::memcpy(offset, plan.loop_offset, sizeof(offset));  // the host is little-endian
  crc = proto::crc32c(offset, sizeof(offset), crc);
  return crc == 0 ? 1u : crc;
}

bool realtime_mode(const SessionOptions& o) {
  return o.mode == SessionMode::kRealtime;
}

void Session::prepare() {
  try {
    sc_ = opt_.scenario_json.empty()
              ? sim::load_scenario(opt_.scenario)
              : sim::parse_scenario(opt_.scenario_json, "manifest of " + opt_.scenario);
  } catch (const std::exception& e) {
    throw SessionError(std::string("scenario: ") + e.what());
  }
  if (opt_.duration_s > 0) sc_.duration_s = opt_.duration_s;
  seed_ = opt_.seed ? *opt_.seed : sc_.seed;
  const double dt = sc_.physics_dt_s;
  steps_per_tick_ = std::lround(sc_.control_period_s / dt);
  if (steps_per_tick_ < 1 ||
      std::fabs(static_cast<double>(steps_per_tick_) * dt - sc_.control_period_s) > 1e-9) {
    throw SessionError("scenario '" + sc_.name +
                       "': control_period_s must be a whole number of physics steps");
  }
  ticks_ = std::lround(sc_.duration_s / sc_.control_period_s);
  physics_dt_us_ = std::llround(dt * 1e6);
  period_us_ = static_cast<int64_t>(steps_per_tick_) * physics_dt_us_;
  if (opt_.controller.host_ipopt)
    host_ctl_ = make_ipopt_controller(sc_, opt_.horizon);  // SessionError if not built
  if (opt_.upload_trajectory) {
    try {
      const sim::TrajectoryPlan plan = sim::trajectory_plan(sc_);
      traj_fit_error_m_ = plan.max_fit_error_m;
      traj_ = sim::upload_messages(plan, trajectory_id_of(plan));
    } catch (const sim::ScenarioError& e) {
      throw SessionError(e.what());
    }
  }

  const std::string out = opt_.out_dir.empty()
                              ? fresh_run_dir("runs", sc_.name, opt_.controller.name, seed_)
                              : opt_.out_dir;
  std::filesystem::create_directories(out);
  result_.out_dir = out;
  result_.log_path = out + "/run.lcm";

  if (realtime_mode(opt_)) {
    poll_ = resolve_poll_mode(opt_.poll, allowed_cpus());
    // nmpcm-mcu-host spins too (its --poll), so neither side of the tick sleeps.
    opt_.link.mcu_poll = to_string(poll_.mode);
    if (opt_.wakeup_sample_s > 0) {
      // The machine's wake-up latency now (before the firmware runs): what a sleeping
      // process on this host pays, the yardstick of the misses' attribution.
      WakeupOptions w;
      w.interval_us = 1000;
      w.duration_s = opt_.wakeup_sample_s;
      w.rt_priority = opt_.realtime_priority;
      wakeup_ = wakeup_json(w, measure_wakeup(w));
      wakeup_.erase("histogram");
    }
  }
  link_.open(seed_, realtime_mode(opt_));
  plant_ = std::make_unique<sim::QuadPlant>(sim::PlantConfig::from_scenario(sc_));
  plant_->reset(sc_.initial_state, true);
  sensors_ = std::make_unique<sim::SensorSuite>(sc_.sensors, seed_, sc_.faults);
  log_.open(result_.log_path, opt_.record_wire);
  // Lockstep over a byte link: the MCU's wall clock runs while the host computes
  // physics, so the firmware's sensor timeout is raised to its maximum (realtime.hpp).
  sensor_timeout_ms_ = session_sensor_timeout_ms(to_string(opt_.mode), link_.virtual_clock());
  wall_start_ = Clock::now();
  last_progress_ = wall_start_;
  link_.start(wall_start_, sensor_timeout_ms_, period_us_);
  if (realtime_mode(opt_)) {
    // Started before the guard raises this thread's priority and pins it: the keepers
    // begin as normal threads (one at SCHED_FIFO on the rig's CPU would never yield it).
    if (poll_.mode == PollMode::kBusy) keepers_.start();
    // The pty's kernel workers above the rig's priority for the run (the rescan thread, like
    // the keepers, is created before this thread becomes SCHED_FIFO).
    boost_ =
        resolve_boost_mode(opt_.boost_kworkers, true, opt_.mcu, allowed_cpus(), has_cap_sys_nice());
    if (boost_.on) {
      kworker_boost_ = std::make_unique<KworkerBoost>();
      kworker_boost_->boost(opt_.kworker_priority > 0 ? opt_.kworker_priority
                                                      : kworker_boost_priority());
      kworker_boost_->start_rescans(kKworkerRescanPeriod);
    }
    rt_guard_ = std::make_unique<RealtimeGuard>(opt_.realtime_priority, link_.transport().mcu_pid(),
                                                opt_.mcu == "pty");
  }
}

nlohmann::json Session::manifest_json(bool have_firmware) const {
  const proto::HelloAck& ack = link_.hello_ack();
  char build_id[sizeof(ack.build_id) + 1] = {};
  if (have_firmware) std::memcpy(build_id, ack.build_id, sizeof(ack.build_id));
  nlohmann::json man;
  man["log_format"] = kLogFormat;
  man["source_version"] = std::string(app::kBuildId);
  man["scenario"] = sc_.name;
  man["scenario_arg"] = opt_.scenario;
  man["scenario_source_path"] = sc_.source_path;
  man["scenario_json"] = sc_.source_json.empty() ? opt_.scenario_json : sc_.source_json;
  man["controller"] = opt_.controller.name;
  man["controller_mcu_kind"] = static_cast<int>(opt_.controller.mcu_kind);
  man["mcu"] = opt_.mcu;
  man["mcu_describe"] = link_.transport().describe();
  man["mode"] = to_string(opt_.mode);
  man["seed"] = seed_;
  man["sensor_seeds"] = {sim::derive_seed(seed_, 0), sim::derive_seed(seed_, 1),
                         sim::derive_seed(seed_, 2), sim::derive_seed(seed_, 3),
                         sim::derive_seed(seed_, 4)};
  man["delay"] = opt_.delay.to_string();
  man["duration_s"] = sc_.duration_s;
  man["duration_override_s"] = opt_.duration_s;
  man["physics_dt_s"] = sc_.physics_dt_s;
  man["control_period_s"] = sc_.control_period_s;
  man["horizon"] = opt_.horizon;
  man["pid_gains"] = opt_.pid_gains;
  man["ekf_delays"] = opt_.ekf_delays;
  {
    proto::Config delays{};
    if (opt_.ekf_delays == "sensors") sim::set_config_sensor_delays(sc_, &delays);
    man["ekf_delays_sent"] = delays.sensor_delays_valid == 1;
    man["ekf_flow_delay_s"] = delays.flow_delay_s;
    man["ekf_range_delay_s"] = delays.range_delay_s;
  }
  man["command_timeout_ms"] = opt_.command_timeout.count();
  man["tick_wait_ms"] = link_.tick_wait().count();
  man["sensor_timeout_ms"] = sensor_timeout_ms_;  // 0 = the firmware's default (50 ms)
  man["rt"] = rt_guard_ ? rt_guard_->to_json()
                        : nlohmann::json{{"sched_fifo", false},
                                         {"mlock", false},
                                         {"notes", "lockstep: not requested"}};
  if (realtime_mode(opt_)) {
    man["rt"]["spin_us"] = opt_.realtime_spin_us;
    man["rt"]["poll"] = poll_.to_json();
    man["rt"]["kworker_boost"] = boost_.to_json();
    man["rt"]["kworker_boost"]["priority_option"] = opt_.kworker_priority;  // 0: the default
    man["rt"]["wakeup"] = wakeup_;  // null: not sampled (--wakeup-sample 0)
  }
  man["record_wire"] = opt_.record_wire;
  man["virtual_cycles"] = opt_.virtual_cycles;
  man["reference_source"] = opt_.upload_trajectory ? "trajectory" : "setpoint";
  if (opt_.upload_trajectory) {
    man["trajectory"] = {
        {"segments", traj_.begin.segment_count},    {"loop_from", traj_.begin.loop_from},
        {"loop_offset", traj_.begin.loop_offset},   {"trajectory_id", traj_.begin.trajectory_id},
        {"segments_crc", traj_.begin.segments_crc}, {"max_fit_error_m", traj_fit_error_m_}};
  }
  man["fault"] = opt_.fault ? opt_.fault->text : std::string();
  man["resend_limit"] = opt_.resend_limit;
  man["hold_limit"] = opt_.hold_limit;
  man["on_reset"] = to_string(opt_.on_reset);
  man["host_controller"] =
      host_ctl_ ? nlohmann::json(host_ctl_->describe()) : nlohmann::json(nullptr);
  man["protocol_version"] = proto::kProtocolVersion;
  man["schema_hash"] = proto::kSchemaHash;
  if (!have_firmware) {
    man["firmware"] = nullptr;  // the handshake did not complete
    return man;
  }
  man["firmware"] = {{"build_id", build_id},
                     {"schema_hash", ack.schema_hash},
                     {"protocol_version", ack.protocol_version},
                     {"boot_counter", ack.boot_counter},
                     {"board", ack.board},
                     {"controller", ack.controller},
                     {"horizon", ack.horizon},
                     {"max_horizon", ack.max_horizon},
                     {"integrator_steps", ack.integrator_steps},
                     {"scalar_bytes", ack.scalar_bytes},
                     {"ts_s", ack.ts_s},
                     {"capabilities", ack.capabilities},
                     {"cpu_hz", ack.cpu_hz}};
  return man;
}

void Session::write_manifest(bool have_firmware) {
  if (manifest_written_) return;
  manifest_written_ = true;
  const nlohmann::json man = manifest_json(have_firmware);
  result_.manifest = man;
  std::ofstream mf(result_.out_dir + "/manifest.json");
  if (mf) mf << man.dump(2) << "\n";

  nmpcm_lcm::manifest_t m;
  m.utime = 0;
  m.log_format = kLogFormat;
  m.source_version = std::string(app::kBuildId);
  m.firmware_build_id =
      man["firmware"].is_null() ? std::string() : man["firmware"]["build_id"].get<std::string>();
  m.schema_hash = proto::kSchemaHash;
  m.mcu_schema_hash = have_firmware ? link_.hello_ack().schema_hash : 0;
  m.protocol_version = proto::kProtocolVersion;
  m.scenario = sc_.name;
  m.controller = opt_.controller.name;
  m.mcu = opt_.mcu;
  m.mode = to_string(opt_.mode);
  m.seed = static_cast<int64_t>(seed_);
  m.json = man.dump();
  log_.manifest(m);
  if (!mf) throw SessionError("cannot write " + result_.out_dir + "/manifest.json");
}

void Session::connect() {
  if (opt_.ekf_delays != "sensors" && opt_.ekf_delays != "firmware") {
    throw SessionError("--ekf-delays: '" + opt_.ekf_delays + "' is not sensors or firmware");
  }
  // Handshake: Hello -> HelloAck with our nonce and schema.
  log_.now_us = 0;
  link_.transport().set_mcu_time_us(0);
  link_.first_handshake();
  write_manifest(true);
  // QEMU's -icount clock is virtual time, not a crystal running beside the host's.
  link_.set_steady_clock(link_.hello_ack().board != static_cast<uint8_t>(proto::Board::kQemuM7));

  // Arming: controller, horizon, estimator, period (config_id 1; again after a reset).
  proto::Config cfg{};
  cfg.config_id = 0;
  cfg.arm = 1;
  cfg.controller = static_cast<uint8_t>(opt_.controller.mcu_kind);
  cfg.horizon = static_cast<uint8_t>(opt_.horizon);
  cfg.pid_gains = static_cast<uint8_t>(parse_pid_gains(opt_.pid_gains));
  cfg.estimator = static_cast<uint8_t>(sc_.estimator);
  cfg.sensor_timeout_ms = sensor_timeout_ms_;
  cfg.ts_s = static_cast<float>(sc_.control_period_s);
  cfg.mass_kg = 0.0f;
  if (opt_.ekf_delays == "sensors") sim::set_config_sensor_delays(sc_, &cfg);
  // The trajectory goes up before the arming Config (and again before each re-arming).
  if (opt_.upload_trajectory) link_.set_trajectory(traj_);
  link_.arm(cfg, "arming");

  // Clock offset from a burst of Pings (byte links; the in-process MCU's clock is set by the rig).
  link_.ping_burst(1);
}

sim::ReferenceSample Session::record_truth(long k) {
  const double t = static_cast<double>(log_.now_us) * 1e-6;
  plant_->truth(&truth_);
  const sim::ReferenceSample ref = sc_.reference_at(t);
  log_.truth(truth_record(truth_, ref, log_.now_us, k));
  return ref;
}

void Session::make_frame(long k, const sim::ReferenceSample& ref, proto::SensorFrame* sf) {
  const double t = static_cast<double>(log_.now_us) * 1e-6;
  sensors_->sample(t, truth_, sf);
  sf->sensor_seq = static_cast<uint32_t>(k);
  sf->sim_time_us = static_cast<uint64_t>(log_.now_us);
  // kTrajectory: the MCU evaluates the uploaded trajectory; the setpoint below stays in
  // the frame (the MCU's fallback, and the log's record of the reference).
  sf->ref_mode = opt_.upload_trajectory ? static_cast<uint8_t>(proto::RefMode::kTrajectory)
                                        : static_cast<uint8_t>(ref.mode);
  for (int i = 0; i < 3; ++i) sf->ref_pos_W_m[i] = static_cast<float>(ref.pos_W_m[i]);
  sf->ref_yaw_rad = static_cast<float>(ref.yaw_rad);
  sf->ref_att_rad[0] = static_cast<float>(ref.att_rad[0]);
  sf->ref_att_rad[1] = static_cast<float>(ref.att_rad[1]);
  log_.sensor(*sf);
}

void Session::progress(double sim_time_s, double solve_us, double position_error_m) {
  if (!opt_.on_progress) return;
  const auto wall_now = Clock::now();
  if (wall_now - last_progress_ < std::chrono::milliseconds(250)) return;
  last_progress_ = wall_now;
  Progress pr;
  pr.sim_time_s = sim_time_s;
  pr.duration_s = sc_.duration_s;
  pr.wall_s = std::chrono::duration<double>(wall_now - wall_start_).count();
  pr.realtime_factor = pr.wall_s > 0 ? pr.sim_time_s / pr.wall_s : 0;
  pr.solve_us_last = solve_us;
  pr.position_error_m = position_error_m;
  opt_.on_progress(pr);
}

PlantCommand Session::plant_command(const proto::MotorCommand& mc, double t,
                                    const sim::ReferenceSample& ref) {
  PlantCommand pc;
  pc.solve_us = mc.solve_us;
  pc.qp_iterations = mc.qp_iterations;
  pc.armed = (mc.flags & proto::kFlagArmed) != 0;
  if (!host_ctl_) {
    for (int i = 0; i < 4; ++i) {
      pc.rotor[i] = mc.rotor_radps[i];
      pc.u[i] = mc.u[i];
    }
    return pc;
  }
  const auto h0 = Clock::now();
  const HostCommand hc = host_ctl_->compute(t, truth_.x, ref);
  pc.host_solve_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - h0).count();
  std::copy(hc.rotor_radps, hc.rotor_radps + 4, pc.rotor);
  std::copy(hc.u, hc.u + 4, pc.u);
  pc.solve_us = pc.host_solve_ns / 1000;
  pc.qp_iterations = hc.iterations;
  pc.armed = pc.armed || mc.controller == static_cast<uint8_t>(proto::ControllerKind::kHold);
  return pc;
}

nmpcm_lcm::timing_t Session::lockstep_timing(long k, const TickAnswer& a, const PlantCommand& pc,
                                             int64_t delay_us) {
  nmpcm_lcm::timing_t tt{};
  tt.utime = log_.now_us;
  tt.tick = static_cast<int32_t>(k);
  tt.round_trip_wall_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(a.t_rx - a.t_sent).count();
  tt.host_solve_wall_ns = pc.host_solve_ns;
  tt.delay_us = delay_us;
  tt.solve_us = static_cast<int32_t>(pc.solve_us);
  tt.qp_iterations = pc.qp_iterations;
  tt.armed = pc.armed ? 1 : 0;
  std::copy(pc.u, pc.u + 4, tt.u);
  std::copy(pc.rotor, pc.rotor + 4, tt.rotor_cmd_radps);
  using std::chrono::duration_cast;
  using us = std::chrono::microseconds;
  link_.account().account_tick(a.command, duration_cast<us>(a.t_sent - wall_start_).count(),
                               duration_cast<us>(a.t_rx - wall_start_).count(),
                               link_.take_ping_rtt_us(), period_us_, &tt);
  if (!a.answered) {  // held: the MCU times are the old command's; no split, and late
    tt.clock_valid = 0;
    tt.uplink_us = 0;
    tt.downlink_us = 0;
    tt.deadline_miss = 1;
  }
  return tt;
}

// One lockstep tick after its truth: frame out, answer (or held), command and
// timing recorded, the physics to the next tick with each command at its step.
void Session::lockstep_tick(long k, const sim::ReferenceSample& ref,
                            std::deque<std::pair<long long, PlantCommand>>* pending,
                            long long* step_index) {
  const double t = static_cast<double>(log_.now_us) * 1e-6;
  proto::SensorFrame sf{};
  make_frame(k, ref, &sf);
  const TickAnswer a = link_.exchange(sf, k);
  const PlantCommand pc = plant_command(a.command, t, ref);
  int64_t delay_us = 0;
  if (opt_.delay.kind == DelayPolicy::Kind::kMeasured) delay_us = pc.solve_us;
  if (opt_.delay.kind == DelayPolicy::Kind::kFixed) delay_us = opt_.delay.fixed_us;
  if (opt_.delay.kind == DelayPolicy::Kind::kQemu)
    delay_us = opt_.delay.qemu_delay_us(a.command.solve_cycles);
  // Quantised up to whole physics steps: the plant sees the command at the
  // first physics instant at or after t + delay.
  const long long apply_step = static_cast<long long>(k) * steps_per_tick_ +
                               (delay_us + physics_dt_us_ - 1) / physics_dt_us_;
  log_.command(motor_command_record(a.command, log_.now_us, apply_step * physics_dt_us_),
               lockstep_timing(k, a, pc, delay_us));
  pending->emplace_back(apply_step, pc);
  link_.ping_if_due(k);

  // Physics to the next tick; commands take effect at their step.
  const long long end_step = static_cast<long long>(k + 1) * steps_per_tick_;
  while (*step_index < end_step) {
    while (!pending->empty() && pending->front().first <= *step_index) {
      plant_->set_rotor_commands(pending->front().second.rotor);
      pending->pop_front();
    }
    plant_->step();
    ++*step_index;
    if (*step_index < end_step) {
      plant_->truth(&truth_);
      sensors_->observe(truth_);
    }
  }
  ticks_done_ = static_cast<int>(k + 1);
  link_.after_tick(k);  // an MCU reset seen on the way (Status, this answer): re-handshake now
  double e2 = 0;
  for (int i = 0; i < 3; ++i) e2 += (truth_.x[i] - ref.pos_W_m[i]) * (truth_.x[i] - ref.pos_W_m[i]);
  progress(static_cast<double>(end_step) * sc_.physics_dt_s, static_cast<double>(pc.solve_us),
           std::sqrt(e2));
}

void Session::run_lockstep() {
  std::deque<std::pair<long long, PlantCommand>> pending;
  long long step_index = 0;
  for (long k = 0; k <= ticks_; ++k) {
    log_.now_us = static_cast<int64_t>(k) * period_us_;
    const sim::ReferenceSample ref = record_truth(k);
    if (k == ticks_) break;         // the last truth closes the run; no command after it
    if (interrupt_signal() != 0) {  // Ctrl-C: this truth closes the run, as the last one would
      interrupted_ = interrupt_signal();
      break;
    }
    if (link_.stopped_on_reset()) break;  // --on-reset stop: this truth closes the run
    lockstep_tick(k, ref, &pending, &step_index);
  }
}

// --mode realtime: the loop is RealtimeLoop (realtime.cpp); this wires it to the
// plant, the sensors, the link and the recorder, through the same per-tick step.
RealtimeIo Session::realtime_io() {
  RealtimeIo io;
  io.set_time = [this](int64_t sim_us) { log_.now_us = sim_us; };
  io.begin_tick = [this](long k, proto::SensorFrame* sf) {
    const sim::ReferenceSample ref = record_truth(k);
    if (sf) make_frame(k, ref, sf);
  };
  io.send_sensor = [this](const proto::SensorFrame& sf) {
    link_.set_realtime_mcu_clock();
    link_.send(sf);
  };
  io.send_ping = [this](const proto::Ping& p) {
    link_.set_realtime_mcu_clock();
    link_.send(p);
  };
  io.poll = [this](std::chrono::microseconds timeout) { link_.poll(timeout); };
  io.apply = [this](const double rotor[4]) { plant_->set_rotor_commands(rotor); };
  io.stop = [this] { return interrupt_signal() != 0 || link_.stopped_on_reset(); };
  // MCU resets (docs/reliability.md): what the answers and Status showed is acted on at
  // the next tick, before its frame: re-handshake, then re-arm or stop (--on-reset).
  io.before_tick = [this](long k) { link_.before_realtime_tick(k); };
  io.step = [this] {
    plant_->step();
    plant_->truth(&truth_);
    sensors_->observe(truth_);
  };
  io.record = [this](const nmpcm_lcm::motor_command_t& ce, const nmpcm_lcm::timing_t& tt) {
    log_.command(ce, tt);
  };
  io.progress = [this](long k, double) {
    ticks_done_ = static_cast<int>(k);
    const auto& timing = log_.run_log().timing;
    progress(static_cast<double>(log_.now_us) * 1e-6,
             timing.empty() ? 0.0 : static_cast<double>(timing.back().solve_us), 0.0);
  };
  return io;
}

void Session::run_realtime() {
  // No allocation and no file I/O on the loop's path: the event vectors are sized for
  // the run, and the log is written by the recorder's writer thread.
  log_.reserve_ticks(static_cast<size_t>(ticks_) + 2);
  log_.recorder().start_writer_thread();
  RealtimeTuning tuning;
  tuning.spin_us = opt_.realtime_spin_us;
  tuning.busy = poll_.mode == PollMode::kBusy;
  const bool virtual_clock = link_.virtual_clock();
  RealtimeLoop loop(realtime_io(), link_.account(), link_.host_clock(), physics_dt_us_,
                    steps_per_tick_, ticks_, !virtual_clock, tuning);
  link_.attach_realtime(&loop);
  RealtimeStats st;
  const int idle_keepers = keepers_.running();
  try {
    st = loop.run();
  } catch (const link::LinkError& e) {
    link_.attach_realtime(nullptr);
    throw SessionError("realtime: link lost at t = " +
                       std::to_string(static_cast<double>(log_.now_us) * 1e-6) + " s: " + e.what());
  }
  link_.attach_realtime(nullptr);
  keepers_.stop();
  log_.recorder().stop_writer_thread();
  rt_guard_.reset();  // back to the normal scheduler before the report
  ticks_done_ = static_cast<int>(st.frames);
  link_.add_timeouts(st.missing);
  interrupted_ = interrupt_signal();  // Ctrl-C ended the real-time loop early
  realtime_stats_ = {
      {"frames", st.frames},         {"commands", st.commands},
      {"missing", st.missing},       {"late", st.late},
      {"stale", st.stale},           {"unmatched", st.unmatched},
      {"late_steps", st.late_steps}, {"max_step_lateness_us", st.max_step_lateness_us},
      {"pings", st.pings},           {"pongs", st.pongs},
      {"busy_polls", st.busy_polls}, {"idle_keepers", idle_keepers}};
  // Every raised worker back to its policy before the report (the destructor does it
  // too when the loop throws).
  if (kworker_boost_) kworker_boost_->restore();
  realtime_stats_["kworker_boost"] = kworker_boost_ ? kworker_boost_->to_json() : nlohmann::json();
}

void Session::write_end(bool ok, const std::string& error) {
  nmpcm_lcm::reliability_t r = link_.reliability();
  r.utime = log_.now_us;
  r.interrupted = interrupted_ != 0 ? 1 : 0;
  r.interrupt_signal = interrupted_;
  log_.reliability(r);

  nmpcm_lcm::session_end_t end{};
  end.utime = log_.now_us;
  end.ticks = ticks_done_;
  end.duration_s = static_cast<double>(log_.now_us) * 1e-6;
  end.wall_s = std::chrono::duration<double>(Clock::now() - wall_start_).count();
  link_.fill_end(&end);
  end.ok = ok ? 1 : 0;
  end.error = error;
  log_.end(end);
}

void Session::end_log_with_error(const std::string& what) {
  if (!log_.is_open()) return;
  try {
    write_manifest(link_.have_hello_ack());
  } catch (const std::exception&) {
  }
  try {
    write_end(false, what);
  } catch (const std::exception&) {
    // The original error matters more than a failed log close.
  }
}

SessionResult Session::run() {
  check_session_options(opt_);
  prepare();
  try {
    connect();
    if (realtime_mode(opt_)) {
      run_realtime();
    } else {
      run_lockstep();
    }
  } catch (const SessionError& e) {
    end_log_with_error(e.what());
    throw;
  }

  // The end: counters, then the report from what was recorded.
  std::string error;
  if (interrupted_) {
    error = "interrupted by signal " + std::to_string(interrupted_) +
            " at t = " + std::to_string(static_cast<double>(log_.now_us) * 1e-6) + " s";
  } else if (link_.stopped_on_reset()) {
    error = link_.stop_message();
  }
  link_.close_open_gap(ticks_done_);
  write_end(!interrupted_ && !link_.stopped_on_reset(), error);

  result_.report = compute_report(
      log_.run_log());  // faults, mcu_resets, interrupted: from the reliability event
  if (!realtime_stats_.is_null()) result_.report["realtime"] = realtime_stats_;
  if (opt_.link.reconnect) result_.report["link"]["reconnects"] = link_.reconnects();
  write_report(result_.out_dir, result_.report);
  return result_;
}

}  // namespace

SessionResult run_session(const SessionOptions& options) {
  Session s(options);
  return s.run();
}

}  // namespace nmpcm::rig
