#include "nmpcm/rig/kworker_boost.hpp"

#include <dirent.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

#include "nmpcm/rig/realtime.hpp"

namespace nmpcm::rig {

// ---------------------------------------------------------------- /proc

bool parse_proc_stat(const std::string& line, ProcThread* out) {
  const size_t open = line.find('(');
  const size_t close = line.rfind(')');
  if (open == std::string::npos || close == std::string::npos || close < open) return false;
  ProcThread t;
  char* end = nullptr;
  const long tid = std::strtol(line.c_str(), &end, 10);
  if (end == line.c_str() || tid <= 0) return false;
  t.tid = static_cast<int>(tid);
  t.comm = line.substr(open + 1, close - open - 1);
  // Fields after the comm, from 3 (state) on: ppid is field 4, nice 19, starttime 22,
  // rt_priority 40, policy 41 (proc(5)).
  std::istringstream rest(line.substr(close + 1));
  std::vector<std::string> f;
  for (std::string w; rest >> w;) f.push_back(w);
  if (f.size() < 39) return false;
  const auto field = [&f](int n) { return f[static_cast<size_t>(n - 3)]; };
  try {
    t.ppid = std::stoi(field(4));
    t.nice = std::stoi(field(19));
    t.start_time = std::stoull(field(22));
    t.rt_priority = std::stoi(field(40));
    t.policy = std::stoi(field(41));
  } catch (const std::exception&) {
    return false;
  }
  *out = t;
  return true;
}

bool read_proc_thread(const std::string& proc_root, int tid, ProcThread* out) {
  std::ifstream f(proc_root + "/" + std::to_string(tid) + "/stat");
  std::string line;
  if (!f || !std::getline(f, line)) return false;
  return parse_proc_stat(line, out) && out->tid == tid;
}

bool is_unbound_kworker(const ProcThread& t) {
  return t.ppid == 2 && t.comm.rfind("kworker/u", 0) == 0;
}

std::vector<ProcThread> scan_unbound_kworkers(const std::string& proc_root) {
  std::vector<ProcThread> out;
  DIR* d = ::opendir(proc_root.c_str());
  if (!d) return out;
  while (dirent* e = ::readdir(d)) {
    char* end = nullptr;
    const long tid = std::strtol(e->d_name, &end, 10);
    if (*e->d_name == '\0' || *end != '\0' || tid <= 0) continue;
    ProcThread t;
    if (read_proc_thread(proc_root, static_cast<int>(tid), &t) && is_unbound_kworker(t))
      out.push_back(t);
  }
  ::closedir(d);
  std::sort(out.begin(), out.end(),
            [](const ProcThread& a, const ProcThread& b) { return a.tid < b.tid; });
  return out;
}

bool has_cap_sys_nice(const std::string& proc_root) {
  std::ifstream f(proc_root + "/self/status");
  for (std::string line; std::getline(f, line);) {
    if (line.rfind("CapEff:", 0) != 0) continue;
    const unsigned long long caps = std::strtoull(line.c_str() + 7, nullptr, 16);
    constexpr int kCapSysNice = 23;  // linux/capability.h
    return (caps >> kCapSysNice) & 1ull;
  }
  return false;
}

// ---------------------------------------------------------------- the decision

BoostMode parse_boost_mode(const std::string& text) {
  if (text == "auto") return BoostMode::kAuto;
  if (text == "on") return BoostMode::kOn;
  if (text == "off") return BoostMode::kOff;
  throw SessionError("--boost-kworkers '" + text + "': expected auto, on or off");
}

const char* to_string(BoostMode mode) {
  switch (mode) {
    case BoostMode::kOn:
      return "on";
    case BoostMode::kOff:
      return "off";
    case BoostMode::kAuto:
      break;
  }
  return "auto";
}

BoostDecision resolve_boost_mode(BoostMode requested, bool realtime, const std::string& mcu,
                                 int cpus, bool cap_sys_nice) {
  BoostDecision d;
  d.requested = requested;
  if (!realtime) {
    d.why = "lockstep: nothing waits on the workers' latency";
  } else if (requested == BoostMode::kOff) {
    d.why = "off: as asked";
  } else if (requested == BoostMode::kOn) {
    d.on = true;
    d.why = "on: as asked";
  } else if (mcu != "pty") {
    d.why = "auto: the link (" + mcu + ") is not a pty";
  } else if (!cap_sys_nice) {
    d.why = "auto: no CAP_SYS_NICE (run as root or `setcap cap_sys_nice+ep`)";
  } else if (cpus < kBoostMinCpus) {
    d.why = "auto: " + std::to_string(cpus) + " CPU allowed (< " + std::to_string(kBoostMinCpus) +
            "): a real-time worker would take the rig's only CPU";
  } else {
    d.on = true;
    d.why = "auto: realtime over pty, CAP_SYS_NICE, " + std::to_string(cpus) + " CPUs";
  }
  return d;
}

nlohmann::json BoostDecision::to_json() const {
  return {{"requested", to_string(requested)}, {"on", on}, {"why", why}};
}

int kworker_boost_priority() {
  return std::min(kRigFifoPriority + 1, ::sched_get_priority_max(SCHED_FIFO));
}

// ---------------------------------------------------------------- emergency table

namespace {

// The threads the live /proc boost has raised, for a signal handler: tid 0 = free.
constexpr int kEmergencySlots = 512;
std::atomic<int> g_tid[kEmergencySlots];
std::atomic<int> g_policy[kEmergencySlots];
std::atomic<int> g_priority[kEmergencySlots];
std::atomic<bool> g_handlers{false};
constexpr int kFatalSignals[] = {SIGSEGV, SIGBUS, SIGILL, SIGFPE, SIGABRT};
struct sigaction g_old_actions[sizeof(kFatalSignals) / sizeof(kFatalSignals[0])];

void emergency_add(int tid, int policy, int priority) {
  // One writer (under the boost's mutex); a handler reads only slots with a tid.
  for (int i = 0; i < kEmergencySlots; ++i) {
    if (g_tid[i].load() != 0) continue;
    g_policy[i].store(policy);
    g_priority[i].store(priority);
    g_tid[i].store(tid);
    return;
  }
}

// False when the tid was not in the table (the emergency restore has taken it).
bool emergency_remove(int tid) {
  for (int i = 0; i < kEmergencySlots; ++i) {
    int t = tid;
    if (g_tid[i].compare_exchange_strong(t, 0)) return true;
  }
  return false;
}

extern "C" void on_fatal_signal(int sig) {
  kworker_boost_emergency_restore();
  for (size_t i = 0; i < sizeof(kFatalSignals) / sizeof(kFatalSignals[0]); ++i) {
    if (kFatalSignals[i] == sig) ::sigaction(sig, &g_old_actions[i], nullptr);
  }
  ::raise(sig);  // delivered on return, with the previous action
}

void install_fatal_handlers() {
  if (g_handlers.exchange(true)) return;
  struct sigaction sa {};
  sa.sa_handler = on_fatal_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESETHAND;
  for (size_t i = 0; i < sizeof(kFatalSignals) / sizeof(kFatalSignals[0]); ++i)
    ::sigaction(kFatalSignals[i], &sa, &g_old_actions[i]);
}

void remove_fatal_handlers() {
  if (!g_handlers.exchange(false)) return;
  for (size_t i = 0; i < sizeof(kFatalSignals) / sizeof(kFatalSignals[0]); ++i)
    ::sigaction(kFatalSignals[i], &g_old_actions[i], nullptr);
}

}  // namespace

void kworker_boost_emergency_restore() {
  for (int i = 0; i < kEmergencySlots; ++i) {
    const int tid = g_tid[i].exchange(0);
    if (tid == 0) continue;
    sched_param p{};
    p.sched_priority = g_priority[i].load();
    ::sched_setscheduler(tid, g_policy[i].load(), &p);
  }
}

// ---------------------------------------------------------------- KworkerBoost

int KworkerBoost::system_set_scheduler(int tid, int policy, int priority) {
  sched_param p{};
  p.sched_priority = priority;
  return ::sched_setscheduler(tid, policy, &p) == 0 ? 0 : errno;
}

KworkerBoost::KworkerBoost(std::string proc_root, SetScheduler set_scheduler)
    : proc_root_(std::move(proc_root)), set_(std::move(set_scheduler)) {
  system_ = proc_root_ == "/proc";
}

KworkerBoost::~KworkerBoost() {
  restore();
}

int KworkerBoost::boost(int priority) {
  std::lock_guard<std::mutex> lock(mu_);
  priority_ = priority;
  if (system_) install_fatal_handlers();
  return scan_locked();
}

int KworkerBoost::rescan() {
  std::lock_guard<std::mutex> lock(mu_);
  if (restored_once_ || priority_ <= 0) return 0;
  return scan_locked();
}

int KworkerBoost::scan_locked() {
  ++scans_;
  const std::vector<ProcThread> now = scan_unbound_kworkers(proc_root_);
  // Forget the workers that exited (or whose tid now names another thread).
  for (auto& [tid, r] : raised_) {
    if (!r.live) continue;
    const auto it = std::find_if(now.begin(), now.end(),
                                 [tid = tid](const ProcThread& t) { return t.tid == tid; });
    if (it == now.end() || it->start_time != r.original.start_time) {
      r.live = false;
      ++gone_;
      if (system_) emergency_remove(tid);
    }
  }
  int raised = 0;
  for (const ProcThread& t : now) {
    // Seen before (raised, refused or skipped): the same thread while its start time is.
    const auto it = raised_.find(t.tid);
    if (it != raised_.end() && it->second.original.start_time == t.start_time) continue;
    if (t.policy != SCHED_OTHER) {
      // Already real-time (another tool, an administrator): not ours to change or restore.
      ++skipped_;
      raised_[t.tid] = Raised{t, false};
      continue;
    }
    const int err = set_(t.tid, SCHED_FIFO, priority_);
    if (err != 0) {
      ++refused_count_;
      ++refused_[std::strerror(err)];
      raised_[t.tid] = Raised{t, false};
      continue;
    }
    raised_[t.tid] = Raised{t, true};
    if (system_) emergency_add(t.tid, t.policy, t.rt_priority);
    threads_.emplace_back(t.tid, t.comm);
    ++boosted_;
    ++raised;
  }
  const int live = static_cast<int>(
      std::count_if(raised_.begin(), raised_.end(), [](const auto& e) { return e.second.live; }));
  max_at_once_ = std::max(max_at_once_, live);
  return raised;
}

void KworkerBoost::start_rescans(std::chrono::milliseconds every) {
  std::lock_guard<std::mutex> lock(mu_);
  if (rescanner_.joinable() || restored_once_) return;
  every_ = every;
  stop_ = false;
  rescanner_ = std::thread([this, every] { rescan_loop(every); });
}

void KworkerBoost::rescan_loop(std::chrono::milliseconds every) {
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_) {
    if (cv_.wait_for(lock, every, [this] { return stop_; })) break;
    scan_locked();
  }
}

int KworkerBoost::restore() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (rescanner_.joinable()) rescanner_.join();
  std::lock_guard<std::mutex> lock(mu_);
  if (restored_once_) return 0;
  restored_once_ = true;
  int n = 0;
  for (auto& [tid, r] : raised_) {
    if (!r.live) continue;
    r.live = false;
    const bool in_table = !system_ || emergency_remove(tid);
    ProcThread now;
    if (!read_proc_thread(proc_root_, tid, &now) || now.start_time != r.original.start_time) {
      ++gone_;
      continue;
    }
    if (!in_table && now.policy == r.original.policy) {
      ++restored_;  // by the emergency restore (the second Ctrl-C)
      continue;
    }
    if (now.policy != SCHED_FIFO || now.rt_priority != priority_) {
      ++changed_;  // someone else set it since: theirs now
      continue;
    }
    if (set_(tid, r.original.policy, r.original.rt_priority) == 0) {
      ++restored_;
      ++n;
    } else {
      ++restore_failed_;
    }
  }
  if (system_) remove_fatal_handlers();
  return n;
}

nlohmann::json KworkerBoost::to_json() const {
  std::lock_guard<std::mutex> lock(mu_);
  nlohmann::json threads = nlohmann::json::array();
  for (const auto& [tid, comm] : threads_) threads.push_back({{"tid", tid}, {"comm", comm}});
  return {{"priority", priority_},
          {"policy", "SCHED_FIFO"},
          {"boosted", boosted_},
          {"max_at_once", max_at_once_},
          {"refused", refused_count_},
          {"refused_errors", refused_},
          {"skipped", skipped_},
          {"gone", gone_},
          {"restored", restored_},
          {"changed", changed_},
          {"restore_failed", restore_failed_},
          {"scans", scans_},
          {"rescan_ms", every_.count()},
          {"threads", threads}};
}

}  // namespace nmpcm::rig
