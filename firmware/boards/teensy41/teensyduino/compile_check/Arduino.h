// NOT Teensyduino. A declarations-only stand-in for <Arduino.h>, used to
// compile-check the Teensyduino glue in the cross build and, on the host, by the
// glue's test (tests/firmware/teensyduino/fake_arduino.cpp defines every
// declaration here as a fake). It declares exactly what src/ calls, with
// Teensyduino's signatures (cores/teensy4: core_pins.h, usb_serial.h, Stream.h,
// imxrt.h); if the glue starts to use something else, the compile check fails
// until it is declared here. scripts/check_teensy_core.sh builds the same glue
// against the real core.
#pragma once

#include <cstddef>
#include <cstdint>

#define OUTPUT 1
#define LOW 0
#define HIGH 1

void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t val);
uint32_t analogWriteResolution(uint32_t bits);
void analogWriteFrequency(uint8_t pin, float frequency);
void analogWrite(uint8_t pin, int val);
uint32_t micros(void);
extern volatile uint32_t F_CPU_ACTUAL;

// ARM debug registers: volatile uint32_t lvalues as in imxrt.h (which maps them at
// 0xE000EDFC, 0xE0001000, 0xE0001004); objects here, so that the host test can define them.
extern volatile uint32_t stand_in_arm_demcr;
extern volatile uint32_t stand_in_arm_dwt_ctrl;
extern volatile uint32_t stand_in_arm_dwt_cyccnt;
#define ARM_DEMCR stand_in_arm_demcr
#define ARM_DEMCR_TRCENA (1u << 24)
#define ARM_DWT_CTRL stand_in_arm_dwt_ctrl
#define ARM_DWT_CTRL_CYCCNTENA (1u << 0)
#define ARM_DWT_CYCCNT stand_in_arm_dwt_cyccnt

// USB CDC serial (usb_serial_class, usb_serial.h; setTimeout() from Stream).
class usb_serial_class {
 public:
  // Waits up to 2 s for the host to open the port (usb_serial.h).
  void begin(long baud);
  void setTimeout(unsigned long timeout_ms);
  // Received bytes ready to read.
  int available();
  // Up to length received bytes; waits up to the timeout for more than available().
  size_t readBytes(char* buffer, size_t length);
  // Bytes write() takes without waiting (free, idle transmit buffers).
  int availableForWrite();
  // Waits up to 120 ms for a transmit buffer when more than availableForWrite() is given.
  size_t write(const uint8_t* buffer, size_t size);
  void send_now();
};
extern usb_serial_class Serial;
