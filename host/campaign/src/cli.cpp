#include "nmpcm/campaign/cli.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <ostream>

#include "nmpcm/campaign/runner.hpp"
#include "nmpcm/campaign/slurm.hpp"
#include "nmpcm/campaign/spec.hpp"
#include "nmpcm/campaign/summary.hpp"

#ifndef NMPCM_RIG_EXE
#define NMPCM_RIG_EXE "nmpcm-rig"
#endif

namespace nmpcm::campaign {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string self_exe() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : p.string();
}

// --rig, else $NMPCM_RIG, else nmpcm-rig beside this executable, else the build's.
std::string resolve_rig(const std::string& given) {
  if (!given.empty()) return fs::absolute(given).lexically_normal().string();
  const char* env = std::getenv("NMPCM_RIG");
  if (env && *env) return fs::absolute(env).lexically_normal().string();
  const std::string self = self_exe();
  if (!self.empty()) {
    const fs::path sib = fs::path(self).parent_path() / "nmpcm-rig";
    if (access(sib.c_str(), X_OK) == 0) return sib.string();
  }
  return NMPCM_RIG_EXE;
}

// Parses argv into app: -1 to go on, else the exit status (0 after --help, 2 for bad usage).
int parse_args(CLI::App& app, int argc, char** argv, std::ostream& out, std::ostream& err) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e, out, err) == 0 ? 0 : 2;
  }
  return -1;
}

// Wall and CPU time (user + system) of the campaign's phases: this process's own, and its
// children's (the runs, the workers, the plot script; counted when reaped), for the line
// `campaign: phases [s]: ...` on stderr (scripts/campaign_scaling.sh reads it).
class Phases {
 public:
  Phases() : t0_(std::chrono::steady_clock::now()), last_(now()) {
    // What the process spent before (start: the loader, the model, the runs' command line).
    line_ = "campaign: phases [s]: start (CPU " + fmt(last_.self) + ")";
  }
  void mark(const char* name) {
    const Mark m = now();
    line_ += std::string(", ") + name + " " + fmt(m.wall - last_.wall) + " (CPU " +
             fmt(m.self - last_.self) + " + children " + fmt(m.children - last_.children) + ")";
    last_ = m;
  }
  const std::string& line() const { return line_; }

 private:
  struct Mark {
    double wall, self, children;
  };
  static double cpu(int who) {
    struct rusage ru;
    getrusage(who, &ru);
    return static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
           1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
  }
  Mark now() const {
    return {std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count(),
            cpu(RUSAGE_SELF), cpu(RUSAGE_CHILDREN)};
  }
  static std::string fmt(double x) {
    char b[24];
    std::snprintf(b, sizeof(b), "%.3f", x);
    return b;
  }
  std::chrono::steady_clock::time_point t0_;
  Mark last_;
  std::string line_;
};

// At most this many workers are forked before the spec is read (more jobs than runs would leave
// them idle); execute_runs forks the rest itself.
constexpr int kEarlyWorkers = 64;

int default_jobs() {
  const long n = sysconf(_SC_NPROCESSORS_ONLN);
  return n > 0 ? static_cast<int>(n) : 1;
}

// Summarises, writes campaign.{json,md,html} (+ JUnit), prints the verdict; 0 when every gate
// holds.
int finish(const CampaignSpec& spec, const std::string& dir, const std::vector<PlannedRun>& runs,
           const std::string& rig, const std::string& junit, std::ostream& out, std::ostream& err,
           Plotter* plotter = nullptr, Phases* phases = nullptr,
           const std::map<size_t, RunOutcome>* booked = nullptr) {
  const json s = summarize(spec, dir, runs, rig, booked);
  if (phases) phases->mark("summary");
  const std::string warn = write_summary(dir, s, plotter);
  if (phases) phases->mark("write+plots");
  if (!warn.empty()) err << "campaign: warning: " << warn << "\n";
  if (!junit.empty()) {
    write_file_atomic(junit, junit_xml(s));
  }
  const json& t = s["totals"];
  out << "campaign " << spec.name << ": " << t["passed"].dump() << " of " << t["runs"].dump()
      << " runs passed (" << t["timeouts"].dump() << " hangs, " << t["errors"].dump() << " errors, "
      << t["missing"].dump() << " not run, " << t["log_failures"].dump()
      << " logs failing check)\n";
  for (const auto& g : s["gates"]) {
    out << "  gate " << g["gate"].get<std::string>() << ": "
        << (g["pass"].get<bool>() ? "holds" : "FAILS");
    if (g.contains("error"))
      out << " (" << g["error"].get<std::string>() << ")";
    else if (!g.value("values", "").empty())
      out << " (" << g["values"].get<std::string>() << ")";
    out << "\n";
  }
  out << "summary: " << (fs::path(dir) / "campaign.md").string()
      << " (campaign.json, campaign.html)\n";
  if (phases) err << phases->line() << "\n";
  return s["ok"].get<bool>() ? 0 : 1;
}

int collect_cli(int argc, char** argv, std::ostream& out, std::ostream& err) {
  CLI::App app{
      "Summarise a campaign folder (any backend): campaign.json, campaign.md, campaign.html",
      "campaign collect"};
  std::string dir, junit, rig;
  app.add_option("dir", dir, "The campaign folder (--out of the campaign)")->required();
  app.add_option("--junit", junit, "Also write the runs as JUnit XML test cases to FILE");
  app.add_option("--rig", rig, "nmpcm-rig in the commands shown (default: beside this program)");
  if (const int rc = parse_args(app, argc, argv, out, err); rc >= 0) return rc;
  try {
    CampaignSpec spec;
    std::vector<PlannedRun> runs;
    read_plan(dir, spec, runs);
    return finish(spec, dir, runs, resolve_rig(rig), junit, out, err);
  } catch (const SpecError& e) {
    err << "campaign collect: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    err << "campaign collect: error: " << e.what() << "\n";
    return 1;
  }
}

int task_cli(int argc, char** argv, std::ostream& out, std::ostream& err) {
  CLI::App app{"One Slurm array task of a campaign (written by --backend slurm)", "campaign task"};
  std::string dir, tasks, rig;
  long index = -1;
  app.add_option("dir", dir, "The campaign folder")->required();
  app.add_option("--tasks", tasks, "The array's tasks file (slurm/tasks-*.json)")->required();
  app.add_option("--index", index, "The array task (default: $SLURM_ARRAY_TASK_ID)");
  app.add_option("--rig", rig, "nmpcm-rig");
  if (const int rc = parse_args(app, argc, argv, out, err); rc >= 0) return rc;
  if (index < 0) {
    const char* env = std::getenv("SLURM_ARRAY_TASK_ID");
    if (!env || !*env) {
      err << "campaign task: no --index and no $SLURM_ARRAY_TASK_ID\n";
      return 2;
    }
    index = std::atol(env);
  }
  try {
    slurm_task(dir, tasks, static_cast<size_t>(index), resolve_rig(rig), err);
    return 0;
  } catch (const std::exception& e) {
    err << "campaign task: error: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace

int run_campaign_cli(int argc, char** argv, std::ostream& out, std::ostream& err) {
  if (argc >= 2 && std::string(argv[1]) == "collect")
    return collect_cli(argc - 1, argv + 1, out, err);
  if (argc >= 2 && std::string(argv[1]) == "task") return task_cli(argc - 1, argv + 1, out, err);

  CLI::App app{
      "Sweep the flight envelope: many `nmpcm-rig run`s from a spec, in parallel or as a Slurm job "
      "array, "
      "judged by pass criteria and gates (docs/campaigns.md).\n"
      "  campaign SPEC.json --out DIR [options]   run (or resume) a campaign\n"
      "  campaign collect DIR                     summarise a campaign folder (e.g. after a Slurm "
      "job)",
      "nmpcm-rig campaign"};
  app.failure_message(CLI::FailureMessage::simple);
  std::string spec_path, dir, junit, backend = "local", rig, partition, time_limit;
  std::vector<std::string> sbatch_args;
  int jobs = 0, chunk = 1;
  long limit = -1;
  bool dry_run = false, no_wait = false, exec_runs = false;
  double poll_s = 2.0;
  app.add_option("spec", spec_path, "The campaign spec (JSON; sim/campaigns/ has examples)")
      ->required();
  app.add_option("--out", dir, "The campaign folder (created; a second invocation resumes)")
      ->required();
  app.add_option("--jobs,-j", jobs, "Runs at a time (local backend; default: the number of cores)")
      ->check(CLI::Range(1, 4096));
  app.add_option("--limit", limit, "Only the first N runs of the spec (a smoke test)")
      ->check(CLI::Range(0L, 100000000L));
  app.add_flag("--dry-run", dry_run, "List the runs and their commands; run nothing");
  app.add_option("--junit", junit, "Also write the runs as JUnit XML test cases to FILE");
  app.add_option("--backend", backend, "local (child processes here) | slurm (a job array)")
      ->check(CLI::IsMember({"local", "slurm"}))
      ->capture_default_str();
  app.add_option("--rig", rig,
                 "The nmpcm-rig executable (default: $NMPCM_RIG, else beside this program)");
  app.add_flag("--exec-runs", exec_runs,
               "Exec the rig for every run (default: fork each run from a worker of this process "
               "when the rig is this program, without exec and library loading)");
  app.add_option("--partition", partition, "slurm: the partition");
  app.add_option("--time", time_limit, "slurm: the time limit of each array task (sbatch --time)");
  app.add_option("--sbatch-arg", sbatch_args,
                 "slurm: an extra sbatch option, verbatim (repeatable)")
      ->allow_extra_args(false);
  app.add_option("--chunk", chunk, "slurm: runs per array task")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_flag("--no-wait", no_wait, "slurm: return once submitted (then `campaign collect DIR`)");
  app.add_option("--poll", poll_s, "slurm: seconds between squeue polls")
      ->capture_default_str()
      ->check(CLI::Range(0.05, 600.0));
  if (const int rc = parse_args(app, argc, argv, out, err); rc >= 0) return rc;
  if (jobs <= 0) jobs = default_jobs();

  Phases phases;
  // The run workers are forked first, while this process holds little more than the rig: each
  // run is forked from a worker, and so copies the page tables of that memory only, not those
  // of the spec's expansion and plan below (200 runs: 4.3 MB of heap against 0.5 MB).
  std::unique_ptr<RunWorkers> workers;
  if (backend == "local" && !dry_run) {
    try {
      workers = std::make_unique<RunWorkers>(std::min(jobs, kEarlyWorkers));
    } catch (const std::exception&) {
      workers.reset();  // execute_runs forks them itself, or says why it cannot
    }
  }
  // With two jobs or more the plot script starts now, as one of them: its imports (most of its
  // CPU) overlap the expansion and the runs instead of following them; with one job nothing runs
  // beside a run.
  Plotter plotter;
  if (backend == "local" && jobs >= 2 && !dry_run) plotter.start(dir);
  CampaignSpec spec;
  std::vector<PlannedRun> runs;
  try {
    spec = load_spec(spec_path);
    runs = expand(spec);
  } catch (const SpecError& e) {
    err << "campaign: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    err << "campaign: " << spec_path << ": " << e.what() << "\n";
    return 2;
  }
  if (limit >= 0 && static_cast<size_t>(limit) < runs.size())
    runs.resize(static_cast<size_t>(limit));
  const std::string rig_exe = resolve_rig(rig);

  if (dry_run) {
    out << "campaign " << spec.name << ": " << runs.size() << " runs into " << dir << "\n";
    for (const auto& r : runs) {
      out << r.id << "  " << r.scenario << "  " << r.controller << "  " << r.mcu
          << (r.cell.empty() ? "" : "  ") << r.cell
          << (r.seed ? "  seed=" + std::to_string(*r.seed) : "") << "\n      "
          << run_command(rig_exe, dir, r) << "\n";
    }
    return 0;
  }

  bool plan_written = false;
  try {
    // The local backend writes plan.json once the first runs are under way (beside them); the
    // Slurm backend before it submits.
    if (backend != "local") {
      write_plan(dir, spec, runs);
      plan_written = true;
    }
    std::vector<size_t> todo;
    for (const auto& r : runs) {
      if (!run_is_done(dir, r)) todo.push_back(r.index);
    }
    std::map<size_t, RunOutcome> booked;
    phases.mark("plan");
    err << "campaign " << spec.name << ": " << runs.size() << " runs, " << runs.size() - todo.size()
        << " done already, " << todo.size() << " to run";
    if (backend == "local") {
      err << " on " << jobs << " jobs\n";
      ExecOptions eo;
      eo.rig = rig_exe;
      eo.jobs = jobs;
      eo.timeout_s = spec.timeout_s;
      eo.check_logs = spec.check_logs;
      eo.fork_runs = !exec_runs;
      eo.workers = workers.get();
      eo.started = [&] {
        write_plan(dir, spec, runs);
        plan_written = true;
      };
      eo.backend = "local";
      eo.progress = &err;
      eo.progress_tty = &err == &std::cerr && isatty(STDERR_FILENO) != 0;
      // Each run is judged once, as it is booked (beside the runs still going); the summary
      // takes these outcomes instead of reading the runs' files again.
      eo.passed = [&](const PlannedRun& r, const json& result, const json& report) {
        return (booked[r.index] = judge_booked(spec, dir, r, result, report)).passed;
      };
      const ExecStats st = execute_runs(dir, runs, todo, eo);
      if (st.interrupted) {
        err << "campaign: interrupted: " << st.completed << " runs completed, " << st.remaining
            << " not done (the running ones were killed and do not count); the same command "
               "resumes\n";
        return 128 + st.signal;
      }
      char b[96];
      std::snprintf(b, sizeof(b), "campaign: %zu runs in %.2f s on %d jobs\n", st.completed,
                    st.wall_s, jobs);
      err << b;
      phases.mark("runs");
    } else {
      err << " through Slurm\n";
      if (!todo.empty()) {
        SlurmOptions so;
        const std::string self = self_exe();
        so.self = {self.empty() ? std::string("nmpcm-rig") : self, "campaign"};
        so.rig = rig_exe;
        so.partition = partition;
        so.time = time_limit;
        so.sbatch_args = sbatch_args;
        so.chunk = chunk;
        const std::string job = slurm_submit(dir, runs, todo, spec.name, so, err);
        if (no_wait) {
          out << "slurm job " << job << " submitted; when it is done: "
              << "nmpcm-rig campaign collect " << dir << "\n";
          return 0;
        }
        if (!slurm_wait(job, so, poll_s, err)) return 130;
      }
      phases.mark("slurm");
    }
    return finish(spec, dir, runs, rig_exe, junit, out, err, &plotter, &phases, &booked);
  } catch (const std::exception& e) {
    err << "campaign: error: " << e.what() << "\n";
    if (!plan_written) {
      try {
        write_plan(dir, spec, runs);  // the folder says what was planned, even if nothing ran
      } catch (const std::exception&) {
      }
    }
    return 1;
  }
}

}  // namespace nmpcm::campaign
