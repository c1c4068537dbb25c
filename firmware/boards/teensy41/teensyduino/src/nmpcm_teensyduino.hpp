// setup()/loop() bodies of the Teensyduino firmware, shared by the Arduino
// sketch (nmpcm_teensy41/nmpcm_teensy41.ino) and the PlatformIO project.
#pragma once

namespace nmpcm::boards::teensy41 {
void teensyduino_setup();
void teensyduino_loop();
}  // namespace nmpcm::boards::teensy41
