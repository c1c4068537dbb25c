// The App's Board over the Teensyduino core: USB serial (`Serial`, USB CDC, the
// baud rate is ignored), micros(), ARM_DWT_CYCCNT at F_CPU_ACTUAL (600 MHz by
// default), ESC PWM on four pins, the LED on pin 13.
//
// The USB port never blocks the loop: the core's Serial.write() waits (up to
// 120 ms) when its transmit buffers are full, so this glue hands it only what
// Serial.availableForWrite() reports free and keeps the rest in a bounded queue
// of its own; a frame that does not fit in that queue is refused whole (the App
// counts it in tx_shortfalls), so the host only ever sees whole frames. Reads
// take every pending byte in one Serial.readBytes() (timeout 0).
//
// Built against the real core by scripts/check_teensy_core.sh; compile-checked
// in the cross build against compile_check/Arduino.h (declarations of exactly
// what this glue calls) and tested on the host over a fake of those calls
// (tests/firmware/teensyduino).
#pragma once

#include <cstddef>
#include <cstdint>

#include "nmpcm/app/board.hpp"

namespace nmpcm::boards::teensy41 {

// ESC outputs: standard servo-style PWM, 400 Hz, 1000 us (stop) .. 2000 us (full).
struct EscConfig {
  uint8_t pins[4] = {2, 3, 4, 5};  // rotor order of quad_params.hpp
  float frequency_hz = 400.0f;
  float min_pulse_us = 1000.0f;
  float max_pulse_us = 2000.0f;
  float rotor_max_radps = 1000.0f;  // = core::Mixer's default rotor limit
};

class TeensyduinoBoard final : public app::Board {
 public:
  // BoardInfo::service_bound_us: Arduino's main calls loop() (App::poll()) again as soon
  // as it returns, with only the core's yield() (USB serial events) in between; 1000 us
  // bounds that with room (not measured: no board here).
  static constexpr uint32_t kServiceBoundUs = 1000;
  // [bytes] The glue's transmit queue, in front of the core's 4 x 2 kB USB buffers:
  // 15 of the largest frames (134 B), 21 ms of MotorCommands (94 B) at 1 kHz.
  static constexpr size_t kTxQueueBytes = 2048;

  explicit TeensyduinoBoard(const EscConfig& esc = EscConfig{}) : esc_(esc) {}

  // Pins, PWM, the cycle counter; ESCs to the stop pulse. Call from setup().
  void begin();
  size_t read(uint8_t* out, size_t capacity) override;
  size_t write(const uint8_t* data, size_t n) override;
  uint64_t now_us() override;
  uint32_t cycles() override;
  void set_motors(const float rotor_radps[4]) override;
  void set_led(bool on) override;
  app::BoardInfo info() const override;

  // PWM compare value for a rotor speed (12-bit resolution).
  uint32_t duty_for(float rotor_radps) const;
  // Hands queued bytes to the core, at most Serial.availableForWrite() of them (never a
  // write that could wait); then Serial.send_now(). read() and write() call it.
  void pump_tx();
  // Bytes waiting in the glue's transmit queue.
  size_t tx_queued() const { return tx_count_; }

 private:
  EscConfig esc_;
  uint8_t tx_queue_[kTxQueueBytes] = {};
  size_t tx_head_ = 0;   // index of the oldest queued byte
  size_t tx_count_ = 0;  // queued bytes
  uint32_t last_micros_ = 0;
  uint32_t micros_wraps_ = 0;
};

}  // namespace nmpcm::boards::teensy41
