// The build id when the firmware is built by PlatformIO or the Arduino IDE
// (CMake generates build_id.cpp from git describe instead). Set NMPCM_BUILD_ID
// with -D to override.
#include "nmpcm/app/app.hpp"

#ifndef NMPCM_BUILD_ID
#define NMPCM_BUILD_ID "teensyduino"
#endif

namespace nmpcm::app {
extern const char kBuildId[] = NMPCM_BUILD_ID;
}  // namespace nmpcm::app
