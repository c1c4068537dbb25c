#include "nmpcm/rig/report.hpp"

#include "nmpcm/rig/latency_report.hpp"
#include "nmpcm/rig/reliability_report.hpp"
#include "nmpcm/rig/wire_records.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "nmpcm/core/quad_params.hpp"
#include "nmpcm/metrics/metrics.hpp"
#include "nmpcm/protocol/messages.hpp"

namespace nmpcm::rig {

namespace {

nlohmann::json num(double v) {
  // JSON has no NaN: a figure that does not exist (never settled) is null.
  if (!std::isfinite(v)) return nullptr;
  return v;
}

nlohmann::json step_json(const metrics::StepMetrics& m) {
  return {{"step_size_m", m.step_size},
          {"settling_time_s", m.settled ? num(m.settling_time_s) : nlohmann::json(nullptr)},
          {"settled", m.settled},
          {"overshoot_pct", m.overshoot_pct},
          {"rise_time_s", num(m.rise_time_s)},
          {"iae", m.iae},
          {"ise", m.ise},
          {"itae", m.itae},
          {"itse", m.itse},
          {"final_error_m", m.final_error}};
}

// The step figures of a run that is not a step: none of them exists.
nlohmann::json no_step_json() {
  nlohmann::json j = step_json(metrics::StepMetrics{});
  for (auto it = j.begin(); it != j.end(); ++it) it.value() = nullptr;
  return j;
}

// Adds the scoring-window statistics of a length error [m] under `*_m` keys.
void add_error_stats(nlohmann::json& j, const metrics::ErrorStats& e, bool scored) {
  j["rmse_m"] = scored ? num(e.rmse) : nlohmann::json(nullptr);
  j["p95_m"] = scored ? num(e.p95) : nlohmann::json(nullptr);
  j["max_m"] = scored ? num(e.max) : nlohmann::json(nullptr);
  j["final_m"] = scored ? num(e.final) : nlohmann::json(nullptr);
}

nlohmann::json angle_json(const metrics::ErrorStats& e) {
  return {{"rmse_rad", num(e.rmse)},
          {"p95_rad", num(e.p95)},
          {"max_rad", num(e.max)},
          {"final_rad", num(e.final)}};
}

// The scenario's scoring window (scenario key `scoring`, validated by
// sim/src/scenario.cpp when the run was made), from the manifest's copy of the scenario.
metrics::WindowRequest scoring_request(const nlohmann::json& man) {
  metrics::WindowRequest w;
  if (!man.contains("scenario_json") || !man["scenario_json"].is_string()) return w;
  const nlohmann::json sc =
      nlohmann::json::parse(man["scenario_json"].get<std::string>(), nullptr, false);
  if (sc.is_discarded() || !sc.is_object() || !sc.contains("scoring") || !sc["scoring"].is_object())
    return w;
  const auto& s = sc["scoring"];
  if (s.contains("start_s") && s["start_s"].is_number()) w.start_s = s["start_s"].get<double>();
  if (s.contains("end_s") && s["end_s"].is_number()) w.end_s = s["end_s"].get<double>();
  return w;
}

// The controller's model (core::QuadParams; the rig sends Config.mass_kg = 0, the default).
metrics::InputModel input_model() {
  const core::QuadParams q;
  metrics::InputModel m;
  m.hover[0] = q.mass_kg * q.gravity_mps2;
  m.bounds.u1_min_N = q.u1_min_N;
  m.bounds.u1_max_N = q.u1_max_N;
  m.bounds.torque_max_Nm = q.torque_max_Nm;
  return m;
}

}  // namespace

nlohmann::json compute_report(const RunLog& log) {
  nlohmann::json j;
  nlohmann::json man = nlohmann::json::object();
  if (!log.manifest.json.empty()) man = nlohmann::json::parse(log.manifest.json, nullptr, false);
  if (man.is_discarded()) man = nlohmann::json::object();
  j["scenario"] = log.manifest.scenario;
  j["controller"] = log.manifest.controller;
  j["mcu"] = log.manifest.mcu;
  j["mode"] = log.manifest.mode;
  j["seed"] = log.manifest.seed;
  j["delay"] = man.value("delay", std::string("zero"));
  j["firmware_build_id"] = log.manifest.firmware_build_id;
  j["source_version"] = log.manifest.source_version;
  char hash[16];
  std::snprintf(hash, sizeof(hash), "0x%08x", static_cast<unsigned>(log.manifest.schema_hash));
  j["schema_hash"] = hash;

  const double duration = log.has_end ? log.end.duration_s : 0.0;
  const double wall = log.has_end ? log.end.wall_s : 0.0;
  j["duration_s"] = duration;
  j["wall_s"] = wall;
  j["realtime_factor"] = wall > 0 ? num(duration / wall) : nlohmann::json(nullptr);
  j["ok"] = log.has_end && log.end.ok != 0;
  if (log.has_end && !log.end.error.empty()) j["error"] = log.end.error;

  // Tracking: truth of tick k with the input the plant got at tick k.
  std::map<int32_t, const nmpcm_lcm::timing_t*> by_tick;
  for (const auto& t : log.timing) by_tick[t.tick] = &t;
  std::vector<metrics::TrackSample> samples;
  samples.reserve(log.truth.size());
  for (const auto& tr : log.truth) {
    metrics::TrackSample s;
    s.t_s = static_cast<double>(tr.utime) * 1e-6;
    for (int i = 0; i < 3; ++i) {
      s.pos_W_m[i] = tr.state[i];
      s.ref_pos_W_m[i] = tr.ref_pos_W_m[i];
      s.euler_rad[i] = tr.state[3 + i];
    }
    s.ref_yaw_rad = tr.ref_yaw_rad;
    s.ref_att_rad[0] = tr.ref_att_rad[0];
    s.ref_att_rad[1] = tr.ref_att_rad[1];
    s.attitude_ref = tr.ref_mode == static_cast<int8_t>(protocol::RefMode::kAttitude);
    auto it = by_tick.find(tr.tick);
    if (it != by_tick.end()) {
      for (int i = 0; i < 4; ++i) s.u[i] = it->second->u[i];
      s.armed = it->second->armed != 0;
    }
    samples.push_back(s);
  }
  const metrics::InputModel model = input_model();
  const metrics::Tracking tr = metrics::compute_tracking(samples, model.bounds);
  const metrics::Scoring sc = metrics::compute_scoring(samples, scoring_request(man), model);
  // The step figures only where they mean something: a step (or hold) reference.
  const bool step = sc.set == metrics::MetricSet::kStep;
  j["metric_set"] = metrics::metric_set_name(sc.set);
  j["scoring"] = {{"start_s", sc.start_s},
                  {"end_s", sc.end_s},
                  {"start_source", sc.start_source},
                  {"samples", sc.samples}};
  nlohmann::json tracking = step ? step_json(tr.norm) : no_step_json();
  tracking["u_max"] = {tr.u_max[0], tr.u_max[1], tr.u_max[2], tr.u_max[3]};
  tracking["t_step_s"] = step ? nlohmann::json(tr.t_step_s) : nlohmann::json(nullptr);
  add_error_stats(tracking, sc.norm, true);
  nlohmann::json axes;
  const char* names[3] = {"x", "y", "z"};
  for (size_t a = 0; a < 3; ++a) {
    nlohmann::json ax = step ? step_json(tr.axes[a]) : no_step_json();
    add_error_stats(ax, sc.axes[a], sc.axis_scored[a]);
    axes[names[a]] = ax;
  }
  tracking["axes"] = axes;
  j["tracking"] = tracking;
  j["yaw"] = angle_json(sc.yaw);
  if (sc.set == metrics::MetricSet::kAttitude) {
    j["attitude"] = {{"roll", angle_json(sc.attitude[0])},
                     {"pitch", angle_json(sc.attitude[1])},
                     {"yaw", angle_json(sc.attitude[2])}};
  } else {
    j["attitude"] = nullptr;
  }
  j["effort"] = {{"u1", sc.effort[0]},
                 {"u2", sc.effort[1]},
                 {"u3", sc.effort[2]},
                 {"u4", sc.effort[3]},
                 {"total", sc.effort_total},
                 {"u_hover", {model.hover[0], model.hover[1], model.hover[2], model.hover[3]}}};
  j["input_bound_ticks"] = {{"u1", sc.bound_ticks[0]},
                            {"u2", sc.bound_ticks[1]},
                            {"u3", sc.bound_ticks[2]},
                            {"u4", sc.bound_ticks[3]}};
  j["constraints"] = {{"input_violations", tr.input_violations}};
  // Flat aliases for a campaign's pass criteria (`ok` is above).
  j["rmse_m"] = num(sc.norm.rmse);
  j["max_error_m"] = num(sc.norm.max);
  j["input_violations"] = tr.input_violations;

  // Timing: every tick that got an answer.
  std::vector<double> solve, qp, rtt;
  for (const auto& t : log.timing) {
    solve.push_back(t.solve_us);
    qp.push_back(t.qp_iterations);
    rtt.push_back(static_cast<double>(t.round_trip_wall_ns) * 1e-3);
  }
  auto mx = [](const std::vector<double>& v) {
    return v.empty() ? NAN : metrics::percentile(v, 100);
  };
  // Deadline: the control period; a solve longer than it would miss the next tick on the MCU.
  const double period_us = man.value("control_period_s", 0.0) * 1e6;
  int deadline_misses = 0;
  if (period_us > 0)
    for (double s_us : solve) deadline_misses += s_us > period_us ? 1 : 0;
  // MCU-side latency: SensorFrame received -> MotorCommand sent, on the MCU's clock.
  std::vector<double> mcu_latency;
  for (const auto& c : log.commands)
    mcu_latency.push_back(static_cast<double>(c.t_tx_us - c.t_rx_us));
  j["timing"] = {
      {"solve_us",
       {{"p50", num(metrics::percentile(solve, 50))},
        {"p99", num(metrics::percentile(solve, 99))},
        {"max", num(mx(solve))}}},
      {"qp_iterations", {{"p50", num(metrics::percentile(qp, 50))}, {"max", num(mx(qp))}}},
      {"round_trip_wall_us",
       {{"p50", num(metrics::percentile(rtt, 50))},
        {"p99", num(metrics::percentile(rtt, 99))},
        {"max", num(mx(rtt))}}},
      {"mcu_latency_us",
       {{"p50", num(metrics::percentile(mcu_latency, 50))},
        {"p99", num(metrics::percentile(mcu_latency, 99))},
        {"max", num(mx(mcu_latency))}}},
      {"deadline_misses", deadline_misses},
      {"ticks", log.has_end ? log.end.ticks : static_cast<int32_t>(log.timing.size())}};
  // Latency accounting (latency_report.hpp): its deadline_misses include late commands.
  const nlohmann::json latency = latency_report(log, man);
  for (auto it = latency.begin(); it != latency.end(); ++it) j["timing"][it.key()] = it.value();

  // Firmware-side counters from the last heartbeat.
  if (!log.status.empty()) {
    const auto& st = log.status.back();
    j["firmware"] = {{"frames_ok", st.frames_ok},
                     {"crc_errors", st.crc_errors},
                     {"decode_errors", st.decode_errors},
                     {"loop_overruns", st.loop_overruns},
                     {"solver_failures", st.solver_failures},
                     {"sensor_timeouts", st.sensor_timeouts},
                     {"stack_free_bytes", st.stack_free_bytes},
                     {"failsafe", st.failsafe},
                     {"boot_counter", st.boot_counter}};
    // A latched failsafe: how long after the last valid frame the firmware made the motors
    // safe, on its own clock (docs/reliability.md, "Failsafe latency").
    if (st.failsafe != 0) {
      j["firmware"]["failsafe_latency_ms"] =
          static_cast<double>(st.failsafe_us - st.last_sensor_us) * 1e-3;
    }
  }
  if (log.has_end) {
    j["link"] = {{"frames_sent", log.end.frames_sent},
                 {"frames_received", log.end.frames_received},
                 {"crc_errors", log.end.crc_errors},
                 {"dropped", log.end.dropped},
                 {"timeouts", log.end.timeouts}};
  } else {
    j["link"] = {{"frames_sent", 0},
                 {"frames_received", 0},
                 {"crc_errors", 0},
                 {"dropped", 0},
                 {"timeouts", 0}};
  }
  // Reliability (log format 2): the fault layer's and the policy's counters, MCU
  // resets and the interrupt flag, recorded once before the session end.
  if (log.has_reliability) {
    j["faults"] = faults_report(log.reliability, log.status.empty() ? nullptr : &log.status.back());
    j["mcu_resets"] = mcu_resets_report(log.reliability, log.mcu_resets);
    j["interrupted"] = log.reliability.interrupted != 0;
  }
  return j;
}

namespace {

std::string fmt(const nlohmann::json& v, const char* f = "%.4g") {
  if (v.is_null()) return "-";
  if (v.is_boolean()) return v.get<bool>() ? "yes" : "no";
  if (v.is_number()) {
    char b[64];
    std::snprintf(b, sizeof(b), f, v.get<double>());
    return b;
  }
  if (v.is_string()) return v.get<std::string>();
  return v.dump();
}

}  // namespace

std::string report_markdown(const nlohmann::json& r) {
  std::ostringstream o;
  o << "# nmpcm-rig run: " << fmt(r["scenario"]) << " / " << fmt(r["controller"]) << "\n\n";
  o << "| | |\n|---|---|\n";
  for (const char* k : {"scenario", "controller", "mcu", "mode", "seed", "delay",
                        "firmware_build_id", "source_version", "schema_hash", "ok"}) {
    if (r.contains(k)) o << "| " << k << " | " << fmt(r[k], "%.0f") << " |\n";
  }
  o << "| duration_s | " << fmt(r["duration_s"]) << " |\n";
  o << "| wall_s | " << fmt(r["wall_s"]) << " |\n";
  o << "| realtime_factor | " << fmt(r["realtime_factor"], "%.1f") << " |\n";
  if (r.contains("error")) o << "| error | " << fmt(r["error"]) << " |\n";

  const auto& t = r["tracking"];
  const std::string set = r.value("metric_set", std::string("step"));
  const auto& w = r["scoring"];
  o << "\n## Tracking (metric set: " << set << ")\n\n";
  o << "Scoring window " << fmt(w["start_s"], "%.3f") << " s (" << fmt(w["start_source"]) << ") to "
    << fmt(w["end_s"], "%.3f") << " s, " << fmt(w["samples"], "%.0f") << " ticks"
    << (set == "attitude" ? "; position: the altitude alone (x, y are not referenced)" : "")
    << ".\n\n";
  o << "| signal | RMSE [m] | p95 [m] | max [m] | final [m] |\n|---|---|---|---|---|\n";
  auto srow = [&](const std::string& name, const nlohmann::json& m) {
    o << "| " << name << " | " << fmt(m["rmse_m"]) << " | " << fmt(m["p95_m"]) << " | "
      << fmt(m["max_m"]) << " | " << fmt(m["final_m"]) << " |\n";
  };
  srow("norm", t);
  for (const char* a : {"x", "y", "z"}) srow(a, t["axes"][a]);
  o << "\n| angle error | RMSE [rad] | p95 [rad] | max [rad] | final [rad] "
       "|\n|---|---|---|---|---|\n";
  auto arow = [&](const std::string& name, const nlohmann::json& m) {
    o << "| " << name << " | " << fmt(m["rmse_rad"]) << " | " << fmt(m["p95_rad"]) << " | "
      << fmt(m["max_rad"]) << " | " << fmt(m["final_rad"]) << " |\n";
  };
  if (r["attitude"].is_object()) {
    for (const char* a : {"roll", "pitch", "yaw"}) arow(a, r["attitude"][a]);
  } else {
    arow("yaw (on the circle)", r["yaw"]);
  }
  if (set == "step") {
    o << "\n### Step response (step to the final reference, 5 % band)\n\n";
    o << "| signal | step [m] | rise 10-90 % [s] | settling [s] | overshoot [%] | IAE | ISE | ITAE "
         "| ITSE | final error [m] |\n";
    o << "|---|---|---|---|---|---|---|---|---|---|\n";
    auto row = [&](const std::string& name, const nlohmann::json& m) {
      o << "| " << name << " | " << fmt(m["step_size_m"]) << " | " << fmt(m["rise_time_s"]) << " | "
        << fmt(m["settling_time_s"]) << " | " << fmt(m["overshoot_pct"]) << " | " << fmt(m["iae"])
        << " | " << fmt(m["ise"]) << " | " << fmt(m["itae"]) << " | " << fmt(m["itse"]) << " | "
        << fmt(m["final_error_m"]) << " |\n";
    };
    row("norm", t);
    for (const char* a : {"x", "y", "z"}) row(a, t["axes"][a]);
  } else {
    o << "\nNo step-response figures: the reference is not a single step.\n";
  }
  const auto& e = r["effort"];
  const auto& b = r["input_bound_ticks"];
  o << "\n### Inputs (every armed tick)\n\n| | U1 [N] | U2 [N m] | U3 [N m] | U4 [N m] | total |\n"
       "|---|---|---|---|---|---|\n";
  o << "| max abs U | " << fmt(t["u_max"][0]) << " | " << fmt(t["u_max"][1]) << " | "
    << fmt(t["u_max"][2]) << " | " << fmt(t["u_max"][3]) << " | |\n";
  o << "| effort int abs(U - U_hover) dt [N s, N m s] | " << fmt(e["u1"]) << " | " << fmt(e["u2"])
    << " | " << fmt(e["u3"]) << " | " << fmt(e["u4"]) << " | " << fmt(e["total"]) << " |\n";
  o << "| ticks at a bound | " << fmt(b["u1"], "%.0f") << " | " << fmt(b["u2"], "%.0f") << " | "
    << fmt(b["u3"], "%.0f") << " | " << fmt(b["u4"], "%.0f") << " | |\n";
  o << "\nU_hover = " << fmt(e["u_hover"][0])
    << " N (m g); input-bound violations (outside the bounds): "
    << fmt(r["constraints"]["input_violations"], "%.0f") << "\n";

  const auto& tm = r["timing"];
  o << "\n## Timing\n\n| figure | p50 | p99 | max |\n|---|---|---|---|\n";
  o << "| solve time [us] | " << fmt(tm["solve_us"]["p50"]) << " | " << fmt(tm["solve_us"]["p99"])
    << " | " << fmt(tm["solve_us"]["max"]) << " |\n";
  o << "| QP iterations | " << fmt(tm["qp_iterations"]["p50"]) << " | | "
    << fmt(tm["qp_iterations"]["max"]) << " |\n";
  o << "| host round trip [us] | " << fmt(tm["round_trip_wall_us"]["p50"]) << " | "
    << fmt(tm["round_trip_wall_us"]["p99"]) << " | " << fmt(tm["round_trip_wall_us"]["max"])
    << " |\n";
  o << "| MCU latency rx -> tx [us] | " << fmt(tm["mcu_latency_us"]["p50"]) << " | "
    << fmt(tm["mcu_latency_us"]["p99"]) << " | " << fmt(tm["mcu_latency_us"]["max"]) << " |\n";
  o << "\nTicks: " << fmt(tm["ticks"], "%.0f")
    << "; deadline misses (solve time > control period): " << fmt(tm["deadline_misses"], "%.0f")
    << "\n";
  o << latency_markdown(r);

  const auto& l = r["link"];
  o << "\n## Link (host side)\n\n| frames sent | frames received | CRC errors | dropped | timeouts "
       "|\n"
       "|---|---|---|---|---|\n";
  o << "| " << fmt(l["frames_sent"], "%.0f") << " | " << fmt(l["frames_received"], "%.0f") << " | "
    << fmt(l["crc_errors"], "%.0f") << " | " << fmt(l["dropped"], "%.0f") << " | "
    << fmt(l["timeouts"], "%.0f") << " |\n";
  if (r.contains("firmware")) {
    o << "\n## Firmware counters (last Status)\n\n| | |\n|---|---|\n";
    for (auto it = r["firmware"].begin(); it != r["firmware"].end(); ++it) {
      o << "| " << it.key() << " | " << fmt(it.value(), "%.0f") << " |\n";
    }
  }
  if (r.contains("faults") && r["faults"].is_object()) {
    const auto& f = r["faults"];
    const auto& d = f["detected"];
    o << "\n## Faults and policy (docs/reliability.md)\n\n| | |\n|---|---|\n";
    o << "| fault spec | "
      << (f["spec"].get<std::string>().empty() ? "(none)" : f["spec"].get<std::string>()) << " |\n";
    if (f["injected"].is_object()) {
      for (const char* dir : {"up", "down"}) {
        const auto& x = f["injected"][dir];
        o << "| injected " << dir << " (frames / dropped / corrupted / duplicated / altered) | "
          << fmt(x["frames"], "%.0f") << " / " << fmt(x["dropped"], "%.0f") << " / "
          << fmt(x["corrupted"], "%.0f") << " / " << fmt(x["duplicated"], "%.0f") << " / "
          << fmt(x["altered"], "%.0f") << " |\n";
      }
      o << "| downlink reconciled (undetected) | " << fmt(f["reconciled"]["ok"]) << " ("
        << fmt(f["reconciled"]["undetected"], "%.0f") << ") |\n";
    }
    o << "| timeouts / resends / held ticks | " << fmt(d["timeouts"], "%.0f") << " / "
      << fmt(d["resends"], "%.0f") << " / " << fmt(d["held_ticks"], "%.0f") << " |\n";
  }
  if (r.contains("mcu_resets") && r["mcu_resets"].is_object()) {
    const auto& m = r["mcu_resets"];
    o << "\nMCU resets: " << fmt(m["count"], "%.0f") << " (--on-reset "
      << m["policy"].get<std::string>() << (m["stopped"].get<bool>() ? ", stopped" : "") << "), "
      << fmt(m["ticks_without_control"], "%.0f") << " ticks / "
      << fmt(m["sim_time_without_control_s"], "%.3f") << " s without control\n";
    for (const auto& e : m["events"]) {
      o << "- tick " << fmt(e["tick"], "%.0f") << " (t = " << fmt(e["t_s"], "%.3f")
        << " s), seen in a " << e["detected_by"].get<std::string>() << " frame, boot counter "
        << fmt(e["old_boot_counter"], "%.0f") << " -> " << fmt(e["new_boot_counter"], "%.0f")
        << ", " << fmt(e["ticks_without_control"], "%.0f") << " ticks without control, "
        << e["action"].get<std::string>() << "\n";
    }
  }
  if (r.value("interrupted", false))
    o << "\nInterrupted by a signal (the log is complete up to its end).\n";
  return o.str();
}

void write_report(const std::string& dir, const nlohmann::json& report) {
  std::filesystem::create_directories(dir);
  {
    std::ofstream f(dir + "/report.json");
    if (!f) throw LogError("cannot write " + dir + "/report.json");
    f << report.dump(2) << "\n";
  }
  std::ofstream f(dir + "/report.md");
  if (!f) throw LogError("cannot write " + dir + "/report.md");
  f << report_markdown(report);
}

namespace {

// A CSV writer with %.17g doubles (exact round trip).
class Csv {
 public:
  Csv(const std::string& path) : f_(path) {
    if (!f_) throw LogError("cannot write " + path);
  }
  Csv& h(const std::string& name, int count = 1) {
    for (int i = 0; i < count; ++i) cell(count == 1 ? name : name + "_" + std::to_string(i));
    return *this;
  }
  template <class T>
  Csv& v(const T& x) {
    if constexpr (std::is_floating_point_v<T>) {
      char b[40];
      std::snprintf(b, sizeof(b), "%.17g", static_cast<double>(x));
      cell(b);
    } else {
      cell(std::to_string(x));
    }
    return *this;
  }
  template <class T, size_t N>
  Csv& v(const T (&x)[N]) {
    for (size_t i = 0; i < N; ++i) v(x[i]);
    return *this;
  }
  Csv& s(const std::string& x) {
    std::string q = "\"";
    for (char c : x) q += (c == '"') ? std::string("\"\"") : std::string(1, c);
    cell(q + "\"");
    return *this;
  }
  void end() {
    f_ << line_ << "\n";
    line_.clear();
    first_ = true;
  }

 private:
  void cell(const std::string& c) {
    if (!first_) line_ += ',';
    line_ += c;
    first_ = false;
  }
  std::ofstream f_;
  std::string line_;
  bool first_ = true;
};

std::string hex(const std::vector<uint8_t>& d) {
  static const char* k = "0123456789abcdef";
  std::string s;
  s.reserve(d.size() * 2);
  for (uint8_t b : d) {
    s += k[b >> 4];
    s += k[b & 15];
  }
  return s;
}

}  // namespace

std::vector<std::string> export_csv(const RunLog& log, const std::string& dir) {
  std::filesystem::create_directories(dir);
  std::vector<std::string> files;
  auto path = [&](const char* ch) {
    files.push_back(dir + "/" + ch + ".csv");
    return files.back();
  };
  {
    files.push_back(dir + "/NMPCM_MANIFEST.json");
    std::ofstream f(files.back());
    nlohmann::json m = nlohmann::json::parse(log.manifest.json, nullptr, false);
    if (m.is_discarded()) m = log.manifest.json;
    f << m.dump(2) << "\n";
  }
  {
    Csv c(path(kChTruth));
    c.h("utime")
        .h("tick")
        .h("x")
        .h("y")
        .h("z")
        .h("phi")
        .h("theta")
        .h("psi")
        .h("vx")
        .h("vy")
        .h("vz")
        .h("phid")
        .h("thetad")
        .h("psid")
        .h("rotor_radps", 4)
        .h("ref_mode")
        .h("ref_pos_W_m", 3)
        .h("ref_yaw_rad")
        .h("ref_att_rad", 2)
        .end();
    for (const auto& e : log.truth)
      c.v(e.utime)
          .v(e.tick)
          .v(e.state)
          .v(e.rotor_radps)
          .v(int{e.ref_mode})
          .v(e.ref_pos_W_m)
          .v(e.ref_yaw_rad)
          .v(e.ref_att_rad)
          .end();
  }
  // The records of wire messages: utime, every wire field (messages.def order), the record's own.
  const auto wire_csv = [&](const char* channel, const auto& events, auto message) {
    using Msg = decltype(message);
    Csv c(path(channel));
    using Record = typename std::decay_t<decltype(events)>::value_type;
    c.h("utime");
    visit_wire_fields<Msg>(Record{},
                           [&](const char* name, const auto&, int count) { c.h(name, count); });
    if constexpr (std::is_same_v<Msg, protocol::MotorCommand>) c.h("apply_utime");
    c.end();
    for (const auto& e : events) {
      c.v(e.utime);
      visit_wire_fields<Msg>(e, [&](const char*, const auto& x, int) { c.v(x); });
      if constexpr (std::is_same_v<Msg, protocol::MotorCommand>) c.v(e.apply_utime);
      c.end();
    }
  };
  wire_csv(kChSensor, log.sensors, protocol::SensorFrame{});
  wire_csv(kChCommand, log.commands, protocol::MotorCommand{});
  wire_csv(kChStatus, log.status, protocol::Status{});
  {
    Csv c(path(kChTiming));
    c.h("utime")
        .h("tick")
        .h("round_trip_wall_ns")
        .h("host_solve_wall_ns")
        .h("delay_us")
        .h("solve_us")
        .h("qp_iterations")
        .h("armed")
        .h("u", 4)
        .h("rotor_cmd_radps", 4)
        // latency accounting (latency_report.hpp)
        .h("host_tx_us")
        .h("host_rx_us")
        .h("mcu_rx_us")
        .h("mcu_solve_start_us")
        .h("mcu_solve_end_us")
        .h("mcu_tx_us")
        .h("clock_valid")
        .h("clock_offset_us")
        .h("clock_drift_ppm")
        .h("uplink_us")
        .h("queue_us")
        .h("mcu_solve_us")
        .h("downlink_us")
        .h("total_us")
        .h("ping_rtt_us")
        .h("deadline_miss")
        .end();
    for (const auto& e : log.timing)
      c.v(e.utime)
          .v(e.tick)
          .v(e.round_trip_wall_ns)
          .v(e.host_solve_wall_ns)
          .v(e.delay_us)
          .v(e.solve_us)
          .v(e.qp_iterations)
          .v(int{e.armed})
          .v(e.u)
          .v(e.rotor_cmd_radps)
          .v(e.host_tx_us)
          .v(e.host_rx_us)
          .v(e.mcu_rx_us)
          .v(e.mcu_solve_start_us)
          .v(e.mcu_solve_end_us)
          .v(e.mcu_tx_us)
          .v(int{e.clock_valid})
          .v(e.clock_offset_us)
          .v(e.clock_drift_ppm)
          .v(e.uplink_us)
          .v(e.queue_us)
          .v(e.mcu_solve_us)
          .v(e.downlink_us)
          .v(e.total_us)
          .v(e.ping_rtt_us)
          .v(int{e.deadline_miss})
          .end();
  }
  for (const auto* ch : {kChWireTx, kChWireRx}) {
    const auto& v = std::string(ch) == kChWireTx ? log.wire_tx : log.wire_rx;
    Csv c(path(ch));
    c.h("utime").h("size").h("data_hex").end();
    for (const auto& e : v) c.v(e.utime).v(e.size).s(hex(e.data)).end();
  }
  if (!log.mcu_resets.empty()) {
    Csv c(path(kChMcuReset));
    c.h("utime")
        .h("tick")
        .h("detected_by")
        .h("old_boot_counter")
        .h("new_boot_counter")
        .h("last_controlled_tick")
        .h("first_controlled_tick")
        .h("ticks_without_control")
        .h("sim_time_without_control_s")
        .h("rehandshake_wall_s")
        .h("action")
        .end();
    for (const auto& e : log.mcu_resets)
      c.v(e.utime)
          .v(e.tick)
          .s(e.detected_by)
          .v(e.old_boot_counter)
          .v(e.new_boot_counter)
          .v(e.last_controlled_tick)
          .v(e.first_controlled_tick)
          .v(e.ticks_without_control)
          .v(e.sim_time_without_control_s)
          .v(e.rehandshake_wall_s)
          .s(e.action)
          .end();
  }
  if (log.has_reliability) {
    Csv c(path(kChReliability));
    const auto& e = log.reliability;
    c.h("utime")
        .h("interrupted")
        .h("interrupt_signal")
        .h("has_fault_layer")
        .h("fault_spec")
        .h("fault_seed")
        .h("frames", 2)
        .h("dropped", 2)
        .h("corrupted", 2)
        .h("duplicated", 2)
        .h("delayed", 2)
        .h("bursts", 2)
        .h("burst_bytes", 2)
        .h("frames_hit_by_burst", 2)
        .h("disconnects")
        .h("mcu_resets_injected")
        .h("mcu_resets_unsupported")
        .h("down_altered_frames")
        .h("down_altered_dups")
        .h("rig_frames_ok")
        .h("rig_drops_by_reason", e.n_drop_reasons)
        .h("rig_unexpected")
        .h("timeouts")
        .h("resends")
        .h("held_ticks")
        .h("max_held_streak")
        .h("stale_commands")
        .h("on_reset")
        .h("mcu_resets_detected")
        .h("stopped_on_reset")
        .end();
    c.v(e.utime)
        .v(int{e.interrupted})
        .v(e.interrupt_signal)
        .v(int{e.has_fault_layer})
        .s(e.fault_spec)
        .v(e.fault_seed)
        .v(e.frames)
        .v(e.dropped)
        .v(e.corrupted)
        .v(e.duplicated)
        .v(e.delayed)
        .v(e.bursts)
        .v(e.burst_bytes)
        .v(e.frames_hit_by_burst)
        .v(e.disconnects)
        .v(e.mcu_resets_injected)
        .v(e.mcu_resets_unsupported)
        .v(e.down_altered_frames)
        .v(e.down_altered_dups)
        .v(e.rig_frames_ok);
    for (int64_t d : e.rig_drops_by_reason) c.v(d);
    c.v(e.rig_unexpected)
        .v(e.timeouts)
        .v(e.resends)
        .v(e.held_ticks)
        .v(e.max_held_streak)
        .v(e.stale_commands)
        .s(e.on_reset)
        .v(e.mcu_resets_detected)
        .v(int{e.stopped_on_reset})
        .end();
  }
  if (log.has_end) {
    Csv c(path(kChSessionEnd));
    c.h("utime")
        .h("ticks")
        .h("duration_s")
        .h("wall_s")
        .h("frames_sent")
        .h("frames_received")
        .h("crc_errors")
        .h("dropped")
        .h("timeouts")
        .h("ok")
        .h("error")
        .end();
    const auto& e = log.end;
    c.v(e.utime)
        .v(e.ticks)
        .v(e.duration_s)
        .v(e.wall_s)
        .v(e.frames_sent)
        .v(e.frames_received)
        .v(e.crc_errors)
        .v(e.dropped)
        .v(e.timeouts)
        .v(int{e.ok})
        .s(e.error)
        .end();
  }
  return files;
}

}  // namespace nmpcm::rig
