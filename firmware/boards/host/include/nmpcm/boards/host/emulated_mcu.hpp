// The NMPCM firmware compiled for the host: one App over an in-memory board,
// for the rig's in-process emulated MCU and for the nmpcm-mcu-host executable.
// Host code: may allocate (the App itself never does).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>

namespace nmpcm::boards::host {

/// BoardInfo::service_bound_us of the host boards (docs/reliability.md, "Failsafe latency").
/// EmulatedMcu: 0, set_time_us() runs the App at its failsafe deadline exactly (an ideal
/// board that wakes on time). nmpcm-mcu-host: its loop sleeps until the App's deadline
/// (at most 2 ms, kMcuHostLoopPeriodUs) and a Linux process wakes up to a few ms late: on
/// the 2-vCPU VM we develop on, `nmpcm-rig wakeup --interval-us 2000 --duration 20` gave
/// p99 213 us, p99.9 1.37 ms, max 3.37 ms even under SCHED_FIFO (load 2), and 1 ms (the
/// first choice) left 2-3 of 100 failsafe trials late. A host that stalls the process
/// longer than 4 ms is late, and the failsafe-latency figure shows it.
inline constexpr uint32_t kEmulatedServiceBoundUs = 0;
inline constexpr uint32_t kMcuHostServiceBoundUs = 4000;
inline constexpr uint32_t kMcuHostLoopPeriodUs = 2000;

/// Where solve_cycles come from.
enum class CycleSource : uint8_t {
  kRealClock,  // steady clock in ns (cpu_hz = 1e9): real solve times (default)
  kVirtual,    // derived from the virtual MCU time (ns = us * 1000): bit-exact repeatable output
};

/// One emulated MCU: an App over a board whose clock is set by the caller (lockstep)
/// and whose serial link is two byte queues. Not thread-safe; one thread per instance.
class EmulatedMcu {
 public:
  /// boot_counter is reported in HelloAck/Status; reset() increments it.
  explicit EmulatedMcu(uint32_t boot_counter = 1, CycleSource cycles = CycleSource::kRealClock);
  ~EmulatedMcu();
  EmulatedMcu(const EmulatedMcu&) = delete;
  EmulatedMcu& operator=(const EmulatedMcu&) = delete;

  /// Sets the MCU clock [us] (must not go backwards; earlier values are ignored)
  /// and runs the App's time-driven work (failsafe timeout, Status). If the App's
  /// failsafe deadline (App::next_deadline_us()) falls before t_us, the work runs at the
  /// deadline first, as on a board whose main loop wakes on time.
  void set_time_us(uint64_t t_us);
  /// Host -> MCU bytes; the App handles them synchronously (a SensorFrame is answered
  /// before this returns).
  void receive(const uint8_t* data, size_t n);
  /// MCU -> host bytes produced so far, up to capacity (drains them). Returns the count.
  size_t transmit(uint8_t* out, size_t capacity);
  /// Bytes waiting in transmit().
  size_t pending_tx() const;
  /// MCU reset: new boot counter, App state lost, motors to the safe command.
  void reset();

  /// Current MCU time [us].
  uint64_t time_us() const;
  /// Boot counter now in use.
  uint32_t boot_counter() const;
  /// The rotor speeds [rad/s] the App last applied to its motors (0 = safe command).
  void motors(float rotor_radps[4]) const;
  /// 1 when the App is armed and not in failsafe.
  bool armed() const;
  /// Latched protocol::FailsafeReason as a number (0 = none).
  uint8_t failsafe() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace nmpcm::boards::host
