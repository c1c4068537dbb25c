// The rig's byte links. Every way of reaching an MCU (in-process emulation, the host
// board executable on a pseudo-terminal, the Cortex-M7 image under QEMU, a real board
// on USB serial) is a Transport: bytes in, bytes out, nothing protocol-specific. The
// rig frames and decodes with nmpcm::protocol on top; only the byte link differs.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace nmpcm::link {

// Why a link failed; the message of LinkError says it for a human.
enum class LinkErrorKind : uint8_t {
  kBadSpec,         // unknown --mcu spec
  kNotFound,        // device path / executable / image / qemu binary missing
  kPermission,      // EACCES / EPERM opening the device
  kDisconnected,    // peer went away (EOF, EIO, hang-up, child exited)
  kTimeout,         // the link did not come up within its timeout
  kSpawnFailed,     // fork/exec of the firmware process failed
  kIo,              // any other OS error
  kNotImplemented,  // the spec is valid but this build lacks the part behind it
};

// Thrown by transports; what() is a message a user can act on (it names the device).
class LinkError : public std::runtime_error {
 public:
  LinkError(LinkErrorKind kind, const std::string& message)
      : std::runtime_error(message), kind_(kind) {}
  // Category of the failure, for callers that react differently (e.g. reconnect).
  LinkErrorKind kind() const { return kind_; }

 private:
  LinkErrorKind kind_;
};

// Byte counters every transport keeps.
struct TransportStats {
  uint64_t bytes_written = 0;  // [B] handed to the link
  uint64_t bytes_read = 0;     // [B] returned by read()
  uint32_t reconnects = 0;     // [-] successful reconnect() calls
};

// One byte link to one MCU. Not thread-safe: one owner (the rig's session loop).
class Transport {
 public:
  virtual ~Transport();

  // Writes all n bytes (blocking until the OS took them). Throws LinkError on disconnect.
  virtual void write(const uint8_t* data, size_t n) = 0;

  // Reads up to cap bytes; waits at most timeout for the first byte, then returns what
  // is available without waiting further. Returns 0 on timeout. Throws LinkError
  // (kind kDisconnected) when the peer is gone. A zero timeout never waits (the busy
  // poll of real-time mode calls it in a spin).
  virtual size_t read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) = 0;

  // Human-readable description, e.g. "pty /dev/pts/7 -> nmpcm-mcu-host (pid 1234)".
  virtual std::string describe() const = 0;

  // Waits up to timeout for the device to come back after a disconnect and reopens it.
  // Returns false if it did not come back (or this link cannot reconnect).
  virtual bool reconnect(std::chrono::milliseconds timeout);

  // In-process MCUs run on a clock the rig drives (virtual time in lockstep); this sets
  // it before bytes are delivered. Byte links to real/emulated processes ignore it.
  virtual void set_mcu_time_us(uint64_t t_us);

  // True when set_mcu_time_us() drives the MCU clock (the emulated link).
  virtual bool has_virtual_clock() const { return false; }

  // Resets the MCU (the fault layer's mcu-reset-at): a firmware process is restarted, an
  // in-process MCU reset. The rig then sees a new Hello. False if this link cannot.
  virtual bool reset_mcu();

  // The firmware's process id when it runs on this machine (pty, qemu), else -1: the
  // real-time mode pins it to its own CPU (rig RealtimeGuard).
  virtual int mcu_pid() const { return -1; }

  // Byte counters.
  const TransportStats& stats() const { return stats_; }

 protected:
  TransportStats stats_;
};

// What open_transport needs besides the spec. Empty paths mean "find the default".
struct LinkOptions {
  // pty: the host board executable (default: nmpcm-mcu-host next to the running program,
  // then build/bin/nmpcm-mcu-host).
  std::string firmware_host_exe;
  std::vector<std::string> firmware_args;  // extra arguments for it
  // pty: an executable named nmpcm-mcu-host also gets `--poll MODE` ("sleep" | "busy",
  // docs/link.md "Poll modes"); empty: not passed (its default, sleep).
  std::string mcu_poll;
  // qemu: the Cortex-M7 image (.elf), the QEMU binary, machine and CPU.
  std::string qemu_image;
  std::string qemu_binary = "qemu-system-arm";
  std::string qemu_machine = "mps2-an500";
  std::string qemu_cpu = "cortex-m7";
  int qemu_icount_shift = 0;  // -icount shift=N: 2^N ns per instruction (0 = 1 GIPS virtual)
  // serial: line speed (ignored by USB CDC devices, which run at USB speed).
  uint32_t baud = 115200;
  // serial: wait for the device to come back after a disconnect (--reconnect).
  bool reconnect = false;
  std::chrono::milliseconds reconnect_timeout{30000};
  // How long to wait for a spawned firmware to expose its device.
  std::chrono::milliseconds open_timeout{10000};
  // emulated: boot counter of the in-process MCU.
  uint32_t boot_counter = 1;
};

// Opens a link: mcu_spec = "emulated" | "pty" | "qemu" | "serial:/dev/ttyACM0" (any path).
// Starts the firmware process for pty/qemu (stopped when the transport is destroyed).
// Throws LinkError with an actionable message.
std::unique_ptr<Transport> open_transport(const std::string& mcu_spec, const LinkOptions& options);

// The spec names open_transport understands, for --help texts.
std::vector<std::string> transport_specs();

// Serial link to a device path (raw 8N1, flushed on open, low-latency where the driver
// has it). Used for "serial:PATH" and underneath pty/qemu. Throws LinkError.
std::unique_ptr<Transport> open_serial(const std::string& device_path, const LinkOptions& options);

// The QEMU board image open_transport("qemu") uses when LinkOptions::qemu_image is empty.
std::string default_qemu_image();

// Cortex-M7 timing under QEMU (-icount): the firmware counts instructions per tick;
// the rig turns them into a control delay with a cycles-per-instruction figure.
inline constexpr double kDefaultCpi = 2.74;        // [cycles/instr] the paper's calibration
inline constexpr double kCortexM7ClockHz = 600e6;  // [Hz] Teensy 4.1

// Control delay [s] of `instructions` at `cpi` cycles per instruction on a `cpu_hz` core.
inline double qemu_delay_s(uint64_t instructions, double cpi = kDefaultCpi,
                           double cpu_hz = kCortexM7ClockHz) {
  return static_cast<double>(instructions) * cpi / cpu_hz;
}

}  // namespace nmpcm::link
