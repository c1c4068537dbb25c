// The Slurm backend against a real single-node cluster: munged, slurmctld and
// slurmd (Debian's munge and slurm-wlm) started here as root under a generated
// slurm.conf in a temporary folder, on 127.0.0.1 only, stopped at the end.
// A campaign goes through `sbatch --array`, is finished by the local backend,
// and `collect` summarises both.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <thread>

#include "campaign_test_util.hpp"

using nlohmann::json;
namespace fs = std::filesystem;
namespace t = nmpcm::campaign::test;

namespace {

const char* kBinaries[] = {"/usr/sbin/munged", "/usr/sbin/mungekey", "/usr/sbin/slurmctld",
                           "/usr/sbin/slurmd", "/usr/bin/sbatch",    "/usr/bin/squeue",
                           "/usr/bin/sinfo"};

// A free TCP port on 127.0.0.1 (bound and released).
int free_port() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof(a);
  if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0 ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    close(fd);
    return -1;
  }
  close(fd);
  return ntohs(a.sin_port);
}

// Output and exit status of a shell command.
int sh(const std::string& cmd, std::string* output = nullptr) {
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return -1;
  std::string o;
  char b[4096];
  size_t n;
  while ((n = fread(b, 1, sizeof(b), p)) > 0) o.append(b, n);
  const int st = pclose(p);
  if (output) *output = o;
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

pid_t start(const std::vector<std::string>& argv, const std::string& log) {
  const pid_t pid = fork();
  if (pid == 0) {
    setpgid(0, 0);
    freopen(log.c_str(), "w", stdout);
    freopen(log.c_str(), "a", stderr);
    std::vector<char*> a;
    for (const auto& s : argv) a.push_back(const_cast<char*>(s.c_str()));
    a.push_back(nullptr);
    execv(a[0], a.data());
    _exit(127);
  }
  return pid;
}

// munged + slurmctld + slurmd in the foreground, children of this process.
class SlurmCluster {
 public:
  explicit SlurmCluster(const std::string& dir) : dir_(dir) {}
  ~SlurmCluster() { stop(); }

  // "" when up, else why not.
  std::string up() {
    const std::string keys = dir_ + "/keys", run = dir_ + "/run", log = dir_ + "/log";
    for (const auto& d : {keys, run, log, dir_ + "/state", dir_ + "/spool"})
      fs::create_directories(d);
    chmod(dir_.c_str(), 0755);
    chmod(keys.c_str(), 0700);
    chmod(run.c_str(), 0755);
    std::string o;
    if (sh("/usr/sbin/mungekey --create --keyfile=" + keys + "/munge.key", &o) != 0)
      return "mungekey: " + o;
    chmod((keys + "/munge.key").c_str(), 0600);
    socket_ = run + "/munge.socket";
    pids_.push_back(
        start({"/usr/sbin/munged", "-F", "--key-file=" + keys + "/munge.key", "--socket=" + socket_,
               "--pid-file=" + run + "/munged.pid", "--seed-file=" + keys + "/munge.seed",
               "--log-file=" + log + "/munged.log"},
              log + "/munged.out"));
    if (!wait_for([&] { return fs::exists(socket_); }, 20))
      return "munged did not start: " + t::read_text(log + "/munged.out");

    char host[256] = {0};
    gethostname(host, sizeof(host) - 1);
    host_ = host;
    const int ctl_port = free_port(), d_port = free_port();
    conf_ = dir_ + "/slurm.conf";
    std::ofstream(conf_)
        << "ClusterName=nmpcmtest\n"
        << "SlurmctldHost=" << host_ << "(127.0.0.1)\n"
        << "SlurmctldPort=" << ctl_port << "\nSlurmdPort=" << d_port << "\n"
        << "SlurmUser=root\nSlurmdUser=root\n"
        << "AuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket=" << socket_ << "\n"
        << "StateSaveLocation=" << dir_ << "/state\nSlurmdSpoolDir=" << dir_ << "/spool\n"
        << "SlurmctldPidFile=" << run << "/slurmctld.pid\nSlurmdPidFile=" << run << "/slurmd.pid\n"
        << "SlurmctldLogFile=" << log << "/slurmctld.log\nSlurmdLogFile=" << log << "/slurmd.log\n"
        << "ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n"
        << "JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n"
        << "JobCompType=jobcomp/none\nSchedulerType=sched/builtin\n"
        << "SelectType=select/cons_tres\nSelectTypeParameters=CR_Core\n"
        << "ReturnToService=2\nMpiDefault=none\nInactiveLimit=0\nMinJobAge=300\nKillWait=5\n"
        << "NodeName=" << host_ << " NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN\n"
        << "PartitionName=campaign Nodes=" << host_ << " Default=YES MaxTime=INFINITE State=UP\n";
    setenv("SLURM_CONF", conf_.c_str(), 1);
    pids_.push_back(
        start({"/usr/sbin/slurmctld", "-D", "-i", "-f", conf_}, log + "/slurmctld.out"));
    pids_.push_back(
        start({"/usr/sbin/slurmd", "-D", "-f", conf_, "-N", host_}, log + "/slurmd.out"));
    std::string state;
    if (!wait_for(
            [&] {
              return sh("/usr/bin/sinfo -h -o %T", &state) == 0 &&
                     state.find("idle") != std::string::npos;
            },
            60)) {
      return "the node did not come up (sinfo: " + state +
             "); slurmctld.log: " + t::read_text(log + "/slurmctld.log") +
             "\nslurmd.log: " + t::read_text(log + "/slurmd.log");
    }
    return "";
  }

  void stop() {
    for (auto it = pids_.rbegin(); it != pids_.rend(); ++it) {
      kill(*it, SIGTERM);
      bool gone = false;
      for (int i = 0; i < 100 && !gone; ++i) {
        gone = waitpid(*it, nullptr, WNOHANG) == *it;
        if (!gone) std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      if (!gone) {
        kill(-*it, SIGKILL);
        kill(*it, SIGKILL);
        waitpid(*it, nullptr, 0);
      }
    }
    pids_.clear();
    unsetenv("SLURM_CONF");
  }

 private:
  template <class F>
  static bool wait_for(F f, double seconds) {
    const auto t0 = std::chrono::steady_clock::now();
    while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < seconds) {
      if (f()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return f();
  }

  std::string dir_, socket_, conf_, host_;
  std::vector<pid_t> pids_;
};

std::string campaign_cmd(const std::string& args) {
  return std::string(NMPCM_RIG_EXE) + " campaign " + args + " --rig " + NMPCM_RIG_EXE;
}

std::map<std::string, int> backends(const std::string& dir) {
  std::map<std::string, int> n;
  for (const auto& e : fs::directory_iterator(dir + "/runs")) {
    if (fs::exists(e.path() / "result.json"))
      ++n[t::read_json((e.path() / "result.json").string())["backend"]];
  }
  return n;
}

}  // namespace

TEST(CampaignSlurm, AJobArrayRunsTheCampaignTheLocalBackendFinishesItAndCollectSummarises) {
  for (const char* b : kBinaries) {
    if (access(b, X_OK) != 0)
      GTEST_SKIP() << b << " is missing: apt-get install slurm-wlm munge (scripts/bootstrap.sh)";
  }
  if (geteuid() != 0) GTEST_SKIP() << "slurmd and munged are started as root here; not root";
  // A short folder name: munged's socket path must fit in sockaddr_un.
  char tmpl[] = "/tmp/nmpcm-slurm-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string root = tmpl;
  chmod(root.c_str(), 0755);  // munged wants every folder above its socket searchable
  SlurmCluster cluster(root + "/cluster");
  const std::string why = cluster.up();
  ASSERT_EQ(why, "");

  const std::string dir = root + "/campaign";
  fs::create_directories(dir);
  const json spec = {
      {"name", "slurm"},
      {"scenarios", {"hover"}},
      {"controllers", {"pid"}},
      {"duration_s", 1},
      {"parameters", {{{"key", "disturbances.mass_scale"}, {"values", {1.0, 1.3, 1.01}}}}},
      {"criteria", "ok and log_ok and tracking.final_error_m <= 0.1"},
      {"gates", {"pass_rate >= 0.5", "hangs == 0"}}};
  t::write_json(dir + "/spec.json", spec);

  // Two of the three runs through Slurm, two runs per array task: one task; waits for it.
  std::string out;
  int rc = sh(campaign_cmd(dir + "/spec.json --out " + dir +
                           "/c --backend slurm --limit 2 --chunk 2 --poll 0.2 "
                           "--partition campaign --time 5 --sbatch-arg=--cpus-per-task=1"),
              &out);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("2 runs in 1 array tasks"), std::string::npos) << out;
  EXPECT_NE(out.find("1 of 2 runs passed"), std::string::npos) << out;
  EXPECT_EQ(backends(dir + "/c"), (std::map<std::string, int>{{"slurm", 2}}));
  json s = t::read_json(dir + "/c/campaign.json");
  EXPECT_EQ(s["totals"]["runs"], 2);
  for (const auto& r : s["runs"]) {
    EXPECT_EQ(r["log_ok"], true);
    EXPECT_EQ(r["backend"], "slurm");
  }

  // The whole spec on the local backend: the Slurm runs are kept, the third is run here.
  rc = sh(campaign_cmd(dir + "/spec.json --out " + dir + "/c"), &out);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("3 runs, 2 done already, 1 to run"), std::string::npos) << out;
  EXPECT_EQ(backends(dir + "/c"), (std::map<std::string, int>{{"local", 1}, {"slurm", 2}}));

  // --no-wait on a fresh folder; collect once the array is through.
  const std::string dir2 = dir + "/c2";
  rc = sh(campaign_cmd(dir + "/spec.json --out " + dir2 + " --backend slurm --no-wait"), &out);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("submitted; when it is done"), std::string::npos) << out;
  EXPECT_NE(out.find("3 runs in 3 array tasks"), std::string::npos) << out;
  const auto t0 = std::chrono::steady_clock::now();
  std::string q = "x";
  while (!q.empty() && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    if (sh("/usr/bin/squeue -h -o %i", &q) != 0) break;
  }
  EXPECT_TRUE(q.empty()) << "the array is still queued: " << q;
  rc = sh(campaign_cmd("collect " + dir2 + " --junit " + dir2 + "/junit.xml"), &out);
  EXPECT_EQ(rc, 0) << out;
  s = t::read_json(dir2 + "/campaign.json");
  EXPECT_EQ(s["totals"]["runs"], 3);
  EXPECT_EQ(s["totals"]["passed"], 2);
  EXPECT_EQ(s["totals"]["missing"], 0);
  EXPECT_EQ(backends(dir2), (std::map<std::string, int>{{"slurm", 3}}));
  EXPECT_NE(t::read_text(dir2 + "/junit.xml").find("tests=\"3\" failures=\"1\""),
            std::string::npos);

  cluster.stop();
  fs::remove_all(root);
}
