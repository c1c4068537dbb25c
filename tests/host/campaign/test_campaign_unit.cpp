// The campaign's parts without running the rig: the expression language, key
// paths, spec parsing and its errors, the expansion (grid, list, seeded random
// samples, derived keys), and judging + gates + JUnit over run folders laid out
// as the runner leaves them.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "campaign_test_util.hpp"
#include "nmpcm/campaign/cli.hpp"
#include "nmpcm/campaign/expr.hpp"
#include "nmpcm/campaign/json_path.hpp"
#include "nmpcm/campaign/runner.hpp"
#include "nmpcm/campaign/spec.hpp"
#include "nmpcm/campaign/summary.hpp"

using nlohmann::json;
namespace nc = nmpcm::campaign;
namespace t = nmpcm::campaign::test;

namespace {

class JsonContext : public nc::ExprContext {
 public:
  explicit JsonContext(json j) : j_(std::move(j)) {}
  json name(const std::string& path) const override {
    const json* v = nc::json_at(j_, path);
    if (!v) throw nc::EvalError("unknown figure '" + path + "'");
    return *v;
  }

 private:
  json j_;
};

const json kReport = {
    {"ok", true},
    {"tracking", {{"ise", 0.5}, {"final_error_m", 0.02}, {"u_max", {20.5, 0.01, 0.02, 0.0}}}},
    {"constraints", {{"input_violations", 0}}},
    {"controller", "nmpc-pid"},
    {"timing", {{"period_jitter_us", nullptr}}}};

bool holds(const std::string& e, const json& j = kReport) {
  return nc::Expr::parse(e).test(JsonContext(j));
}

std::string spec_error(const json& spec) {
  try {
    const nc::CampaignSpec s = nc::parse_spec(spec.dump(), "bad.json");
    (void)nc::expand(s);
  } catch (const nc::SpecError& e) {
    return e.what();
  }
  return "(no error)";
}

json base_spec() {
  return {{"name", "unit"},
          {"scenarios", {"hover"}},
          {"controllers", {"pid", "nmpc-pid"}},
          {"duration_s", 1},
          {"parameters",
           {{{"key", "disturbances.mass_scale"}, {"values", {0.8, 1.0, 1.2}}},
            {{"key", "motor.time_constant_s"}, {"values", {0.02, 0.05}}}}}};
}

}  // namespace

TEST(CampaignExpr, CriteriaCombineComparisonsOverDottedReportPaths) {
  EXPECT_TRUE(holds("tracking.ise <= 0.6 and constraints.input_violations == 0 and ok"));
  EXPECT_FALSE(holds("tracking.ise <= 0.4 and constraints.input_violations == 0 and ok"));
  EXPECT_TRUE(holds("tracking.ise <= 0.4 or tracking.final_error_m < 0.05"));
  EXPECT_TRUE(holds("tracking.u_max[0] > 19.5 and abs(tracking.u_max[1]) <= 0.1"));
  EXPECT_TRUE(holds("controller == 'nmpc-pid' and controller != \"pid\""));
  EXPECT_FALSE(holds("not ok"));
  EXPECT_TRUE(holds("1 + 2 * 3 == 7 and (1 + 2) * 3 == 9 and -2 * -2 == 4 and 7 / 2 == 3.5"));
  EXPECT_TRUE(
      holds("abs(sind(90) - 1) < 1e-12 and abs(cosd(180) + 1) < 1e-12 and max(1, 4, 2) == 4"));
  json worse = kReport;
  worse["ok"] = false;
  EXPECT_FALSE(holds("tracking.ise <= 0.6 and ok", worse));
}

TEST(CampaignExpr, AnUnknownOrNullFigureIsAnEvaluationErrorNamingIt) {
  try {
    (void)holds("tracking.rmse_m <= 0.1 and ok");
    FAIL() << "no error";
  } catch (const nc::EvalError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown figure 'tracking.rmse_m'"), std::string::npos)
        << e.what();
  }
  try {
    (void)holds("timing.period_jitter_us < 100");
    FAIL() << "no error";
  } catch (const nc::EvalError& e) {
    EXPECT_NE(std::string(e.what()).find("timing.period_jitter_us is null"), std::string::npos)
        << e.what();
  }
  // Both sides of 'or' are evaluated: a typo is reported even when the other side decides.
  EXPECT_THROW((void)holds("ok or tracking.iseee < 1"), nc::EvalError);
  EXPECT_THROW((void)holds("controller < 3"), nc::EvalError);
}

TEST(CampaignExpr, SyntaxErrorsAreParseErrorsWithThePosition) {
  for (const char* bad :
       {"tracking.ise <=", "a < b < c", "(ok", "ok $ 1", "and ok", "'open", "f(1,", "a..b"}) {
    try {
      (void)nc::Expr::parse(bad);
      ADD_FAILURE() << bad << ": no error";
    } catch (const nc::ExprError& e) {
      EXPECT_NE(std::string(e.what()).find("position"), std::string::npos)
          << bad << ": " << e.what();
    }
  }
  EXPECT_EQ(nc::Expr::parse("ok and tracking.ise < p50 or ok").names(),
            (std::vector<std::string>{"ok", "tracking.ise", "p50"}));
}

TEST(CampaignJsonPath, SetCreatesObjectKeysButArrayElementsMustExist) {
  json j = {{"disturbances", {{"gusts", {{{"t_s", 1}, {"force_N", {0, 0, 0}}}}}}}};
  nc::json_set(j, "disturbances.gusts[0].force_N[1]", 3.0);
  EXPECT_EQ(j["disturbances"]["gusts"][0]["force_N"][1], 3.0);
  nc::json_set(j, "disturbances.weak_rotor.thrust_scale", 0.9);
  EXPECT_EQ(j["disturbances"]["weak_rotor"]["thrust_scale"], 0.9);
  try {
    nc::json_set(j, "disturbances.gusts[1].t_s", 2);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'disturbances.gusts' has no element [1]"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(nc::json_set(j, "disturbances.gusts.t_s", 1),
               std::invalid_argument);  // an array, not an object
  EXPECT_THROW((void)nc::parse_path("a[x]"), std::invalid_argument);
  EXPECT_EQ(nc::json_at(j, "disturbances.gusts[0].t_s")->get<int>(), 1);
  EXPECT_EQ(nc::json_at(j, "disturbances.gusts[3]"), nullptr);
}

TEST(CampaignSpec, GridExpandsEveryCombinationPerControllerFirstParameterSlowest) {
  const nc::CampaignSpec s = nc::parse_spec(base_spec().dump(), "unit.json");
  const auto runs = nc::expand(s);
  ASSERT_EQ(runs.size(), 2u * 3u * 2u);
  EXPECT_EQ(runs[0].controller, "pid");
  EXPECT_EQ(runs[6].controller, "nmpc-pid");
  EXPECT_EQ(runs[0].cell, "disturbances.mass_scale=0.8, motor.time_constant_s=0.02");
  EXPECT_EQ(runs[1].cell, "disturbances.mass_scale=0.8, motor.time_constant_s=0.05");
  EXPECT_EQ(runs[2].cell, "disturbances.mass_scale=1, motor.time_constant_s=0.02");
  EXPECT_EQ(runs[5].scenario_json["disturbances"]["mass_scale"], 1.2);
  EXPECT_EQ(runs[5].scenario_json["motor"]["time_constant_s"], 0.05);
  EXPECT_EQ(runs[5].scenario_json["name"], "hover");
  std::set<std::string> ids, keys;
  for (const auto& r : runs) {
    ids.insert(r.id);
    keys.insert(r.key);
    EXPECT_EQ(r.rig_args[0], "run");
    EXPECT_NE(std::find(r.rig_args.begin(), r.rig_args.end(), "runs/" + r.id + "/scenario.json"),
              r.rig_args.end());
    EXPECT_NE(std::find(r.rig_args.begin(), r.rig_args.end(), r.controller), r.rig_args.end());
  }
  EXPECT_EQ(ids.size(), runs.size());
  EXPECT_EQ(keys.size(), runs.size()) << "every run has its own key";
}

TEST(CampaignSpec, ListModeTakesTheIthValuesTogetherAndRigKeysBecomeOptions) {
  json j = base_spec();
  j["mode"] = "list";
  j["controllers"] = {"pid"};
  j["parameters"] = {{{"key", "rig.fault"}, {"values", {"drop:0.01", "corrupt:0.001"}}},
                     {{"key", "rig.seed"}, {"values", {3, 4}}}};
  const auto runs = nc::expand(nc::parse_spec(j.dump(), "unit.json"));
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[1].fault, "corrupt:0.001");
  ASSERT_TRUE(runs[1].seed.has_value());
  EXPECT_EQ(*runs[1].seed, 4u);
  const auto& a = runs[1].rig_args;
  const auto at = [&](const std::string& opt) {
    const auto it = std::find(a.begin(), a.end(), opt);
    return it == a.end() || it + 1 == a.end() ? std::string("(none)") : *(it + 1);
  };
  EXPECT_EQ(at("--fault"), "corrupt:0.001");
  EXPECT_EQ(at("--seed"), "4");
  EXPECT_EQ(at("--duration"), "1");

  j["parameters"][1]["values"] = {3, 4, 5};
  EXPECT_NE(spec_error(j).find("key 'parameters[1].values'"), std::string::npos) << spec_error(j);
}

// Real-time runs block in their reads (--poll sleep) unless the spec says how they poll:
// --jobs runs busy-polling beside each other would fight for the cores.
TEST(CampaignSpec, RealtimeRunsSleepInTheirReadsUnlessTheSpecSetsPoll) {
  const auto args_of = [](const std::vector<std::string>& rig_args) {
    json j = base_spec();
    j["controllers"] = {"pid"};
    j["rig_args"] = rig_args;
    return nc::expand(nc::parse_spec(j.dump(), "unit.json")).at(0).rig_args;
  };
  const auto tail = [](const std::vector<std::string>& a, size_t n) {
    return std::vector<std::string>(a.end() - static_cast<long>(std::min(n, a.size())), a.end());
  };
  using V = std::vector<std::string>;
  EXPECT_EQ(tail(args_of({"--mode", "realtime"}), 4), V({"--mode", "realtime", "--poll", "sleep"}));
  EXPECT_EQ(tail(args_of({"--mode=realtime"}), 3), V({"--mode=realtime", "--poll", "sleep"}));
  EXPECT_EQ(tail(args_of({"--mode", "realtime", "--poll", "busy"}), 4),
            V({"--mode", "realtime", "--poll", "busy"}));
  EXPECT_EQ(tail(args_of({"--poll=auto", "--mode", "realtime"}), 3),
            V({"--poll=auto", "--mode", "realtime"}));
  for (const V& lockstep : {V{}, V{"--mode", "lockstep"}}) {
    const V a = args_of(lockstep);
    EXPECT_EQ(std::find(a.begin(), a.end(), "--poll"), a.end());
  }
}

TEST(CampaignSpec, DerivedKeysComputeGustComponentsFromMagnitudeAndDirection) {
  json j = {{"name", "gusts"},
            {"scenarios", "hover"},
            {"set",
             {{"disturbances.gusts", {{{"t_s", 1}, {"duration_s", 0.5}, {"force_N", {0, 0, 0}}}}}}},
            {"parameters",
             {{{"name", "gust_N"}, {"values", {4}}}, {{"name", "dir_deg"}, {"values", {0, 90}}}}},
            {"derived",
             {{"disturbances.gusts[0].force_N[0]", "gust_N * cosd(dir_deg)"},
              {"disturbances.gusts[0].force_N[1]", "gust_N * sind(dir_deg)"}}}};
  const auto runs = nc::expand(nc::parse_spec(j.dump(), "gusts.json"));
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[0].scenario_json["disturbances"]["gusts"][0]["force_N"], json({4.0, 0.0, 0}));
  EXPECT_EQ(runs[1].scenario_json["disturbances"]["gusts"][0]["force_N"], json({0.0, 4.0, 0}));
  EXPECT_EQ(runs[1].cell, "gust_N=4, dir_deg=90");
}

TEST(CampaignSpec, RandomSamplesAreReproducibleFromTheSeedAndStayInTheirRanges) {
  json j = {{"name", "random"},
            {"scenarios", "hover"},
            {"mode", "random"},
            {"samples", 50},
            {"sample_seed", 11},
            {"parameters",
             {{{"key", "disturbances.mass_scale"}, {"min", 0.8}, {"max", 1.2}},
              {{"key", "rig.seed"}, {"min", 1}, {"max", 6}, {"integer", true}},
              {{"key", "rig.fault"}, {"values", {"", "drop:0.01", "corrupt:0.01"}}}}}};
  const auto a = nc::expand_cells(nc::parse_spec(j.dump(), "r.json"));
  const auto b = nc::expand_cells(nc::parse_spec(j.dump(), "r.json"));
  ASSERT_EQ(a.size(), 50u);
  EXPECT_EQ(a, b) << "the same seed gives the same samples";
  std::set<int64_t> seeds;
  std::set<std::string> faults;
  for (const auto& c : a) {
    const double m = c["disturbances.mass_scale"].get<double>();
    EXPECT_GE(m, 0.8);
    EXPECT_LE(m, 1.2);
    ASSERT_TRUE(c["rig.seed"].is_number_integer()) << c.dump();
    seeds.insert(c["rig.seed"].get<int64_t>());
    faults.insert(c["rig.fault"].get<std::string>());
  }
  EXPECT_EQ(*seeds.begin(), 1);
  EXPECT_EQ(*seeds.rbegin(), 6);
  EXPECT_EQ(seeds.size(), 6u) << "50 draws of 6 whole numbers reach each";
  EXPECT_EQ(faults.size(), 3u);
  j["sample_seed"] = 12;
  EXPECT_NE(nc::expand_cells(nc::parse_spec(j.dump(), "r.json")), a)
      << "another seed, other samples";
}

TEST(CampaignSpec, ErrorsNameTheFileAndTheKey) {
  struct Case {
    const char* what;
    std::function<void(json&)> change;
    const char* expect;
  };
  const std::vector<Case> cases = {
      {"typo at the top", [](json& j) { j["critera"] = "ok"; },
       "bad.json: key 'critera': unknown key"},
      {"no scenario", [](json& j) { j.erase("scenarios"); }, "key 'scenarios': required"},
      {"unknown scenario", [](json& j) { j["scenarios"] = {"hoverr"}; }, "key 'scenarios[0]'"},
      {"controller", [](json& j) { j["controllers"] = {"lqr"}; },
       "key 'controllers': unknown controller 'lqr'"},
      {"mcu", [](json& j) { j["mcu"] = "board"; }, "key 'mcu': unknown MCU kind 'board'"},
      {"no values", [](json& j) { j["parameters"][0].erase("values"); },
       "key 'parameters[0]': give exactly one of"},
      {"empty values", [](json& j) { j["parameters"][1]["values"] = json::array(); },
       "key 'parameters[1].values'"},
      {"param typo", [](json& j) { j["parameters"][0]["vals"] = {1}; },
       "key 'parameters[0].vals': unknown key"},
      {"rig option", [](json& j) { j["parameters"][0]["key"] = "rig.faults"; },
       "unknown rig option 'rig.faults'"},
      {"criteria syntax", [](json& j) { j["criteria"] = "ok and"; },
       "key 'criteria': expression 'ok and'"},
      {"gate syntax", [](json& j) { j["gates"] = {"pass_rate >="}; }, "key 'gates[0]'"},
      {"min without random",
       [](json& j) {
         j["parameters"][0] = {{"key", "disturbances.mass_scale"}, {"min", 0.8}, {"max", 1}};
       },
       "key 'parameters[0].min'"},
      {"samples without random", [](json& j) { j["samples"] = 3; }, "key 'samples': only with"},
      {"heatmap axis",
       [](json& j) {
         j["heatmaps"] = {{{"x", "disturbances.mass_scale"}, {"y", "mass"}}};
       },
       "key 'heatmaps[0].y': 'mass' is not a parameter name"},
      {"derived name",
       [](json& j) {
         j["derived"] = {{"disturbances.wind_N[0]", "speed * 2"}};
       },
       "key 'derived.disturbances.wind_N[0]': 'speed' is not a parameter name"},
      {"scenario key typo", [](json& j) { j["parameters"][0]["key"] = "disturbances.mass_scal"; },
       "key 'disturbances.mass_scal'"},
      {"array index", [](json& j) { j["parameters"][0]["key"] = "disturbances.gusts[2].t_s"; },
       "key 'parameters[0].key': run 0000"},
      {"value out of range", [](json& j) { j["parameters"][0]["values"] = {50}; },
       "key 'disturbances.mass_scale'"},
  };
  for (const auto& c : cases) {
    json j = base_spec();
    c.change(j);
    const std::string e = spec_error(j);
    EXPECT_NE(e.find(c.expect), std::string::npos) << c.what << ": " << e;
  }
  EXPECT_NE(spec_error(json::array()).find("must be a JSON object"), std::string::npos);
  try {
    (void)nc::parse_spec("{\"name\": ", "cut.json");
    ADD_FAILURE() << "no error";
  } catch (const nc::SpecError& e) {
    EXPECT_NE(std::string(e.what()).find("cut.json: not JSON"), std::string::npos) << e.what();
  }
}

namespace {

// A run folder as the runner leaves it after a finished run (status "finished")
// or a hang ("timeout"), with the report's figures given.
void fake_run(const std::string& dir, const nc::PlannedRun& r, const std::string& status,
              const json& report) {
  const std::string rd = dir + "/runs/" + r.id;
  std::filesystem::create_directories(rd);
  json res = {{"id", r.id},
              {"key", r.key},
              {"status", status},
              {"exit_code", status == "finished" ? 0 : -1},
              {"wall_s", 0.25},
              {"max_rss_kb", 20000},
              {"log_ok", status == "finished" ? json(true) : json(nullptr)}};
  if (status == "timeout") res["timeout_s"] = 5;
  t::write_json(rd + "/result.json", res);
  if (status != "finished") return;
  t::write_json(rd + "/report.json", report);
  json man = {{"controller", r.controller},
              {"mcu", r.mcu},
              {"fault", r.fault},
              {"delay", "zero"},
              {"scenario_json", r.scenario_json.dump()}};
  if (r.seed) man["seed"] = *r.seed;
  t::write_json(rd + "/manifest.json", man);
}

// A spec of four pid runs over the plant's mass.
json four_mass_runs_spec() {
  json j = base_spec();
  j["controllers"] = {"pid"};
  j["parameters"] = {{{"key", "disturbances.mass_scale"}, {"values", {0.9, 1.0, 1.1, 1.2}}}};
  return j;
}

}  // namespace

TEST(CampaignSummary, GatesDecideOkAndJunitHasOneTestcasePerRun) {
  const std::string dir = t::scratch_dir("c");
  json j = four_mass_runs_spec();
  j["criteria"] = "ok and log_ok and tracking.ise <= 1";
  j["gates"] = {"pass_rate >= 0.25", "p50(tracking.ise) == 1.25", "max(tracking.ise) == 2"};
  nc::CampaignSpec spec = nc::parse_spec(j.dump(), dir + "/spec.json");
  const auto runs = nc::expand(spec);
  ASSERT_EQ(runs.size(), 4u);
  fake_run(dir, runs[0], "finished", {{"ok", true}, {"tracking", {{"ise", 0.5}}}});
  fake_run(dir, runs[1], "finished", {{"ok", true}, {"tracking", {{"ise", 2.0}}}});
  fake_run(dir, runs[2], "timeout", {});
  // runs[3]: not run.

  json s = nc::summarize(spec, dir, runs, "/opt/nmpcm-rig");
  EXPECT_EQ(s["totals"]["runs"], 4);
  EXPECT_EQ(s["totals"]["passed"], 1);
  EXPECT_EQ(s["totals"]["timeouts"], 1);
  EXPECT_EQ(s["totals"]["missing"], 1);
  EXPECT_DOUBLE_EQ(s["totals"]["pass_rate"].get<double>(), 0.25);
  for (const auto& g : s["gates"]) EXPECT_TRUE(g["pass"].get<bool>()) << g.dump();
  EXPECT_TRUE(s["ok"].get<bool>());
  EXPECT_EQ(s["runs"][1]["reason"], "criteria false: ok = true, log_ok = true, tracking.ise = 2");
  EXPECT_NE(s["runs"][2]["reason"].get<std::string>().find("hang"), std::string::npos);
  // The worst runs: the hang first, then the failed run; each with the command that runs it again.
  ASSERT_GE(s["worst"].size(), 2u);
  EXPECT_EQ(s["worst"][0]["id"], runs[2].id);
  EXPECT_EQ(s["worst"][1]["id"], runs[1].id);
  EXPECT_NE(s["worst"][1]["command"].get<std::string>().find(
                "/opt/nmpcm-rig run --scenario runs/0001/scenario.json"),
            std::string::npos);

  spec.gates = {nc::Expr::parse("pass_rate >= 0.25"), nc::Expr::parse("hangs == 0")};
  s = nc::summarize(spec, dir, runs, "nmpcm-rig");
  EXPECT_FALSE(s["ok"].get<bool>()) << "one gate fails";
  spec.gates = {nc::Expr::parse("pass_rate >= 0.25 and rmse_gate < 1")};
  s = nc::summarize(spec, dir, runs, "nmpcm-rig");
  EXPECT_FALSE(s["ok"].get<bool>()) << "an unknown gate figure fails the gate";
  EXPECT_NE(s["gates"][0]["error"].get<std::string>().find("unknown campaign figure 'rmse_gate'"),
            std::string::npos);

  const std::string x = nc::junit_xml(s);
  size_t cases = 0;
  for (size_t p = x.find("<testcase "); p != std::string::npos; p = x.find("<testcase ", p + 1))
    ++cases;
  EXPECT_EQ(cases, 4u);
  EXPECT_NE(x.find("tests=\"4\" failures=\"2\" errors=\"1\""), std::string::npos) << x;
  EXPECT_NE(x.find("<error type=\"timeout\""), std::string::npos) << x;
  EXPECT_NE(x.find("<failure type=\"not-run\""), std::string::npos) << x;
}

// The runner judges each run as it books it (judge_booked) and the summary takes those outcomes:
// the same summary as one judged from the folders, and of a report only the figures it reads.
TEST(CampaignSummary, BookedOutcomesGiveTheSameSummaryAsTheFoldersAndKeepOnlyReadFigures) {
  const std::string dir = t::scratch_dir("b");
  json j = four_mass_runs_spec();
  j["criteria"] = "ok and tracking.ise <= 1";
  j["metrics"] = {"tracking.ise"};
  j["gates"] = {"pass_rate >= 0.25", "max(tracking.u_max[1]) <= 3"};
  const nc::CampaignSpec spec = nc::parse_spec(j.dump(), dir + "/spec.json");
  const auto runs = nc::expand(spec);
  ASSERT_EQ(runs.size(), 4u);
  const json big = {{"ok", true},
                    {"tracking", {{"ise", 0.5}, {"u_max", {1, 2}}, {"rmse_m", 0.1}}},
                    {"timing", {{"p99_us", 17}}}};
  fake_run(dir, runs[0], "finished", big);
  fake_run(dir, runs[1], "finished",
           {{"ok", true}, {"tracking", {{"ise", 2.0}, {"u_max", {1, 3}}}}});
  fake_run(dir, runs[2], "timeout", {});
  fake_run(dir, runs[3], "finished", big);
  // Run 3's rig wrote a manifest of another controller: not a result of this run.
  json man = t::read_json(dir + "/runs/0003/manifest.json");
  man["controller"] = "nmpc";
  t::write_json(dir + "/runs/0003/manifest.json", man);

  std::map<size_t, nc::RunOutcome> booked;
  for (const auto& r : runs) {
    json report;
    const std::string rd = dir + "/runs/" + r.id;
    if (std::filesystem::exists(rd + "/report.json")) report = t::read_json(rd + "/report.json");
    booked[r.index] = nc::judge_booked(spec, dir, r, t::read_json(rd + "/result.json"), report);
  }
  EXPECT_EQ(booked[3].status, "missing");
  EXPECT_EQ(booked[3].reason, "not run (manifest: other controller)");
  EXPECT_EQ(booked[0].figures["tracking"], json({{"ise", 0.5}, {"u_max", {1, 2}}}))
      << "the metric and the gate's array are kept, rmse_m is not read";
  EXPECT_FALSE(booked[0].figures.contains("timing"));
  EXPECT_EQ(booked[0].figures["log_ok"], true);

  json a = nc::summarize(spec, dir, runs, "nmpcm-rig", &booked);
  json b = nc::summarize(spec, dir, runs, "nmpcm-rig");
  a.erase("generated_utc");
  b.erase("generated_utc");
  EXPECT_EQ(a, b);
  EXPECT_EQ(a["totals"]["passed"], 1);
  EXPECT_EQ(a["totals"]["missing"], 1);
  EXPECT_TRUE(a["gates"][1]["pass"].get<bool>()) << a["gates"][1].dump();
}

TEST(CampaignResume, ARunIsDoneOnlyWithItsResultAndAMatchingManifest) {
  const std::string dir = t::scratch_dir("r");
  const nc::CampaignSpec spec = nc::parse_spec(base_spec().dump(), dir + "/spec.json");
  const auto runs = nc::expand(spec);
  std::string why;
  EXPECT_FALSE(nc::run_is_done(dir, runs[0], &why));
  EXPECT_EQ(why, "no result.json");
  fake_run(dir, runs[0], "finished", {{"ok", true}});
  EXPECT_TRUE(nc::run_is_done(dir, runs[0], &why)) << why;
  // Another run's parameters: the key differs.
  nc::PlannedRun other = runs[1];
  other.id = runs[0].id;
  EXPECT_FALSE(nc::run_is_done(dir, other, &why));
  EXPECT_NE(why.find("spec changed"), std::string::npos) << why;
  // The manifest says another controller ran.
  json man = t::read_json(dir + "/runs/0000/manifest.json");
  man["controller"] = "nmpc-full";
  t::write_json(dir + "/runs/0000/manifest.json", man);
  EXPECT_FALSE(nc::run_is_done(dir, runs[0], &why));
  EXPECT_EQ(why, "manifest: other controller");
  // A report without its manifest's scenario.
  man["controller"] = runs[0].controller;
  json sc = runs[0].scenario_json;
  sc["disturbances"]["mass_scale"] = 3;
  man["scenario_json"] = sc.dump();
  t::write_json(dir + "/runs/0000/manifest.json", man);
  EXPECT_FALSE(nc::run_is_done(dir, runs[0], &why));
  EXPECT_EQ(why, "manifest: other scenario");
  std::filesystem::remove(dir + "/runs/0000/report.json");
  EXPECT_FALSE(nc::run_is_done(dir, runs[0], &why));
  EXPECT_EQ(why, "no report.json");
  // A hang is a result for the summary, but the next invocation runs it again.
  fake_run(dir, runs[1], "timeout", {});
  EXPECT_FALSE(nc::run_is_done(dir, runs[1], &why));
  EXPECT_EQ(why, "the last attempt ended in timeout");
  EXPECT_EQ(nc::judge_run(spec, dir, runs[1]).status, "timeout");
}

TEST(CampaignCli, DryRunWithLimitListsTheFirstRunsAndWritesNothing) {
  const std::string dir = t::scratch_dir("d");
  t::write_json(dir + "/spec.json", base_spec());
  std::vector<std::string> args = {
      "campaign", dir + "/spec.json",        "--out", dir + "/c", "--limit", "3", "--dry-run",
      "--rig",    "/opt/nmpcm/bin/nmpcm-rig"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  std::ostringstream out, err;
  ASSERT_EQ(nmpcm::campaign::run_campaign_cli(static_cast<int>(argv.size()), argv.data(), out, err),
            0)
      << err.str();
  const std::string o = out.str();
  EXPECT_NE(o.find("campaign unit: 3 runs"), std::string::npos) << o;
  for (const char* id : {"0000  hover  pid", "0001  hover  pid", "0002  hover  pid"})
    EXPECT_NE(o.find(id), std::string::npos) << o;
  EXPECT_EQ(o.find("0003"), std::string::npos) << o;
  EXPECT_NE(
      o.find("/opt/nmpcm/bin/nmpcm-rig run --scenario runs/0002/scenario.json --controller pid"),
      std::string::npos)
      << o;
  EXPECT_FALSE(std::filesystem::exists(dir + "/c"));

  // A bad spec: exit status 2, the key named.
  json bad = base_spec();
  bad["controllers"] = {"lqr"};
  t::write_json(dir + "/spec.json", bad);
  std::ostringstream out2, err2;
  EXPECT_EQ(
      nmpcm::campaign::run_campaign_cli(static_cast<int>(argv.size()), argv.data(), out2, err2), 2);
  EXPECT_NE(err2.str().find("key 'controllers'"), std::string::npos) << err2.str();
}
