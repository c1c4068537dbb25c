// The board interface of the NMPCM firmware: everything the portable App needs
// from the hardware, and nothing else. One implementation per board
// (host/EmulatedMcu, qemu_m7, teensy41). Virtual functions without RTTI: one
// indirect call per use, negligible next to a solve.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nmpcm/protocol/messages.hpp"

namespace nmpcm::app {

/// Static facts about a board, reported in HelloAck.
struct BoardInfo {
  protocol::Board board = protocol::Board::kHost;  // which board this is
  uint32_t cpu_hz = 0;                             // [Hz] rate of cycles() (host: 1e9, cycles = ns)
  uint32_t boot_counter = 1;  // increments on every MCU reset (kept by the board)
  uint32_t capabilities = 0;  // extra protocol::Capability bits (e.g. kCapInstructionCount)
  // [us] How late the board's main loop may run the App's time-driven work: the longest
  // gap between two App::poll()/service() passes while no valid SensorFrame arrives, or,
  // for a board that sleeps until App::next_deadline_us(), how late after it it may wake.
  // The sensor-timeout failsafe latches this much before the timeout (at most half of it),
  // so that the motors are safe no later than the timeout after the last valid frame
  // (docs/reliability.md, "Failsafe latency").
  uint32_t service_bound_us = 0;
};

/// What the App calls on the board. Implementations must not block in write() for
/// longer than the link needs, and must never call back into the App.
class Board {
 public:
  virtual ~Board() = default;

  /// Copies up to capacity received bytes into out; returns how many (0: none pending).
  virtual size_t read(uint8_t* out, size_t capacity) = 0;
  /// Queues n bytes for transmission; returns how many were accepted (n unless the
  /// link buffer is full; the App counts the shortfall).
  virtual size_t write(const uint8_t* data, size_t n) = 0;
  /// MCU time [us], monotonic. The only clock the App's decisions use.
  virtual uint64_t now_us() = 0;
  /// Free-running cycle counter (wraps) at BoardInfo::cpu_hz; only used to report
  /// solve_cycles / solve_us, never for control decisions (lockstep determinism).
  virtual uint32_t cycles() = 0;
  /// Applies rotor speed commands [rad/s], rotor order of quad_params.hpp. The App
  /// guarantees finite values in [0, rotor max]; 0 is the safe command.
  virtual void set_motors(const float rotor_radps[4]) = 0;
  /// Optional status LED.
  virtual void set_led(bool /*on*/) {}
  /// Bytes of stack never written since boot (the board paints the stack at reset);
  /// UINT32_MAX when the board cannot measure it.
  virtual uint32_t stack_free_bytes() { return UINT32_MAX; }
  /// Static board facts.
  virtual BoardInfo info() const = 0;
};

}  // namespace nmpcm::app
