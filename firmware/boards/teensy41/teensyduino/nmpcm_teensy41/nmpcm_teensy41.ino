// NMPCM firmware for the Teensy 4.1 with Teensyduino: the protocol on the USB
// serial port. Build with the Arduino IDE + Teensyduino (Board: Teensy 4.1,
// USB Type: Serial, CPU speed: 600 MHz) in the folder make_sketch.sh assembles
// (see docs/boards.md), or use the PlatformIO project one level up.
#include "src/nmpcm_teensyduino.hpp"

void setup() { nmpcm::boards::teensy41::teensyduino_setup(); }

void loop() { nmpcm::boards::teensy41::teensyduino_loop(); }
