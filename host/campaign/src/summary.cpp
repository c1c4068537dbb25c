#include "nmpcm/campaign/summary.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>

#include "nmpcm/campaign/json_path.hpp"
#include "nmpcm/campaign/runner.hpp"

#ifndef NMPCM_CAMPAIGN_PLOT_SCRIPT
#define NMPCM_CAMPAIGN_PLOT_SCRIPT "host/campaign/plot/nmpcm_campaign.py"
#endif

namespace nmpcm::campaign {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// A run's figures: the campaign's own first, then report.json's by path.
class RunContext : public ExprContext {
 public:
  explicit RunContext(const json& figures) : f_(figures) {}
  json name(const std::string& path) const override {
    const json* v = json_at(f_, path);
    if (!v) throw EvalError("unknown figure '" + path + "'");
    if (v->is_null()) throw EvalError(path + " is null");
    return *v;
  }

 private:
  const json& f_;
};

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const double pos = p / 100.0 * static_cast<double>(v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - static_cast<double>(lo));
}

json num_or_null(double x) {
  return std::isfinite(x) ? json(x) : json(nullptr);
}

json stats(const std::vector<double>& v) {
  if (v.empty()) return {{"n", 0}};
  double sum = 0;
  for (double x : v) sum += x;
  return {{"n", v.size()},
          {"min", *std::min_element(v.begin(), v.end())},
          {"p50", percentile(v, 50)},
          {"p90", percentile(v, 90)},
          {"p99", percentile(v, 99)},
          {"max", *std::max_element(v.begin(), v.end())},
          {"mean", sum / static_cast<double>(v.size())}};
}

// Gates read the campaign's totals and aggregate figures over the finished runs.
class GateContext : public ExprContext {
 public:
  GateContext(const json& totals, const std::vector<RunOutcome>& outcomes)
      : totals_(totals), outcomes_(outcomes) {}
  json name(const std::string& path) const override {
    const auto it = totals_.find(path);
    if (it == totals_.end()) {
      std::string known;
      for (auto k = totals_.begin(); k != totals_.end(); ++k)
        known += (known.empty() ? "" : ", ") + k.key();
      throw EvalError("unknown campaign figure '" + path + "' (figures: " + known +
                      "; and min, max, mean, p50, p90, p95, p99, count of a run figure)");
    }
    return *it;
  }
  json call(const std::string& fn, const std::string& arg) const override {
    std::vector<double> v;
    for (const auto& o : outcomes_) {
      if (o.status != "finished") continue;
      const json* x = json_at(o.figures, arg);
      if (x && (x->is_number() || x->is_boolean()))
        v.push_back(x->is_boolean() ? (x->get<bool>() ? 1.0 : 0.0) : x->get<double>());
    }
    if (fn == "count") return v.size();
    if (v.empty())
      throw EvalError(fn + "(" + arg + "): no finished run has the figure '" + arg + "'");
    if (fn == "min") return *std::min_element(v.begin(), v.end());
    if (fn == "max") return *std::max_element(v.begin(), v.end());
    if (fn == "mean") {
      double s = 0;
      for (double x : v) s += x;
      return s / static_cast<double>(v.size());
    }
    if (fn.size() > 1 && fn[0] == 'p') {
      try {
        const double p = std::stod(fn.substr(1));
        if (p >= 0 && p <= 100) return percentile(v, p);
      } catch (const std::exception&) {
      }
    }
    throw EvalError("unknown function '" + fn +
                    "' (gates: min, max, mean, p50, p90, p95, p99, count)");
  }

 private:
  const json& totals_;
  const std::vector<RunOutcome>& outcomes_;
};

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  char b[32];
  std::strftime(b, sizeof(b), "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return b;
}

std::string xml_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&':
        o += "&amp;";
        break;
      case '<':
        o += "&lt;";
        break;
      case '>':
        o += "&gt;";
        break;
      case '"':
        o += "&quot;";
        break;
      case '\'':
        o += "&apos;";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20 && c != '\n' && c != '\t') {
          o += ' ';
        } else {
          o += c;
        }
    }
  }
  return o;
}

std::string g(const json& v, const char* f = "%.4g") {
  if (v.is_null()) return "-";
  if (v.is_boolean()) return v.get<bool>() ? "true" : "false";
  if (!v.is_number()) return v.is_string() ? v.get<std::string>() : v.dump();
  char b[48];
  std::snprintf(b, sizeof(b), f, v.get<double>());
  return b;
}

std::string pct(double x) {
  char b[16];
  std::snprintf(b, sizeof(b), "%.1f %%", 100.0 * x);
  return b;
}

}  // namespace

RunOutcome judge_run(const CampaignSpec& spec, const std::string& dir, const PlannedRun& run) {
  const fs::path rd = fs::path(dir) / "runs" / run.id;
  std::string why;
  json result, report;
  // A hang or an error is a result (reported as such, and run again by the next invocation);
  // a finished run counts only with its report and a manifest that matches the run.
  if (!read_json_file((rd / "result.json").string(), result) ||
      result.value("key", "") != run.key ||
      (result.value("status", "") == "finished" &&
       !run_is_done(dir, run, &why, &result, &report))) {
    RunOutcome o;
    o.status = "missing";
    o.reason =
        "not run (" + (why.empty() ? std::string("no result.json of these parameters") : why) + ")";
    return o;
  }
  return judge_result(spec, result, report);
}

RunOutcome judge_booked(const CampaignSpec& spec, const std::string& dir, const PlannedRun& run,
                        const json& result, const json& report) {
  std::string why;
  if (result.value("status", "") == "finished" && !manifest_matches(dir, run, &why)) {
    RunOutcome o;
    o.status = "missing";
    o.reason = "not run (" + why + ")";
    return o;
  }
  return judge_result(spec, result, report);
}

RunOutcome judge_result(const CampaignSpec& spec, const json& result, const json& report) {
  RunOutcome o;
  o.result = result;
  o.status = o.result.value("status", "error");
  const bool has_report = o.status == "finished" && report.is_object();
  if (has_report) o.figures = report;
  o.figures["log_ok"] = o.result.contains("log_ok") ? o.result["log_ok"] : json(nullptr);
  o.figures["exit_code"] = o.result.value("exit_code", -1);
  o.figures["timed_out"] = o.status == "timeout";
  o.figures["run_wall_s"] = o.result.value("wall_s", 0.0);
  o.figures["max_rss_kb"] = o.result.value("max_rss_kb", 0);
  if (o.status == "timeout") {
    o.reason = "hang: killed after the timeout of " +
               g(o.result.value("timeout_s", json(spec.timeout_s))) + " s";
    return o;
  }
  if (o.status != "finished") {
    std::string err = o.result.value("error", std::string());
    while (!err.empty() && (err.back() == '\n' || err.back() == ' ')) err.pop_back();
    const size_t nl = err.rfind('\n');
    o.reason = "no report (exit " + std::to_string(o.result.value("exit_code", -1)) +
               "): " + (nl == std::string::npos ? err : err.substr(nl + 1));
    return o;
  }
  const RunContext ctx(o.figures);
  try {
    o.passed = spec.criteria.test(ctx);
    std::string vals;
    for (const auto& n : spec.criteria.names()) {
      const json* v = json_at(o.figures, n);
      vals += (vals.empty() ? "" : ", ") + n + " = " + (v ? g(*v) : "?");
    }
    o.reason = o.passed ? vals : "criteria false: " + vals;
  } catch (const EvalError& e) {
    o.passed = false;
    o.reason = std::string("criteria cannot be evaluated: ") + e.what();
  }
  // Judged: of the report only what the summary reads stays (a campaign's outcomes are held
  // together, and a report is some 50 times larger).
  json kept = json::object();
  for (const char* own : {"log_ok", "exit_code", "timed_out", "run_wall_s", "max_rss_kb"})
    kept[own] = o.figures[own];
  const auto keep = [&](std::string path) {
    path = path.substr(0, path.find('['));  // an array element: the whole array
    const json* v = path.empty() ? nullptr : json_at(o.figures, path);
    if (v) json_set(kept, path, *v);
  };
  for (const auto& m : spec.metrics) keep(m);
  for (const auto& h : spec.heatmaps) keep(h.metric);
  if (!spec.worst_metric.empty()) keep(spec.worst_metric);
  for (const auto& gexpr : spec.gates)
    for (const auto& n : gexpr.names()) keep(n);
  o.figures = std::move(kept);
  return o;
}

json summarize(const CampaignSpec& spec, const std::string& dir,
               const std::vector<PlannedRun>& runs, const std::string& rig,
               const std::map<size_t, RunOutcome>* booked) {
  std::vector<RunOutcome> outs;
  outs.reserve(runs.size());
  for (const auto& r : runs) {
    const auto it = booked ? booked->find(r.index) : decltype(booked->end())();
    outs.push_back(booked && it != booked->end() ? it->second : judge_run(spec, dir, r));
  }

  // Every metric the summary shows: the spec's, the heat maps', the worst-run ranking.
  std::vector<std::string> metrics = spec.metrics;
  const auto add_metric = [&](const std::string& m) {
    if (std::find(metrics.begin(), metrics.end(), m) == metrics.end()) metrics.push_back(m);
  };
  for (const auto& h : spec.heatmaps) add_metric(h.metric);
  add_metric(spec.worst_metric);
  const auto metric_value = [&](const RunOutcome& o, const std::string& m) -> double {
    if (o.status != "finished") return NAN;
    const json* v = json_at(o.figures, m);
    return v && v->is_number() ? v->get<double>() : NAN;
  };

  json s;
  s["name"] = spec.name;
  s["description"] = spec.description;
  s["spec"] = fs::absolute(spec.origin).lexically_normal().string();
  s["dir"] = fs::absolute(dir).lexically_normal().string();
  s["generated_utc"] = utc_now();
  s["criteria"] = spec.criteria.text();
  s["metrics"] = metrics;
  json params = json::array();
  for (const auto& p : spec.parameters) params.push_back({{"name", p.name}, {"key", p.key}});
  s["parameters"] = params;
  json hms = json::array();
  for (const auto& h : spec.heatmaps) hms.push_back({{"x", h.x}, {"y", h.y}, {"metric", h.metric}});
  s["heatmaps"] = hms;

  // Totals.
  size_t passed = 0, timeouts = 0, errors = 0, missing = 0, log_failures = 0;
  std::vector<double> rss, wall, cpu, faults;
  for (const auto& o : outs) {
    passed += o.passed ? 1 : 0;
    timeouts += o.status == "timeout" ? 1 : 0;
    errors += o.status == "error" ? 1 : 0;
    missing += o.status == "missing" ? 1 : 0;
    if (o.figures.contains("log_ok") && o.figures["log_ok"].is_boolean() &&
        !o.figures["log_ok"].get<bool>()) {
      ++log_failures;
    }
    if (o.status != "missing") {
      rss.push_back(o.result.value("max_rss_kb", 0.0));
      wall.push_back(o.result.value("wall_s", 0.0));
      cpu.push_back(o.result.value("user_s", 0.0) + o.result.value("sys_s", 0.0));
      faults.push_back(o.result.value("minor_faults", 0.0));
    }
  }
  const size_t n = runs.size();
  json totals = {{"runs", n},
                 {"passed", passed},
                 {"failed", n - passed},
                 {"pass_rate", n ? static_cast<double>(passed) / static_cast<double>(n) : 0.0},
                 {"timeouts", timeouts},
                 {"hangs", timeouts},
                 {"errors", errors},
                 {"missing", missing},
                 {"log_failures", log_failures}};
  s["totals"] = totals;
  s["resources"] = {{"max_rss_kb", stats(rss)},
                    {"run_wall_s", stats(wall)},
                    {"run_cpu_s", stats(cpu)},
                    {"minor_faults", stats(faults)}};

  // Gates.
  const GateContext gctx(totals, outs);
  bool ok = true;
  json gates = json::array();
  for (const auto& gexpr : spec.gates) {
    json gj = {{"gate", gexpr.text()}};
    try {
      const bool hold = gexpr.test(gctx);
      gj["pass"] = hold;
      std::string vals;
      for (const auto& nm : gexpr.names()) {
        json v;
        try {
          v = totals.contains(nm) ? totals[nm] : json(nullptr);
        } catch (...) {
        }
        if (!v.is_null()) vals += (vals.empty() ? "" : ", ") + nm + " = " + g(v);
      }
      gj["values"] = vals;
      ok = ok && hold;
    } catch (const EvalError& e) {
      gj["pass"] = false;
      gj["error"] = e.what();
      ok = false;
    }
    gates.push_back(gj);
  }
  s["gates"] = gates;
  s["ok"] = ok;

  // Per controller, per (controller, cell).
  const auto group = [&](const std::vector<size_t>& idx) {
    json gj;
    size_t p = 0;
    for (size_t i : idx) p += outs[i].passed ? 1 : 0;
    gj["runs"] = idx.size();
    gj["passed"] = p;
    gj["pass_rate"] = idx.empty() ? 0.0 : static_cast<double>(p) / static_cast<double>(idx.size());
    json ms = json::object();
    for (const auto& m : metrics) {
      std::vector<double> v;
      for (size_t i : idx) {
        const double x = metric_value(outs[i], m);
        if (std::isfinite(x)) v.push_back(x);
      }
      ms[m] = stats(v);
    }
    gj["metrics"] = ms;
    return gj;
  };
  std::vector<std::string> ctl_order;
  std::map<std::string, std::vector<size_t>> by_ctl;
  std::vector<std::pair<std::string, std::string>> cell_order;
  std::map<std::pair<std::string, std::string>, std::vector<size_t>> by_cell;
  for (size_t i = 0; i < runs.size(); ++i) {
    const auto& r = runs[i];
    if (!by_ctl.count(r.controller)) ctl_order.push_back(r.controller);
    by_ctl[r.controller].push_back(i);
    const auto key = std::make_pair(r.controller, r.scenario + "|" + r.mcu + "|" + r.cell);
    if (!by_cell.count(key)) cell_order.push_back(key);
    by_cell[key].push_back(i);
  }
  json ctls = json::array();
  for (const auto& c : ctl_order) {
    json gj = group(by_ctl[c]);
    gj["controller"] = c;
    ctls.push_back(gj);
  }
  s["controllers"] = ctls;
  json cells = json::array();
  for (const auto& key : cell_order) {
    const auto& idx = by_cell[key];
    json gj = group(idx);
    const PlannedRun& r0 = runs[idx.front()];
    gj["controller"] = r0.controller;
    gj["scenario"] = r0.scenario;
    gj["mcu"] = r0.mcu;
    gj["cell"] = r0.cell;
    json vals = r0.values;
    vals.erase("seed");
    gj["values"] = vals;
    cells.push_back(gj);
  }
  s["cells"] = cells;

  // Runs.
  json rj = json::array();
  const std::string dir_abs = fs::absolute(dir).lexically_normal().string();
  for (size_t i = 0; i < runs.size(); ++i) {
    const auto& r = runs[i];
    const auto& o = outs[i];
    json m = json::object();
    for (const auto& name : metrics) m[name] = num_or_null(metric_value(o, name));
    rj.push_back({{"id", r.id},
                  {"scenario", r.scenario},
                  {"controller", r.controller},
                  {"mcu", r.mcu},
                  {"cell", r.cell},
                  {"values", r.values},
                  {"status", o.status},
                  {"passed", o.passed},
                  {"reason", o.reason},
                  {"metrics", m},
                  {"log_ok", o.figures.contains("log_ok") ? o.figures["log_ok"] : json(nullptr)},
                  {"wall_s", o.result.value("wall_s", 0.0)},
                  {"max_rss_kb", o.result.value("max_rss_kb", 0)},
                  {"host", o.result.value("host", "")},
                  {"backend", o.result.value("backend", "")},
                  {"dir", dir_abs + "/runs/" + r.id}});
  }
  s["runs"] = rj;

  // The worst runs: failed first (hangs, errors, criteria), then by the ranking metric, larger is
  // worse.
  std::vector<size_t> order(runs.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  const auto severity = [&](size_t i) {
    const auto& o = outs[i];
    if (o.status == "timeout") return 0;
    if (o.status == "error") return 1;
    if (o.status == "missing") return 3;
    return o.passed ? 4 : 2;
  };
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    const int sa = severity(a), sb = severity(b);
    if (sa != sb) return sa < sb;
    const double ma = metric_value(outs[a], spec.worst_metric),
                 mb = metric_value(outs[b], spec.worst_metric);
    if (std::isfinite(ma) != std::isfinite(mb)) return !std::isfinite(ma);
    return ma > mb;
  });
  json worst = json::array();
  for (size_t k = 0; k < order.size() && static_cast<int>(k) < spec.worst_count; ++k) {
    const size_t i = order[k];
    if (outs[i].status == "missing") continue;
    const auto& r = runs[i];
    worst.push_back(
        {{"id", r.id},
         {"controller", r.controller},
         {"scenario", r.scenario},
         {"cell", r.cell},
         {"status", outs[i].status},
         {"passed", outs[i].passed},
         {"reason", outs[i].reason},
         {"metric", spec.worst_metric},
         {"value", num_or_null(metric_value(outs[i], spec.worst_metric))},
         {"command", run_command(rig, dir, r)},
         {"replay", shell_quote(rig) + " replay " + shell_quote(dir_abs + "/runs/" + r.id) +
                        " --rerun --out " + shell_quote(dir_abs + "/runs/" + r.id + "/rerun")}});
  }
  s["worst"] = worst;
  return s;
}

std::string summary_markdown(const json& s) {
  std::ostringstream m;
  const json& t = s["totals"];
  m << "# Campaign " << s["name"].get<std::string>() << "\n\n";
  if (!s["description"].get<std::string>().empty())
    m << s["description"].get<std::string>() << "\n\n";
  m << "Spec `" << s["spec"].get<std::string>() << "`, generated "
    << s["generated_utc"].get<std::string>() << ". Criteria per run: `"
    << s["criteria"].get<std::string>() << "`.\n\n";
  m << "**" << (s["ok"].get<bool>() ? "PASS" : "FAIL") << "**: " << t["passed"].dump() << " of "
    << t["runs"].dump() << " runs passed (" << pct(t["pass_rate"].get<double>()) << "); "
    << t["timeouts"].dump() << " hangs, " << t["errors"].dump() << " errors, "
    << t["missing"].dump() << " not run, " << t["log_failures"].dump()
    << " logs failing `check`.\n\n";
  m << "| gate | holds | figures |\n|---|---|---|\n";
  for (const auto& gj : s["gates"]) {
    m << "| `" << gj["gate"].get<std::string>() << "` | "
      << (gj["pass"].get<bool>() ? "yes" : "**no**") << " | "
      << (gj.contains("error") ? gj["error"].get<std::string>() : gj.value("values", "")) << " |\n";
  }
  const auto& metrics = s["metrics"];
  const auto metric_head = [&]() {
    std::string h;
    for (const auto& mm : metrics) h += " | " + mm.get<std::string>() + " p50 / p90 / max";
    return h;
  };
  const auto metric_cells = [&](const json& gj) {
    std::string c;
    for (const auto& mm : metrics) {
      const json& st = gj["metrics"][mm.get<std::string>()];
      c += " | " + (st.value("n", 0) ? g(st["p50"]) + " / " + g(st["p90"]) + " / " + g(st["max"])
                                     : std::string("-"));
    }
    return c;
  };
  const auto seps = [&](size_t fixed) {
    std::string c;
    for (size_t i = 0; i < fixed + metrics.size(); ++i) c += "|---";
    return c + "|\n";
  };
  m << "\n## Per controller\n\n| controller | runs | pass rate" << metric_head() << " |\n"
    << seps(3);
  for (const auto& gj : s["controllers"]) {
    m << "| " << gj["controller"].get<std::string>() << " | " << gj["runs"].dump() << " | "
      << pct(gj["pass_rate"].get<double>()) << metric_cells(gj) << " |\n";
  }
  m << "\n## Per cell\n\n| controller | scenario | cell | runs | pass rate" << metric_head()
    << " |\n"
    << seps(5);
  for (const auto& gj : s["cells"]) {
    m << "| " << gj["controller"].get<std::string>() << " | " << gj["scenario"].get<std::string>()
      << " | " << (gj["cell"].get<std::string>().empty() ? "-" : gj["cell"].get<std::string>())
      << " | " << gj["runs"].dump() << " | " << pct(gj["pass_rate"].get<double>())
      << metric_cells(gj) << " |\n";
  }
  m << "\n## Worst runs\n\n";
  if (s["worst"].empty()) m << "(none run)\n";
  for (const auto& w : s["worst"]) {
    m << "- run " << w["id"].get<std::string>() << " (" << w["controller"].get<std::string>()
      << ", " << w["scenario"].get<std::string>()
      << (w["cell"].get<std::string>().empty() ? "" : ", ") << w["cell"].get<std::string>()
      << "): " << w["status"].get<std::string>() << ", "
      << (w["passed"].get<bool>() ? "passed" : "**failed**") << "; "
      << w["metric"].get<std::string>() << " = " << g(w["value"]) << "; "
      << w["reason"].get<std::string>() << "\n"
      << "  - run again: `" << w["command"].get<std::string>() << "`\n"
      << "  - replay: `" << w["replay"].get<std::string>() << "`\n";
  }
  const json& rs = s["resources"];
  m << "\n## Resources\n\nRig process per run: max RSS p50 "
    << g(rs["max_rss_kb"].value("p50", json(nullptr)), "%.0f") << " kB, max "
    << g(rs["max_rss_kb"].value("max", json(nullptr)), "%.0f") << " kB; wall time p50 "
    << g(rs["run_wall_s"].value("p50", json(nullptr)), "%.3f") << " s, max "
    << g(rs["run_wall_s"].value("max", json(nullptr)), "%.3f")
    << " s; CPU time (user + system) p50 "
    << g(rs.contains("run_cpu_s") ? rs["run_cpu_s"].value("p50", json(nullptr)) : json(nullptr),
         "%.3f")
    << " s; minor page faults p50 "
    << g(rs.contains("minor_faults") ? rs["minor_faults"].value("p50", json(nullptr))
                                     : json(nullptr),
         "%.0f")
    << ".\n";
  if (s.contains("plots") && !s["plots"].empty()) {
    m << "\n## Plots\n\n";
    for (const auto& p : s["plots"])
      m << "![" << p.get<std::string>() << "](" << p.get<std::string>() << ")\n\n";
  }
  m << "\nEvery run with its figures: campaign.json; the same summary with the plots embedded: "
       "campaign.html.\n";
  return m.str();
}

std::string junit_xml(const json& s) {
  std::ostringstream x;
  const json& t = s["totals"];
  double total_time = 0;
  for (const auto& r : s["runs"]) total_time += r.value("wall_s", 0.0);
  const size_t errors = t["timeouts"].get<size_t>() + t["errors"].get<size_t>();
  const size_t failures = t["failed"].get<size_t>() - errors;
  x << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  x << "<testsuites name=\"" << xml_escape(s["name"].get<std::string>()) << "\" tests=\""
    << t["runs"].dump() << "\" failures=\"" << failures << "\" errors=\"" << errors << "\" time=\""
    << total_time << "\">\n";
  x << "  <testsuite name=\"campaign." << xml_escape(s["name"].get<std::string>()) << "\" tests=\""
    << t["runs"].dump() << "\" failures=\"" << failures << "\" errors=\"" << errors
    << "\" skipped=\"0\" time=\"" << total_time << "\" timestamp=\""
    << s["generated_utc"].get<std::string>() << "\">\n";
  for (const auto& r : s["runs"]) {
    const std::string name =
        r["id"].get<std::string>() + " " + r["scenario"].get<std::string>() +
        (r["cell"].get<std::string>().empty() ? "" : " " + r["cell"].get<std::string>()) +
        (r["values"].contains("seed") ? " seed=" + r["values"]["seed"].dump() : "");
    x << "    <testcase classname=\""
      << xml_escape(s["name"].get<std::string>() + "." + r["controller"].get<std::string>())
      << "\" name=\"" << xml_escape(name) << "\" time=\"" << r.value("wall_s", 0.0) << "\">";
    const std::string status = r["status"].get<std::string>();
    const std::string reason = xml_escape(r["reason"].get<std::string>());
    if (status == "timeout" || status == "error") {
      x << "\n      <error type=\"" << status << "\" message=\"" << reason << "\">"
        << xml_escape(r["dir"].get<std::string>()) << "</error>\n    ";
    } else if (!r["passed"].get<bool>()) {
      x << "\n      <failure type=\"" << (status == "missing" ? "not-run" : "criteria")
        << "\" message=\"" << reason << "\">" << xml_escape(r["dir"].get<std::string>())
        << "</failure>\n    ";
    }
    x << "</testcase>\n";
  }
  x << "  </testsuite>\n</testsuites>\n";
  return x.str();
}

namespace {

std::string plot_script() {
  const char* env_script = std::getenv("NMPCM_CAMPAIGN_PLOT");
  return env_script && *env_script ? env_script : NMPCM_CAMPAIGN_PLOT_SCRIPT;
}

}  // namespace

bool Plotter::start(const std::string& dir) {
  const std::string script = plot_script();
  if (started() || !fs::exists("/usr/bin/python3") || !fs::exists(script)) return false;
  int p[2];
  if (pipe2(p, O_CLOEXEC) != 0) return false;
  const int log_fd = memfd_create("nmpcm-plot-log", MFD_CLOEXEC);
  std::cout.flush();
  std::cerr.flush();
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid < 0) {
    close(p[0]);
    close(p[1]);
    if (log_fd >= 0) close(log_fd);
    return false;
  }
  if (pid == 0) {
    dup2(p[0], 0);  // dup2 clears close-on-exec on the copy
    if (log_fd >= 0) {
      dup2(log_fd, 1);
      dup2(log_fd, 2);
    }
    execl("/usr/bin/python3", "python3", script.c_str(), "--wait", dir.c_str(),
          static_cast<char*>(nullptr));
    _exit(127);
  }
  close(p[0]);
  pid_ = pid;
  fd_ = p[1];
  log_fd_ = log_fd;
  dir_ = dir;
  return true;
}

void Plotter::save_log() {
  if (log_fd_ < 0) return;
  std::string text;
  char b[4096];
  ssize_t n;
  lseek(log_fd_, 0, SEEK_SET);
  while ((n = read(log_fd_, b, sizeof(b))) > 0) text.append(b, static_cast<size_t>(n));
  close(log_fd_);
  log_fd_ = -1;
  std::error_code ec;
  if (!fs::is_directory(dir_, ec)) return;  // the campaign ended before its folder was made
  std::ofstream((fs::path(dir_) / "plot.log").string(), std::ios::trunc) << text;
}

int Plotter::finish() {
  if (!started()) return -1;
  const char go[] = "go\n";
  const bool sent = write(fd_, go, sizeof(go) - 1) == static_cast<ssize_t>(sizeof(go) - 1);
  close(fd_);
  fd_ = -1;
  int status = 0;
  while (waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
  }
  pid_ = -1;
  save_log();
  return sent && WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

Plotter::~Plotter() {
  // No go (interrupted, an error): the script has nothing to draw; it would see the end of its
  // input after its imports, but need not finish them.
  if (fd_ >= 0) close(fd_);
  if (pid_ > 0) {
    kill(pid_, SIGTERM);
    while (waitpid(pid_, nullptr, 0) < 0 && errno == EINTR) {
    }
  }
  save_log();
}

std::string write_summary(const std::string& dir, const json& summary_in, Plotter* plotter) {
  const fs::path d(dir);
  json summary = summary_in;
  // Plots of an earlier summary go; the script draws them again from campaign.json.
  for (const auto& e : fs::directory_iterator(d)) {
    const std::string n = e.path().filename().string();
    if ((n.rfind("envelope-", 0) == 0 || n.rfind("dist-", 0) == 0) &&
        e.path().extension() == ".png")
      fs::remove(e.path());
  }
  write_file_atomic((d / "campaign.json").string(), summary.dump(1) + "\n");
  std::string warning;
  const std::string script = plot_script();
  if (plotter && plotter->started()) {
    if (plotter->finish() != 0) {
      warning = "the plot script failed (see " + (d / "plot.log").string() +
                "; needs python3-matplotlib)";
    }
  } else if (!fs::exists("/usr/bin/python3")) {
    warning = "no /usr/bin/python3: no plots and no campaign.html";
  } else if (!fs::exists(script)) {
    warning = "plot script " + script + " not found: no plots and no campaign.html";
  } else {
    const std::string cmd = "/usr/bin/python3 " + shell_quote(script) + " " + shell_quote(dir) +
                            " > " + shell_quote((d / "plot.log").string()) + " 2>&1";
    if (std::system(cmd.c_str()) != 0) {
      warning = "the plot script failed (see " + (d / "plot.log").string() +
                "; needs python3-matplotlib)";
    }
  }
  std::vector<std::string> plots;
  for (const auto& e : fs::directory_iterator(d)) {
    const std::string n = e.path().filename().string();
    if ((n.rfind("envelope-", 0) == 0 || n.rfind("dist-", 0) == 0) &&
        e.path().extension() == ".png")
      plots.push_back(n);
  }
  std::sort(plots.begin(), plots.end());
  summary["plots"] = plots;
  write_file_atomic((d / "campaign.md").string(), summary_markdown(summary));
  return warning;
}

}  // namespace nmpcm::campaign
