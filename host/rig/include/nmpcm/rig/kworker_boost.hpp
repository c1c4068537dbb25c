// Raising the kernel's unbound workqueue workers for a real-time run (docs/link.md,
// "The pty's kernel worker"). Bytes written to a pty reach the other end through
// flush_to_ldisc, queued on the unbound workqueue (events_unbound) and run by a
// `kworker/u<pool>:<n>` thread of normal priority: on a loaded machine every pty hop
// waits behind the compilers for it. With CAP_SYS_NICE those threads can be made
// SCHED_FIFO (as `chrt -f -p PRIO TID` does) for the run's duration; KworkerBoost does
// that, re-scans /proc for workers the pool creates meanwhile, and puts every thread
// it raised back to its original policy at the end (also on a fatal signal or the
// second Ctrl-C, as far as a signal handler can).
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "nmpcm/rig/session_options.hpp"

namespace nmpcm::rig {

// One thread as /proc/TID/stat describes it.
struct ProcThread {
  int tid = 0;
  std::string comm;                   // e.g. "kworker/u8:3-events_unbound"
  int ppid = 0;                       // 2 (kthreadd) for a kernel thread
  unsigned long long start_time = 0;  // clock ticks after boot: tells a reused tid apart
  int policy = 0;                     // SCHED_OTHER 0, SCHED_FIFO 1, ...
  int rt_priority = 0;
  int nice = 0;
};

// Parses one /proc/TID/stat line (the comm may hold spaces and parentheses); false if
// it is malformed.
bool parse_proc_stat(const std::string& line, ProcThread* out);

// Reads proc_root/TID/stat; false if the thread is gone or the file malformed.
bool read_proc_thread(const std::string& proc_root, int tid, ProcThread* out);

// True for a worker of an unbound workqueue pool: a kernel thread (ppid 2) named
// kworker/u*.
bool is_unbound_kworker(const ProcThread& t);

// The unbound workqueue workers under proc_root (every numeric entry's stat), by tid.
std::vector<ProcThread> scan_unbound_kworkers(const std::string& proc_root);

// Whether this process has CAP_SYS_NICE in its effective set (proc_root/self/status).
bool has_cap_sys_nice(const std::string& proc_root = "/proc");

// --boost-kworkers (BoostMode, session_options.hpp): auto is on in real-time mode over
// the pty when permitted (CAP_SYS_NICE) and the rig may run on >= kBoostMinCpus CPUs.
inline constexpr int kBoostMinCpus = 2;
struct BoostDecision {
  BoostMode requested = BoostMode::kAuto;
  bool on = false;
  std::string why;
  // The manifest's rt.kworker_boost: {requested, on, why}.
  nlohmann::json to_json() const;
};
BoostDecision resolve_boost_mode(BoostMode requested, bool realtime, const std::string& mcu,
                                 int cpus, bool cap_sys_nice);

// The workers' SCHED_FIFO priority: one above the rig's (RealtimeGuard,
// kRigFifoPriority, 40), so above nmpcm-mcu-host's (39), the keepers (SCHED_IDLE) and
// every normal thread. A woken worker then preempts whatever runs on the CPU it is
// placed on, the two busy-pollers included, and never waits behind another worker's
// long work item (writeback, at the same priority) while the other CPU runs the rig or
// the MCU: docs/link.md has the measurements against the rig's own priority.
int kworker_boost_priority();

// How often a session re-scans /proc for workers the pool created during the run.
inline constexpr std::chrono::milliseconds kKworkerRescanPeriod{250};

class KworkerBoost {
 public:
  // set_scheduler(tid, policy, priority): 0 or an errno (the real one calls
  // sched_setscheduler); tests pass a fake with a fake proc_root.
  using SetScheduler = std::function<int(int tid, int policy, int priority)>;
  static int system_set_scheduler(int tid, int policy, int priority);

  explicit KworkerBoost(std::string proc_root = "/proc",
                        SetScheduler set_scheduler = &KworkerBoost::system_set_scheduler);
  ~KworkerBoost();
  KworkerBoost(const KworkerBoost&) = delete;
  KworkerBoost& operator=(const KworkerBoost&) = delete;

  // Raises every SCHED_OTHER unbound worker to SCHED_FIFO `priority`; returns how many
  // were raised by this call. Workers already raised are left alone; one found at
  // another policy (an administrator's choice) is never touched.
  int boost(int priority);
  // A later scan: raises the workers created since, forgets those that are gone.
  int rescan();
  // Runs rescan() every `every` on a normal-priority thread (create it before the
  // caller becomes SCHED_FIFO) until restore().
  void start_rescans(std::chrono::milliseconds every);
  // Stops the rescans and puts every raised thread that is still the same thread
  // (same start time) and still at the boost back to its original policy and priority
  // (the nice value is kept by the kernel). Returns how many were restored. Idempotent.
  int restore();

  // report.json realtime.kworker_boost: {priority, boosted (threads raised over the
  // run), max_at_once, refused, refused_errors {strerror: n}, skipped (not SCHED_OTHER),
  // gone (exited, or the tid reused, before the end), restored, changed (someone else
  // changed it: left alone), restore_failed, scans, rescan_ms, threads [{tid, comm}]}.
  nlohmann::json to_json() const;

 private:
  struct Raised {
    ProcThread original;
    bool live = true;  // still to be restored
  };
  int scan_locked();
  void rescan_loop(std::chrono::milliseconds every);

  std::string proc_root_;
  SetScheduler set_;
  bool system_ = false;  // the real /proc: registered for the emergency restore
  int priority_ = 0;
  mutable std::mutex mu_;
  std::map<int, Raised> raised_;  // by tid
  std::map<std::string, int> refused_;
  std::vector<std::pair<int, std::string>> threads_;  // every thread raised (tid, comm)
  int boosted_ = 0, max_at_once_ = 0, refused_count_ = 0, skipped_ = 0, gone_ = 0;
  int restored_ = 0, changed_ = 0, restore_failed_ = 0, scans_ = 0;
  std::chrono::milliseconds every_{0};
  bool restored_once_ = false;
  std::thread rescanner_;
  std::condition_variable cv_;
  bool stop_ = false;
};

// The emergency restore (async-signal-safe: only sched_setscheduler on a fixed table):
// every thread the live KworkerBoost on /proc has raised back to its original policy.
// Installed for SIGSEGV, SIGBUS, SIGILL, SIGFPE and SIGABRT while a boost is live and
// run on the second SIGINT / SIGTERM (interrupt.hpp).
void kworker_boost_emergency_restore();

}  // namespace nmpcm::rig
