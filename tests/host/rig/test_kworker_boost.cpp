// --boost-kworkers' /proc scan and restore (kworker_boost.hpp) against a fake /proc tree
// whose stat files a fake sched_setscheduler rewrites, and the auto rule.
#include <gtest/gtest.h>
#include <sched.h>

#include <cerrno>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "nmpcm/rig/kworker_boost.hpp"
#include "nmpcm/rig/realtime.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;
namespace fs = std::filesystem;

namespace {

// A /proc tree of stat files: fields 3..52 as the kernel writes them, with the ones the
// scan reads (ppid 4, nice 19, starttime 22, rt_priority 40, policy 41) set. Thread-safe
// (the boost's rescan thread calls the setter).
class FakeProc {
 public:
  explicit FakeProc(std::string root) : root_(std::move(root)) {}
  const std::string& root() const { return root_; }

  void add(int tid, const std::string& comm, int ppid, unsigned long long start, int policy = 0,
           int rt_priority = 0, int nice = 0) {
    std::lock_guard<std::recursive_mutex> lock(mu_);
    threads_[tid] = {comm, ppid, start, policy, rt_priority, nice};
    write(tid);
  }
  void remove(int tid) {
    std::lock_guard<std::recursive_mutex> lock(mu_);
    threads_.erase(tid);
    fs::remove_all(root_ + "/" + std::to_string(tid));
  }
  void set(int tid, int policy, int rt_priority) {
    std::lock_guard<std::recursive_mutex> lock(mu_);
    threads_.at(tid).policy = policy;
    threads_.at(tid).rt_priority = rt_priority;
    write(tid);
  }
  int policy(int tid) const {
    std::lock_guard<std::recursive_mutex> lock(mu_);
    return threads_.at(tid).policy;
  }
  int rt_priority(int tid) const {
    std::lock_guard<std::recursive_mutex> lock(mu_);
    return threads_.at(tid).rt_priority;
  }

  // The fake sched_setscheduler: EPERM for the tids in `refuse`, ESRCH for unknown ones.
  KworkerBoost::SetScheduler setter() {
    return [this](int tid, int policy, int priority) {
      std::lock_guard<std::recursive_mutex> lock(mu_);
      calls.push_back({tid, policy, priority});
      if (refuse.count(tid)) return EPERM;
      if (!threads_.count(tid)) return ESRCH;
      set(tid, policy, priority);
      return 0;
    };
  }
  struct Call {
    int tid, policy, priority;
  };
  std::vector<Call> calls;
  std::set<int> refuse;

 private:
  struct T {
    std::string comm;
    int ppid;
    unsigned long long start;
    int policy, rt_priority, nice;
  };
  void write(int tid) {
    const T& t = threads_.at(tid);
    fs::create_directories(root_ + "/" + std::to_string(tid));
    std::ofstream f(root_ + "/" + std::to_string(tid) + "/stat");
    f << tid << " (" << t.comm << ") I";
    for (int field = 4; field <= 52; ++field) {
      long long v = 0;
      if (field == 4) v = t.ppid;
      if (field == 5) v = -1;
      if (field == 19) v = t.nice;
      if (field == 20) v = 1;
      if (field == 22) v = static_cast<long long>(t.start);
      if (field == 40) v = t.rt_priority;
      if (field == 41) v = t.policy;
      f << ' ' << v;
    }
    f << '\n';
  }
  std::string root_;
  mutable std::recursive_mutex mu_;
  std::map<int, T> threads_;
};

int calls_for(const FakeProc& p, int tid) {
  int n = 0;
  for (const auto& c : p.calls) n += c.tid == tid;
  return n;
}

}  // namespace

TEST(ProcStat, ParsesACommWithSpacesAndParentheses) {
  ProcThread t;
  ASSERT_TRUE(parse_proc_stat(
      "4172 (kworker/u8:0-ext4 (x) y) I 2 0 0 0 -1 69238880 0 0 0 0 0 153 0 0 20 -20 1 0 "
      "8812345 0 0 18446744073709551615 0 0 0 0 0 0 0 2147483647 0 0 0 0 17 1 7 1 0 0 0 0 0 0 "
      "0 0 0 0 0",
      &t));
  EXPECT_EQ(t.tid, 4172);
  EXPECT_EQ(t.comm, "kworker/u8:0-ext4 (x) y");
  EXPECT_EQ(t.ppid, 2);
  EXPECT_EQ(t.nice, -20);
  EXPECT_EQ(t.start_time, 8812345ull);
  EXPECT_EQ(t.rt_priority, 7);
  EXPECT_EQ(t.policy, 1);
  EXPECT_TRUE(is_unbound_kworker(t));
  EXPECT_FALSE(parse_proc_stat("12 (short) S 1 2 3", &t));
  EXPECT_FALSE(parse_proc_stat("no pid here", &t));
}

TEST(KworkerBoost, RaisesOnlyUnboundWorkersAndRestoresThoseStillItsOwn) {
  FakeProc p(scratch_dir("proc"));
  p.add(10, "kworker/u8:0-events_unbound", 2, 100);
  p.add(11, "kworker/0:1-events", 2, 101);                 // per-CPU pool: not the pty's
  p.add(12, "kworker/u9:0", 2, 102, SCHED_OTHER, 0, -20);  // the highpri unbound pool
  p.add(13, "kworker/u-not-a-kthread", 500, 103);          // a user process of that name
  p.add(14, "kworker/u8:1", 2, 104, SCHED_FIFO, 50);       // an administrator's choice
  p.add(15, "kworker/u8:2", 2, 105);                       // refused (EPERM)
  p.add(17, "kworker/u8:4", 2, 107);
  p.add(1234, "cc1plus", 1200, 900);
  p.refuse.insert(15);
  std::filesystem::create_directories(p.root() + "/self");  // not a tid: ignored

  KworkerBoost b(p.root(), p.setter());
  EXPECT_EQ(b.boost(40), 3);  // 10, 12, 17
  for (int tid : {10, 12, 17}) {
    EXPECT_EQ(p.policy(tid), SCHED_FIFO) << tid;
    EXPECT_EQ(p.rt_priority(tid), 40) << tid;
  }
  EXPECT_EQ(p.policy(11), SCHED_OTHER);
  EXPECT_EQ(p.policy(13), SCHED_OTHER);
  EXPECT_EQ(p.rt_priority(14), 50);
  EXPECT_EQ(calls_for(p, 14), 0);

  // The pool creates a worker; another exits; a tid is reused by a new worker (another
  // start time); someone re-prioritises one of ours.
  p.add(16, "kworker/u8:3", 2, 106);
  EXPECT_EQ(b.rescan(), 1);
  EXPECT_EQ(p.policy(16), SCHED_FIFO);
  EXPECT_EQ(calls_for(p, 15), 1) << "a refused worker is not asked again";
  p.remove(10);
  p.remove(12);
  p.add(12, "kworker/u9:0", 2, 999, SCHED_OTHER, 0, -20);
  p.set(16, SCHED_FIFO, 60);

  p.calls.clear();
  EXPECT_EQ(b.restore(), 1);  // only 17 is still ours
  EXPECT_EQ(p.policy(17), SCHED_OTHER);
  EXPECT_EQ(p.rt_priority(17), 0);
  EXPECT_EQ(calls_for(p, 12), 0) << "the reused tid is another thread";
  EXPECT_EQ(calls_for(p, 16), 0) << "changed by someone else: theirs";
  EXPECT_EQ(p.rt_priority(16), 60);
  EXPECT_EQ(p.calls.size(), 1u);
  EXPECT_EQ(b.restore(), 0);  // idempotent
  EXPECT_EQ(p.calls.size(), 1u);

  const nlohmann::json j = b.to_json();
  EXPECT_EQ(j["priority"], 40);
  EXPECT_EQ(j["boosted"], 4);  // 10, 12, 17, then 16
  EXPECT_EQ(j["max_at_once"], 4);
  EXPECT_EQ(j["refused"], 1);
  EXPECT_EQ(j["refused_errors"]["Operation not permitted"], 1);
  EXPECT_EQ(j["skipped"], 1);  // 14
  EXPECT_EQ(j["restored"], 1);
  EXPECT_EQ(j["gone"], 2);  // 10 exited, 12 reused
  EXPECT_EQ(j["changed"], 1);
  EXPECT_EQ(j["restore_failed"], 0);
  EXPECT_EQ(j["scans"], 2);
  ASSERT_EQ(j["threads"].size(), 4u);
  EXPECT_EQ(j["threads"][0]["comm"], "kworker/u8:0-events_unbound");
}

TEST(KworkerBoost, RescanThreadRaisesAWorkerCreatedDuringTheRun) {
  FakeProc p(scratch_dir("proc"));
  p.add(20, "kworker/u8:0", 2, 1);
  KworkerBoost b(p.root(), p.setter());
  EXPECT_EQ(b.boost(40), 1);
  b.start_rescans(std::chrono::milliseconds(5));
  // The fake's files are rewritten only from the rescan thread from here on.
  p.add(21, "kworker/u8:1", 2, 2);
  bool raised = false;
  for (int i = 0; i < 400 && !raised; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    raised = b.to_json()["boosted"] == 2;
  }
  ASSERT_TRUE(raised) << "the new worker was not raised within 2 s";
  EXPECT_EQ(b.restore(), 2);
  EXPECT_EQ(p.policy(20), SCHED_OTHER);
  EXPECT_EQ(p.policy(21), SCHED_OTHER);
  EXPECT_GE(b.to_json()["scans"].get<int>(), 2);
  EXPECT_EQ(b.to_json()["rescan_ms"], 5);
}

TEST(BoostDecision, AutoNeedsRealtimeAPtyTheCapabilityAndTwoCpus) {
  EXPECT_TRUE(resolve_boost_mode(BoostMode::kAuto, true, "pty", 2, true).on);
  EXPECT_FALSE(resolve_boost_mode(BoostMode::kAuto, false, "pty", 2, true).on);
  EXPECT_FALSE(resolve_boost_mode(BoostMode::kAuto, true, "emulated", 2, true).on);
  EXPECT_FALSE(resolve_boost_mode(BoostMode::kAuto, true, "serial:/dev/ttyACM0", 4, true).on);
  const BoostDecision no_cap = resolve_boost_mode(BoostMode::kAuto, true, "pty", 2, false);
  EXPECT_FALSE(no_cap.on);
  EXPECT_NE(no_cap.why.find("CAP_SYS_NICE"), std::string::npos) << no_cap.why;
  EXPECT_FALSE(resolve_boost_mode(BoostMode::kAuto, true, "pty", 1, true).on);
  EXPECT_TRUE(resolve_boost_mode(BoostMode::kOn, true, "qemu", 1, false).on);
  EXPECT_FALSE(resolve_boost_mode(BoostMode::kOn, false, "pty", 2, true).on);  // lockstep
  EXPECT_FALSE(resolve_boost_mode(BoostMode::kOff, true, "pty", 2, true).on);
  EXPECT_EQ(parse_boost_mode("on"), BoostMode::kOn);
  EXPECT_THROW(parse_boost_mode("yes"), SessionError);
  EXPECT_EQ(kworker_boost_priority(), kRigFifoPriority + 1);  // one above the rig's
}
