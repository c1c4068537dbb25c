// setup()/loop() for the PlatformIO build (the Arduino sketch has its own .ino).
#include <Arduino.h>

#include "nmpcm_teensyduino.hpp"

void setup() {
  nmpcm::boards::teensy41::teensyduino_setup();
}

void loop() {
  nmpcm::boards::teensy41::teensyduino_loop();
}
