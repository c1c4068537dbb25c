// kBuildId for the clang++-built fuzz_app (the g++ build takes it from nmpcm_app).
#include "nmpcm/app/app.hpp"

namespace nmpcm::app {
const char kBuildId[] = "fuzz_app";
}  // namespace nmpcm::app
