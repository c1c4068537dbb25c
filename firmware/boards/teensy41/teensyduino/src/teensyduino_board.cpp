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
  Serial.begin(115200);  // USB CDC: the rate is ignored
}

size_t TeensyduinoBoard::read(uint8_t* out, size_t capacity) {
  size_t n = 0;
  while (n < capacity && Serial.available() > 0) {
    const int b = Serial.read();
    if (b < 0) break;
    out[n++] = static_cast<uint8_t>(b);
  }
  return n;
}

size_t TeensyduinoBoard::write(const uint8_t* data, size_t n) {
  const size_t sent = Serial.write(data, n);
  Serial.send_now();  // a frame is a unit: do not wait for the USB packet timer
  return sent;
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
