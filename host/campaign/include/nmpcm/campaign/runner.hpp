// Executes planned runs as `nmpcm-rig run` child processes, several at a time (one worker
// process per job forks them), each into its own run folder; and the campaign folder's files
// (plan, results).
//
// Campaign folder layout (the same on every backend):
//   DIR/plan.json              the spec and the planned runs (written by `campaign SPEC`)
//   DIR/runs/<id>/scenario.json  the run's scenario (the base with the parameters set)
//   DIR/runs/<id>/{run.lcm, manifest.json, report.json, report.md}  the ordinary run folder
//   DIR/runs/<id>/rig.out      the rig's output
//   DIR/runs/<id>/check.out, check.json  the log check (`run --check-log`): text, verdict
//   DIR/runs/<id>/result.json  written last (atomically): the run's exit, wall time, max RSS,
//                              log check; a run without it is not done
#pragma once

#include <nlohmann/json.hpp>

#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "nmpcm/campaign/spec.hpp"

namespace nmpcm::campaign {

// The rig's entry point (`nmpcm-rig ARGS...` without the program name: its exit status), for
// runs forked from this process instead of exec'ing the rig: nmpcm-rig registers it
// (host/cli/src/cmd_campaign.cpp). Each run is still a child process of its own (own session,
// folder, output, rusage); it skips exec, the dynamic loader and the relocation of the rig's
// shared libraries, which this process has done once.
using InProcessRig = int (*)(const std::vector<std::string>& args);
void set_in_process_rig(InProcessRig entry);

// The processes that start and reap the runs (one per job; runner.cpp). Forked as early as
// possible, before the spec is expanded, a worker holds little memory, and so does each run
// forked from it: fewer page tables to copy at each fork and to tear down at each run's end.
// execute_runs forks its own when given none; a pool serves one execute_runs, which stops it.
class RunWorkers {
 public:
  explicit RunWorkers(int n);  // throws std::runtime_error when a pipe or a fork fails
  RunWorkers(const RunWorkers&) = delete;
  RunWorkers& operator=(const RunWorkers&) = delete;
  ~RunWorkers();
  size_t size() const;
  int request_fd(size_t i) const;  // worker i's requests (write end)
  int report_fd(size_t i) const;   // worker i's reports (read end)
  void stop();                     // closes the requests and reaps the workers

 private:
  struct Worker;
  std::vector<Worker> workers_;
};

struct ExecOptions {
  std::string rig;         // the nmpcm-rig executable
  int jobs = 1;            // runs at a time
  double timeout_s = 600;  // wall limit per run (its log check included): killed, failed past it
  bool check_logs = true;  // check each run's log (`nmpcm-rig run --check-log`)
  std::string backend = "local";     // recorded in result.json
  std::ostream* progress = nullptr;  // progress lines (done / failed / remaining, ETA)
  bool progress_tty = false;         // redraw one line in place
  // Fork each run from this process (the registered InProcessRig) when `rig` is this very
  // executable; false: always fork + exec `rig`. result.json's "launch" says which.
  bool fork_runs = true;
  RunWorkers* workers = nullptr;  // forked early by the caller; null: execute_runs forks them
  // Called once the first runs are sent to the workers (e.g. to write plan.json beside them);
  // an exception from it stops the runs and propagates.
  std::function<void()> started;
  // Judges an ended run from its result.json content and report.json content (null when it
  // has none), for the progress line's "failed".
  std::function<bool(const PlannedRun&, const nlohmann::json& result, const nlohmann::json& report)>
      passed;
};

struct ExecStats {
  size_t completed = 0;  // runs that got a result.json in this call
  size_t failed = 0;     // of those, judged failed
  size_t remaining = 0;  // not run (interrupted)
  double wall_s = 0;     // [s] from the first start to the last child booked
  bool interrupted =
      false;  // SIGINT / SIGTERM: the running children were killed, their runs stay not done
  int signal = 0;
};

// Runs `todo` (indices into runs) in folder dir: forks min(jobs, todo) workers, each of which
// prepares, starts and reaps the runs it is sent, one at a time, and reports their rusage; this
// process books them. SIGINT and SIGTERM are held while it runs and stop it cleanly (the
// running runs killed, the workers ended). Each run is in its own session and process group.
ExecStats execute_runs(const std::string& dir, const std::vector<PlannedRun>& runs,
                       const std::vector<size_t>& todo, const ExecOptions& opt);

// True when runs/<id>/result.json is there with the run's key and status
// "finished", report.json exists and manifest.json matches the run's
// parameters (scenario, controller, MCU, seed, fault, delay). A run that hung
// or ended without a report is not done: the next invocation runs it again.
// result: result.json's content when the caller has read it already (else it is read);
// report: receives report.json's content.
bool run_is_done(const std::string& dir, const PlannedRun& run, std::string* why_not = nullptr,
                 const nlohmann::json* result = nullptr, nlohmann::json* report = nullptr);

// True when runs/<id>/manifest.json matches the run's parameters (the part of run_is_done that
// reads the manifest).
bool manifest_matches(const std::string& dir, const PlannedRun& run,
                      std::string* why_not = nullptr);

// plan.json: the spec (text and origin), the rig used, and every run.
void write_plan(const std::string& dir, const CampaignSpec& spec,
                const std::vector<PlannedRun>& runs);
// Reads plan.json back: the spec (parsed without loading its scenarios) and the runs.
void read_plan(const std::string& dir, CampaignSpec& spec, std::vector<PlannedRun>& runs);

// The exact shell command of a run (cd into the campaign folder, then the rig).
std::string run_command(const std::string& rig, const std::string& dir, const PlannedRun& run);

// Quotes one word for a POSIX shell.
std::string shell_quote(const std::string& s);

// Reads a JSON file; false when missing or not JSON.
bool read_json_file(const std::string& path, nlohmann::json& out);

// Writes text to path through a temporary file and a rename (never half-written).
void write_file_atomic(const std::string& path, const std::string& text);

}  // namespace nmpcm::campaign
