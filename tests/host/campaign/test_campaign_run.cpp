// Campaigns end to end on the emulated MCU: real `nmpcm-rig run` children,
// the criteria and gates deciding the exit status, JUnit, resume after a
// change of gates and after Ctrl-C, and the per-run timeout.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "campaign_test_util.hpp"

using nlohmann::json;
namespace fs = std::filesystem;
namespace t = nmpcm::campaign::test;
using t::campaign;

namespace {

// The hover scenario, 1 s, the plant's mass nominal and 30 % heavier, two controllers.
json mass_spec() {
  return {{"name", "mass"},
          {"scenarios", {"hover"}},
          {"controllers", {"pid", "nmpc-pid"}},
          {"duration_s", 1},
          {"parameters", {{{"key", "disturbances.mass_scale"}, {"values", {1.0, 1.3}}}}},
          {"criteria", "ok and log_ok and tracking.final_error_m <= 0.1"},
          {"gates", {"pass_rate >= 0.5"}},
          {"metrics", {"tracking.final_error_m", "tracking.ise"}},
          {"heatmaps", {{{"x", "disturbances.mass_scale"}, {"y", "disturbances.mass_scale"}}}}};
}

// The processes (other than zombies) whose command line names `word`: a campaign's workers and
// its forked runs carry the campaign's command line.
std::vector<std::string> processes_naming(const std::string& word) {
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string pid = e.path().filename().string();
    if (pid.find_first_not_of("0123456789") != std::string::npos) continue;
    std::string cmd = t::read_text(e.path().string() + "/cmdline");
    std::replace(cmd.begin(), cmd.end(), '\0', ' ');
    if (cmd.find(word) != std::string::npos) found.push_back(pid + ": " + cmd);
  }
  return found;
}

size_t count_results(const std::string& dir) {
  size_t n = 0;
  if (!fs::exists(dir + "/runs")) return 0;
  for (const auto& e : fs::directory_iterator(dir + "/runs"))
    n += fs::exists(e.path() / "result.json") ? 1 : 0;
  return n;
}

}  // namespace

TEST(CampaignRun, AHeavierPlantFailsTheCriterionAndTheGatesSetTheExitStatus) {
  const std::string dir = t::scratch_dir("m");
  t::write_json(dir + "/spec.json", mass_spec());
  std::string out, err;
  ASSERT_EQ(campaign({dir + "/spec.json", "--out", dir + "/c", "--jobs", "2", "--junit",
                      dir + "/junit.xml"},
                     &out, &err),
            0)
      << out << err;
  const json s = t::read_json(dir + "/c/campaign.json");
  EXPECT_EQ(s["totals"]["runs"], 4);
  EXPECT_EQ(s["totals"]["passed"], 2);
  // The runner judges each run as it ends, from what it just read (the progress line).
  EXPECT_NE(err.find("campaign: 4/4 done, 2 failed, 0 remaining"), std::string::npos) << err;
  EXPECT_NE(err.find("campaign: 4 runs in "), std::string::npos) << err;
  for (const auto& r : s["runs"]) {
    const bool heavy = r["values"]["disturbances.mass_scale"].get<double>() > 1.1;
    EXPECT_EQ(r["passed"].get<bool>(), !heavy) << r.dump();
    EXPECT_EQ(r["log_ok"], true) << "every log passes nmpcm-rig check";
    // The check ran in the run process (run --check-log): its verdict and text are in the folder.
    EXPECT_EQ(t::read_json(r["dir"].get<std::string>() + "/check.json")["ok"], true);
    EXPECT_NE(t::read_text(r["dir"].get<std::string>() + "/check.out").find("\nOK\n"),
              std::string::npos);
    EXPECT_GT(r["max_rss_kb"].get<int64_t>(), 1000);
    for (const char* f :
         {"run.lcm", "manifest.json", "report.json", "report.md", "scenario.json", "result.json"}) {
      EXPECT_TRUE(fs::exists(r["dir"].get<std::string>() + "/" + f)) << f;
    }
  }
  // The rig's memory and CPU per run process (wait4), summarised in campaign.json and .md.
  EXPECT_EQ(s["resources"]["max_rss_kb"]["n"], 4);
  EXPECT_GT(s["resources"]["max_rss_kb"]["p50"].get<double>(), 1000);
  EXPECT_GT(s["resources"]["run_cpu_s"]["p50"].get<double>(), 0);
  EXPECT_NE(t::read_text(dir + "/c/campaign.md").find("Rig process per run: max RSS p50 "),
            std::string::npos);
  for (const auto& c : s["controllers"])
    EXPECT_DOUBLE_EQ(c["pass_rate"].get<double>(), 0.5) << c.dump();
  ASSERT_EQ(s["cells"].size(), 4u);
  EXPECT_EQ(s["cells"][1]["metrics"]["tracking.final_error_m"]["n"], 1);
  for (const char* f : {"campaign.md", "campaign.html", "plan.json", "envelope-0-pid.png",
                        "dist-0-tracking.final_error_m.png"}) {
    EXPECT_TRUE(fs::exists(dir + "/c/" + f)) << f;
  }
  const std::string x = t::read_text(dir + "/junit.xml");
  EXPECT_NE(x.find("tests=\"4\" failures=\"2\" errors=\"0\""), std::string::npos) << x;

  // A campaign's run folder is an ordinary run folder: replay recomputes its report from the log
  // alone.
  const std::string replay = std::string(NMPCM_RIG_EXE) + " replay " + dir +
                             "/c/runs/0001 --report --out " + dir + "/replayed > /dev/null 2>&1";
  ASSERT_EQ(std::system(replay.c_str()), 0) << replay;
  EXPECT_EQ(t::read_json(dir + "/replayed/report.json")["tracking"]["final_error_m"],
            t::read_json(dir + "/c/runs/0001/report.json")["tracking"]["final_error_m"]);

  // The worst run's command runs it again into the same folder: the same figures.
  const json& w = s["worst"][0];
  EXPECT_EQ(w["passed"], false);
  const std::string rep_before =
      t::read_text(dir + "/c/runs/" + w["id"].get<std::string>() + "/report.json");
  ASSERT_EQ(std::system((w["command"].get<std::string>() + " > /dev/null 2>&1").c_str()), 0)
      << w["command"];
  const json again = t::read_json(dir + "/c/runs/" + w["id"].get<std::string>() + "/report.json");
  EXPECT_EQ(again["tracking"]["final_error_m"],
            json::parse(rep_before)["tracking"]["final_error_m"]);

  // Stricter gates, same runs: nothing is run again and the exit status says the gate fails.
  json strict = mass_spec();
  strict["gates"] = {"pass_rate >= 0.75"};
  t::write_json(dir + "/spec.json", strict);
  ASSERT_EQ(campaign({dir + "/spec.json", "--out", dir + "/c"}, &out, &err), 1) << out << err;
  EXPECT_NE(err.find("4 runs, 4 done already, 0 to run"), std::string::npos) << err;
  EXPECT_NE(out.find("gate pass_rate >= 0.75: FAILS"), std::string::npos) << out;
}

TEST(CampaignRun, CtrlCKillsTheRunningChildAndASecondInvocationResumes) {
  const std::string dir = t::scratch_dir("i");
  json spec = mass_spec();
  spec["controllers"] = {"pid"};
  spec["duration_s"] = 2;
  spec["parameters"] = {{{"key", "disturbances.mass_scale"},
                         {"values", {0.9, 0.95, 1.0, 1.05, 1.1, 1.15, 1.2, 1.25}}}};
  spec.erase("heatmaps");
  spec["gates"] = {"pass_rate >= 0"};
  t::write_json(dir + "/spec.json", spec);

  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string log = dir + "/first.log";
    freopen(log.c_str(), "w", stderr);
    freopen("/dev/null", "w", stdout);
    execl(NMPCM_RIG_EXE, NMPCM_RIG_EXE, "campaign", (dir + "/spec.json").c_str(), "--out",
          (dir + "/c").c_str(), "--jobs", "2", "--rig", NMPCM_RIG_EXE, static_cast<char*>(nullptr));
    _exit(127);
  }
  const auto t0 = std::chrono::steady_clock::now();
  while (count_results(dir + "/c") < 2 &&
         std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  kill(pid, SIGINT);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 128 + SIGINT) << t::read_text(dir + "/first.log");
  // Nothing of the campaign outlives it: its workers and the runs they had started are gone.
  for (const auto& p : processes_naming(dir + "/spec.json"))
    ADD_FAILURE() << "still running: " << p;
  const size_t done_first = count_results(dir + "/c");
  ASSERT_GE(done_first, 2u);
  ASSERT_LT(done_first, 8u) << "the campaign ended before the interrupt; nothing to resume";
  EXPECT_NE(t::read_text(dir + "/first.log").find("the same command resumes"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir + "/c/campaign.json")) << "no summary of an interrupted campaign";
  // The plot script, started beside the runs (--jobs 2), was ended without drawing.
  EXPECT_TRUE(fs::exists(dir + "/c/plot.log"));
  EXPECT_FALSE(fs::exists(dir + "/c/campaign.html"));
  std::vector<std::string> first_results;
  for (size_t i = 0; i < 8; ++i) {
    char id[8];
    std::snprintf(id, sizeof(id), "%04zu", i);
    const std::string rd = dir + "/c/runs/" + id;
    first_results.push_back(fs::exists(rd + "/result.json") ? t::read_text(rd + "/result.json")
                                                            : "");
    if (!first_results.back().empty()) {
      EXPECT_TRUE(fs::exists(rd + "/report.json")) << id;
    }
  }

  std::string out, err;
  ASSERT_EQ(campaign({dir + "/spec.json", "--out", dir + "/c", "--jobs", "2"}, &out, &err), 0)
      << out << err;
  EXPECT_NE(err.find("8 runs, " + std::to_string(done_first) + " done already, " +
                     std::to_string(8 - done_first) + " to run"),
            std::string::npos)
      << err;
  EXPECT_EQ(count_results(dir + "/c"), 8u);
  for (size_t i = 0; i < 8; ++i) {
    char id[8];
    std::snprintf(id, sizeof(id), "%04zu", i);
    if (!first_results[i].empty()) {
      EXPECT_EQ(t::read_text(dir + "/c/runs/" + id + "/result.json"), first_results[i])
          << id << " was not redone";
    }
  }
  const json s = t::read_json(dir + "/c/campaign.json");
  EXPECT_EQ(s["totals"]["missing"], 0);
  EXPECT_EQ(s["totals"]["errors"], 0);
}

TEST(CampaignRun, ARunPastItsTimeoutIsKilledAndCountedAsAHang) {
  const std::string dir = t::scratch_dir("h");
  // Real-time mode: 5 s of wall time, far beyond the 1 s timeout.
  const json spec = {{"name", "hang"},
                     {"scenarios", "hover"},
                     {"controllers", "pid"},
                     {"duration_s", 5},
                     {"rig_args", {"--mode", "realtime", "--no-rt-priority"}},
                     {"timeout_s", 1},
                     {"criteria", "ok and log_ok"},
                     {"gates", {"hangs == 0"}}};
  t::write_json(dir + "/spec.json", spec);
  std::string out, err;
  EXPECT_EQ(
      campaign({dir + "/spec.json", "--out", dir + "/c", "--junit", dir + "/j.xml"}, &out, &err), 1)
      << out << err;
  const json s = t::read_json(dir + "/c/campaign.json");
  EXPECT_EQ(s["totals"]["timeouts"], 1);
  EXPECT_EQ(s["runs"][0]["status"], "timeout");
  EXPECT_EQ(s["gates"][0]["pass"], false);
  EXPECT_NE(t::read_text(dir + "/j.xml").find("<error type=\"timeout\""), std::string::npos);
  const json res = t::read_json(dir + "/c/runs/0000/result.json");
  EXPECT_EQ(res["signal"], SIGKILL);
  // Killed at the timeout, not after the 5 s the real-time run would have taken.
  EXPECT_GE(res["wall_s"].get<double>(), 1.0);
  EXPECT_LT(res["wall_s"].get<double>(), 4.5);
  // Not done: the next invocation tries it again.
  EXPECT_EQ(campaign({dir + "/spec.json", "--out", dir + "/c"}, &out, &err), 1) << out << err;
  EXPECT_NE(err.find("1 runs, 0 done already, 1 to run"), std::string::npos) << err;
}

// `nmpcm-rig campaign` forks each run from itself (no exec of the rig per run) when the rig is
// that very program; --exec-runs execs it. Either way a run is a child of its own writing the
// same run folder: the same files, the same report figures and log verdict, the rusage of the
// run's own process.
TEST(CampaignRun, ForkedRunsWriteTheSameRunFoldersAsExecdRuns) {
  const std::string dir = t::scratch_dir("f");
  json spec = mass_spec();
  spec["controllers"] = {"nmpc-pid"};
  t::write_json(dir + "/spec.json", spec);
  const std::string rig = NMPCM_RIG_EXE;
  for (const char* mode : {"fork", "exec"}) {
    const std::string cmd = rig + " campaign " + dir + "/spec.json --out " + dir + "/" + mode +
                            " --jobs 2 --rig " + rig +
                            (std::string(mode) == "exec" ? " --exec-runs" : "") + " > " + dir +
                            "/" + mode + ".log 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd << t::read_text(dir + "/" + mode + ".log");
  }
  for (const char* id : {"0000", "0001"}) {
    const std::string f = dir + "/fork/runs/" + id, e = dir + "/exec/runs/" + id;
    const json rf = t::read_json(f + "/result.json"), re = t::read_json(e + "/result.json");
    EXPECT_EQ(rf["launch"], "fork");
    EXPECT_EQ(re["launch"], "exec");
    EXPECT_EQ(rf["status"], "finished");
    EXPECT_EQ(rf["exit_code"], re["exit_code"]);
    EXPECT_EQ(rf["log_ok"], true);
    EXPECT_EQ(re["log_ok"], true);
    // wait4 of the run's own process: its CPU time and page faults, not the campaign's.
    EXPECT_GT(rf["user_s"].get<double>() + rf["sys_s"].get<double>(), 0);
    EXPECT_GT(rf["minor_faults"].get<int64_t>(), 100);
    EXPECT_GT(rf["max_rss_kb"].get<int64_t>(), 1000);
    std::vector<std::string> ff, fe;
    for (const auto& x : fs::directory_iterator(f)) ff.push_back(x.path().filename().string());
    for (const auto& x : fs::directory_iterator(e)) fe.push_back(x.path().filename().string());
    std::sort(ff.begin(), ff.end());
    std::sort(fe.begin(), fe.end());
    EXPECT_EQ(ff, fe);
    const json pf = t::read_json(f + "/report.json"), pe = t::read_json(e + "/report.json");
    EXPECT_EQ(pf["tracking"], pe["tracking"]) << id;
    EXPECT_EQ(pf["ok"], pe["ok"]);
    EXPECT_EQ(t::read_json(f + "/check.json")["ok"], true);
    // The run's output went to its own rig.out, once (nothing of the campaign's buffers).
    for (const std::string& out : {t::read_text(f + "/rig.out"), t::read_text(e + "/rig.out")}) {
      const size_t at = out.find("log check: OK");
      EXPECT_NE(at, std::string::npos) << out;
      EXPECT_EQ(out.find("log check: OK", at + 1), std::string::npos) << out;
      EXPECT_EQ(out.find("campaign"), std::string::npos) << out;
    }
  }
  EXPECT_EQ(t::read_json(dir + "/fork/campaign.json")["totals"]["passed"], 1);
}
