// Compiled with nmpcm_strict() (the firmware's flags: -Werror -Wdouble-promotion -Wconversion
// -Wold-style-cast, no exceptions, no RTTI): every core template is instantiated for float
// and double, so a warning in any member fails the build. Then a few control steps run
// with the heap armed to abort: the core allocates nothing.
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <new>

#include "nmpcm/core/disturbance.hpp"
#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/kernels.hpp"
#include "nmpcm/core/mixer.hpp"
#include "nmpcm/core/model.hpp"
#include "nmpcm/core/nmpc.hpp"
#include "nmpcm/core/paper_pid.hpp"
#include "nmpcm/core/pid.hpp"
#include "nmpcm/core/qp.hpp"
#include "nmpcm/core/quad_model.hpp"

namespace nmpcm::core {
template class QuadModel<float>;
template class QuadModel<double>;
template class Rk4<QuadModel<float>, 1>;
template class Rk4<QuadModel<float>, 9>;
template class DenseQp<float, 84, 160>;
template class DenseQp<double, 44, 80>;
template class Nmpc<float, 20, 5>;
template class Nmpc<float, 4, 1>;
template class Nmpc<double, 10, 5>;
template class CascadedPid<float>;
template class CascadedPid<double>;
template class PaperPid<float>;
template class PaperPid<double>;
template class Mixer<float>;
template class Mixer<double>;
template class DisturbanceObserver<float>;
template class DisturbanceObserver<double>;
template void thrust_attitude<float>(const float*, float, float, float, float*, float*, float*);
template void offset_free_full_state_reference<float>(const float*, const float*, float, float,
                                                      bool, float*, float*);
// The kernels' reference forms (the QP instantiates the dispatching ones).
#define NMPCM_STRICT_KERNELS(T)                                                                    \
  template T kernels::ref::dot<T>(const T*, const T*, int);                                        \
  template void kernels::ref::dot4<T>(const T*, const T*, const T*, const T*, const T*, int, T*);  \
  template void kernels::ref::dot4x4p<7, T>(const T*, const T*, const T*, const T*, const T*, int, \
                                            T(*)[4]);                                              \
  template void kernels::ref::dot4x4p_lanes<7, T>(const T*, const T*, const T*, const T*,          \
                                                  const T*, int, T(*)[4]);                         \
  template void kernels::ref::axpy4<T>(T*, const T*, const T*, const T*, const T*, const T*, int,  \
                                       int);                                                       \
  template void kernels::ref::forward4x4<7, T>(T*, const T*, const T*, const T*, const T*,         \
                                               const T(*)[4], const T*, T, T, T, T, T, T);
NMPCM_STRICT_KERNELS(float)
NMPCM_STRICT_KERNELS(double)
#undef NMPCM_STRICT_KERNELS
}  // namespace nmpcm::core

namespace {
volatile bool g_heap_armed = false;
void heap_violation() {
  std::fputs("core.strict_no_heap: heap allocation while the core ran\n", stderr);
  std::abort();
}
}  // namespace

void* operator new(std::size_t n) {
  if (g_heap_armed) heap_violation();
  void* p = std::malloc(n == 0 ? 1 : n);
  if (p == nullptr) std::abort();
  return p;
}
void* operator new[](std::size_t n) {
  return operator new(n);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}

#if !defined(__SANITIZE_ADDRESS__) && defined(__GLIBC__)
// glibc lets a program replace malloc; forward to its own implementation when not armed.
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void __libc_free(void*);
void* malloc(std::size_t n) noexcept {
  if (g_heap_armed) heap_violation();
  return __libc_malloc(n);
}
void* calloc(std::size_t a, std::size_t b) noexcept {
  if (g_heap_armed) heap_violation();
  return __libc_calloc(a, b);
}
void* realloc(void* p, std::size_t n) noexcept {
  if (g_heap_armed) heap_violation();
  return __libc_realloc(p, n);
}
void free(void* p) noexcept {
  __libc_free(p);
}
}
#endif

namespace {
using namespace nmpcm::core;
// Static: the solvers live where a board keeps them (.bss), not on the stack.
Nmpc<float, 20, 5> g_nmpc;
CascadedPid<float> g_pid;
Mixer<float> g_mixer;

int run_core() {
  auto s = Nmpc<float, 20, 5>::default_settings(CostLayout::kPaper);
  s.horizon = 20;
  if (!g_nmpc.configure(s)) return 1;
  float x[kStateSize] = {};
  x[kZ] = 0.15f;
  const float target[3] = {5.0f, 5.0f, 5.0f};
  int failures = 0;
  for (int k = 0; k < 20; ++k) {
    const auto out = g_pid.update_position(x, target, 0.0f, 0.02f);
    const float y[8] = {target[2], out.phi_ref_rad, out.theta_ref_rad, 0.0f,
                        out.u[0],  out.u[1],        out.u[2],          out.u[3]};
    const float yN[4] = {y[0], y[1], y[2], y[3]};
    g_nmpc.set_reference_constant(y, yN);
    g_nmpc.prepare();
    float u[kInputSize];
    const SolverStatus st = g_nmpc.feedback(x, u);
    if (st == SolverStatus::kInfeasible || st == SolverStatus::kNanDetected) ++failures;
    float w[kRotorCount];
    g_mixer.mix(u, w);
    float xn[kStateSize];
    Rk4<QuadModel<float>, 5>::integrate(g_nmpc.model(), x, u, 0.02f, xn);
    for (int i = 0; i < kStateSize; ++i) x[i] = xn[i];
  }
  float u[kInputSize];
  g_nmpc.solve_to_convergence(x, 5, 1e-4f, u);
  return failures;
}
}  // namespace

int main() {
  g_heap_armed = true;
  const int failures = run_core();
  g_heap_armed = false;
  std::printf("core ran without heap; %d failed solves; sizeof(Nmpc<float,20,5>) = %zu\n", failures,
              sizeof(Nmpc<float, 20, 5>));
  return failures == 0 ? 0 : 1;
}
