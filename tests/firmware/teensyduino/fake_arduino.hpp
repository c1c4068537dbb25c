// A fake of the Teensyduino calls the glue makes (the declarations of
// firmware/boards/teensy41/teensyduino/compile_check/Arduino.h), for the glue's host
// test. Time is simulated: every call costs kCallCostUs, and the calls that wait in the
// real core (cores/teensy4 at 7f107ee) cost what they wait there:
//  - Serial.begin(): 2 s (usb_serial.h: up to 2 s for the host to open the port);
//  - Serial.write() of more than availableForWrite(): 120 ms (usb_serial.c,
//    TX_TIMEOUT_MSEC, while the host does not read), counted as a blocking write;
//  - Serial.readBytes() of more than available(): the Stream timeout, counted.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <vector>

namespace fake_arduino {

inline constexpr uint64_t kCallCostUs = 1;         // [us] any call into the core
inline constexpr uint64_t kBeginWaitUs = 2000000;  // [us] Serial.begin() with no host
inline constexpr uint64_t kTxTimeoutUs = 120000;   // [us] a write that does not fit
inline constexpr size_t kUsbTxBytes = 3 * 2048;    // the core's free transmit buffers

struct PinState {
  int analog = -1;            // last analogWrite() value (-1: never written)
  float frequency_hz = 0.0f;  // last analogWriteFrequency()
  int analog_writes = 0;
};

struct Fake {
  uint64_t now_us = 0;  // simulated time [us]
  // USB serial.
  std::deque<uint8_t> rx;           // bytes from the host not yet read by the glue
  std::vector<uint8_t> usb_tx;      // accepted by Serial.write(), not yet taken by the host
  std::vector<uint8_t> host_rx;     // taken by the host, in order
  bool host_reading = true;         // the host takes every written byte at once
  unsigned long timeout_ms = 1000;  // Stream's default
  int begin_calls = 0;
  int write_calls = 0;
  int blocking_writes = 0;  // writes of more than availableForWrite()
  int read_waits = 0;       // readBytes() of more than available()
  int readbytes_calls = 0;
  int send_now_calls = 0;
  // Pins and PWM.
  uint32_t analog_resolution = 0;
  std::map<uint8_t, PinState> pins;
  std::map<uint8_t, int> digital;
  // The ESC pins as Serial.begin() found them (its wait starts there).
  std::map<uint8_t, PinState> pins_at_begin;
  uint32_t resolution_at_begin = 0;

  // Moves what the core holds to the host (the host reads the port).
  void host_read() {
    host_rx.insert(host_rx.end(), usb_tx.begin(), usb_tx.end());
    usb_tx.clear();
  }
  void host_send(const std::vector<uint8_t>& b) { rx.insert(rx.end(), b.begin(), b.end()); }
};

// The one fake behind the declarations; reset() before each test.
Fake& fake();
void reset();

}  // namespace fake_arduino
