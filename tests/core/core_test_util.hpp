// Shared helpers of the core tests: a deterministic RNG and precision-aware tolerances.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>

namespace nmpcm::core::test {

// xorshift64*: deterministic across platforms, no <random> distribution differences.
class Rng {
 public:
  explicit Rng(uint64_t seed) : s_(seed * 0x9E3779B97F4A7C15ull + 1) {}
  double uniform(double lo, double hi) {
    s_ ^= s_ >> 12;
    s_ ^= s_ << 25;
    s_ ^= s_ >> 27;
    const uint64_t v = s_ * 0x2545F4914F6CDD1Dull;
    return lo + (hi - lo) * static_cast<double>(v >> 11) * (1.0 / 9007199254740992.0);
  }

 private:
  uint64_t s_;
};

// Relative tolerance of a computation in T that loses a few digits.
template <typename T>
constexpr double tol() {
  return sizeof(T) <= 4 ? 2e-3 : 1e-8;
}

}  // namespace nmpcm::core::test
