// Judging a campaign's runs and writing its summary: campaign.json,
// campaign.md, JUnit XML, and (through plot/nmpcm_campaign.py) the PNG plots
// and campaign.html.
#pragma once

#include <nlohmann/json.hpp>

#include <map>
#include <string>
#include <vector>

#include "nmpcm/campaign/spec.hpp"

namespace nmpcm::campaign {

// One run as judged.
struct RunOutcome {
  std::string
      status;  // "finished", "timeout" (killed as a hang), "error" (no report), "missing" (not run)
  bool passed = false;
  std::string reason;  // why it failed; for a pass, the figures the criteria read
  // The campaign's own figures, and of report.json the figures the summary reads (the metrics,
  // the heat maps' and the worst-run ranking's metric, the gates' names), at their paths.
  nlohmann::json figures = nlohmann::json::object();
  nlohmann::json result = nlohmann::json::object();  // result.json
};

// The figures a criterion can read besides report.json's:
//   log_ok (`nmpcm-rig check` passed; null when not checked), exit_code, timed_out,
//   run_wall_s, max_rss_kb (the rig process's peak resident memory).
// Criteria: a run passes when its status is "finished" and the criteria hold; a name
// that does not resolve (or a null figure) fails the criterion for that run, the
// reason naming it.
RunOutcome judge_run(const CampaignSpec& spec, const std::string& dir, const PlannedRun& run);

// The same judgement of a run whose result.json content and report.json content are known
// (report: null or not an object when the run has none), e.g. by the runner that just wrote
// them: reads no file.
RunOutcome judge_result(const CampaignSpec& spec, const nlohmann::json& result,
                        const nlohmann::json& report);

// judge_run of a run that has just been booked (its result.json written from result, its
// report.json read into report): reads only its manifest.json (does it match the run?).
RunOutcome judge_booked(const CampaignSpec& spec, const std::string& dir, const PlannedRun& run,
                        const nlohmann::json& result, const nlohmann::json& report);

// The campaign summary (campaign.json's content): totals, gates, per controller
// and per (controller, cell) pass rates and metric percentiles, the worst runs
// with their commands, resources. `rig` names the executable in the commands.
// booked: the outcomes of runs judged already (judge_booked, by PlannedRun::index), e.g. those
// this invocation ran; every other run is judged from its folder (judge_run).
nlohmann::json summarize(const CampaignSpec& spec, const std::string& dir,
                         const std::vector<PlannedRun>& runs, const std::string& rig,
                         const std::map<size_t, RunOutcome>* booked = nullptr);

// Gate figures: runs, passed, failed, pass_rate, timeouts (= hangs), errors,
// missing, log_failures; aggregates over finished runs: min, max, mean, p50,
// p90, p95, p99, count (FN(report.path)).
// The summary's "ok" is true only when every gate holds.

// Markdown of a summary.
std::string summary_markdown(const nlohmann::json& summary);
// JUnit XML: one testsuite, one testcase per run (a failure with the reason; a hang or an error as
// <error>).
std::string junit_xml(const nlohmann::json& summary);

// The plot script started ahead of the summary: `python3 nmpcm_campaign.py --wait DIR` imports
// matplotlib and numpy (about half a second of CPU, most of the script's) and then waits on its
// stdin for write_summary's go, so that with --jobs >= 2 its imports run beside the runs, as one
// of the jobs. Destroyed without the go, it ends the script (SIGTERM), which has drawn nothing.
class Plotter {
 public:
  Plotter() = default;
  Plotter(const Plotter&) = delete;
  Plotter& operator=(const Plotter&) = delete;
  ~Plotter();
  // Starts the script; false when python3 or the script is missing (write_summary then says
  // so). DIR need not exist yet: the script's output is held in an anonymous file and written to
  // DIR/plot.log when the script has ended (finish, or the destructor when DIR exists).
  bool start(const std::string& dir);
  bool started() const { return pid_ > 0; }
  // The go: the script draws; returns its exit status (-1 when it did not exit normally).
  int finish();

 private:
  int pid_ = -1;
  void save_log();
  int fd_ = -1;      // the write end of the script's stdin
  int log_fd_ = -1;  // the script's output (a memfd)
  std::string dir_;
};

// Writes campaign.json and campaign.md into dir, then runs the plot script (PNG plots and
// campaign.html; the one of plotter when started); returns "" or a warning when plotting failed.
std::string write_summary(const std::string& dir, const nlohmann::json& summary,
                          Plotter* plotter = nullptr);

}  // namespace nmpcm::campaign
