// Links to a firmware process the rig starts: the host board executable on a
// pseudo-terminal pair ("pty") and the Cortex-M7 image under QEMU ("qemu"). The
// process lives exactly as long as the transport (see ChildProcess).
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "nmpcm/link/child_process.hpp"
#include "nmpcm/link/serial_transport.hpp"
#include "nmpcm/link/transport.hpp"

namespace nmpcm::link {

// A SerialTransport plus the process at its other end. A read/write failure, or a read
// timeout while the process has exited, is reported as kDisconnected naming the process
// and how it ended.
class ProcessTransport : public Transport {
 public:
  void write(const uint8_t* data, size_t n) override;
  size_t read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) override;
  std::string describe() const override;
  int mcu_pid() const override { return static_cast<int>(child_.pid()); }

  // The firmware process (pid, running(), stop()).
  ChildProcess& process() { return child_; }
  // The device the rig talks on (a /dev/pts/N).
  const std::string& device() const { return device_; }

 protected:
  ProcessTransport() = default;
  [[noreturn]] void fail_exited();
  virtual std::string diagnostics() { return ""; }

  std::string kind_;  // "pty" / "qemu"
  std::string device_;
  ChildProcess child_;
  std::unique_ptr<SerialTransport> serial_;
};

// "pty": openpty(); the child (nmpcm-mcu-host) gets one end, the rig the other. An
// executable named nmpcm-mcu-host also gets "--boot-counter N" (LinkOptions::boot_counter,
// +1 after each reset_mcu()).
// Default: the child's stdin/stdout is the pty master and the rig opens the slave
// /dev/pts/N by path through SerialTransport, exactly as it opens a USB device.
class PtyTransport : public ProcessTransport {
 public:
  // How the child is connected.
  enum class ChildEnd : uint8_t {
    kStdioMaster,  // child stdin/stdout = master; rig opens the slave path (default)
    kDeviceArg,    // child gets "--device /dev/pts/N"; rig keeps the master
  };
  PtyTransport(const std::string& exe, const LinkOptions& options,
               ChildEnd end = ChildEnd::kStdioMaster);
  ~PtyTransport() override;
  size_t read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) override;
  // MCU reset: the firmware process is stopped and started again on a fresh pty.
  bool reset_mcu() override;

 private:
  void start();
  void close_held_slave();
  std::string exe_;
  LinkOptions options_;
  ChildEnd end_;
  uint32_t boot_counter_;   // passed to nmpcm-mcu-host as --boot-counter
  int held_slave_fd_ = -1;  // kDeviceArg: kept open until the child spoke (no early EIO)
};

// "qemu": qemu-system-arm -M mps2-an500 -cpu cortex-m7 -icount shift=N -kernel IMAGE
// -display none -monitor none -serial pty; the /dev/pts/N of UART0 is parsed from QEMU's
// "char device redirected to" line.
class QemuTransport : public ProcessTransport {
 public:
  QemuTransport(const std::string& image, const LinkOptions& options);
  ~QemuTransport() override;
  // MCU reset: QEMU is stopped and started again (a cold boot of the image).
  bool reset_mcu() override;
  // Also drains QEMU's output pipe so a chatty QEMU never blocks on it.
  size_t read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) override;
  // QEMU's output so far (diagnostics), last few kB.
  const std::string& qemu_output() const { return qemu_output_; }

 private:
  std::string diagnostics() override;
  void drain_output();
  void start();
  void stop();
  std::string image_;
  LinkOptions options_;
  int output_fd_ = -1;
  std::string qemu_output_;
};

// Path of a QEMU "char device redirected to /dev/pts/N" line in text, or "".
std::string parse_qemu_pty(const std::string& qemu_output);

}  // namespace nmpcm::link
