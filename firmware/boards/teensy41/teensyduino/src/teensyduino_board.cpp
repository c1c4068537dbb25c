// TeensyduinoBoard: the Board interface over Teensyduino's API (see the header).
#include "teensyduino_board.hpp"

#include <Arduino.h>

namespace nmpcm::boards::teensy41 {
namespace {
constexpr uint8_t kLedPin = 13;
constexpr int kPwmBits = 12;
constexpr float kPwmCounts = 4096.0f;
}  // namespace

void TeensyduinoBoard::begin() {
  pinMode(kLedPin, OUTPUT);
  digitalWrite(kLedPin, LOW);
  // The cycle counter (Teensyduino enables it at startup; repeated here so the
  // glue does not depend on that).
  ARM_DEMCR |= ARM_DEMCR_TRCENA;
  ARM_DWT_CTRL |= ARM_DWT_CTRL_CYCCNTENA;
  analogWriteResolution(kPwmBits);
  for (uint8_t pin : esc_.pins) {
    analogWriteFrequency(pin, esc_.frequency_hz);
    analogWrite(pin, static_cast<int>(duty_for(0.0f)));
  }
  // Last: the core's begin() waits up to 2 s for the host to open the port, and the
  // ESCs must see the stop pulse during that wait.
  Serial.begin(115200);  // USB CDC: the rate is ignored
  Serial.setTimeout(0);  // readBytes() returns what is there, never waits
}

size_t TeensyduinoBoard::read(uint8_t* out, size_t capacity) {
  pump_tx();
  const int pending = Serial.available();
  if (pending <= 0 || capacity == 0) return 0;
  const size_t want =
      static_cast<size_t>(pending) < capacity ? static_cast<size_t>(pending) : capacity;
  return Serial.readBytes(reinterpret_cast<char*>(out), want);
}

size_t TeensyduinoBoard::write(const uint8_t* data, size_t n) {
  // All or nothing: a frame cut short would only cost the host a CRC error.
  if (n > kTxQueueBytes - tx_count_) {
    pump_tx();
    if (n > kTxQueueBytes - tx_count_) return 0;
  }
  size_t tail = (tx_head_ + tx_count_) % kTxQueueBytes;
  for (size_t i = 0; i < n; ++i) {
    tx_queue_[tail] = data[i];
    tail = tail + 1 == kTxQueueBytes ? 0 : tail + 1;
  }
  tx_count_ += n;
  pump_tx();
  return n;
}

void TeensyduinoBoard::pump_tx() {
  if (tx_count_ == 0) return;
  const int free_bytes = Serial.availableForWrite();
  size_t room = free_bytes > 0 ? static_cast<size_t>(free_bytes) : 0;
  bool sent_any = false;
  while (tx_count_ > 0 && room > 0) {
    size_t chunk = kTxQueueBytes - tx_head_;  // contiguous run from the oldest byte
    if (chunk > tx_count_) chunk = tx_count_;
    if (chunk > room) chunk = room;
    const size_t sent = Serial.write(tx_queue_ + tx_head_, chunk);
    if (sent == 0) break;  // not configured (no host): keep the bytes
    sent_any = true;
    tx_head_ = (tx_head_ + sent) % kTxQueueBytes;
    tx_count_ -= sent;
    room -= sent;
    if (sent < chunk) break;
  }
  // A frame is a unit: do not wait for the core's USB packet timer.
  if (sent_any) Serial.send_now();
}

uint64_t TeensyduinoBoard::now_us() {
  const uint32_t t = micros();
  if (t < last_micros_) ++micros_wraps_;
  last_micros_ = t;
  return (static_cast<uint64_t>(micros_wraps_) << 32) | t;
}

uint32_t TeensyduinoBoard::cycles() {
  return ARM_DWT_CYCCNT;
}

uint32_t TeensyduinoBoard::duty_for(float rotor_radps) const {
  float f = rotor_radps / esc_.rotor_max_radps;
  f = f < 0.0f ? 0.0f : (f > 1.0f ? 1.0f : f);
  const float pulse_us = esc_.min_pulse_us + f * (esc_.max_pulse_us - esc_.min_pulse_us);
  const float period_us = 1.0e6f / esc_.frequency_hz;
  return static_cast<uint32_t>(pulse_us / period_us * kPwmCounts + 0.5f);
}

void TeensyduinoBoard::set_motors(const float rotor_radps[4]) {
  for (int i = 0; i < 4; ++i) analogWrite(esc_.pins[i], static_cast<int>(duty_for(rotor_radps[i])));
}

void TeensyduinoBoard::set_led(bool on) {
  if (on) {
    digitalWrite(kLedPin, HIGH);
  } else {
    digitalWrite(kLedPin, LOW);
  }
}

app::BoardInfo TeensyduinoBoard::info() const {
  app::BoardInfo b;
  b.board = protocol::Board::kTeensy41;
  b.cpu_hz = F_CPU_ACTUAL;
  b.boot_counter = 1;
  b.capabilities = 0;
  b.service_bound_us = kServiceBoundUs;
  return b;
}

}  // namespace nmpcm::boards::teensy41
