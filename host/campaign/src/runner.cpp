#include "nmpcm/campaign/runner.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/resource.h>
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
#include <iostream>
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
            const std::string& out_path, const sigset_t& old_mask, InProcessRig entry) {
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
  json rep, man;
  json& rep_out = report ? *report : rep;
  if (!read_json_file((rd / "report.json").string(), rep_out)) return no("no report.json");
  if (!read_json_file((rd / "manifest.json").string(), man)) return no("no manifest.json");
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

ExecStats execute_runs(const std::string& dir, const std::vector<PlannedRun>& runs,
                       const std::vector<size_t>& todo, const ExecOptions& opt) {
  ExecStats st;
  if (access(opt.rig.c_str(), X_OK) != 0)
    throw std::runtime_error("the rig '" + opt.rig + "' is not an executable");
  const int jobs = std::max(1, opt.jobs);
  const InProcessRig entry =
      opt.fork_runs && g_in_process_rig && is_self_exe(opt.rig) ? g_in_process_rig : nullptr;

  struct Slot {
    size_t run = 0;
    pid_t pid = 0;
    Clock::time_point started;
    bool timed_out = false;
  };
  // A child that ended, reaped but not yet booked (result.json, the judgement).
  struct Ended {
    size_t run = 0;
    int status = 0;
    struct rusage ru;
    double wall_s = 0;
    bool timed_out = false;
  };
  std::vector<Slot> active;
  std::vector<Ended> ended;

  // SIGCHLD, SIGINT and SIGTERM are taken synchronously (sigtimedwait) while the runs go.
  sigset_t mask, old_mask;
  sigemptyset(&mask);
  sigaddset(&mask, SIGCHLD);
  sigaddset(&mask, SIGINT);
  sigaddset(&mask, SIGTERM);
  sigprocmask(SIG_BLOCK, &mask, &old_mask);

  const auto t0 = Clock::now();
  size_t next = 0;
  double last_print = -1e9;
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
        st.completed, todo.size(), st.failed, remaining, active.size(), fmt_duration(el).c_str(),
        st.completed ? fmt_duration(eta).c_str() : "?");
    if (opt.progress_tty) {
      *opt.progress << "\r" << b << "\033[K" << std::flush;
    } else {
      *opt.progress << b << "\n" << std::flush;
    }
  };

  const auto start_run = [&](size_t ri) {
    const PlannedRun& r = runs[ri];
    const fs::path rd = fs::path(dir) / "runs" / r.id;
    fs::remove_all(rd);  // nothing of an earlier, other or unfinished attempt survives
    fs::create_directories(rd);
    write_file_atomic((rd / "scenario.json").string(), r.scenario_json.dump(2) + "\n");
    std::vector<std::string> argv{opt.rig};
    argv.insert(argv.end(), r.rig_args.begin(), r.rig_args.end());
    Slot s;
    s.run = ri;
    s.started = Clock::now();
    s.pid = spawn(dir, argv, fs::absolute(rd / "rig.out").string(), old_mask, entry);
    active.push_back(s);
  };
  const auto fill = [&] {
    while (!st.interrupted && next < todo.size() && static_cast<int>(active.size()) < jobs)
      start_run(todo[next++]);
  };

  // result.json of an ended run, and its judgement for the progress line.
  const auto book = [&](const Ended& e) {
    const PlannedRun& r = runs[e.run];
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
    if (e.timed_out) {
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

  const auto kill_all = [&] {
    for (auto& s : active) kill_group(s.pid);
    for (auto& s : active) waitpid(s.pid, nullptr, 0);
    active.clear();
  };

  try {
    fill();
    while (!active.empty()) {
      print(false);
      // Sleep until a child ends, a signal comes or the nearest timeout is due.
      double wait_s = 1.0;
      for (const auto& s : active) {
        if (s.timed_out) continue;
        const double el = std::chrono::duration<double>(Clock::now() - s.started).count();
        wait_s = std::min(wait_s, opt.timeout_s - el);
      }
      wait_s = std::clamp(wait_s, 0.0, 1.0);
      struct timespec ts {
        static_cast<time_t>(wait_s), static_cast<long>((wait_s - std::floor(wait_s)) * 1e9)
      };
      siginfo_t info;
      const int sig = sigtimedwait(&mask, &info, &ts);
      if (sig == SIGINT || sig == SIGTERM) {
        st.interrupted = true;
        st.signal = sig;
        kill_all();
        break;
      }
      // Reap every child that ended (signals coalesce: poll each of ours; a wait for any child,
      // -1, could reap a process of the program that called us, e.g. a test's daemons).
      for (size_t i = 0; i < active.size();) {
        Ended e;
        std::memset(&e.ru, 0, sizeof(e.ru));
        const pid_t p = wait4(active[i].pid, &e.status, WNOHANG, &e.ru);
        if (p != active[i].pid) {
          ++i;
          continue;
        }
        kill(-p, SIGKILL);  // anything the child left in its group (a pty firmware, QEMU)
        e.run = active[i].run;
        e.wall_s = std::chrono::duration<double>(Clock::now() - active[i].started).count();
        e.timed_out = active[i].timed_out;
        ended.push_back(e);
        active.erase(active.begin() + static_cast<long>(i));
      }
      // The next runs start before the ended ones are booked, so no slot waits for the bookkeeping.
      fill();
      for (const auto& e : ended) book(e);
      if (!ended.empty()) print(false);
      ended.clear();
      // Timeouts: kill the group; the run is failed as a hang.
      for (auto& s : active) {
        const double el = std::chrono::duration<double>(Clock::now() - s.started).count();
        if (!s.timed_out && el > opt.timeout_s) {
          s.timed_out = true;
          kill_group(s.pid);
        }
      }
    }
  } catch (...) {
    kill_all();
    sigprocmask(SIG_SETMASK, &old_mask, nullptr);
    throw;
  }
  // Discard pending SIGCHLDs before unblocking (their default action is to ignore them anyway).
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
