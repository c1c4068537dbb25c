// Boost.Asio serial_port link: a real MCU on USB serial ("serial:PATH"), and the rig's
// end of the pty/qemu links. Raw 8N1, no flow control, flushed on open, low-latency
// where the driver has it, O_CLOEXEC so firmware processes never inherit it.
#pragma once

#include <boost/asio/io_context.hpp>
#include <boost/asio/serial_port.hpp>

#include <chrono>
#include <string>

#include "nmpcm/link/transport.hpp"

namespace nmpcm::link {

class SerialTransport : public Transport {
 public:
  // Opens device_path. Throws LinkError: kNotFound (no such device), kPermission (EACCES,
  // with the dialout / udev-rule hint), kIo (busy, not a tty, ...).
  SerialTransport(const std::string& device_path, const LinkOptions& options);
  // Takes ownership of an already open tty fd (e.g. a pty master); `name` for messages.
  SerialTransport(int fd, const std::string& name, const LinkOptions& options);
  ~SerialTransport() override;

  void write(const uint8_t* data, size_t n) override;
  size_t read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) override;
  std::string describe() const override;
  // Closes the port and waits up to timeout for device_path to reappear, then reopens it
  // (same path: a re-enumerated USB device, or a re-pointed symlink). False on timeout or
  // for an fd-based port.
  bool reconnect(std::chrono::milliseconds timeout) override;

  // The device path ("" for an fd-based port).
  const std::string& path() const { return path_; }
  // True after a disconnect was detected and before a successful reconnect.
  bool disconnected() const { return disconnected_; }
  // Timeout for one write() to be accepted by the OS.
  void set_write_timeout(std::chrono::milliseconds t) { write_timeout_ = t; }

 private:
  void open_path();
  void configure(int fd);
  [[noreturn]] void fail_disconnected(const std::string& what);
  // Waits up to timeout for fd to become readable (edge-triggered epoll): the events
  // seen, 0 on timeout, -1 if epoll cannot be used.
  int wait_readable(int fd, std::chrono::nanoseconds timeout);

  boost::asio::io_context io_;
  boost::asio::serial_port port_;
  std::string path_;
  std::string name_;
  LinkOptions options_;
  bool disconnected_ = false;
  std::chrono::milliseconds write_timeout_{2000};
  int epoll_fd_ = -1;
  int epoll_watched_fd_ = -1;
};

}  // namespace nmpcm::link
