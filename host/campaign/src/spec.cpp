#include "nmpcm/campaign/spec.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <sstream>

#include "nmpcm/campaign/json_path.hpp"
#include "nmpcm/sim/scenario.hpp"

namespace nmpcm::campaign {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const std::vector<std::string> kControllers = {"pid", "nmpc", "nmpc-pid", "nmpc-full",
                                               "nmpc-ipopt"};
const std::vector<std::string> kMcus = {"emulated", "pty", "qemu"};
const std::vector<std::string> kRigKeys = {"rig.fault", "rig.delay", "rig.seed", "rig.duration_s",
                                           "rig.horizon"};

struct Where {
  const std::string& origin;
  [[noreturn]] void fail(const std::string& key, const std::string& why) const {
    throw SpecError(origin + ": key '" + key + "': " + why);
  }
};

std::string join(const std::vector<std::string>& v, const char* sep = ", ") {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? sep : "") + v[i];
  return s;
}

void check_keys(const Where& w, const json& obj, const std::string& at,
                const std::vector<std::string>& known) {
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    if (std::find(known.begin(), known.end(), it.key()) == known.end()) {
      w.fail(at.empty() ? it.key() : at + "." + it.key(),
             "unknown key (known: " + join(known) + ")");
    }
  }
}

std::string get_string(const Where& w, const json& j, const std::string& key_path) {
  if (!j.is_string()) w.fail(key_path, "expected a string, got " + j.dump());
  return j.get<std::string>();
}

double get_number(const Where& w, const json& j, const std::string& key_path) {
  if (!j.is_number()) w.fail(key_path, "expected a number, got " + j.dump());
  return j.get<double>();
}

uint64_t get_uint(const Where& w, const json& j, const std::string& key_path) {
  if (!j.is_number_integer() || j.get<int64_t>() < 0)
    w.fail(key_path, "expected a non-negative integer, got " + j.dump());
  return j.get<uint64_t>();
}

// A string or an array of strings, as a list.
std::vector<std::string> string_list(const Where& w, const json& j, const std::string& key_path) {
  std::vector<std::string> out;
  if (j.is_string()) {
    out.push_back(j.get<std::string>());
  } else if (j.is_array() && !j.empty()) {
    for (size_t i = 0; i < j.size(); ++i)
      out.push_back(get_string(w, j[i], key_path + "[" + std::to_string(i) + "]"));
  } else {
    w.fail(key_path, "expected a string or a non-empty array of strings, got " + j.dump());
  }
  return out;
}

Expr parse_expr(const Where& w, const json& j, const std::string& key_path) {
  const std::string text = get_string(w, j, key_path);
  try {
    return Expr::parse(text);
  } catch (const ExprError& e) {
    w.fail(key_path, e.what());
  }
}

std::string value_text(const json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number_float()) {
    char b[32];
    std::snprintf(b, sizeof(b), "%g", v.get<double>());
    return b;
  }
  return v.dump();
}

// Names a parameter context for expressions in `derived`.
class CellContext : public ExprContext {
 public:
  explicit CellContext(const json& cell) : cell_(cell) {}
  json name(const std::string& path) const override {
    const auto it = cell_.find(path);
    if (it == cell_.end()) throw EvalError("unknown parameter '" + path + "'");
    return *it;
  }

 private:
  const json& cell_;
};

// A uniform double in [0, 1) from the 53 high bits (the same on every standard library).
double unit(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0);
}

}  // namespace

std::string fnv1a_hex(const std::string& text) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  char b[17];
  std::snprintf(b, sizeof(b), "%016llx", static_cast<unsigned long long>(h));
  return b;
}

CampaignSpec parse_spec(const std::string& json_text, const std::string& origin,
                        bool check_scenarios) {
  const Where w{origin};
  CampaignSpec s;
  s.origin = origin;
  json j;
  try {
    j = json::parse(json_text);
  } catch (const json::parse_error& e) {
    throw SpecError(origin + ": not JSON: " + e.what());
  }
  if (!j.is_object()) throw SpecError(origin + ": the spec must be a JSON object");
  s.source = j;
  check_keys(w, j, "",
             {"name",       "description", "scenarios", "scenario", "controllers", "mcu",
              "seeds",      "duration_s",  "delay",     "fault",    "rig_args",    "timeout_s",
              "check_logs", "set",         "mode",      "samples",  "sample_seed", "parameters",
              "derived",    "criteria",    "gates",     "metrics",  "worst",       "heatmaps"});

  if (!j.contains("name")) w.fail("name", "required");
  s.name = get_string(w, j["name"], "name");
  if (j.contains("description")) s.description = get_string(w, j["description"], "description");

  // Base scenarios: names in the scenario directory, or paths relative to the spec file.
  if (j.contains("scenario") && j.contains("scenarios"))
    w.fail("scenario", "give 'scenario' or 'scenarios', not both");
  const char* sc_key = j.contains("scenarios") ? "scenarios" : "scenario";
  if (!j.contains(sc_key))
    w.fail("scenarios", "required (a scenario name or path, or an array of them)");
  const fs::path spec_dir = fs::absolute(fs::path(origin)).parent_path();
  const auto sc_list = string_list(w, j[sc_key], sc_key);
  for (size_t i = 0; i < sc_list.size(); ++i) {
    std::string sc = sc_list[i];
    const bool is_path =
        sc.find('/') != std::string::npos || (sc.size() > 5 && sc.substr(sc.size() - 5) == ".json");
    if (is_path && fs::path(sc).is_relative()) sc = (spec_dir / sc).lexically_normal().string();
    try {
      if (check_scenarios) (void)sim::load_scenario(sc);
    } catch (const std::exception& e) {
      w.fail(std::string(sc_key) + (j[sc_key].is_array() ? "[" + std::to_string(i) + "]" : ""),
             e.what());
    }
    s.scenarios.push_back(sc);
  }

  s.controllers = j.contains("controllers") ? string_list(w, j["controllers"], "controllers")
                                            : std::vector<std::string>{"nmpc-pid"};
  for (size_t i = 0; i < s.controllers.size(); ++i) {
    if (std::find(kControllers.begin(), kControllers.end(), s.controllers[i]) ==
        kControllers.end()) {
      w.fail("controllers", "unknown controller '" + s.controllers[i] +
                                "' (controllers: " + join(kControllers) + ")");
    }
  }
  s.mcus =
      j.contains("mcu") ? string_list(w, j["mcu"], "mcu") : std::vector<std::string>{"emulated"};
  for (const auto& m : s.mcus) {
    if (std::find(kMcus.begin(), kMcus.end(), m) == kMcus.end() && m.rfind("serial:", 0) != 0) {
      w.fail("mcu", "unknown MCU kind '" + m + "' (emulated, pty, qemu, serial:PATH)");
    }
  }
  if (j.contains("seeds")) {
    if (!j["seeds"].is_array() || j["seeds"].empty())
      w.fail("seeds", "expected a non-empty array of seeds");
    for (size_t i = 0; i < j["seeds"].size(); ++i) {
      s.seeds.push_back(get_uint(w, j["seeds"][i], "seeds[" + std::to_string(i) + "]"));
    }
  }
  if (j.contains("duration_s")) {
    s.duration_s = get_number(w, j["duration_s"], "duration_s");
    if (!(*s.duration_s > 0)) w.fail("duration_s", "must be > 0");
  }
  if (j.contains("delay")) s.delay = get_string(w, j["delay"], "delay");
  if (j.contains("fault")) s.fault = get_string(w, j["fault"], "fault");
  if (j.contains("rig_args")) {
    if (!j["rig_args"].is_array()) w.fail("rig_args", "expected an array of strings");
    for (size_t i = 0; i < j["rig_args"].size(); ++i) {
      s.rig_args.push_back(get_string(w, j["rig_args"][i], "rig_args[" + std::to_string(i) + "]"));
    }
  }
  if (j.contains("timeout_s")) {
    s.timeout_s = get_number(w, j["timeout_s"], "timeout_s");
    if (!(s.timeout_s > 0)) w.fail("timeout_s", "must be > 0");
  }
  if (j.contains("check_logs")) {
    if (!j["check_logs"].is_boolean()) w.fail("check_logs", "expected true or false");
    s.check_logs = j["check_logs"].get<bool>();
  }
  if (j.contains("set")) {
    if (!j["set"].is_object()) w.fail("set", "expected an object of scenario key path -> value");
    for (auto it = j["set"].begin(); it != j["set"].end(); ++it) {
      try {
        (void)parse_path(it.key());
      } catch (const std::invalid_argument& e) {
        w.fail("set." + it.key(), e.what());
      }
    }
    s.set = j["set"];
  }

  // The sweep.
  if (j.contains("mode")) {
    s.mode = get_string(w, j["mode"], "mode");
    if (s.mode != "grid" && s.mode != "list" && s.mode != "random") {
      w.fail("mode", "expected grid, list or random, got \"" + s.mode + "\"");
    }
  }
  if (j.contains("samples")) {
    if (s.mode != "random") w.fail("samples", "only with \"mode\": \"random\"");
    const uint64_t n = get_uint(w, j["samples"], "samples");
    if (n < 1 || n > 1000000) w.fail("samples", "must be in [1, 1000000]");
    s.samples = static_cast<int>(n);
  } else if (s.mode == "random") {
    w.fail("samples", "required with \"mode\": \"random\"");
  }
  if (j.contains("sample_seed")) s.sample_seed = get_uint(w, j["sample_seed"], "sample_seed");
  std::set<std::string> names;
  if (j.contains("parameters")) {
    const json& ps = j["parameters"];
    if (!ps.is_array())
      w.fail("parameters", "expected an array of {key|name, values|range|min+max}");
    for (size_t i = 0; i < ps.size(); ++i) {
      const std::string at = "parameters[" + std::to_string(i) + "]";
      const json& p = ps[i];
      if (!p.is_object()) w.fail(at, "expected an object");
      check_keys(w, p, at, {"key", "name", "values", "range", "min", "max", "integer"});
      Parameter par;
      if (p.contains("key")) {
        par.key = get_string(w, p["key"], at + ".key");
        if (par.key.rfind("rig.", 0) == 0) {
          if (std::find(kRigKeys.begin(), kRigKeys.end(), par.key) == kRigKeys.end()) {
            w.fail(at + ".key",
                   "unknown rig option '" + par.key + "' (rig options: " + join(kRigKeys) + ")");
          }
        } else {
          try {
            (void)parse_path(par.key);
          } catch (const std::invalid_argument& e) {
            w.fail(at + ".key", e.what());
          }
        }
      }
      if (p.contains("name")) par.name = get_string(w, p["name"], at + ".name");
      if (par.key.empty() && par.name.empty())
        w.fail(at, "needs a 'key' (what it sets) or a 'name' (a variable)");
      if (par.name.empty()) par.name = par.key;
      if (par.name == "seed" || par.name == "controller" || par.name == "mcu" ||
          par.name == "scenario") {
        w.fail(at + ".name", "'" + par.name + "' is reserved");
      }
      if (!names.insert(par.name).second)
        w.fail(at + ".name", "duplicate parameter '" + par.name + "'");
      const int given = (p.contains("values") ? 1 : 0) + (p.contains("range") ? 1 : 0) +
                        (p.contains("min") || p.contains("max") ? 1 : 0);
      if (given != 1)
        w.fail(at, "give exactly one of 'values', 'range' [min, max, count], or 'min' and 'max'");
      if (p.contains("values")) {
        if (!p["values"].is_array() || p["values"].empty())
          w.fail(at + ".values", "must be a non-empty array");
        for (const auto& v : p["values"]) par.values.push_back(v);
      }
      if (p.contains("range")) {
        const json& r = p["range"];
        if (!r.is_array() || r.size() != 3 || !r[0].is_number() || !r[1].is_number() ||
            !r[2].is_number_integer() || r[2].get<int64_t>() < 1) {
          w.fail(at + ".range", "expected [min, max, count] with count >= 1");
        }
        const double lo = r[0].get<double>(), hi = r[1].get<double>();
        const int64_t n = r[2].get<int64_t>();
        for (int64_t k = 0; k < n; ++k) {
          const double v =
              n == 1 ? lo : lo + (hi - lo) * static_cast<double>(k) / static_cast<double>(n - 1);
          // Round to 12 significant digits so that 0.1 steps read as 0.1 in the summaries.
          char b[40];
          std::snprintf(b, sizeof(b), "%.12g", v);
          par.values.push_back(std::stod(b));
        }
      }
      if (p.contains("min") || p.contains("max")) {
        if (!p.contains("min") || !p.contains("max")) w.fail(at, "'min' and 'max' go together");
        if (s.mode != "random")
          w.fail(at + ".min", "a 'min'/'max' range is sampled: only with \"mode\": \"random\"");
        par.min = get_number(w, p["min"], at + ".min");
        par.max = get_number(w, p["max"], at + ".max");
        if (!(*par.max >= *par.min)) w.fail(at + ".max", "must be >= min");
      }
      if (p.contains("integer")) {
        if (!p["integer"].is_boolean()) w.fail(at + ".integer", "expected true or false");
        par.integer = p["integer"].get<bool>();
      }
      s.parameters.push_back(std::move(par));
    }
    if (s.mode == "list") {
      for (size_t i = 1; i < s.parameters.size(); ++i) {
        if (s.parameters[i].values.size() != s.parameters[0].values.size()) {
          w.fail("parameters[" + std::to_string(i) + "].values",
                 "\"mode\": \"list\" takes the i-th value of every parameter together: " +
                     std::to_string(s.parameters[i].values.size()) +
                     " values, but parameters[0] has " +
                     std::to_string(s.parameters[0].values.size()));
        }
      }
    }
  }
  if (j.contains("derived")) {
    if (!j["derived"].is_object())
      w.fail("derived", "expected an object of scenario key path -> expression");
    for (auto it = j["derived"].begin(); it != j["derived"].end(); ++it) {
      const std::string at = "derived." + it.key();
      try {
        (void)parse_path(it.key());
      } catch (const std::invalid_argument& e) {
        w.fail(at, e.what());
      }
      Expr e = parse_expr(w, it.value(), at);
      for (const auto& n : e.names()) {
        if (!names.count(n))
          w.fail(at, "'" + n + "' is not a parameter name (parameters: " +
                         join(std::vector<std::string>(names.begin(), names.end())) + ")");
      }
      s.derived.emplace_back(it.key(), std::move(e));
    }
  }

  // Judging.
  s.criteria =
      j.contains("criteria") ? parse_expr(w, j["criteria"], "criteria") : Expr::parse("ok");
  if (j.contains("gates")) {
    const auto gl = string_list(w, j["gates"], "gates");
    for (size_t i = 0; i < gl.size(); ++i) {
      s.gates.push_back(parse_expr(w, json(gl[i]), "gates[" + std::to_string(i) + "]"));
    }
  } else {
    s.gates.push_back(Expr::parse("pass_rate >= 1"));
  }
  s.metrics = j.contains("metrics")
                  ? string_list(w, j["metrics"], "metrics")
                  : std::vector<std::string>{"tracking.ise", "tracking.final_error_m"};
  for (size_t i = 0; i < s.metrics.size(); ++i) {
    try {
      (void)parse_path(s.metrics[i]);
    } catch (const std::invalid_argument& e) {
      w.fail("metrics[" + std::to_string(i) + "]", e.what());
    }
  }
  s.worst_metric = s.metrics.front();
  if (j.contains("worst")) {
    const json& wj = j["worst"];
    if (!wj.is_object()) w.fail("worst", "expected {\"metric\": PATH, \"count\": N}");
    check_keys(w, wj, "worst", {"metric", "count"});
    if (wj.contains("metric")) s.worst_metric = get_string(w, wj["metric"], "worst.metric");
    if (wj.contains("count"))
      s.worst_count = static_cast<int>(get_uint(w, wj["count"], "worst.count"));
  }
  if (j.contains("heatmaps")) {
    if (!j["heatmaps"].is_array()) w.fail("heatmaps", "expected an array of {x, y, metric}");
    for (size_t i = 0; i < j["heatmaps"].size(); ++i) {
      const std::string at = "heatmaps[" + std::to_string(i) + "]";
      const json& h = j["heatmaps"][i];
      if (!h.is_object()) w.fail(at, "expected {x, y, metric}");
      check_keys(w, h, at, {"x", "y", "metric"});
      Heatmap hm;
      if (!h.contains("x") || !h.contains("y")) w.fail(at, "needs 'x' and 'y' (parameter names)");
      hm.x = get_string(w, h["x"], at + ".x");
      hm.y = get_string(w, h["y"], at + ".y");
      for (const auto* axis : {&hm.x, &hm.y}) {
        if (!names.count(*axis)) {
          w.fail(at + (axis == &hm.x ? ".x" : ".y"), "'" + *axis + "' is not a parameter name");
        }
      }
      hm.metric =
          h.contains("metric") ? get_string(w, h["metric"], at + ".metric") : s.metrics.front();
      s.heatmaps.push_back(hm);
    }
  }
  return s;
}

CampaignSpec load_spec(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw SpecError(path + ": cannot read the spec");
  std::stringstream ss;
  ss << f.rdbuf();
  return parse_spec(ss.str(), path);
}

std::vector<json> expand_cells(const CampaignSpec& spec) {
  std::vector<json> cells;
  const auto& ps = spec.parameters;
  if (ps.empty()) {
    cells.push_back(json::object());
    return cells;
  }
  if (spec.mode == "grid") {
    // The first parameter varies slowest.
    std::vector<size_t> idx(ps.size(), 0);
    while (true) {
      json c = json::object();
      for (size_t i = 0; i < ps.size(); ++i) c[ps[i].name] = ps[i].values[idx[i]];
      cells.push_back(std::move(c));
      size_t k = ps.size();
      while (k > 0) {
        --k;
        if (++idx[k] < ps[k].values.size()) break;
        idx[k] = 0;
        if (k == 0) return cells;
      }
    }
  }
  if (spec.mode == "list") {
    for (size_t r = 0; r < ps[0].values.size(); ++r) {
      json c = json::object();
      for (const auto& p : ps) c[p.name] = p.values[r];
      cells.push_back(std::move(c));
    }
    return cells;
  }
  // random: one mt19937_64 stream, the parameters drawn in spec order for each sample.
  std::mt19937_64 rng(spec.sample_seed);
  for (int n = 0; n < spec.samples; ++n) {
    json c = json::object();
    for (const auto& p : ps) {
      if (p.min) {
        const double u = unit(rng);
        if (p.integer) {
          const double lo = std::ceil(*p.min), hi = std::floor(*p.max);
          c[p.name] = static_cast<int64_t>(std::min(hi, lo + std::floor(u * (hi - lo + 1))));
        } else {
          char b[40];
          std::snprintf(b, sizeof(b), "%.9g", *p.min + u * (*p.max - *p.min));
          c[p.name] = std::stod(b);
        }
      } else {
        c[p.name] = p.values[static_cast<size_t>(rng() % p.values.size())];
      }
    }
    cells.push_back(std::move(c));
  }
  return cells;
}

namespace {

// rig_args ask for `--mode realtime` and say nothing of --poll: the runs then block in their
// reads (--poll sleep) instead of the rig's default on >= 2 CPUs, busy polling, with which
// --jobs runs (each with its in-process firmware polling too) would spin against each other
// for the cores.
bool realtime_without_poll(const std::vector<std::string>& args) {
  bool realtime = false, poll = false;
  for (size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--mode=realtime" ||
        (args[i] == "--mode" && i + 1 < args.size() && args[i + 1] == "realtime"))
      realtime = true;
    if (args[i] == "--poll" || args[i].rfind("--poll=", 0) == 0) poll = true;
  }
  return realtime && !poll;
}

}  // namespace

std::vector<PlannedRun> expand(const CampaignSpec& spec) {
  const Where w{spec.origin};
  const std::vector<json> cells = expand_cells(spec);
  std::vector<PlannedRun> runs;
  std::vector<std::optional<uint64_t>> seeds;
  for (uint64_t sd : spec.seeds) seeds.emplace_back(sd);
  if (seeds.empty()) seeds.emplace_back(std::nullopt);

  for (const auto& sc : spec.scenarios) {
    const sim::Scenario base = sim::load_scenario(sc);
    const json base_json = json::parse(base.source_json);
    for (const auto& ctl : spec.controllers) {
      for (const auto& mcu : spec.mcus) {
        for (const auto& cell : cells) {
          for (const auto& seed_opt : seeds) {
            PlannedRun r;
            r.index = runs.size();
            char id[16];
            std::snprintf(id, sizeof(id), "%04zu", r.index);
            r.id = id;
            r.scenario = base.name;
            r.controller = ctl;
            r.mcu = mcu;
            r.values = cell;
            r.seed = seed_opt;
            r.fault = spec.fault;
            r.delay = spec.delay;
            std::optional<double> duration = spec.duration_s;
            std::optional<int64_t> horizon;
            std::vector<std::string> cell_parts;
            for (const auto& p : spec.parameters)
              cell_parts.push_back(p.name + "=" + value_text(cell[p.name]));
            r.cell = join(cell_parts);
            const std::string what = "run " + r.id + " (" + r.scenario + ", " + ctl +
                                     (r.cell.empty() ? "" : ", ") + r.cell + ")";

            json scen = base_json;
            for (auto it = spec.set.begin(); it != spec.set.end(); ++it) {
              try {
                json_set(scen, it.key(), it.value());
              } catch (const std::invalid_argument& e) {
                w.fail("set." + it.key(), what + ": " + e.what());
              }
            }
            for (size_t pi = 0; pi < spec.parameters.size(); ++pi) {
              const Parameter& p = spec.parameters[pi];
              const json& v = cell[p.name];
              const std::string at = "parameters[" + std::to_string(pi) + "]";
              if (p.key.empty()) continue;
              if (p.key == "rig.fault" || p.key == "rig.delay") {
                if (!v.is_string())
                  w.fail(at + ".values", what + ": " + p.key + " takes strings, got " + v.dump());
                (p.key == "rig.fault" ? r.fault : r.delay) = v.get<std::string>();
              } else if (p.key == "rig.seed") {
                if (!v.is_number_integer() || v.get<int64_t>() < 0) {
                  w.fail(at + ".values",
                         what + ": rig.seed takes non-negative integers, got " + v.dump());
                }
                r.seed = v.get<uint64_t>();
              } else if (p.key == "rig.duration_s") {
                if (!v.is_number() || !(v.get<double>() > 0))
                  w.fail(at + ".values", what + ": rig.duration_s must be > 0");
                duration = v.get<double>();
              } else if (p.key == "rig.horizon") {
                if (!v.is_number_integer())
                  w.fail(at + ".values", what + ": rig.horizon takes integers");
                horizon = v.get<int64_t>();
              } else {
                try {
                  json_set(scen, p.key, v);
                } catch (const std::invalid_argument& e) {
                  w.fail(at + ".key", what + ": " + e.what());
                }
              }
            }
            for (const auto& [key, e] : spec.derived) {
              json v;
              try {
                v = e.eval(CellContext(cell));
              } catch (const EvalError& ex) {
                w.fail("derived." + key, what + ": " + ex.what());
              }
              if (v.is_number_float()) {
                // Round off trigonometric dust (cosd(90) = 6e-17) so the scenario says 0.
                double d = v.get<double>();
                if (std::fabs(d) < 1e-12) d = 0;
                char b[40];
                std::snprintf(b, sizeof(b), "%.12g", d);
                v = std::stod(b);
              }
              try {
                json_set(scen, key, v);
              } catch (const std::invalid_argument& ex) {
                w.fail("derived." + key, what + ": " + ex.what());
              }
            }
            try {
              (void)sim::parse_scenario(scen.dump(), "runs/" + r.id + "/scenario.json");
            } catch (const std::exception& e) {
              throw SpecError(spec.origin + ": " + what +
                              ": the run's scenario is invalid: " + e.what());
            }
            r.scenario_json = scen;
            if (seeds.size() > 1 && r.seed) r.values["seed"] = *r.seed;

            std::vector<std::string>& a = r.rig_args;
            a = {"run",
                 "--scenario",
                 "runs/" + r.id + "/scenario.json",
                 "--controller",
                 ctl,
                 "--mcu",
                 mcu,
                 "--out",
                 "runs/" + r.id,
                 "-q"};
            if (r.seed) a.insert(a.end(), {"--seed", std::to_string(*r.seed)});
            if (!r.delay.empty()) a.insert(a.end(), {"--delay", r.delay});
            if (!r.fault.empty()) a.insert(a.end(), {"--fault", r.fault});
            if (duration) {
              char b[40];
              std::snprintf(b, sizeof(b), "%.12g", *duration);
              a.insert(a.end(), {"--duration", b});
            }
            if (horizon) a.insert(a.end(), {"--horizon", std::to_string(*horizon)});
            // The log check runs in the run process itself, after the session (the code of
            // `nmpcm-rig check`): no second process per run.
            if (spec.check_logs) a.push_back("--check-log");
            a.insert(a.end(), spec.rig_args.begin(), spec.rig_args.end());
            if (realtime_without_poll(spec.rig_args)) a.insert(a.end(), {"--poll", "sleep"});

            const json key_doc = {{"scenario_json", scen}, {"args", a}};
            r.key = fnv1a_hex(key_doc.dump());
            runs.push_back(std::move(r));
          }
        }
      }
    }
  }
  return runs;
}

}  // namespace nmpcm::campaign
