#include "nmpcm/link/child_process.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <thread>

#include "nmpcm/link/transport.hpp"

namespace nmpcm::link {
namespace {

// Async-signal-safe write of an errno and a stage code from the forked child.
void report_and_exit(int fd, int stage, int err) {
  int msg[2] = {stage, err};
  ssize_t ignored = ::write(fd, msg, sizeof msg);
  (void)ignored;
  _exit(127);
}

}  // namespace

ChildProcess::ChildProcess(const std::vector<std::string>& argv, const Stdio& stdio) {
  if (argv.empty()) throw LinkError(LinkErrorKind::kSpawnFailed, "link: empty command line");
  name_ = argv[0];
  if (name_.find('/') != std::string::npos && ::access(name_.c_str(), F_OK) != 0) {
    throw LinkError(LinkErrorKind::kNotFound, "link: executable " + name_ + " does not exist");
  }
  // Everything the child needs is prepared before fork: only async-signal-safe calls after.
  std::vector<char*> cargv;
  for (const auto& a : argv) cargv.push_back(const_cast<char*>(a.c_str()));
  cargv.push_back(nullptr);
  int err_pipe[2];
  if (::pipe2(err_pipe, O_CLOEXEC) != 0) {
    throw LinkError(LinkErrorKind::kSpawnFailed,
                    std::string("link: pipe2 failed: ") + std::strerror(errno));
  }
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) {
    const int e = errno;
    ::close(err_pipe[0]);
    ::close(err_pipe[1]);
    throw LinkError(LinkErrorKind::kSpawnFailed,
                    "link: fork for " + name_ + " failed: " + std::strerror(e));
  }
  if (pid == 0) {
    // Child. Own process group: the terminal's SIGINT goes to the rig only.
    ::setpgid(0, 0);
    // Die with the rig (the thread that forked, strictly: fork from the session thread).
    if (::prctl(PR_SET_PDEATHSIG, SIGKILL) != 0) report_and_exit(err_pipe[1], 1, errno);
    if (::getppid() != parent) _exit(126);  // the rig died before prctl took effect
    const int devnull = ::open("/dev/null", O_RDWR);
    const int in = stdio.stdin_fd >= 0 ? stdio.stdin_fd : devnull;
    const int out = stdio.stdout_fd >= 0 ? stdio.stdout_fd : devnull;
    if (::dup2(in, 0) < 0 || ::dup2(out, 1) < 0) report_and_exit(err_pipe[1], 2, errno);
    if (stdio.stderr_fd >= 0 && ::dup2(stdio.stderr_fd, 2) < 0)
      report_and_exit(err_pipe[1], 2, errno);
    // No other descriptor of the rig leaks into the firmware (a pty end held open by the
    // child would hide the rig's hang-up from it). err_pipe[1] is O_CLOEXEC.
    for (int fd = 3; fd < 1024; ++fd) {
      if (fd != err_pipe[1]) ::close(fd);
    }
    ::signal(SIGPIPE, SIG_DFL);
    sigset_t none;
    sigemptyset(&none);
    ::sigprocmask(SIG_SETMASK, &none, nullptr);
    ::execvp(cargv[0], cargv.data());
    report_and_exit(err_pipe[1], 3, errno);
  }
  // Parent: also set the group from this side so kill(-pid) works right away.
  ::setpgid(pid, pid);
  ::close(err_pipe[1]);
  int msg[2] = {0, 0};
  ssize_t got;
  do {
    got = ::read(err_pipe[0], msg, sizeof msg);
  } while (got < 0 && errno == EINTR);
  ::close(err_pipe[0]);
  if (got == static_cast<ssize_t>(sizeof msg)) {
    int status = 0;
    ::waitpid(pid, &status, 0);
    const LinkErrorKind kind = (msg[0] == 3 && (msg[1] == ENOENT || msg[1] == ENOTDIR))
                                   ? LinkErrorKind::kNotFound
                                   : LinkErrorKind::kSpawnFailed;
    const char* stage = msg[0] == 1 ? "prctl" : msg[0] == 2 ? "dup2" : "exec";
    throw LinkError(kind,
                    "link: cannot start " + name_ + " (" + stage + "): " + std::strerror(msg[1]));
  }
  pid_ = pid;
}

ChildProcess::~ChildProcess() {
  stop();
}

ChildProcess::ChildProcess(ChildProcess&& other) noexcept
    : pid_(other.pid_),
      name_(std::move(other.name_)),
      exit_description_(std::move(other.exit_description_)) {
  other.pid_ = -1;
}

ChildProcess& ChildProcess::operator=(ChildProcess&& other) noexcept {
  if (this != &other) {
    stop();
    pid_ = other.pid_;
    name_ = std::move(other.name_);
    exit_description_ = std::move(other.exit_description_);
    other.pid_ = -1;
  }
  return *this;
}

void ChildProcess::record_exit(int status) {
  if (WIFEXITED(status)) {
    exit_description_ = "exit status " + std::to_string(WEXITSTATUS(status));
  } else if (WIFSIGNALED(status)) {
    exit_description_ = "killed by signal " + std::to_string(WTERMSIG(status));
  } else {
    exit_description_ = "stopped";
  }
  pid_ = -1;
}

bool ChildProcess::running() {
  if (pid_ < 0) return false;
  int status = 0;
  const pid_t r = ::waitpid(pid_, &status, WNOHANG);
  if (r == pid_) {
    record_exit(status);
    return false;
  }
  return true;
}

void ChildProcess::stop(std::chrono::milliseconds grace) {
  if (pid_ < 0) return;
  ::kill(-pid_, SIGTERM);
  ::kill(pid_, SIGTERM);
  const auto deadline = std::chrono::steady_clock::now() + grace;
  while (std::chrono::steady_clock::now() < deadline) {
    if (!running()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  if (pid_ >= 0) {
    ::kill(-pid_, SIGKILL);
    ::kill(pid_, SIGKILL);
    int status = 0;
    pid_t r;
    do {
      r = ::waitpid(pid_, &status, 0);
    } while (r < 0 && errno == EINTR);
    record_exit(status);
  }
  // Grandchildren in the group (none expected) get the SIGKILL too.
}

}  // namespace nmpcm::link
