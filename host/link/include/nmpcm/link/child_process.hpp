// A firmware process the rig starts and stops (nmpcm-mcu-host, qemu-system-arm).
// The child runs in its own process group (so the terminal's Ctrl-C reaches only the
// rig, which then stops it in order) and has PR_SET_PDEATHSIG = SIGKILL (so a rig that
// crashes or is SIGKILLed leaves no stray firmware behind).
#pragma once

#include <sys/types.h>

#include <chrono>
#include <string>
#include <vector>

namespace nmpcm::link {

class ChildProcess {
 public:
  // How the child's standard streams are connected.
  struct Stdio {
    int stdin_fd = -1;   // dup2'ed to the child's fd 0; -1 = /dev/null
    int stdout_fd = -1;  // dup2'ed to fd 1; -1 = /dev/null
    int stderr_fd = -1;  // dup2'ed to fd 2; -1 = inherit the rig's stderr
  };

  ChildProcess() = default;
  // Starts argv[0] (searched in PATH if it has no '/'). Throws LinkError (kNotFound when
  // the executable does not exist, kSpawnFailed otherwise). All other fds are closed.
  ChildProcess(const std::vector<std::string>& argv, const Stdio& stdio);
  ~ChildProcess();  // stop()
  ChildProcess(ChildProcess&& other) noexcept;
  ChildProcess& operator=(ChildProcess&& other) noexcept;
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  // Process id (also its process group id); -1 when not running.
  pid_t pid() const { return pid_; }
  // True while the child has not exited (reaps it if it has).
  bool running();
  // Exit description once it exited ("exit status 3", "killed by signal 9"); "" while running.
  const std::string& exit_description() const { return exit_description_; }
  // SIGTERM to the process group, wait up to grace, then SIGKILL; reaps. Idempotent.
  void stop(std::chrono::milliseconds grace = std::chrono::milliseconds(500));
  // The program name, for messages.
  const std::string& name() const { return name_; }

 private:
  void record_exit(int status);
  pid_t pid_ = -1;
  std::string name_;
  std::string exit_description_;
};

}  // namespace nmpcm::link
