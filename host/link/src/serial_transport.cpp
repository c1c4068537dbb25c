#include "nmpcm/link/serial_transport.hpp"

#include <fcntl.h>
#include <linux/serial.h>
#include <sys/epoll.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <cerrno>
#include <cstring>
#include <thread>

namespace nmpcm::link {
namespace {

namespace asio = boost::asio;

const char* kPermissionHint =
    "add yourself to group dialout (sudo usermod -aG dialout $USER, then log in again) or "
    "install scripts/99-nmpcm-teensy.rules (sudo cp scripts/99-nmpcm-teensy.rules "
    "/etc/udev/rules.d/ && sudo udevadm control --reload && sudo udevadm trigger)";

[[noreturn]] void throw_open_error(const std::string& path, int err) {
  const std::string why = std::strerror(err);
  switch (err) {
    case ENOENT:
    case ENODEV:
    case ENXIO:
      throw LinkError(LinkErrorKind::kNotFound,
                      "link: no serial device at " + path + " (" + why +
                          "): is the board plugged in and running the NMPCM firmware? "
                          "(ls /dev/ttyACM* /dev/serial/by-id/)");
    case EACCES:
    case EPERM:
      throw LinkError(LinkErrorKind::kPermission,
                      "link: permission denied opening " + path + ": " + kPermissionHint);
    case EBUSY:
      throw LinkError(LinkErrorKind::kIo, "link: " + path +
                                              " is busy: another program (a serial monitor, "
                                              "ModemManager) has it open");
    default:
      throw LinkError(LinkErrorKind::kIo, "link: cannot open " + path + ": " + why);
  }
}

bool is_disconnect(const boost::system::error_code& ec) {
  return ec == asio::error::eof || ec == asio::error::connection_reset ||
         ec == asio::error::broken_pipe || ec == asio::error::bad_descriptor ||
         (ec.category() == boost::system::system_category() &&
          (ec.value() == EIO || ec.value() == ENXIO || ec.value() == ENODEV));
}

}  // namespace

SerialTransport::SerialTransport(const std::string& device_path, const LinkOptions& options)
    : port_(io_), path_(device_path), name_(device_path), options_(options) {
  open_path();
}

SerialTransport::SerialTransport(int fd, const std::string& name, const LinkOptions& options)
    : port_(io_), name_(name), options_(options) {
  configure(fd);
}

SerialTransport::~SerialTransport() {
  boost::system::error_code ignored;
  port_.close(ignored);
  if (epoll_fd_ >= 0) ::close(epoll_fd_);
}

int SerialTransport::wait_readable(int fd, std::chrono::nanoseconds timeout) {
  if (fd != epoll_watched_fd_) {  // a new port (open, reconnect): register it
    if (epoll_fd_ < 0) epoll_fd_ = ::epoll_create1(EPOLL_CLOEXEC);
    if (epoll_fd_ < 0) return -1;
    epoll_event e{};
    e.events = EPOLLIN | EPOLLET | EPOLLRDHUP;
    e.data.fd = fd;
    if (::epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, fd, &e) != 0 &&
        (errno != EEXIST || ::epoll_ctl(epoll_fd_, EPOLL_CTL_MOD, fd, &e) != 0)) {
      return -1;
    }
    epoll_watched_fd_ = fd;
  }
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(timeout.count() / 1000000000);
  ts.tv_nsec = static_cast<long>(timeout.count() % 1000000000);
  epoll_event got{};
  const int n = ::epoll_pwait2(epoll_fd_, &got, 1, &ts, nullptr);
  if (n < 0) return errno == EINTR ? 0 : -1;
  return n == 0 ? 0 : static_cast<int>(got.events);
}

void SerialTransport::open_path() {
  const int fd = ::open(path_.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) throw_open_error(path_, errno);
  configure(fd);
}

void SerialTransport::configure(int fd) {
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) {
    const int e = errno;
    ::close(fd);
    throw LinkError(LinkErrorKind::kIo,
                    "link: " + name_ + " is not a serial device (" + std::strerror(e) + ")");
  }
  // Raw 8N1: no echo, no line editing, no CR/LF translation, no software flow control;
  // reads return whatever arrived. VMIN=1 (not 0): with VMIN=0/VTIME=0 an empty tty's
  // read() returns 0 even under O_NONBLOCK, which Asio (rightly) takes for end of file;
  // with VMIN=1 it is EAGAIN and Asio's reactor waits.
  ::cfmakeraw(&tio);
  tio.c_cflag |= CLOCAL | CREAD;
  tio.c_cflag &= ~static_cast<tcflag_t>(CSTOPB | CRTSCTS);
  tio.c_cc[VMIN] = 1;
  tio.c_cc[VTIME] = 0;
  ::tcsetattr(fd, TCSANOW, &tio);
  // Low latency (8250/FTDI drivers; cdc-acm and pty have no such setting: ENOTTY, ignored).
  serial_struct ss{};
  if (::ioctl(fd, TIOCGSERIAL, &ss) == 0) {
    ss.flags |= ASYNC_LOW_LATENCY;
    ::ioctl(fd, TIOCSSERIAL, &ss);
  }
  // Stale bytes from before this session (an old run, a boot banner) would be decoded
  // as garbage frames; drop them.
  ::tcflush(fd, TCIOFLUSH);
  // Non-blocking (a pty master from openpty is not): the zero-timeout read never waits
  // for bytes.
  ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) | O_NONBLOCK);
  boost::system::error_code ec;
  port_.assign(fd, ec);
  if (ec) {
    ::close(fd);
    throw LinkError(LinkErrorKind::kIo, "link: cannot use " + name_ + ": " + ec.message());
  }
  // Baud rate matters on real UARTs only (USB CDC ignores it; ptys accept any).
  port_.set_option(asio::serial_port_base::baud_rate(options_.baud), ec);
  port_.set_option(asio::serial_port_base::character_size(8), ec);
  port_.set_option(asio::serial_port_base::parity(asio::serial_port_base::parity::none), ec);
  port_.set_option(asio::serial_port_base::stop_bits(asio::serial_port_base::stop_bits::one), ec);
  port_.set_option(asio::serial_port_base::flow_control(asio::serial_port_base::flow_control::none),
                   ec);
  disconnected_ = false;
  epoll_watched_fd_ =
      -1;  // a new port: registered again at the next wait (a closed fd left the epoll set)
}

void SerialTransport::fail_disconnected(const std::string& what) {
  disconnected_ = true;
  boost::system::error_code ignored;
  port_.close(ignored);
  std::string hint = path_.empty() ? "" : " (--reconnect waits for it to come back)";
  throw LinkError(LinkErrorKind::kDisconnected,
                  "link: device " + name_ + " disconnected: " + what + hint);
}

void SerialTransport::write(const uint8_t* data, size_t n) {
  if (disconnected_ || !port_.is_open()) fail_disconnected("write on a closed link");
  boost::system::error_code ec;
  size_t written = 0;
  bool done = false;
  asio::async_write(port_, asio::buffer(data, n),
                    [&](const boost::system::error_code& e, size_t k) {
                      ec = e;
                      written = k;
                      done = true;
                    });
  io_.restart();
  io_.run_for(write_timeout_);
  if (!done) {
    port_.cancel(ec);
    io_.restart();
    io_.run();
    stats_.bytes_written += written;
    throw LinkError(LinkErrorKind::kTimeout, "link: " + name_ + " did not accept data for " +
                                                 std::to_string(write_timeout_.count()) +
                                                 " ms (MCU not reading?)");
  }
  stats_.bytes_written += written;
  if (ec) {
    if (is_disconnect(ec)) fail_disconnected(ec.message());
    throw LinkError(LinkErrorKind::kIo, "link: write to " + name_ + " failed: " + ec.message());
  }
}

size_t SerialTransport::read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) {
  if (disconnected_ || !port_.is_open()) fail_disconnected("read on a closed link");
  if (cap == 0) return 0;
  // With nothing in the line discipline's buffer yet, read() and poll() on a tty wait
  // until its kernel worker has moved the pending bytes, which a busy machine schedules
  // late (docs/link.md, "Pseudo-terminal latency"): the caller would be stuck past its
  // timeout. So wait for readiness on an edge-triggered epoll (no such wait) and read
  // only once bytes are decoded; a hang-up or an error is left to the read below.
  const int fd = port_.native_handle();
  if (timeout.count() <= 0) {
    // The busy poll's read (docs/link.md, "Poll modes"): a plain non-blocking read().
    // With nothing decoded but bytes pending in the pty's flip buffer, the kernel waits
    // in it for its worker to move them (the CPU is then free for that worker, which
    // a spin on FIONREAD would keep from running); otherwise it returns at once.
    const ssize_t n = ::read(fd, out, cap);
    if (n > 0) {
      stats_.bytes_read += static_cast<size_t>(n);
      return static_cast<size_t>(n);
    }
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) return 0;
    const int err = n == 0 ? 0 : errno;
    if (n == 0 || err == EIO || err == ENXIO || err == ENODEV)
      fail_disconnected(n == 0 ? "end of file (hang-up)" : std::strerror(err));
    throw LinkError(LinkErrorKind::kIo,
                    "link: read from " + name_ + " failed: " + std::strerror(err));
  }
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    int avail = 0;
    if (::ioctl(fd, FIONREAD, &avail) != 0 || avail > 0) break;
    const auto left = deadline - std::chrono::steady_clock::now();
    if (left <= std::chrono::steady_clock::duration::zero()) return 0;
    const int ev = wait_readable(fd, std::chrono::duration_cast<std::chrono::nanoseconds>(left));
    if (ev < 0) break;                                          // no epoll: the plain read
    if ((ev & (EPOLLHUP | EPOLLERR | EPOLLRDHUP)) != 0) break;  // report it
  }
  timeout =
      std::max(std::chrono::microseconds(0), std::chrono::duration_cast<std::chrono::microseconds>(
                                                 deadline - std::chrono::steady_clock::now()));
  boost::system::error_code ec;
  size_t got = 0;
  bool done = false;
  port_.async_read_some(asio::buffer(out, cap), [&](const boost::system::error_code& e, size_t k) {
    ec = e;
    got = k;
    done = true;
  });
  io_.restart();
  io_.run_for(timeout);
  if (!done) {
    boost::system::error_code ignored;
    port_.cancel(ignored);
    io_.restart();
    io_.run();  // the handler runs now: aborted, or with bytes that raced the cancel
  }
  if (ec == asio::error::operation_aborted) return got;
  if (ec) {
    if (is_disconnect(ec))
      fail_disconnected(ec == asio::error::eof ? "end of file (hang-up)" : ec.message());
    throw LinkError(LinkErrorKind::kIo, "link: read from " + name_ + " failed: " + ec.message());
  }
  stats_.bytes_read += got;
  return got;
}

std::string SerialTransport::describe() const {
  return "serial " + name_;
}

bool SerialTransport::reconnect(std::chrono::milliseconds timeout) {
  if (path_.empty()) return false;
  boost::system::error_code ignored;
  port_.close(ignored);
  disconnected_ = true;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    const int fd = ::open(path_.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (fd >= 0) {
      try {
        configure(fd);
      } catch (const LinkError&) {
        // Node exists but is not usable yet (udev still setting it up): keep waiting.
        if (std::chrono::steady_clock::now() >= deadline) return false;
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        continue;
      }
      ++stats_.reconnects;
      return true;
    }
    if (errno == EACCES || errno == EPERM) throw_open_error(path_, errno);
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

}  // namespace nmpcm::link
