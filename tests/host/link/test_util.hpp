// Shared helpers for the link tests: a pseudo-terminal whose master end plays the MCU.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <termios.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "nmpcm/link/transport.hpp"

namespace nmpcm::link::testing {

// Reads from t until want bytes arrived or timeout passed; returns what arrived.
inline std::vector<uint8_t> read_n(Transport& t, size_t want, std::chrono::milliseconds timeout) {
  std::vector<uint8_t> got;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (got.size() < want && std::chrono::steady_clock::now() < deadline) {
    uint8_t buf[256];
    const size_t n = t.read(buf, sizeof buf, std::chrono::milliseconds(20));
    got.insert(got.end(), buf, buf + n);
  }
  return got;
}

// One openpty pair: the test holds the master (the "MCU"), the code under test opens
// slave_path() like a USB device.
class FakeMcuPty {
 public:
  FakeMcuPty() {
    termios raw{};
    ::cfmakeraw(&raw);
    char name[128] = {};
    if (::openpty(&master_, &slave_, name, &raw, nullptr) != 0) return;
    ::fcntl(master_, F_SETFD, FD_CLOEXEC);
    ::fcntl(slave_, F_SETFD, FD_CLOEXEC);
    path_ = name;
  }
  ~FakeMcuPty() { close_all(); }
  FakeMcuPty(const FakeMcuPty&) = delete;
  FakeMcuPty& operator=(const FakeMcuPty&) = delete;

  bool ok() const { return master_ >= 0; }
  const std::string& slave_path() const { return path_; }
  int master() const { return master_; }
  // Drops the test's own slave fd so that, once the code under test closes its end too,
  // the master sees the hang-up (and a hang-up of the master reaches the code's end).
  void close_slave() {
    if (slave_ >= 0) ::close(slave_);
    slave_ = -1;
  }
  // The MCU unplugged: master closed (the code under test sees EOF / EIO).
  void hang_up() {
    close_slave();
    if (master_ >= 0) ::close(master_);
    master_ = -1;
  }
  void close_all() { hang_up(); }

  // Writes all bytes from the MCU side.
  bool send(const std::vector<uint8_t>& bytes) {
    size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::write(master_, bytes.data() + done, bytes.size() - done);
      if (n <= 0) return false;
      done += static_cast<size_t>(n);
    }
    return true;
  }
  // Reads until `want` bytes arrived or timeout.
  std::vector<uint8_t> receive(size_t want, std::chrono::milliseconds timeout) {
    std::vector<uint8_t> got;
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (got.size() < want) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) break;
      pollfd p{master_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
      uint8_t buf[512];
      const ssize_t n = ::read(master_, buf, sizeof buf);
      if (n <= 0) break;
      got.insert(got.end(), buf, buf + n);
    }
    return got;
  }

 private:
  int master_ = -1;
  int slave_ = -1;
  std::string path_;
};

// A fresh directory under /tmp, removed (non-recursively, files first) by the test.
inline std::string make_temp_dir() {
  char tmpl[] = "/tmp/nmpcm-link-XXXXXX";
  const char* d = ::mkdtemp(tmpl);
  return d ? std::string(d) : std::string();
}

}  // namespace nmpcm::link::testing
