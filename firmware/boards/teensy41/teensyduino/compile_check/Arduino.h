// NOT Teensyduino. A declarations-only stand-in for <Arduino.h>, used solely
// to compile-check the Teensyduino glue in the cross build (it is never linked
// or run). It declares exactly what src/ calls, with Teensyduino's signatures
// (cores/teensy4: core_pins.h, usb_serial.h, imxrt.h); if the glue starts to
// use something else, the compile check fails until it is declared here.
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

// ARM debug registers (same addresses as imxrt.h).
#define ARM_DEMCR (*reinterpret_cast<volatile uint32_t*>(0xE000EDFCu))
#define ARM_DEMCR_TRCENA (1u << 24)
#define ARM_DWT_CTRL (*reinterpret_cast<volatile uint32_t*>(0xE0001000u))
#define ARM_DWT_CTRL_CYCCNTENA (1u << 0)
#define ARM_DWT_CYCCNT (*reinterpret_cast<volatile uint32_t*>(0xE0001004u))

// USB CDC serial (usb_serial_class).
class usb_serial_class {
 public:
  void begin(long baud);
  int available();
  int read();
  size_t write(const uint8_t* buffer, size_t size);
  void send_now();
};
extern usb_serial_class Serial;
