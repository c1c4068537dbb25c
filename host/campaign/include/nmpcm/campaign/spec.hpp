// A campaign spec (docs/campaigns.md): base scenarios, controllers, MCU kinds
// and parameters to vary, expanded into a plan of ordinary `nmpcm-rig run`s.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "nmpcm/campaign/expr.hpp"

namespace nmpcm::campaign {

// A bad spec; the message names the file and the key, e.g.
// "gusts.json: key 'parameters[1].values': must be a non-empty array".
class SpecError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// One varied parameter.
struct Parameter {
  std::string name;  // how summaries and heat maps call it (default: the key)
  std::string
      key;  // a scenario key path, "rig.fault" / "rig.delay" / "rig.seed" / "rig.duration_s" /
            // "rig.horizon", or empty for a variable only used by `derived`
  std::vector<nlohmann::json> values;  // grid / list: the values; random: choices (when no range)
  std::optional<double> min, max;      // random: a uniform range
  bool integer = false;                // random range: whole numbers in [min, max]
};

// A heat map over two parameters.
struct Heatmap {
  std::string x, y;    // parameter names
  std::string metric;  // a report.json path; the cell's median is drawn
};

struct CampaignSpec {
  std::string origin;  // the spec file (for messages and relative paths)
  std::string name;
  std::string description;
  std::vector<std::string> scenarios;    // as resolved: names or absolute paths
  std::vector<std::string> controllers;  // default {"nmpc-pid"}
  std::vector<std::string> mcus;         // default {"emulated"}
  std::vector<uint64_t> seeds;           // empty: the scenario's seed
  std::optional<double> duration_s;      // --duration
  std::string delay;                     // --delay (empty: the rig's default)
  std::string fault;                     // --fault
  std::vector<std::string> rig_args;     // more `nmpcm-rig run` options, verbatim
  double timeout_s = 600;                // per-run wall limit: killed and failed ("hang") past it
  bool check_logs = true;                // `nmpcm-rig check` per run: the `log_ok` figure
  nlohmann::json set = nlohmann::json::object();  // constant scenario changes, path -> value
  std::string mode = "grid";                      // grid | list | random
  int samples = 0;                                // random: how many
  uint64_t sample_seed = 1;                       // random: the sampler's seed
  std::vector<Parameter> parameters;
  std::vector<std::pair<std::string, Expr>>
      derived;                       // scenario key path -> expression over parameter names
  Expr criteria;                     // per run; empty: `ok`
  std::vector<Expr> gates;           // over the campaign; empty: `pass_rate >= 1`
  std::vector<std::string> metrics;  // figures summarised with percentiles
  std::string worst_metric;          // worst runs ranked by this (failed runs first)
  int worst_count = 5;
  std::vector<Heatmap> heatmaps;
  nlohmann::json source;  // the spec as read
};

// One planned run.
struct PlannedRun {
  size_t index = 0;
  std::string id;        // "0007": runs/<id>/ in the campaign folder
  std::string scenario;  // the base scenario as named in the spec
  std::string controller;
  std::string mcu;
  nlohmann::json values =
      nlohmann::json::object();       // parameter name -> value (the cell), plus "seed" when swept
  std::string cell;                   // "gust_N=2, gust_dir_deg=90" (without seed)
  nlohmann::json scenario_json;       // the run's scenario, written to runs/<id>/scenario.json
  std::vector<std::string> rig_args;  // `nmpcm-rig` arguments, relative to the campaign folder
  std::optional<uint64_t> seed;
  std::string fault, delay;
  std::string key;  // a hash of everything that defines the run (resume compares it)
};

// Parses a spec; throws SpecError. `origin` names it in messages and anchors relative scenario
// paths. check_scenarios = false skips loading the base scenarios (collecting results needs only
// the judging part).
CampaignSpec parse_spec(const std::string& json_text, const std::string& origin,
                        bool check_scenarios = true);
CampaignSpec load_spec(const std::string& path);

// Expands the spec into runs, in a fixed order (scenarios x controllers x MCUs x
// cells x seeds); each run's scenario is built and validated with sim's parser.
// Throws SpecError naming the run and the key.
std::vector<PlannedRun> expand(const CampaignSpec& spec);

// The cells (parameter value sets) alone, in order: grid, list, or random samples
// (seeded: the same spec gives the same samples on every machine).
std::vector<nlohmann::json> expand_cells(const CampaignSpec& spec);

// 64-bit FNV-1a of text, as 16 hex digits.
std::string fnv1a_hex(const std::string& text);

}  // namespace nmpcm::campaign
