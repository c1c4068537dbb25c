// Definitions of compile_check/Arduino.h's declarations over fake_arduino::Fake.
#include "fake_arduino.hpp"

#include <Arduino.h>

#include <algorithm>

namespace fake_arduino {
namespace {
Fake g_fake;
void cost() {
  g_fake.now_us += kCallCostUs;
}
}  // namespace

Fake& fake() {
  return g_fake;
}
void reset() {
  g_fake = Fake{};
}

}  // namespace fake_arduino

using fake_arduino::fake;

volatile uint32_t F_CPU_ACTUAL = 600000000u;
volatile uint32_t stand_in_arm_demcr = 0;
volatile uint32_t stand_in_arm_dwt_ctrl = 0;
volatile uint32_t stand_in_arm_dwt_cyccnt = 0;
usb_serial_class Serial;

void pinMode(uint8_t, uint8_t) {
  fake_arduino::cost();
}
void digitalWrite(uint8_t pin, uint8_t val) {
  fake_arduino::cost();
  fake().digital[pin] = val;
}
uint32_t analogWriteResolution(uint32_t bits) {
  const uint32_t old = fake().analog_resolution;
  fake().analog_resolution = bits;
  return old;
}
void analogWriteFrequency(uint8_t pin, float frequency) {
  fake().pins[pin].frequency_hz = frequency;
}
void analogWrite(uint8_t pin, int val) {
  fake_arduino::cost();
  fake().pins[pin].analog = val;
  ++fake().pins[pin].analog_writes;
}
uint32_t micros(void) {
  return static_cast<uint32_t>(fake().now_us);
}

void usb_serial_class::begin(long) {
  fake_arduino::Fake& f = fake();
  ++f.begin_calls;
  f.pins_at_begin = f.pins;
  f.resolution_at_begin = f.analog_resolution;
  f.now_us += fake_arduino::kBeginWaitUs;
}
void usb_serial_class::setTimeout(unsigned long timeout_ms) {
  fake().timeout_ms = timeout_ms;
}
int usb_serial_class::available() {
  fake_arduino::cost();
  return static_cast<int>(fake().rx.size());
}
size_t usb_serial_class::readBytes(char* buffer, size_t length) {
  fake_arduino::cost();
  fake_arduino::Fake& f = fake();
  ++f.readbytes_calls;
  const size_t n = std::min(length, f.rx.size());
  for (size_t i = 0; i < n; ++i) {
    buffer[i] = static_cast<char>(f.rx.front());
    f.rx.pop_front();
  }
  if (n < length) {
    ++f.read_waits;
    f.now_us += static_cast<uint64_t>(f.timeout_ms) * 1000u;
  }
  return n;
}
int usb_serial_class::availableForWrite() {
  fake_arduino::cost();
  return static_cast<int>(fake_arduino::kUsbTxBytes - fake().usb_tx.size());
}
size_t usb_serial_class::write(const uint8_t* buffer, size_t size) {
  fake_arduino::cost();
  fake_arduino::Fake& f = fake();
  ++f.write_calls;
  const size_t room = fake_arduino::kUsbTxBytes - f.usb_tx.size();
  const size_t n = std::min(size, room);
  if (size > room) {
    ++f.blocking_writes;
    f.now_us += fake_arduino::kTxTimeoutUs;
  }
  f.usb_tx.insert(f.usb_tx.end(), buffer, buffer + n);
  if (f.host_reading) f.host_read();
  return n;
}
void usb_serial_class::send_now() {
  fake_arduino::cost();
  ++fake().send_now_calls;
}
