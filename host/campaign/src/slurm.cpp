#include "nmpcm/campaign/slurm.hpp"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <stdexcept>
#include <thread>

#include <nlohmann/json.hpp>

#include "nmpcm/campaign/runner.hpp"

namespace nmpcm::campaign {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Runs a shell command; returns its exit status and its output (stdout and stderr).
int capture(const std::string& cmd, std::string& output) {
  output.clear();
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return -1;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) output.append(buf, n);
  const int st = pclose(p);
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

std::string trim(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == '\r' || s.back() == ' ')) s.pop_back();
  size_t i = 0;
  while (i < s.size() && (s[i] == ' ' || s[i] == '\n')) ++i;
  return s.substr(i);
}

}  // namespace

std::string slurm_submit(const std::string& dir, const std::vector<PlannedRun>& runs,
                         const std::vector<size_t>& todo, const std::string& campaign_name,
                         const SlurmOptions& opt, std::ostream& err) {
  if (todo.empty()) throw std::runtime_error("slurm: nothing to submit");
  const fs::path dabs = fs::absolute(dir).lexically_normal();
  const fs::path sdir = dabs / "slurm";
  fs::create_directories(sdir);
  char stamp[32];
  const std::time_t now = std::time(nullptr);
  std::strftime(stamp, sizeof(stamp), "%Y%m%dT%H%M%S", std::gmtime(&now));
  const std::string tag = std::string(stamp) + "-" + std::to_string(getpid());

  const size_t chunk = static_cast<size_t>(std::max(1, opt.chunk));
  json tasks = json::array();
  for (size_t i = 0; i < todo.size(); i += chunk) {
    json t = json::array();
    for (size_t k = i; k < std::min(todo.size(), i + chunk); ++k) t.push_back(runs[todo[k]].id);
    tasks.push_back(t);
  }
  const fs::path tasks_file = sdir / ("tasks-" + tag + ".json");
  write_file_atomic(tasks_file.string(), json({{"tasks", tasks}}).dump(1) + "\n");

  std::string task_cmd;
  for (const auto& w : opt.self) task_cmd += shell_quote(w) + " ";
  task_cmd += "task " + shell_quote(dabs.string()) + " --tasks " +
              shell_quote(tasks_file.string()) + " --rig " + shell_quote(opt.rig);
  const fs::path script = sdir / ("job-" + tag + ".sh");
  write_file_atomic(script.string(),
                    "#!/bin/sh\n"
                    "# nmpcm campaign '" +
                        campaign_name + "': array task $SLURM_ARRAY_TASK_ID runs its chunk of " +
                        tasks_file.filename().string() +
                        "\n"
                        "exec " +
                        task_cmd + " --index \"$SLURM_ARRAY_TASK_ID\"\n");
  fs::permissions(script, fs::perms::owner_all | fs::perms::group_read | fs::perms::others_read);

  std::string cmd = shell_quote(opt.sbatch) +
                    " --parsable --job-name=" + shell_quote("nmpcm-" + campaign_name) +
                    " --array=0-" + std::to_string(tasks.size() - 1) +
                    " --output=" + shell_quote((sdir / "task-%A_%a.out").string()) +
                    " --chdir=" + shell_quote(dabs.string());
  if (!opt.partition.empty()) cmd += " --partition=" + shell_quote(opt.partition);
  if (!opt.time.empty()) cmd += " --time=" + shell_quote(opt.time);
  for (const auto& a : opt.sbatch_args) cmd += " " + shell_quote(a);
  cmd += " " + shell_quote(script.string());
  std::string out;
  const int rc = capture(cmd, out);
  if (rc != 0)
    throw std::runtime_error("sbatch failed (exit " + std::to_string(rc) + "): " + trim(out) +
                             "\n  command: " + cmd);
  // --parsable: "JOBID" or "JOBID;CLUSTER" (and possibly warnings on earlier lines).
  std::string last = trim(out);
  const size_t nl = last.rfind('\n');
  if (nl != std::string::npos) last = last.substr(nl + 1);
  const std::string job = last.substr(0, last.find(';'));
  if (job.empty() || job.find_first_not_of("0123456789") != std::string::npos) {
    throw std::runtime_error("sbatch: cannot read the job id from: " + trim(out));
  }
  err << "campaign: submitted Slurm job " << job << ": " << todo.size() << " runs in "
      << tasks.size() << " array tasks (" << script.string() << ")\n";
  return job;
}

bool slurm_wait(const std::string& job_id, const SlurmOptions& opt, double poll_s,
                std::ostream& err) {
  sigset_t mask, old_mask;
  sigemptyset(&mask);
  sigaddset(&mask, SIGINT);
  sigaddset(&mask, SIGTERM);
  sigprocmask(SIG_BLOCK, &mask, &old_mask);
  const auto t0 = std::chrono::steady_clock::now();
  double last_print = -1e9;
  bool done = false;
  while (true) {
    std::string out;
    const int rc = capture(shell_quote(opt.squeue) + " -h -j " + job_id + " -o %T", out);
    // A finished job leaves squeue's list (or, after MinJobAge, squeue no longer knows the id).
    out = trim(out);
    if (rc != 0 || out.empty()) {
      done = true;
      break;
    }
    size_t pending = 0, running = 0;
    size_t pos = 0;
    while (pos < out.size()) {
      size_t e = out.find('\n', pos);
      if (e == std::string::npos) e = out.size();
      const std::string st = trim(out.substr(pos, e - pos));
      pending += st == "PENDING" ? 1 : 0;
      running += st == "RUNNING" || st == "COMPLETING" || st == "CONFIGURING" ? 1 : 0;
      pos = e + 1;
    }
    const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (el - last_print >= 10.0) {
      err << "campaign: Slurm job " << job_id << ": " << running << " tasks running, " << pending
          << " pending entries, " << static_cast<int>(el) << " s\n";
      last_print = el;
    }
    struct timespec ts;
    ts.tv_sec = static_cast<time_t>(poll_s);
    ts.tv_nsec = static_cast<long>((poll_s - static_cast<double>(ts.tv_sec)) * 1e9);
    siginfo_t info;
    const int sig = sigtimedwait(&mask, &info, &ts);
    if (sig == SIGINT || sig == SIGTERM) {
      err << "campaign: stopped waiting; Slurm job " << job_id << " goes on (scancel " << job_id
          << " stops it; `campaign collect DIR` summarises what is done)\n";
      break;
    }
  }
  sigprocmask(SIG_SETMASK, &old_mask, nullptr);
  return done;
}

size_t slurm_task(const std::string& dir, const std::string& tasks_file, size_t index,
                  const std::string& rig, std::ostream& err) {
  CampaignSpec spec;
  std::vector<PlannedRun> runs;
  read_plan(dir, spec, runs);
  std::ifstream f(tasks_file);
  if (!f) throw std::runtime_error("cannot read " + tasks_file);
  const json t = json::parse(f);
  const json& tasks = t.at("tasks");
  if (index >= tasks.size()) {
    throw std::runtime_error("task index " + std::to_string(index) + " out of range (" +
                             std::to_string(tasks.size()) + " tasks in " + tasks_file + ")");
  }
  std::vector<size_t> todo;
  for (const auto& id : tasks[index]) {
    for (const auto& r : runs) {
      if (r.id == id.get<std::string>()) {
        // A run another backend finished meanwhile is not redone.
        if (!run_is_done(dir, r)) todo.push_back(r.index);
      }
    }
  }
  ExecOptions eo;
  eo.rig = rig;
  const char* cpus = std::getenv("SLURM_CPUS_PER_TASK");
  eo.jobs = cpus && std::atoi(cpus) > 0 ? std::atoi(cpus) : 1;
  eo.timeout_s = spec.timeout_s;
  eo.check_logs = spec.check_logs;
  eo.backend = "slurm";
  eo.progress = &err;
  err << "campaign task " << index << ": " << todo.size() << " of " << tasks[index].size()
      << " runs to do\n";
  const ExecStats st = execute_runs(dir, runs, todo, eo);
  return st.completed;
}

}  // namespace nmpcm::campaign
