// nmpcm-mcu-host: the NMPCM firmware (App) as a host process. It speaks the
// protocol on stdin/stdout, or on --device PATH (a pty or tty, put in raw mode).
// MCU clock: the steady clock in us since start; cycle counter: steady ns.
// Main loop (--poll sleep, the default): sleeps until a byte arrives, the App's failsafe
// deadline or 2 ms, whichever is first (BoardInfo::service_bound_us =
// kMcuHostServiceBoundUs, docs/reliability.md). --poll busy (the rig passes it in
// real-time mode, docs/link.md "Poll modes"): while armed and a frame is due, spins on
// non-blocking reads (FIONREAD, no system call that waits) instead of sleeping.
// Exits 0 on end of input (EOF, or the pty's other side closed) and on SIGTERM/SIGINT.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>

#include "nmpcm/app/app.hpp"
#include "nmpcm/boards/host/busy_poll.hpp"
#include "nmpcm/boards/host/emulated_mcu.hpp"

namespace {

volatile sig_atomic_t g_stop = 0;

void on_signal(int /*sig*/) {
  g_stop = 1;
}

// The App's board over two file descriptors (the same one for a device).
class FdBoard final : public nmpcm::app::Board {
 public:
  FdBoard(int in_fd, int out_fd, uint32_t boot_counter)
      : in_fd_(in_fd),
        out_fd_(out_fd),
        boot_counter_(boot_counter),
        start_(std::chrono::steady_clock::now()) {}

  size_t read(uint8_t* out, size_t capacity) override {
    if (eof_) return 0;
    pollfd p{in_fd_, POLLIN, 0};
    if (::poll(&p, 1, 0) <= 0) return 0;  // nothing pending: never block here
    const ssize_t n = ::read(in_fd_, out, capacity);
    if (n > 0) return static_cast<size_t>(n);
    if (n == 0 || (errno != EINTR && errno != EAGAIN)) eof_ = true;  // EOF, or EIO: pty closed
    return 0;
  }

  size_t write(const uint8_t* data, size_t n) override {
    size_t done = 0;
    while (done < n && !failed_) {
      const ssize_t w = ::write(out_fd_, data + done, n - done);
      if (w > 0) {
        done += static_cast<size_t>(w);
      } else if (w < 0 && errno == EAGAIN) {
        pollfd p{out_fd_, POLLOUT, 0};
        ::poll(&p, 1, 10);
      } else if (!(w < 0 && errno == EINTR)) {
        failed_ = true;  // EPIPE, EIO: the host is gone
      }
    }
    return done;
  }

  uint64_t now_us() override {
    return static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                     std::chrono::steady_clock::now() - start_)
                                     .count());
  }
  uint32_t cycles() override {
    return static_cast<uint32_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                     std::chrono::steady_clock::now() - start_)
                                     .count());
  }
  void set_motors(const float rotor_radps[4]) override {
    for (int i = 0; i < 4; ++i) motors_[i] = rotor_radps[i];
  }
  nmpcm::app::BoardInfo info() const override {
    nmpcm::app::BoardInfo b{};
    b.board = nmpcm::protocol::Board::kHost;
    b.cpu_hz = 1000000000u;
    b.boot_counter = boot_counter_;
    b.service_bound_us = nmpcm::boards::host::kMcuHostServiceBoundUs;
    return b;
  }

  bool done() const { return eof_ || failed_; }
  bool eof() const { return eof_; }

 private:
  int in_fd_;
  int out_fd_;
  uint32_t boot_counter_;
  std::chrono::steady_clock::time_point start_;
  bool eof_ = false;
  bool failed_ = false;
  float motors_[4] = {0.0f, 0.0f, 0.0f, 0.0f};
};

// Opens a pty/tty in raw mode (no echo, no line discipline, 8 bits). -1 on failure.
int open_device(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_CLOEXEC);
  if (fd < 0) {
    std::fprintf(stderr, "nmpcm-mcu-host: cannot open %s: %s\n", path.c_str(),
                 std::strerror(errno));
    return -1;
  }
  if (::isatty(fd)) {
    termios t{};
    if (::tcgetattr(fd, &t) == 0) {
      ::cfmakeraw(&t);
      t.c_cc[VMIN] = 1;
      t.c_cc[VTIME] = 0;
      ::cfsetispeed(&t, B115200);  // ignored by a pty; USB CDC ignores it too
      ::cfsetospeed(&t, B115200);
      if (::tcsetattr(fd, TCSANOW, &t) != 0) {
        std::fprintf(stderr, "nmpcm-mcu-host: cannot set raw mode on %s: %s\n", path.c_str(),
                     std::strerror(errno));
      }
    }
  }
  return fd;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App cli{
      "NMPCM firmware on the host: the MCU program speaking the NMPCM-HIL protocol on\n"
      "stdin/stdout or on a pseudo-terminal / tty. MCU clock = steady clock since start."};
  std::string device;
  uint32_t boot_counter = 1;
  bool verbose = false;
  std::string poll_mode = "sleep";
  cli.add_option("--device", device, "pty/tty to speak on (raw mode) instead of stdin/stdout");
  cli.add_option("--poll", poll_mode,
                 "sleep: wait for bytes in ppoll; busy: while armed and a frame is due, spin on "
                 "non-blocking reads (real-time mode, docs/link.md)")
      ->capture_default_str()
      ->check(CLI::IsMember({"sleep", "busy"}));

  cli.add_option("--boot-counter", boot_counter, "boot counter reported in HelloAck/Status")
      ->check(CLI::PositiveNumber);
  cli.add_flag("--verbose,-v", verbose, "one line on stderr at start and at exit");
  CLI11_PARSE(cli, argc, argv);

  int in_fd = STDIN_FILENO;
  int out_fd = STDOUT_FILENO;
  if (!device.empty()) {
    in_fd = out_fd = open_device(device);
    if (in_fd < 0) return 1;
  }

  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: poll() returns on the signal
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);

  FdBoard board(in_fd, out_fd, boot_counter);
  // The App holds the NMPC workspace (tens of kB): on the heap, not the stack.
  auto app = std::make_unique<nmpcm::app::App>(board);
  app->boot();
  if (verbose) {
    std::fprintf(stderr, "nmpcm-mcu-host %s: on %s, App %zu B\n", nmpcm::app::kBuildId,
                 device.empty() ? "stdin/stdout" : device.c_str(), sizeof(nmpcm::app::App));
  }
  const bool busy = poll_mode == "busy";
  uint64_t spins = 0;  // busy mode: spin phases that ended with bytes to read
  while (!g_stop && !board.done()) {
    // Wakes at least every 2 ms for the time-driven work, and at the failsafe deadline.
    const uint64_t now = board.now_us();
    const uint64_t deadline = app->next_deadline_us();
    uint64_t until = now + nmpcm::boards::host::kMcuHostLoopPeriodUs;
    if (busy) {
      const auto period_us = static_cast<uint64_t>(app->config().ts_s * 1e6f);
      const nmpcm::boards::host::BusyPollPlan plan =
          nmpcm::boards::host::busy_poll_plan(now, app->armed(), app->last_valid_sensor_us(),
                                              period_us, nmpcm::boards::host::kMcuHostLoopPeriodUs);
      until = plan.until_us;
      if (plan.spin) {
        // Non-blocking reads (the board's read: poll with a zero timeout, then read): with
        // bytes pending in the pty's flip buffer the kernel waits in them for its worker to
        // move them, so the worker gets this CPU (docs/link.md, "Pseudo-terminal latency").
        const uint32_t frames = app->counters().frames_ok;
        for (uint64_t t = now; !g_stop && !board.done() && t < until && t < deadline;
             t = board.now_us()) {
          app->poll();
          if (app->counters().frames_ok != frames) {
            ++spins;
            break;
          }
          nmpcm::boards::host::cpu_relax();
        }
        continue;
      }
    }
    until = std::min({until, deadline, now + nmpcm::boards::host::kMcuHostLoopPeriodUs});
    const uint64_t wait_us = until > now ? until - now : 0;
    const timespec ts{static_cast<time_t>(wait_us / 1000000u),
                      static_cast<long>((wait_us % 1000000u) * 1000u)};
    pollfd p{in_fd, POLLIN, 0};
    ::ppoll(&p, 1, &ts, nullptr);
    app->poll();
  }
  if (verbose) {
    const auto& c = app->counters();
    std::fprintf(stderr,
                 "nmpcm-mcu-host: exit (%s), %u frames, %u ticks, %u crc errors, poll %s (%llu "
                 "spins ended by bytes)\n",
                 g_stop ? "signal" : (board.eof() ? "end of input" : "write failed"), c.frames_ok,
                 c.control_ticks, c.crc_errors, poll_mode.c_str(),
                 static_cast<unsigned long long>(spins));
  }
  if (!device.empty()) ::close(in_fd);
  return 0;
}
