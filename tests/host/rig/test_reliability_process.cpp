// nmpcm-rig as a child process: SIGINT ends a long run cleanly (exit 130, a
// complete log, report.json "interrupted": true); after SIGKILL the log is
// readable up to its last flush (both signals sent once the log holds some
// events, not after a fixed wall time) and `check --truncate` repairs the tail; `check`
// finds the first bad byte offset of a log cut in the middle of an event.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "nmpcm/rig/log_check.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/session.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;

namespace {

// Starts nmpcm-rig with args; stdout/stderr to files in dir. Returns the pid.
pid_t spawn_rig(const std::vector<std::string>& args, const std::string& dir) {
  const pid_t pid = fork();
  if (pid == 0) {
    std::vector<char*> argv;
    std::string exe = NMPCM_RIG_EXE;
    argv.push_back(exe.data());
    std::vector<std::string> copy = args;
    for (auto& a : copy) argv.push_back(a.data());
    argv.push_back(nullptr);
    const std::string o = dir + "/stdout.txt", e = dir + "/stderr.txt";
    if (!freopen(o.c_str(), "w", stdout) || !freopen(e.c_str(), "w", stderr)) _exit(126);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

// A long paper-step run (10 simulated minutes: many seconds of wall time).
std::vector<std::string> long_run(const std::string& out) {
  return {"run", "--scenario", "paper-step", "--duration", "600", "--virtual-cycles",
          "-q",  "--out",      out};
}

int wait_status(pid_t pid) {
  int status = 0;
  EXPECT_EQ(waitpid(pid, &status, 0), pid);
  return status;
}

// Waits until the log at path holds at least min_events good events on disk (the
// recorder flushes every 256 events and every 100 ms), at most 60 s; returns how
// many it saw (0: never got there). Signals sent after this do not depend on how
// fast this host runs the session.
int64_t wait_for_events(const std::string& path, int64_t min_events) {
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < give_up) {
    if (std::filesystem::exists(path)) {
      const int64_t n = check_log_file(path, false).events;
      if (n >= min_events) return n;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ADD_FAILURE() << path << ": fewer than " << min_events << " events after 60 s";
  return 0;
}

int run_check(const std::string& log, bool truncate, std::string* out_text) {
  const std::string dir = std::filesystem::path(log).parent_path().string();
  std::vector<std::string> args = {"check", log};
  if (truncate) args.push_back("--truncate");
  const int st = wait_status(spawn_rig(args, dir));
  std::ifstream f(dir + "/stdout.txt");
  *out_text = std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

}  // namespace

TEST(RigProcess, SigintEndsTheRunWithACompleteLogAndAnInterruptedReport) {
  const std::string dir = scratch_dir("sigint");
  const std::string out = dir + "/run";
  const pid_t pid = spawn_rig(long_run(out), dir);
  wait_for_events(out + "/run.lcm", 200);  // some 30 ticks recorded
  ASSERT_EQ(kill(pid, SIGINT), 0);
  const int st = wait_status(pid);
  ASSERT_TRUE(WIFEXITED(st)) << "killed by signal " << (WIFSIGNALED(st) ? WTERMSIG(st) : 0);
  EXPECT_EQ(WEXITSTATUS(st), 128 + SIGINT);

  const RunLog log = read_log(out + "/run.lcm");  // lcm::LogFile reads it to the end
  ASSERT_TRUE(log.has_end);
  EXPECT_EQ(log.end.ok, 0);
  EXPECT_NE(log.end.error.find("interrupted"), std::string::npos) << log.end.error;
  EXPECT_GT(log.end.ticks, 10);
  EXPECT_LT(log.end.ticks, 30000);  // stopped well before the end
  EXPECT_EQ(static_cast<int>(log.truth.size()), log.end.ticks + 1);
  std::ifstream rf(out + "/report.json");
  ASSERT_TRUE(rf.good());
  const nlohmann::json report = nlohmann::json::parse(rf);
  EXPECT_TRUE(report["interrupted"].get<bool>());
  EXPECT_EQ(report["timing"]["ticks"].get<int>(), log.end.ticks);
  std::string text;
  EXPECT_EQ(run_check(out + "/run.lcm", false, &text), 0) << text;  // counters reconcile
}

TEST(RigProcess, AfterSigkillTheLogReadsUpToItsLastFlushAndCheckTruncates) {
  const std::string dir = scratch_dir("sigkill");
  const std::string out = dir + "/run";
  const pid_t pid = spawn_rig(long_run(out), dir);
  const std::string path = out + "/run.lcm";
  const int64_t flushed = wait_for_events(path, 200);  // some 30 ticks on disk
  ASSERT_EQ(kill(pid, SIGKILL), 0);
  const int st = wait_status(pid);
  ASSERT_TRUE(WIFSIGNALED(st));
  // What was flushed before the kill stays readable.
  const LogCheckResult c = check_log_file(path, false);
  EXPECT_FALSE(c.ok);
  EXPECT_FALSE(c.has_end);
  EXPECT_GE(c.events, flushed);
  std::string text;
  EXPECT_NE(run_check(path, true, &text), 0) << text;  // no session_end: still not OK
  const LogCheckResult after = check_log_file(path, false);
  EXPECT_TRUE(after.readable) << text;
  EXPECT_EQ(after.bad_offset, -1);
  const RunLog log = read_log(path);
  EXPECT_GT(log.truth.size(), 10u);
}

TEST(RigProcess, CheckFindsACutEventAndTruncateRepairsIt) {
  const std::string dir = scratch_dir("cut");
  SessionOptions o;
  o.scenario = "paper-step";
  o.duration_s = 1.0;
  o.virtual_cycles = true;
  o.out_dir = dir + "/run";
  const SessionResult r = run_session(o);
  const std::string path = r.log_path;
  std::string text;
  ASSERT_EQ(run_check(path, false, &text), 0) << text;
  const LogCheckResult good = check_log_file(path, false);
  ASSERT_TRUE(good.ok);
  const auto size = static_cast<int64_t>(std::filesystem::file_size(path));
  EXPECT_EQ(good.good_bytes, size);

  // Cut in the middle of an event, then append a few bytes of garbage too.
  const int64_t cut = size / 2;
  std::filesystem::resize_file(path, static_cast<uintmax_t>(cut));
  const LogCheckResult bad = check_log_file(path, false);
  EXPECT_FALSE(bad.ok);
  ASSERT_GE(bad.bad_offset, 0);
  EXPECT_LT(bad.bad_offset, cut);
  EXPECT_EQ(bad.good_bytes, bad.bad_offset);  // the good prefix ends where the bad event starts
  EXPECT_EQ(run_check(path, false, &text), 1);
  EXPECT_NE(text.find("offset " + std::to_string(bad.bad_offset)), std::string::npos) << text;

  // --truncate keeps the good prefix; then the log is readable (no session_end).
  run_check(path, true, &text);
  EXPECT_EQ(static_cast<int64_t>(std::filesystem::file_size(path)), bad.good_bytes);
  const LogCheckResult fixed = check_log_file(path, false);
  EXPECT_TRUE(fixed.readable);
  EXPECT_EQ(fixed.bad_offset, -1);
  EXPECT_EQ(fixed.events, bad.events);
  EXPECT_NO_THROW(read_log(path));
}

TEST(RigProcess, CountersThatDoNotReconcileAreReported) {
  // A log whose session_end claims more frames than the wire bytes hold.
  const std::string dir = scratch_dir("reconcile");
  SessionOptions o;
  o.scenario = "paper-step";
  o.duration_s = 0.5;
  o.virtual_cycles = true;
  o.out_dir = dir + "/run";
  const SessionResult r = run_session(o);
  RunLog log = read_log(r.log_path);
  const std::string forged = dir + "/forged.lcm";
  {
    Recorder w(forged);
    w.write(kChManifest, 0, log.manifest);
    for (const auto& e : log.wire_tx) w.write(kChWireTx, e.utime, e);
    for (const auto& e : log.wire_rx) w.write(kChWireRx, e.utime, e);
    log.end.frames_sent += 1;
    w.write(kChSessionEnd, log.end.utime, log.end);
    w.close();
  }
  const LogCheckResult c = check_log_file(forged, false);
  EXPECT_TRUE(c.readable);
  EXPECT_FALSE(c.ok);
  bool named = false;
  for (const auto& p : c.problems) named = named || p.find("frames sent") != std::string::npos;
  EXPECT_TRUE(named);
}
