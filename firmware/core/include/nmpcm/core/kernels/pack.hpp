// n scalars handled as one value, for the condensing's products whose inner lengths are the
// quadrotor's nu = 4 inputs or nr = 8 relevant states. On x86-64 in float (SSE2 is its
// baseline) a Pack of 4k floats is k SSE registers and each operation k instructions;
// elsewhere (the Cortex-M7, double, other lengths) it is n scalars the compiler keeps in
// registers. Both forms do the same operation on each lane in the same order (acc + a * x,
// rounded the same way), so the results do not depend on the form.
#pragma once

#include <cstddef>
#include <cstring>
#include <type_traits>

namespace nmpcm::core {

#if defined(__SSE2__) && defined(__GNUC__)
#define NMPCM_PACK_SSE 1
#else
#define NMPCM_PACK_SSE 0
#endif

template <typename T, int n, bool kVector = NMPCM_PACK_SSE&& std::is_same_v<T, float>&& n % 4 == 0>
struct Pack {
  static constexpr bool kVectorized = false;
  T v[static_cast<std::size_t>(n)];
  static Pack zero() {
    Pack p;
    for (int i = 0; i < n; ++i) p.v[i] = T(0);
    return p;
  }
  static Pack load(const T* x) {
    Pack p;
    for (int i = 0; i < n; ++i) p.v[i] = x[i];
    return p;
  }
  void store(T* x) const {
    for (int i = 0; i < n; ++i) x[i] = v[i];
  }
  // this += a * x, lane by lane.
  void fma(T a, const T* x) {
    for (int i = 0; i < n; ++i) v[i] += a * x[i];
  }
  void fma(T a, const Pack& x) { fma(a, x.v); }
  // fma() on the lanes c0..n-1 at least (the scalar form skips the others; the vector form
  // does them all: the caller reads only lanes >= c0).
  void fma_from(int c0, T a, const T* x) {
    for (int i = c0; i < n; ++i) v[i] += a * x[i];
  }
  T operator[](int i) const { return v[i]; }
};

#if NMPCM_PACK_SSE
template <int n>
struct Pack<float, n, true> {
  typedef float V __attribute__((vector_size(16)));
  static constexpr bool kVectorized = true;
  static constexpr int kV = n / 4;
  V v[static_cast<std::size_t>(kV)];
  static Pack zero() {
    Pack p;
    for (int i = 0; i < kV; ++i) p.v[i] = V{0.0f, 0.0f, 0.0f, 0.0f};
    return p;
  }
  static Pack load(const float* x) {
    Pack p;
    std::memcpy(p.v, x, sizeof p.v);
    return p;
  }
  void store(float* x) const { std::memcpy(x, v, sizeof v); }
  void fma(float a, const float* x) {
    V xv[static_cast<std::size_t>(kV)];
    std::memcpy(xv, x, sizeof xv);
    for (int i = 0; i < kV; ++i) v[i] += a * xv[i];
  }
  void fma(float a, const Pack& x) {
    for (int i = 0; i < kV; ++i) v[i] += a * x.v[i];
  }
  void fma_from(int, float a, const float* x) { fma(a, x); }
  float operator[](int i) const {
    float f;  // lane i of the vectors' bytes
    const unsigned char* bytes = reinterpret_cast<const unsigned char*>(v);
    std::memcpy(&f, bytes + sizeof f * static_cast<std::size_t>(i), sizeof f);
    return f;
  }
};
#endif

// One value per lane for kW independent problems at once (the integrator's sensitivity
// columns): a vector of 4 floats on x86-64 in float, one scalar elsewhere. V supports +, * and
// scalar * V, lane by lane, rounded as the scalar operations.
template <typename T, bool kVector = NMPCM_PACK_SSE&& std::is_same_v<T, float>>
struct Lanes {
  static constexpr int kW = 1;
  using V = T;
  static V load(const T* x) { return x[0]; }
  static void store(V v, T* x) { x[0] = v; }
};

#if NMPCM_PACK_SSE
template <>
struct Lanes<float, true> {
  static constexpr int kW = 4;
  typedef float V __attribute__((vector_size(16)));
  static V load(const float* x) {
    V v;
    std::memcpy(&v, x, sizeof v);
    return v;
  }
  static void store(V v, float* x) { std::memcpy(x, &v, sizeof v); }
};
#endif

}  // namespace nmpcm::core
