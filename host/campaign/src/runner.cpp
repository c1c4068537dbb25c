#include "nmpcm/campaign/runner.hpp"

#include <fcntl.h>
#include <limits.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/signalfd.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <iostream>
#include <memory>
#include <ostream>
#include <sstream>

namespace nmpcm::campaign {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

std::string read_text(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::string hostname() {
  char b[256] = {0};
  if (gethostname(b, sizeof(b) - 1) != 0) return "";
  return b;
}

InProcessRig g_in_process_rig = nullptr;

// True when path is the executable of this process (same file: device and inode).
bool is_self_exe(const std::string& path) {
  struct stat a, b;
  return stat(path.c_str(), &a) == 0 && stat("/proc/self/exe", &b) == 0 && a.st_dev == b.st_dev &&
         a.st_ino == b.st_ino;
}

// fork (+ exec argv, unless entry is given) in dir, stdout and stderr to out_path, in a session
// (and process group) of its own: a terminal's Ctrl-C or hangup reaches the campaign only, which
// kills the children itself; and with the kernel's autogroup scheduling (sched_autogroup_enabled)
// each run is scheduled as its own group, as if started from its own terminal; in one session all
// --jobs children would share one group's CPU share on a loaded machine. With entry the child runs
// entry(argv[1..]) in the forked copy of this process and _exits with its status (no exec: the
// rig's libraries are mapped and relocated already); an exception out of it aborts the child, as it
// would abort the exec'd rig.
pid_t spawn(const std::string& dir, const std::vector<std::string>& argv,
            const std::string& out_path, const sigset_t& old_mask, InProcessRig entry,
            std::initializer_list<int> close_fds) {
  std::vector<char*> cargv;
  for (const auto& a : argv) cargv.push_back(const_cast<char*>(a.c_str()));
  cargv.push_back(nullptr);
  // Nothing buffered in this process may be written twice (by the child too).
  std::cout.flush();
  std::cerr.flush();
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error(std::string("fork: ") + std::strerror(errno));
  if (pid == 0) {
    for (int fd : close_fds) close(fd);
    setsid();
    sigprocmask(SIG_SETMASK, &old_mask, nullptr);
    signal(SIGINT, SIG_DFL);
    signal(SIGTERM, SIG_DFL);
    if (chdir(dir.c_str()) != 0) _exit(126);
    const int fd = open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
      close(fd);
    }
    const int devnull = open("/dev/null", O_RDONLY);
    if (devnull >= 0) {
      dup2(devnull, 0);
      close(devnull);
    }
    if (entry) {
      int rc = 1;
      try {
        rc = entry(std::vector<std::string>(argv.begin() + 1, argv.end()));
      } catch (const std::exception& e) {
        std::fprintf(stderr, "terminate called after throwing an exception: %s\n", e.what());
        std::abort();
      }
      std::cout.flush();
      std::cerr.flush();
      std::fflush(nullptr);
      _exit(rc & 0xff);
    }
    execv(cargv[0], cargv.data());
    std::fprintf(stderr, "exec %s: %s\n", cargv[0], std::strerror(errno));
    _exit(127);
  }
  return pid;
}

// SIGKILL to the child's group, and to the child itself in case it has not yet called setsid().
void kill_group(pid_t pid) {
  kill(-pid, SIGKILL);
  kill(pid, SIGKILL);
}

std::string fmt_duration(double s) {
  char b[32];
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 60) {
    std::snprintf(b, sizeof(b), "%.0f s", s);
  } else if (s < 3600) {
    std::snprintf(b, sizeof(b), "%dm%02ds", static_cast<int>(s) / 60, static_cast<int>(s) % 60);
  } else {
    std::snprintf(b, sizeof(b), "%dh%02dm", static_cast<int>(s) / 3600,
                  (static_cast<int>(s) % 3600) / 60);
  }
  return b;
}

}  // namespace

void set_in_process_rig(InProcessRig entry) {
  g_in_process_rig = entry;
}

bool read_json_file(const std::string& path, json& out) {
  std::ifstream f(path);
  if (!f) return false;
  try {
    out = json::parse(f);
    return true;
  } catch (const json::exception&) {
    return false;
  }
}

std::string shell_quote(const std::string& s) {
  if (!s.empty() &&
      s.find_first_not_of(
          "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_./=:,+@%") ==
          std::string::npos) {
    return s;
  }
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

void write_file_atomic(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp." + std::to_string(getpid());
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    f << text;
    f.flush();
    if (!f) throw std::runtime_error("cannot write " + tmp);
  }
  fs::rename(tmp, path);
}

std::string run_command(const std::string& rig, const std::string& dir, const PlannedRun& run) {
  std::string c = "cd " + shell_quote(fs::absolute(dir).lexically_normal().string()) + " && " +
                  shell_quote(rig);
  for (const auto& a : run.rig_args) c += " " + shell_quote(a);
  return c;
}

bool run_is_done(const std::string& dir, const PlannedRun& run, std::string* why_not,
                 const json* result, json* report) {
  const fs::path rd = fs::path(dir) / "runs" / run.id;
  const auto no = [&](const std::string& why) {
    if (why_not) *why_not = why;
    return false;
  };
  json read_res;
  if (!result && !read_json_file((rd / "result.json").string(), read_res))
    return no("no result.json");
  const json& res = result ? *result : read_res;
  if (res.value("key", "") != run.key)
    return no("result.json is of other parameters (the spec changed)");
  const std::string status = res.value("status", "");
  if (status != "finished")
    return no("the last attempt ended in " + (status.empty() ? std::string("?") : status));
  json rep;
  json& rep_out = report ? *report : rep;
  if (!read_json_file((rd / "report.json").string(), rep_out)) return no("no report.json");
  return manifest_matches(dir, run, why_not);
}

bool manifest_matches(const std::string& dir, const PlannedRun& run, std::string* why_not) {
  const auto no = [&](const std::string& why) {
    if (why_not) *why_not = why;
    return false;
  };
  json man;
  if (!read_json_file((fs::path(dir) / "runs" / run.id / "manifest.json").string(), man))
    return no("no manifest.json");
  if (man.value("controller", "") != run.controller) return no("manifest: other controller");
  if (man.value("mcu", "") != run.mcu) return no("manifest: other MCU");
  if (man.value("fault", "") != run.fault) return no("manifest: other fault spec");
  if (!run.delay.empty() && man.value("delay", "") != run.delay) return no("manifest: other delay");
  if (run.seed && (!man.contains("seed") || man["seed"] != json(*run.seed)))
    return no("manifest: other seed");
  try {
    if (json::parse(man.value("scenario_json", "{}")) != run.scenario_json)
      return no("manifest: other scenario");
  } catch (const json::exception&) {
    return no("manifest: unreadable scenario_json");
  }
  return true;
}

void write_plan(const std::string& dir, const CampaignSpec& spec,
                const std::vector<PlannedRun>& runs) {
  json p;
  p["format"] = 1;
  p["spec_origin"] = fs::absolute(spec.origin).lexically_normal().string();
  p["spec"] = spec.source;
  p["runs"] = json::array();
  for (const auto& r : runs) {
    p["runs"].push_back({{"id", r.id},
                         {"scenario", r.scenario},
                         {"controller", r.controller},
                         {"mcu", r.mcu},
                         {"values", r.values},
                         {"cell", r.cell},
                         {"seed", r.seed ? json(*r.seed) : json(nullptr)},
                         {"fault", r.fault},
                         {"delay", r.delay},
                         {"rig_args", r.rig_args},
                         {"key", r.key},
                         {"scenario_json", r.scenario_json}});
  }
  fs::create_directories(dir);
  write_file_atomic((fs::path(dir) / "plan.json").string(), p.dump(1) + "\n");
}

void read_plan(const std::string& dir, CampaignSpec& spec, std::vector<PlannedRun>& runs) {
  json p;
  const fs::path path = fs::path(dir) / "plan.json";
  if (!read_json_file(path.string(), p))
    throw std::runtime_error(path.string() + ": missing or not JSON (is this a campaign folder?)");
  spec = parse_spec(p.at("spec").dump(), p.value("spec_origin", path.string()), false);
  runs.clear();
  for (const auto& j : p.at("runs")) {
    PlannedRun r;
    r.index = runs.size();
    r.id = j.at("id").get<std::string>();
    r.scenario = j.at("scenario").get<std::string>();
    r.controller = j.at("controller").get<std::string>();
    r.mcu = j.at("mcu").get<std::string>();
    r.values = j.at("values");
    r.cell = j.at("cell").get<std::string>();
    if (!j.at("seed").is_null()) r.seed = j.at("seed").get<uint64_t>();
    r.fault = j.at("fault").get<std::string>();
    r.delay = j.at("delay").get<std::string>();
    r.rig_args = j.at("rig_args").get<std::vector<std::string>>();
    r.key = j.at("key").get<std::string>();
    r.scenario_json = j.at("scenario_json");
    runs.push_back(std::move(r));
  }
}

namespace {

// The campaign and its workers talk over pipes in fixed-size messages (each one write() below
// PIPE_BUF, so atomic). A request is the index of a run; a worker reports that it started the
// run (its pid, to time it out or kill it) and that the run ended (wait4's status and rusage).
// A request: this header, then `bytes` of NUL-terminated strings: the run folder, the
// scenario JSON to write into it, the rig's output file, then argv (the rig and its arguments).
struct WorkerRequest {
  uint64_t run;
  uint32_t fork_entry;  // 1: fork and call the registered InProcessRig, 0: fork + exec argv[0]
  uint32_t bytes;
};
struct WorkerReport {
  enum Kind : int32_t { kStarted = 0, kEnded = 1, kFailed = 2 };
  int32_t kind;
  int32_t status;
  uint64_t run;
  int64_t pid;
  int64_t started_ns;  // when the worker began the run (steady clock: the same in every process)
  double wall_s;
  struct rusage ru;
  char error[256];
};
static_assert(sizeof(WorkerReport) < PIPE_BUF, "a worker's report must be one atomic write");

// All n bytes through io (read or write), resumed after a signal; false at an error or the end.
template <typename Byte, typename Io>
bool io_full(int fd, Byte* p, size_t n, Io io) {
  while (n > 0) {
    const ssize_t k = io(fd, p, n);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) return false;
    p += k;
    n -= static_cast<size_t>(k);
  }
  return true;
}

bool read_full(int fd, void* buf, size_t n) {
  return io_full(fd, static_cast<char*>(buf), n, ::read);
}

bool write_full(int fd, const void* buf, size_t n) {
  return io_full(fd, static_cast<const char*>(buf), n, ::write);
}

// A worker: a child of the campaign forked once, which prepares, starts (spawn: fork, or fork +
// exec) and reaps the runs the campaign sends it, one at a time, and reports each. The runs fork
// from the worker, not from the campaign: between two runs a worker writes next to nothing, so a
// fork copies few pages on write; the campaign itself, which parses the runs' reports and writes
// their results while they run, forks nothing and so takes no copy-on-write fault (each of which
// costs a page copy and, on a VM, an inter-processor TLB-flush interrupt that also stalls the run
// on the other core). A request carries all a run needs, so the workers can be forked before the
// campaign expands its spec (RunWorkers): a run's fork then copies the page tables of the rig
// alone, not of the 200 planned runs' JSON besides. The worker ends at the end of its requests,
// or with the campaign (PR_SET_PDEATHSIG).
[[noreturn]] void worker_main(int req_fd, int rep_fd, pid_t campaign, const sigset_t& run_mask) {
  prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (getppid() != campaign) _exit(0);
  std::string payload;
  for (;;) {
    WorkerRequest rq;
    if (!read_full(req_fd, &rq, sizeof(rq))) _exit(0);
    payload.resize(rq.bytes);
    if (!read_full(req_fd, payload.data(), payload.size())) _exit(0);
    std::vector<std::string> parts;
    for (size_t at = 0; at < payload.size();) {
      const size_t end = payload.find('\0', at);
      if (end == std::string::npos) break;
      parts.emplace_back(payload, at, end - at);
      at = end + 1;
    }
    WorkerReport rp;
    std::memset(&rp, 0, sizeof(rp));
    rp.run = rq.run;
    const auto started = Clock::now();
    pid_t pid = -1;
    try {
      if (parts.size() < 4) throw std::runtime_error("a campaign worker got a malformed request");
      const fs::path rd = parts[0];
      fs::remove_all(rd);  // nothing of an earlier, other or unfinished attempt survives
      fs::create_directories(rd);
      write_file_atomic((rd / "scenario.json").string(), parts[1]);
      const std::vector<std::string> argv(parts.begin() + 3, parts.end());
      pid = spawn(rd.parent_path().parent_path().string(), argv, parts[2], run_mask,
                  rq.fork_entry ? g_in_process_rig : nullptr, {req_fd, rep_fd});
    } catch (const std::exception& e) {
      rp.kind = WorkerReport::kFailed;
      std::snprintf(rp.error, sizeof(rp.error), "%s", e.what());
      if (!write_full(rep_fd, &rp, sizeof(rp))) _exit(1);
      continue;
    }
    rp.kind = WorkerReport::kStarted;
    rp.pid = pid;
    rp.started_ns =
        std::chrono::duration_cast<std::chrono::nanoseconds>(started.time_since_epoch()).count();
    if (!write_full(rep_fd, &rp, sizeof(rp))) {
      kill_group(pid);
      _exit(1);
    }
    int status = 0;
    while (wait4(pid, &status, 0, &rp.ru) < 0 && errno == EINTR) {
    }
    kill(-pid, SIGKILL);  // anything the run left in its group (a pty firmware, QEMU)
    rp.kind = WorkerReport::kEnded;
    rp.status = status;
    rp.wall_s = std::chrono::duration<double>(Clock::now() - started).count();
    if (!write_full(rep_fd, &rp, sizeof(rp))) _exit(1);
  }
}

}  // namespace

struct RunWorkers::Worker {
  pid_t pid = -1;
  int req = -1;  // requests to the worker (write end)
  int rep = -1;  // its reports (read end)
};

RunWorkers::RunWorkers(int n) {
  // The workers block SIGINT and SIGTERM (a terminal's Ctrl-C reaches the campaign only, which
  // stops them); their runs get this process's mask back.
  sigset_t mask, run_mask;
  sigemptyset(&mask);
  sigaddset(&mask, SIGINT);
  sigaddset(&mask, SIGTERM);
  sigprocmask(SIG_BLOCK, &mask, &run_mask);
  // Nothing buffered in this process may be written twice (by a worker too).
  std::cout.flush();
  std::cerr.flush();
  std::fflush(nullptr);
  try {
    for (int i = 0; i < n; ++i) {
      int rq[2], rp[2];
      if (pipe2(rq, O_CLOEXEC) != 0)
        throw std::runtime_error("pipe: " + std::string(strerror(errno)));
      if (pipe2(rp, O_CLOEXEC) != 0) {
        close(rq[0]);
        close(rq[1]);
        throw std::runtime_error("pipe: " + std::string(strerror(errno)));
      }
      const pid_t self = getpid();
      const pid_t pid = fork();
      if (pid < 0) {
        for (int fd : {rq[0], rq[1], rp[0], rp[1]}) close(fd);
        throw std::runtime_error(std::string("fork: ") + std::strerror(errno));
      }
      if (pid == 0) {
        close(rq[1]);
        close(rp[0]);
        for (const auto& w : workers_) {
          close(w.req);
          close(w.rep);
        }
        worker_main(rq[0], rp[1], self, run_mask);
      }
      close(rq[0]);
      close(rp[1]);
      Worker w;
      w.pid = pid;
      w.req = rq[1];
      w.rep = rp[0];
      workers_.push_back(w);
    }
  } catch (...) {
    sigprocmask(SIG_SETMASK, &run_mask, nullptr);
    stop();
    throw;
  }
  sigprocmask(SIG_SETMASK, &run_mask, nullptr);
}

RunWorkers::~RunWorkers() {
  stop();
}

size_t RunWorkers::size() const {
  return workers_.size();
}

int RunWorkers::request_fd(size_t i) const {
  return workers_.at(i).req;
}

int RunWorkers::report_fd(size_t i) const {
  return workers_.at(i).rep;
}

void RunWorkers::stop() {
  for (auto& w : workers_) {
    close(w.req);
    close(w.rep);
    while (waitpid(w.pid, nullptr, 0) < 0 && errno == EINTR) {
    }
  }
  workers_.clear();
}

ExecStats execute_runs(const std::string& dir, const std::vector<PlannedRun>& runs,
                       const std::vector<size_t>& todo, const ExecOptions& opt) {
  ExecStats st;
  if (access(opt.rig.c_str(), X_OK) != 0)
    throw std::runtime_error("the rig '" + opt.rig + "' is not an executable");
  const int jobs = std::max(1, opt.jobs);
  const InProcessRig entry =
      opt.fork_runs && g_in_process_rig && is_self_exe(opt.rig) ? g_in_process_rig : nullptr;

  // The workers: the caller's (forked early, before the plan was built), or forked now.
  std::unique_ptr<RunWorkers> own;
  const size_t needed = std::min(static_cast<size_t>(jobs), std::max<size_t>(todo.size(), 1));
  RunWorkers* pool = opt.workers;
  if (!pool || pool->size() < needed) {
    if (pool) pool->stop();
    own = std::make_unique<RunWorkers>(static_cast<int>(needed));
    pool = own.get();
  }
  struct Worker {
    int req = -1;  // requests to the worker (write end)
    int rep = -1;  // its reports (read end)
    bool busy = false;
    size_t run = 0;
    pid_t run_pid = 0;  // 0 until the worker reported the start
    Clock::time_point started;
    bool timed_out = false;
  };
  std::vector<Worker> workers;
  for (size_t i = 0; i < pool->size() && i < static_cast<size_t>(jobs); ++i) {
    Worker w;
    w.req = pool->request_fd(i);
    w.rep = pool->report_fd(i);
    workers.push_back(w);
  }

  // SIGINT and SIGTERM are taken synchronously (a signalfd beside the workers' pipes) while the
  // runs go; the workers block them (RunWorkers), so a terminal's Ctrl-C reaches only this process.
  sigset_t mask, old_mask;
  sigemptyset(&mask);
  sigaddset(&mask, SIGINT);
  sigaddset(&mask, SIGTERM);
  sigprocmask(SIG_BLOCK, &mask, &old_mask);
  const int sfd = signalfd(-1, &mask, SFD_CLOEXEC);
  if (sfd < 0) {
    sigprocmask(SIG_SETMASK, &old_mask, nullptr);
    throw std::runtime_error(std::string("signalfd: ") + std::strerror(errno));
  }

  const auto t0 = Clock::now();
  size_t next = 0;
  double last_print = -1e9;
  const auto busy_count = [&] {
    size_t n = 0;
    for (const auto& w : workers) n += w.busy ? 1 : 0;
    return n;
  };
  const auto print = [&](bool force) {
    if (!opt.progress) return;
    const double el = std::chrono::duration<double>(Clock::now() - t0).count();
    if (!force && !opt.progress_tty && el - last_print < 5.0) return;
    last_print = el;
    const size_t remaining = todo.size() - st.completed;
    const double eta = st.completed
                           ? el / static_cast<double>(st.completed) * static_cast<double>(remaining)
                           : NAN;
    char b[256];
    std::snprintf(
        b, sizeof(b),
        "campaign: %zu/%zu done, %zu failed, %zu remaining (%zu running), %s elapsed, ETA %s",
        st.completed, todo.size(), st.failed, remaining, busy_count(), fmt_duration(el).c_str(),
        st.completed ? fmt_duration(eta).c_str() : "?");
    if (opt.progress_tty) {
      *opt.progress << "\r" << b << "\033[K" << std::flush;
    } else {
      *opt.progress << b << "\n" << std::flush;
    }
  };

  const auto fill = [&] {
    for (auto& w : workers) {
      if (st.interrupted || next >= todo.size()) return;
      if (w.busy) continue;
      const PlannedRun& r = runs[todo[next++]];
      const fs::path rd = fs::absolute(fs::path(dir) / "runs" / r.id);
      std::string payload;
      for (const std::string& part :
           {rd.string(), r.scenario_json.dump(2) + "\n", (rd / "rig.out").string(), opt.rig})
        payload += part + '\0';
      for (const auto& a : r.rig_args) payload += a + '\0';
      WorkerRequest rq;
      rq.run = r.index;
      rq.fork_entry = entry ? 1 : 0;
      rq.bytes = static_cast<uint32_t>(payload.size());
      w.busy = true;
      w.run = rq.run;
      w.run_pid = 0;
      w.timed_out = false;
      w.started = Clock::now();
      if (!write_full(w.req, &rq, sizeof(rq)) || !write_full(w.req, payload.data(), payload.size()))
        throw std::runtime_error("a campaign worker is gone (" + std::string(strerror(errno)) +
                                 ")");
    }
  };

  // result.json of an ended run, and its judgement for the progress line.
  const auto book = [&](size_t ri, const WorkerReport& e, bool timed_out) {
    const PlannedRun& r = runs[ri];
    const fs::path rd = fs::path(dir) / "runs" / r.id;
    json res;
    res["exit_code"] = WIFEXITED(e.status) ? WEXITSTATUS(e.status) : -1;
    res["signal"] = WIFSIGNALED(e.status) ? WTERMSIG(e.status) : 0;
    res["wall_s"] = e.wall_s;
    res["max_rss_kb"] = static_cast<int64_t>(e.ru.ru_maxrss);
    res["user_s"] = static_cast<double>(e.ru.ru_utime.tv_sec) +
                    1e-6 * static_cast<double>(e.ru.ru_utime.tv_usec);
    res["sys_s"] = static_cast<double>(e.ru.ru_stime.tv_sec) +
                   1e-6 * static_cast<double>(e.ru.ru_stime.tv_usec);
    res["minor_faults"] = static_cast<int64_t>(e.ru.ru_minflt);
    res["major_faults"] = static_cast<int64_t>(e.ru.ru_majflt);
    res["log_ok"] = nullptr;
    json report;
    if (timed_out) {
      res["status"] = "timeout";
      res["timeout_s"] = opt.timeout_s;
    } else if (!read_json_file((rd / "report.json").string(), report)) {
      res["status"] = "error";
      std::string tail = read_text(rd / "rig.out");
      if (tail.size() > 600) tail = tail.substr(tail.size() - 600);
      res["error"] = tail;
    } else {
      res["status"] = "finished";
      if (opt.check_logs) {
        json check;
        if (read_json_file((rd / "check.json").string(), check) && check.contains("ok")) {
          res["log_ok"] = check["ok"];
        } else {
          // A report but no verdict: the check did not run to its end (the rig died in it);
          // no verdict on the log, the run is not done.
          res["status"] = "error";
          std::string tail = read_text(rd / "rig.out");
          if (tail.size() > 600) tail = tail.substr(tail.size() - 600);
          res["error"] =
              "the log check of `nmpcm-rig run --check-log` wrote no check.json: " + tail;
        }
      }
    }
    res["launch"] = entry ? "fork" : "exec";
    res["id"] = r.id;
    res["key"] = r.key;
    res["backend"] = opt.backend;
    res["host"] = hostname();
    write_file_atomic((rd / "result.json").string(), res.dump(2) + "\n");
    ++st.completed;
    if (opt.passed && !opt.passed(r, res, report)) ++st.failed;
  };

  // Kills the running runs (their process groups), lets the workers reap them, ends the workers.
  const auto stop_all = [&](bool kill_runs) {
    for (auto& w : workers) {
      if (!w.busy || !kill_runs) continue;
      WorkerReport rp;
      while (w.run_pid == 0 && read_full(w.rep, &rp, sizeof(rp))) {
        if (rp.kind == WorkerReport::kStarted) w.run_pid = static_cast<pid_t>(rp.pid);
        if (rp.kind != WorkerReport::kStarted) break;  // failed to start: nothing runs
      }
      if (w.run_pid > 0) kill_group(w.run_pid);
    }
    for (auto& w : workers) {
      if (kill_runs && w.busy && w.run_pid > 0) {
        // The worker reaps the killed run and reports it; the report is dropped (no result.json:
        // the run is not done).
        WorkerReport rp;
        while (read_full(w.rep, &rp, sizeof(rp)) && rp.kind != WorkerReport::kEnded) {
        }
      }
    }
    workers.clear();
    pool->stop();  // the workers end (a pool serves one campaign)
  };

  try {
    fill();
    if (opt.started) opt.started();
    while (busy_count() > 0) {
      print(false);
      // Sleep until a worker reports, a signal comes or the nearest timeout is due.
      double wait_s = 1.0;
      for (const auto& w : workers) {
        if (!w.busy || w.timed_out) continue;
        const double el = std::chrono::duration<double>(Clock::now() - w.started).count();
        wait_s = std::min(wait_s, opt.timeout_s - el);
      }
      wait_s = std::clamp(wait_s, 0.0, 1.0);
      std::vector<struct pollfd> fds;
      fds.push_back({sfd, POLLIN, 0});
      for (const auto& w : workers) fds.push_back({w.rep, POLLIN, 0});
      const int n = poll(fds.data(), fds.size(), static_cast<int>(std::ceil(wait_s * 1e3)));
      if (n < 0 && errno != EINTR)
        throw std::runtime_error("poll: " + std::string(strerror(errno)));
      if (n > 0 && (fds[0].revents & POLLIN)) {
        struct signalfd_siginfo si;
        if (read(sfd, &si, sizeof(si)) == static_cast<ssize_t>(sizeof(si))) {
          st.interrupted = true;
          st.signal = static_cast<int>(si.ssi_signo);
          stop_all(true);
          break;
        }
      }
      // Every report that came: the next runs are sent before the ended ones are booked, so no
      // worker waits for the bookkeeping.
      std::vector<std::pair<size_t, WorkerReport>> ended;
      std::vector<bool> timed_out;
      for (size_t i = 0; n > 0 && i < workers.size(); ++i) {
        if (!(fds[i + 1].revents & (POLLIN | POLLHUP | POLLERR))) continue;
        Worker& w = workers[i];
        WorkerReport rp;
        if (!read_full(w.rep, &rp, sizeof(rp)))
          throw std::runtime_error("a campaign worker ended unexpectedly");
        if (!w.busy || rp.run != w.run)
          throw std::runtime_error("a campaign worker reported a run it was not given");
        if (rp.kind == WorkerReport::kStarted) {
          // The timeout counts from the run's start as the worker times it (its wall_s).
          w.run_pid = static_cast<pid_t>(rp.pid);
          w.started = Clock::time_point(
              std::chrono::duration_cast<Clock::duration>(std::chrono::nanoseconds(rp.started_ns)));
          continue;
        }
        if (rp.kind == WorkerReport::kFailed) throw std::runtime_error(rp.error);
        ended.emplace_back(w.run, rp);
        timed_out.push_back(w.timed_out);
        w.busy = false;
        w.run_pid = 0;
      }
      fill();
      for (size_t k = 0; k < ended.size(); ++k) book(ended[k].first, ended[k].second, timed_out[k]);
      if (!ended.empty()) print(false);
      // Timeouts: kill the group; the run is failed as a hang.
      for (auto& w : workers) {
        if (!w.busy || w.timed_out || w.run_pid <= 0) continue;
        const double el = std::chrono::duration<double>(Clock::now() - w.started).count();
        if (el > opt.timeout_s) {
          w.timed_out = true;
          kill_group(w.run_pid);
        }
      }
    }
    stop_all(false);
  } catch (...) {
    stop_all(true);
    close(sfd);
    sigprocmask(SIG_SETMASK, &old_mask, nullptr);
    throw;
  }
  close(sfd);
  // A signal that came after the last run stays pending until unblocked: its default action
  // then ends the process as it would have without a campaign.
  sigprocmask(SIG_SETMASK, &old_mask, nullptr);
  st.remaining = todo.size() - st.completed;
  st.wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  if (opt.progress) {
    print(true);
    if (opt.progress_tty) *opt.progress << "\n";
  }
  return st;
}

}  // namespace nmpcm::campaign
