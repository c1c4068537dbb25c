#include "nmpcm/link/process_transport.hpp"

#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <thread>

namespace nmpcm::link {

// ---- ProcessTransport ----

void ProcessTransport::fail_exited() {
  // The hang-up can reach us a moment before the exit is reapable: give the child a
  // little time so the message can say how it ended.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(300);
  while (child_.running() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  std::string how =
      child_.running() ? "link lost, process still running" : child_.exit_description();
  std::string extra = diagnostics();
  throw LinkError(LinkErrorKind::kDisconnected, "link: " + kind_ + " firmware " + child_.name() +
                                                    " on " + device_ + " went away (" + how + ")" +
                                                    (extra.empty() ? "" : ": " + extra));
}

void ProcessTransport::write(const uint8_t* data, size_t n) {
  // A dead child with the pty still held open would swallow bytes until the buffer fills.
  if (!serial_ || !child_.running()) fail_exited();
  try {
    serial_->write(data, n);
  } catch (const LinkError& e) {
    if (e.kind() == LinkErrorKind::kDisconnected) fail_exited();
    throw;
  }
  stats_.bytes_written = serial_->stats().bytes_written;
}

size_t ProcessTransport::read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) {
  if (!serial_) fail_exited();  // a restart (reset_mcu) that failed
  size_t got = 0;
  try {
    got = serial_->read(out, cap, timeout);
  } catch (const LinkError& e) {
    if (e.kind() == LinkErrorKind::kDisconnected) fail_exited();
    throw;
  }
  stats_.bytes_read = serial_->stats().bytes_read;
  if (got == 0 && !child_.running()) fail_exited();
  return got;
}

std::string ProcessTransport::describe() const {
  return kind_ + " " + device_ + " -> " + child_.name() + " (pid " + std::to_string(child_.pid()) +
         ")";
}

// ---- PtyTransport ----

PtyTransport::PtyTransport(const std::string& exe, const LinkOptions& options, ChildEnd end)
    : exe_(exe), options_(options), end_(end), boot_counter_(options.boot_counter) {
  kind_ = "pty";
  if (::access(exe.c_str(), X_OK) != 0) {
    throw LinkError(LinkErrorKind::kNotFound,
                    "link: host board executable " + exe +
                        " not found or not executable (build it: cmake --build build --target "
                        "nmpcm-mcu-host, or pass its path)");
  }
  start();
}

void PtyTransport::start() {
  const std::string& exe = exe_;
  const LinkOptions& options = options_;
  const ChildEnd end = end_;
  int master = -1;
  int slave = -1;
  char name[128] = {};
  termios raw{};
  ::cfmakeraw(&raw);
  if (::openpty(&master, &slave, name, &raw, nullptr) != 0) {
    throw LinkError(LinkErrorKind::kIo,
                    std::string("link: openpty failed: ") + std::strerror(errno));
  }
  ::fcntl(master, F_SETFD, FD_CLOEXEC);
  ::fcntl(slave, F_SETFD, FD_CLOEXEC);
  device_ = name;
  std::vector<std::string> argv{exe};
  // The host board executable reports the rig's boot counter (and a higher one after
  // every reset_mcu(), as a real board would).
  const size_t slash = exe.rfind('/');
  if (exe.compare(slash == std::string::npos ? 0 : slash + 1, std::string::npos,
                  "nmpcm-mcu-host") == 0) {
    argv.push_back("--boot-counter");
    argv.push_back(std::to_string(boot_counter_));
    if (!options.mcu_poll.empty()) {
      argv.push_back("--poll");
      argv.push_back(options.mcu_poll);
    }
  }
  try {
    if (end == ChildEnd::kStdioMaster) {
      // The rig's end first (flush on open happens before the child can write).
      serial_ = std::make_unique<SerialTransport>(device_, options);
      ::close(slave);
      slave = -1;
      for (const auto& a : options.firmware_args) argv.push_back(a);
      ChildProcess::Stdio stdio;
      stdio.stdin_fd = master;
      stdio.stdout_fd = master;
      child_ = ChildProcess(argv, stdio);
      ::close(master);  // only the child holds the master: its exit is our hang-up
      master = -1;
    } else {
      argv.push_back("--device");
      argv.push_back(device_);
      for (const auto& a : options.firmware_args) argv.push_back(a);
      child_ = ChildProcess(argv, ChildProcess::Stdio{});
      serial_ = std::make_unique<SerialTransport>(master, device_ + " (master)", options);
      master = -1;
      held_slave_fd_ = slave;
      slave = -1;
    }
  } catch (...) {
    if (master >= 0) ::close(master);
    if (slave >= 0) ::close(slave);
    throw;
  }
}

PtyTransport::~PtyTransport() {
  close_held_slave();
  serial_.reset();
  child_.stop();
}

void PtyTransport::close_held_slave() {
  if (held_slave_fd_ >= 0) ::close(held_slave_fd_);
  held_slave_fd_ = -1;
}

bool PtyTransport::reset_mcu() {
  close_held_slave();
  serial_.reset();
  child_.stop();
  ++boot_counter_;
  start();
  return true;
}

size_t PtyTransport::read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) {
  const size_t got = ProcessTransport::read(out, cap, timeout);
  if (got > 0 && held_slave_fd_ >= 0) {
    // The child has the slave open (it wrote to it); from now on its exit is our EIO.
    ::close(held_slave_fd_);
    held_slave_fd_ = -1;
  }
  return got;
}

// ---- QemuTransport ----

std::string parse_qemu_pty(const std::string& text) {
  const std::string key = "char device redirected to ";
  const size_t at = text.find(key);
  if (at == std::string::npos) return "";
  size_t begin = at + key.size();
  size_t stop = begin;
  while (stop < text.size() && text[stop] != ' ' && text[stop] != '\n' && text[stop] != '\r' &&
         text[stop] != '\t') {
    ++stop;
  }
  return text.substr(begin, stop - begin);
}

QemuTransport::QemuTransport(const std::string& image, const LinkOptions& options)
    : image_(image), options_(options) {
  kind_ = "qemu";
  if (::access(image.c_str(), R_OK) != 0) {
    throw LinkError(LinkErrorKind::kNotFound,
                    "link: firmware image " + image +
                        " not found (build the Cortex-M7 images: configure with "
                        "-DNMPCM_BUILD_M7=ON and build target firmware_m7, or pass its path)");
  }
  try {
    start();
  } catch (...) {
    stop();  // no destructor runs for a throwing constructor: close the pipe, stop QEMU
    throw;
  }
}

void QemuTransport::start() {
  const std::string& image = image_;
  const LinkOptions& options = options_;
  device_.clear();
  qemu_output_.clear();
  int out_pipe[2];
  if (::pipe2(out_pipe, O_CLOEXEC) != 0) {
    throw LinkError(LinkErrorKind::kIo, std::string("link: pipe2: ") + std::strerror(errno));
  }
  std::vector<std::string> argv{options.qemu_binary,
                                "-M",
                                options.qemu_machine,
                                "-cpu",
                                options.qemu_cpu,
                                "-icount",
                                "shift=" + std::to_string(options.qemu_icount_shift),
                                "-kernel",
                                image,
                                "-display",
                                "none",
                                "-monitor",
                                "none",
                                "-serial",
                                "pty"};
  for (const auto& a : options.firmware_args) argv.push_back(a);
  ChildProcess::Stdio stdio;
  stdio.stdout_fd = out_pipe[1];
  stdio.stderr_fd = out_pipe[1];
  try {
    child_ = ChildProcess(argv, stdio);
  } catch (const LinkError& e) {
    ::close(out_pipe[0]);
    ::close(out_pipe[1]);
    if (e.kind() == LinkErrorKind::kNotFound) {
      throw LinkError(LinkErrorKind::kNotFound,
                      "link: QEMU binary " + options.qemu_binary +
                          " not found (apt-get install qemu-system-arm, or pass its path)");
    }
    throw;
  }
  ::close(out_pipe[1]);
  output_fd_ = out_pipe[0];
  ::fcntl(output_fd_, F_SETFL, O_NONBLOCK);
  // Wait for QEMU to tell which pty UART0 went to.
  const auto deadline = std::chrono::steady_clock::now() + options.open_timeout;
  while (device_.empty()) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      throw LinkError(LinkErrorKind::kTimeout, "link: QEMU did not report its UART pty within " +
                                                   std::to_string(options.open_timeout.count()) +
                                                   " ms: " + qemu_output_);
    }
    pollfd p{output_fd_, POLLIN, 0};
    ::poll(&p, 1, static_cast<int>(left.count()));
    drain_output();
    device_ = parse_qemu_pty(qemu_output_);
    if (device_.empty() && !child_.running()) {
      // Give the last words a chance to arrive.
      drain_output();
      throw LinkError(LinkErrorKind::kSpawnFailed,
                      "link: QEMU exited (" + child_.exit_description() + "): " + qemu_output_);
    }
  }
  serial_ = std::make_unique<SerialTransport>(device_, options);
}

QemuTransport::~QemuTransport() {
  stop();
}

void QemuTransport::stop() {
  serial_.reset();
  child_.stop();
  if (output_fd_ >= 0) ::close(output_fd_);
  output_fd_ = -1;
}

bool QemuTransport::reset_mcu() {
  stop();
  start();
  return true;
}

size_t QemuTransport::read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) {
  drain_output();
  return ProcessTransport::read(out, cap, timeout);
}

void QemuTransport::drain_output() {
  if (output_fd_ < 0) return;
  char buf[1024];
  for (;;) {
    const ssize_t n = ::read(output_fd_, buf, sizeof buf);
    if (n <= 0) break;
    qemu_output_.append(buf, static_cast<size_t>(n));
  }
  // Keep the beginning (the pty line) and the most recent output.
  constexpr size_t kKeep = 4096;
  if (qemu_output_.size() > 2 * kKeep) {
    qemu_output_ = qemu_output_.substr(0, kKeep / 2) + "\n[...]\n" +
                   qemu_output_.substr(qemu_output_.size() - kKeep);
  }
}

std::string QemuTransport::diagnostics() {
  drain_output();
  return qemu_output_;
}

}  // namespace nmpcm::link
