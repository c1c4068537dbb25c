// Scenario files: strict JSON parsing (unknown keys are errors, so a typo
// cannot silently fall back to a default) and the reference as a function of time.
#include "nmpcm/sim/scenario.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

namespace nmpcm::sim {
namespace {

using nlohmann::json;
constexpr double kPi = 3.14159265358979323846;

// Walks one JSON object; every accessor names the full key path in errors.
class Reader {
 public:
  Reader(const json& j, std::string path, const std::string& origin)
      : j_(j), path_(std::move(path)), origin_(origin) {
    if (!j_.is_object()) fail(path_.empty() ? "(top level)" : path_, "expected an object");
  }

  [[noreturn]] void fail(const std::string& key, const std::string& why) const {
    throw ScenarioError(origin_ + ": key '" + key + "': " + why);
  }
  std::string key(const std::string& k) const { return path_.empty() ? k : path_ + "." + k; }
  bool has(const std::string& k) const {
    used_.insert(k);
    return j_.contains(k);
  }
  const json& at(const std::string& k) const {
    used_.insert(k);
    if (!j_.contains(k)) fail(key(k), "missing (required)");
    return j_.at(k);
  }

  double number(const std::string& k, double def, double lo = -1e300, double hi = 1e300,
                bool required = false) const {
    if (!has(k)) {
      if (required) fail(key(k), "missing (required)");
      return def;
    }
    const json& v = j_.at(k);
    if (!v.is_number()) fail(key(k), "expected a number");
    const double x = v.get<double>();
    if (!std::isfinite(x) || x < lo || x > hi) {
      std::ostringstream os;
      os << "value " << x << " out of range [" << lo << ", " << hi << "]";
      fail(key(k), os.str());
    }
    return x;
  }
  double positive(const std::string& k, double def, bool required = false) const {
    const double x = number(k, def, 0, 1e300, required);
    if (!(x > 0)) fail(key(k), "must be > 0");
    return x;
  }
  int integer(const std::string& k, int def, int lo, int hi) const {
    if (!has(k)) return def;
    const json& v = j_.at(k);
    if (!v.is_number_integer()) fail(key(k), "expected an integer");
    const long long x = v.get<long long>();
    if (x < lo || x > hi) fail(key(k), "out of range");
    return static_cast<int>(x);
  }
  bool boolean(const std::string& k, bool def) const {
    if (!has(k)) return def;
    if (!j_.at(k).is_boolean()) fail(key(k), "expected true or false");
    return j_.at(k).get<bool>();
  }
  std::string string(const std::string& k, const std::string& def, bool required = false) const {
    if (!has(k)) {
      if (required) fail(key(k), "missing (required)");
      return def;
    }
    if (!j_.at(k).is_string()) fail(key(k), "expected a string");
    return j_.at(k).get<std::string>();
  }
  void vec(const std::string& k, double* out, size_t n, bool required = false) const {
    if (!has(k)) {
      if (required) fail(key(k), "missing (required)");
      return;
    }
    const json& v = j_.at(k);
    if (!v.is_array() || v.size() != n)
      fail(key(k), "expected an array of " + std::to_string(n) + " numbers");
    for (size_t i = 0; i < n; ++i) {
      if (!v[i].is_number() || !std::isfinite(v[i].get<double>()))
        fail(key(k) + "[" + std::to_string(i) + "]", "expected a finite number");
      out[i] = v[i].get<double>();
    }
  }
  Reader child(const std::string& k) const { return Reader(at(k), key(k), origin_); }
  // Every key present must have been read: catches typos.
  void finish() const {
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (!used_.count(it.key())) fail(key(it.key()), "unknown key");
  }
  const json& raw() const { return j_; }
  const std::string& path() const { return path_; }
  const std::string& origin() const { return origin_; }

 private:
  const json& j_;
  std::string path_;
  const std::string& origin_;
  mutable std::set<std::string> used_;
};

void parse_initial_state(const Reader& top, Scenario* s) {
  if (!top.has("initial_state")) return;
  const json& v = top.at("initial_state");
  if (v.is_array()) {
    top.vec("initial_state", s->initial_state, 12);
    return;
  }
  Reader r = top.child("initial_state");
  double* x = s->initial_state;
  r.vec("position", x + 0, 3);
  r.vec("euler", x + 3, 3);
  if (r.has("yaw")) x[5] = r.number("yaw", 0);
  r.vec("velocity", x + 6, 3);
  r.vec("euler_rates", x + 9, 3);
  r.finish();
}

bool parse_interpolate(const Reader& r) {
  const std::string mode = r.string("interpolate", "hold");
  if (mode == "hold") return false;
  if (mode == "linear") return true;
  r.fail(r.key("interpolate"), "expected \"hold\" or \"linear\"");
}

// The points of a piecewise reference: each a Reader with its t_s read and checked (sorted;
// strictly increasing when `strict`), then own(p, &pt) for the rest.
template <class Own>
void parse_point_list(const Reader& r, bool strict, Reference* ref, Own&& own) {
  const json& pts = r.at("points");
  if (!pts.is_array() || pts.empty()) r.fail(r.key("points"), "expected a non-empty array");
  double last_t = -1e300;
  for (size_t i = 0; i < pts.size(); ++i) {
    Reader p(pts[i], r.key("points") + "[" + std::to_string(i) + "]", r.origin());
    ReferencePoint pt;
    pt.t_s = p.number("t_s", 0, 0, 1e9, true);
    if (pt.t_s < last_t) p.fail(p.key("t_s"), "points must be sorted by t_s");
    if (strict && i > 0 && !(pt.t_s > last_t))
      p.fail(p.key("t_s"), "points must be sorted by t_s, strictly increasing");
    last_t = pt.t_s;
    pt.yaw_rad = p.number("yaw", 0);
    own(p, &pt);
    p.finish();
    ref->points.push_back(pt);
  }
}

void parse_points(const Reader& r, bool attitude, Reference* ref) {
  parse_point_list(r, false, ref, [attitude](const Reader& p, ReferencePoint* pt) {
    if (attitude) {
      pt->att_rad[0] = p.number("roll", 0, -1.0, 1.0);
      pt->att_rad[1] = p.number("pitch", 0, -1.0, 1.0);
      pt->pos_W_m[2] = p.number("altitude", 0, -100, 1000, true);
    } else {
      p.vec("position", pt->pos_W_m, 3, true);
    }
  });
}

// kPolynomial's points: position and yaw, optionally their derivatives.
void parse_polynomial_points(const Reader& r, Reference* ref) {
  parse_point_list(r, true, ref, [](const Reader& p, ReferencePoint* pt) {
    p.vec("position", pt->pos_W_m, 3, true);
    p.vec("velocity", pt->vel_W_mps, 3);
    p.vec("acceleration", pt->acc_W_mps2, 3);
    pt->yaw_rate_radps = p.number("yaw_rate", 0);
  });
}

void parse_reference(const Reader& top, Scenario* s) {
  Reference& ref = s->reference;
  ref.position_W_m[0] = s->initial_state[0];
  ref.position_W_m[1] = s->initial_state[1];
  ref.position_W_m[2] = s->initial_state[2];
  ref.yaw_rad = s->initial_state[5];
  if (!top.has("reference")) return;
  Reader r = top.child("reference");
  const std::string type = r.string("type", "", true);
  if (type == "step") {
    ref.type = Reference::Type::kStep;
    ref.at_s = r.number("at_s", 0, 0);
    r.vec("position", ref.position_W_m, 3, true);
    ref.yaw_rad = r.number("yaw", ref.yaw_rad);
  } else if (type == "waypoints") {
    ref.type = Reference::Type::kWaypoints;
    ref.linear = parse_interpolate(r);
    parse_points(r, false, &ref);
  } else if (type == "figure8") {
    ref.type = Reference::Type::kFigure8;
    r.vec("center", ref.center_W_m, 3, true);
    r.vec("amplitude_m", ref.amplitude_m, 2, true);
    ref.period_s = r.positive("period_s", 10, true);
    ref.start_s = r.number("start_s", 0, 0);
    ref.yaw_rad = r.number("yaw", ref.yaw_rad);
  } else if (type == "helix") {
    ref.type = Reference::Type::kHelix;
    r.vec("center", ref.center_W_m, 3, true);
    ref.radius_m = r.positive("radius_m", 1, true);
    ref.period_s = r.positive("period_s", 10, true);
    ref.climb_mps = r.number("climb_mps", 0);
    ref.start_s = r.number("start_s", 0, 0);
    ref.yaw_rad = r.number("yaw", ref.yaw_rad);
    ref.yaw_end_rad = r.number("yaw_end", ref.yaw_rad);
    ref.yaw_turn_s = r.positive("yaw_turn_s", ref.period_s);
  } else if (type == "attitude") {
    ref.type = Reference::Type::kAttitude;
    ref.linear = parse_interpolate(r);
    parse_points(r, true, &ref);
  } else if (type == "polynomial") {
    ref.type = Reference::Type::kPolynomial;
    parse_polynomial_points(r, &ref);
  } else {
    r.fail(r.key("type"),
           "expected \"step\", \"waypoints\", \"figure8\", \"helix\", \"attitude\" or "
           "\"polynomial\", got \"" +
               type + "\"");
  }
  r.finish();
}

// One sensor block: the keys every sensor has (enabled, rate_hz, delay_s), then its own.
template <class Settings, class Own>
void parse_sensor(const Reader& parent, const char* name, Settings* s, Own&& own) {
  if (!parent.has(name)) return;
  Reader r = parent.child(name);
  s->enabled = r.boolean("enabled", s->enabled);
  s->rate_hz = r.positive("rate_hz", s->rate_hz);
  s->delay_s = r.number("delay_s", s->delay_s, 0, 1);
  own(r, *s);
  r.finish();
}

void parse_sensors(const Reader& top, SensorSettings* ss) {
  if (!top.has("sensors")) return;
  Reader r = top.child("sensors");
  parse_sensor(r, "imu", &ss->imu, [](const Reader& i, ImuSettings& s) {
    s.accel_noise_density = i.number("accel_noise_density", s.accel_noise_density, 0, 10);
    s.gyro_noise_density = i.number("gyro_noise_density", s.gyro_noise_density, 0, 10);
    s.accel_bias_rw = i.number("accel_bias_rw", s.accel_bias_rw, 0, 10);
    s.gyro_bias_rw = i.number("gyro_bias_rw", s.gyro_bias_rw, 0, 10);
    i.vec("accel_bias_init", s.accel_bias_init, 3);
    i.vec("gyro_bias_init", s.gyro_bias_init, 3);
  });
  parse_sensor(r, "flow", &ss->flow, [](const Reader& f, FlowSettings& s) {
    s.noise_radps = f.number("noise_radps", s.noise_radps, 0, 100);
    s.min_range_m = f.number("min_range_m", s.min_range_m, 0, 1000);
    s.max_range_m = f.number("max_range_m", s.max_range_m, 0, 1000);
    if (s.max_range_m <= s.min_range_m) f.fail(f.key("max_range_m"), "must exceed min_range_m");
  });
  parse_sensor(r, "range", &ss->range, [](const Reader& g, RangeSettings& s) {
    s.noise_m = g.number("noise_m", s.noise_m, 0, 100);
    s.min_m = g.number("min_m", s.min_m, 0, 1000);
    s.max_m = g.number("max_m", s.max_m, 0, 1000);
    s.max_tilt_rad = g.number("max_tilt_rad", s.max_tilt_rad, 0, 1.5707963);
    if (s.max_m <= s.min_m) g.fail(g.key("max_m"), "must exceed min_m");
  });
  parse_sensor(r, "truth", &ss->truth, [](const Reader&, TruthSettings&) {});
  r.finish();
}

void parse_disturbances(const Reader& top, Disturbances* d) {
  if (!top.has("disturbances")) return;
  Reader r = top.child("disturbances");
  r.vec("wind_N", d->wind_W_N, 3);
  if (r.has("gusts")) {
    const json& g = r.at("gusts");
    if (!g.is_array()) r.fail(r.key("gusts"), "expected an array");
    for (size_t i = 0; i < g.size(); ++i) {
      Reader gr(g[i], r.key("gusts") + "[" + std::to_string(i) + "]", r.origin());
      Gust gust;
      gust.t_s = gr.number("t_s", 0, 0, 1e9, true);
      gust.duration_s = gr.number("duration_s", 0, 0, 1e9, true);
      gr.vec("force_N", gust.force_W_N, 3, true);
      gr.finish();
      d->gusts.push_back(gust);
    }
  }
  d->mass_scale = r.number("mass_scale", 1, 0.1, 10);
  d->inertia_scale = r.number("inertia_scale", 1, 0.1, 10);
  if (r.has("weak_rotor")) {
    Reader w = r.child("weak_rotor");
    d->weak_rotor_index = w.integer("index", 0, 0, 3);
    d->weak_rotor_thrust_scale = w.number("thrust_scale", 1, 0, 2, true);
    w.finish();
  }
  r.finish();
}

FaultTarget parse_target(const Reader& r) {
  const std::string t = r.string("target", "", true);
  if (t == "imu") return FaultTarget::kImu;
  if (t == "accel") return FaultTarget::kAccel;
  if (t == "gyro") return FaultTarget::kGyro;
  if (t == "flow") return FaultTarget::kFlow;
  if (t == "range") return FaultTarget::kRange;
  if (t == "truth") return FaultTarget::kTruth;
  if (t == "rotor") return FaultTarget::kRotor;
  r.fail(r.key("target"),
         "expected imu, accel, gyro, flow, range, truth or rotor, got \"" + t + "\"");
}

FaultKind parse_kind(const Reader& r) {
  const std::string k = r.string("kind", "", true);
  if (k == "stuck") return FaultKind::kStuck;
  if (k == "dropout") return FaultKind::kDropout;
  if (k == "bias_step") return FaultKind::kBiasStep;
  if (k == "nan") return FaultKind::kNan;
  if (k == "inf") return FaultKind::kInf;
  if (k == "thrust_loss") return FaultKind::kThrustLoss;
  r.fail(r.key("kind"),
         "expected stuck, dropout, bias_step, nan, inf or thrust_loss, got \"" + k + "\"");
}

void parse_faults(const Reader& top, std::vector<Fault>* faults) {
  if (!top.has("faults")) return;
  const json& arr = top.at("faults");
  if (!arr.is_array()) top.fail("faults", "expected an array");
  for (size_t i = 0; i < arr.size(); ++i) {
    Reader r(arr[i], "faults[" + std::to_string(i) + "]", top.origin());
    Fault f;
    f.target = parse_target(r);
    f.kind = parse_kind(r);
    const bool rotor_target = f.target == FaultTarget::kRotor;
    if (rotor_target != (f.kind == FaultKind::kThrustLoss))
      r.fail(r.key("kind"), "thrust_loss goes with target rotor, and only with it");
    f.start_s = r.number("start_s", 0, 0, 1e9);
    f.duration_s = r.number("duration_s", -1, -1, 1e9);
    f.value = r.number("value", rotor_target ? 0 : 0, -1e6, 1e6);
    f.probability = r.number("probability", 1, 0, 1);
    f.rotor = r.integer("rotor", 0, 0, 3);
    if (rotor_target && !(f.value >= 0)) r.fail(r.key("value"), "thrust scale must be >= 0");
    r.finish();
    faults->push_back(f);
  }
}

// The scoring window: inside the run, end after start. The report reads the
// same keys back from the manifest's copy of the scenario.
void parse_scoring(const Reader& top, Scenario* s) {
  if (!top.has("scoring")) return;
  Reader r = top.child("scoring");
  ScoringWindow& w = s->scoring;
  if (r.has("start_s")) {
    w.start_s = r.number("start_s", 0, 0, s->duration_s);
    if (!(w.start_s < s->duration_s)) r.fail(r.key("start_s"), "must be < duration_s");
  }
  if (r.has("end_s")) {
    w.end_s = r.number("end_s", 0, 0, s->duration_s);
    const double start = std::isfinite(w.start_s) ? w.start_s : 0.0;
    if (!(w.end_s > start))
      r.fail(r.key("end_s"), std::isfinite(w.start_s) ? "must be > start_s" : "must be > 0");
  }
  r.finish();
}

// Piecewise reference from sorted points.
void points_at(const Reference& ref, double t, ReferencePoint* out) {
  const auto& p = ref.points;
  if (t <= p.front().t_s) {
    *out = p.front();
    return;
  }
  // Last point with t_s <= t.
  size_t i = 0;
  while (i + 1 < p.size() && p[i + 1].t_s <= t) ++i;
  *out = p[i];
  if (!ref.linear || i + 1 >= p.size()) return;
  const double span = p[i + 1].t_s - p[i].t_s;
  const double a = span > 0 ? (t - p[i].t_s) / span : 1.0;
  for (int k = 0; k < 3; ++k) out->pos_W_m[k] += a * (p[i + 1].pos_W_m[k] - p[i].pos_W_m[k]);
  for (int k = 0; k < 2; ++k) out->att_rad[k] += a * (p[i + 1].att_rad[k] - p[i].att_rad[k]);
  out->yaw_rad += a * (p[i + 1].yaw_rad - p[i].yaw_rad);
}

// kPolynomial at t: the quintic between the two points around t; the first point before
// the first, the last after the last.
void polynomial_at(const Reference& ref, double t, ReferenceSample* r) {
  const auto& p = ref.points;
  if (t <= p.front().t_s || p.size() == 1 || t >= p.back().t_s) {
    const ReferencePoint& e = t <= p.front().t_s ? p.front() : p.back();
    for (int k = 0; k < 3; ++k) r->pos_W_m[k] = e.pos_W_m[k];
    r->yaw_rad = e.yaw_rad;
    return;
  }
  size_t i = 0;
  while (i + 2 < p.size() && p[i + 1].t_s <= t) ++i;
  const ReferencePoint& a = p[i];
  const ReferencePoint& b = p[i + 1];
  const double h = b.t_s - a.t_s;
  const double tau = t - a.t_s;
  double c[6];
  auto eval = [&] {
    double v = c[5];
    for (int k = 4; k >= 0; --k) v = v * tau + c[k];
    return v;
  };
  for (int k = 0; k < 3; ++k) {
    quintic_hermite(a.pos_W_m[k], a.vel_W_mps[k], a.acc_W_mps2[k], b.pos_W_m[k], b.vel_W_mps[k],
                    b.acc_W_mps2[k], h, c);
    r->pos_W_m[k] = eval();
  }
  quintic_hermite(a.yaw_rad, a.yaw_rate_radps, 0, b.yaw_rad, b.yaw_rate_radps, 0, h, c);
  r->yaw_rad = eval();
}

}  // namespace

void quintic_hermite(double p0, double v0, double a0, double p1, double v1, double a1, double h,
                     double c[6]) {
  const double d = p1 - p0;
  const double h2 = h * h;
  c[0] = p0;
  c[1] = v0;
  c[2] = 0.5 * a0;
  c[3] = (20 * d - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h2) / (2 * h2 * h);
  c[4] = (-30 * d + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h2) / (2 * h2 * h2);
  c[5] = (12 * d - 6 * (v1 + v0) * h - (a0 - a1) * h2) / (2 * h2 * h2 * h);
}

ReferenceSample Scenario::reference_at(double t_s) const {
  ReferenceSample r;
  const Reference& ref = reference;
  switch (ref.type) {
    case Reference::Type::kStep: {
      const bool after = t_s >= ref.at_s;
      for (int k = 0; k < 3; ++k) r.pos_W_m[k] = after ? ref.position_W_m[k] : initial_state[k];
      r.yaw_rad = after ? ref.yaw_rad : initial_state[5];
      break;
    }
    case Reference::Type::kWaypoints:
    case Reference::Type::kAttitude: {
      ReferencePoint p;
      points_at(ref, t_s, &p);
      for (int k = 0; k < 3; ++k) r.pos_W_m[k] = p.pos_W_m[k];
      r.yaw_rad = p.yaw_rad;
      if (ref.type == Reference::Type::kAttitude) {
        r.mode = protocol::RefMode::kAttitude;
        r.pos_W_m[0] = 0;
        r.pos_W_m[1] = 0;
        r.att_rad[0] = p.att_rad[0];
        r.att_rad[1] = p.att_rad[1];
      }
      break;
    }
    case Reference::Type::kFigure8: {
      const double tp = std::max(0.0, t_s - ref.start_s);
      const double w = 2.0 * kPi / ref.period_s;
      r.pos_W_m[0] = ref.center_W_m[0] + ref.amplitude_m[0] * std::sin(w * tp);
      r.pos_W_m[1] = ref.center_W_m[1] + ref.amplitude_m[1] * std::sin(2.0 * w * tp);
      r.pos_W_m[2] = ref.center_W_m[2];
      r.yaw_rad = ref.yaw_rad;
      break;
    }
    case Reference::Type::kHelix: {
      const double tp = std::max(0.0, t_s - ref.start_s);
      const double w = 2.0 * kPi / ref.period_s;
      r.pos_W_m[0] = ref.center_W_m[0] + ref.radius_m * std::cos(w * tp);
      r.pos_W_m[1] = ref.center_W_m[1] + ref.radius_m * std::sin(w * tp);
      r.pos_W_m[2] = ref.center_W_m[2] + ref.climb_mps * tp;
      const double s = std::min(tp / ref.yaw_turn_s, 1.0);
      r.yaw_rad = ref.yaw_rad + (ref.yaw_end_rad - ref.yaw_rad) * 0.5 * (1.0 - std::cos(kPi * s));
      break;
    }
    case Reference::Type::kPolynomial:
      polynomial_at(ref, t_s, &r);
      break;
  }
  return r;
}

std::string scenario_dir() {
  if (const char* env = std::getenv("NMPCM_SCENARIO_DIR"); env && *env) return env;
  return NMPCM_SIM_SCENARIO_DIR;
}

Scenario parse_scenario(const std::string& json_text, const std::string& origin) {
  json j;
  try {
    j = json::parse(json_text);
  } catch (const json::parse_error& e) {
    throw ScenarioError(origin + ": not valid JSON: " + e.what());
  }
  Reader top(j, "", origin);
  Scenario s;
  s.source_path = origin;
  s.source_json = j.dump();
  s.name = top.string("name", "", true);
  if (s.name.empty()) top.fail("name", "must not be empty");
  s.description = top.string("description", "");
  s.duration_s = top.positive("duration_s", s.duration_s, true);
  // The physics step, as a rate or as a period (one of the two).
  if (top.has("physics_rate_hz")) {
    if (top.has("physics_dt_s"))
      top.fail("physics_dt_s", "give physics_rate_hz or physics_dt_s, not both");
    s.physics_dt_s = 1.0 / top.number("physics_rate_hz", 1000, 100, 1e5);
  } else {
    s.physics_dt_s = top.number("physics_dt_s", s.physics_dt_s, 1e-5, 0.01);
  }
  s.control_period_s = top.number("control_period_s", s.control_period_s, 1e-4, 1.0);
  {
    const double ratio = s.control_period_s / s.physics_dt_s;
    if (std::fabs(ratio - std::round(ratio)) > 1e-6)
      top.fail("control_period_s", "must be a whole multiple of physics_dt_s");
  }
  if (top.has("seed")) {
    const json& v = top.at("seed");
    if (!v.is_number_unsigned()) top.fail("seed", "expected a non-negative integer");
    s.seed = v.get<uint64_t>();
  }
  parse_initial_state(top, &s);
  parse_reference(top, &s);
  parse_sensors(top, &s.sensors);
  {
    const std::string est = top.string("estimator", "truth");
    if (est == "truth")
      s.estimator = protocol::Estimator::kTruth;
    else if (est == "ekf")
      s.estimator = protocol::Estimator::kEkf;
    else
      top.fail("estimator", "expected \"truth\" or \"ekf\", got \"" + est + "\"");
  }
  if (top.has("motor")) {
    Reader m = top.child("motor");
    s.motor.time_constant_s = m.number("time_constant_s", 0, 0, 10);
    s.motor.min_radps = m.number("min_radps", 0, 0, 1e5);
    s.motor.max_radps = m.positive("max_radps", 1000);
    if (s.motor.max_radps <= s.motor.min_radps) m.fail(m.key("max_radps"), "must exceed min_radps");
    m.finish();
  }
  parse_disturbances(top, &s.disturbances);
  parse_faults(top, &s.faults);
  parse_scoring(top, &s);
  top.finish();
  return s;
}

Scenario load_scenario(const std::string& name_or_path) {
  namespace fs = std::filesystem;
  const bool is_path =
      name_or_path.find('/') != std::string::npos ||
      (name_or_path.size() > 5 && name_or_path.compare(name_or_path.size() - 5, 5, ".json") == 0);
  const std::string path = is_path ? name_or_path : scenario_dir() + "/" + name_or_path + ".json";
  std::ifstream in(path);
  if (!in) {
    std::string msg = "cannot open scenario " + path;
    if (!is_path) {
      msg += " (known scenarios:";
      for (const std::string& n : list_scenarios()) msg += " " + n;
      msg += ")";
    }
    throw ScenarioError(msg);
  }
  std::ostringstream text;
  text << in.rdbuf();
  return parse_scenario(text.str(), path);
}

std::vector<std::array<double, 3>> reference_path(const Scenario& s, double step_s) {
  std::vector<std::array<double, 3>> path;
  if (s.reference.type == Reference::Type::kAttitude) return path;
  if (!(step_s > 0)) step_s = 0.05;
  const long n = static_cast<long>(std::ceil(s.duration_s / step_s));
  for (long k = 0; k <= n; ++k) {
    const ReferenceSample r = s.reference_at(std::min(s.duration_s, k * step_s));
    const std::array<double, 3> p = {r.pos_W_m[0], r.pos_W_m[1], r.pos_W_m[2]};
    // A held reference repeats: keep only the points where it moves.
    if (path.empty() || p != path.back()) path.push_back(p);
  }
  // A step drawn from where the vehicle starts.
  if (s.reference.type == Reference::Type::kStep) {
    const std::array<double, 3> start = {s.initial_state[0], s.initial_state[1],
                                         s.initial_state[2]};
    if (path.front() != start) path.insert(path.begin(), start);
  }
  return path;
}

std::vector<std::string> list_scenarios() {
  namespace fs = std::filesystem;
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(scenario_dir(), ec))
    if (e.is_regular_file() && e.path().extension() == ".json") names.push_back(e.path().stem());
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace nmpcm::sim
