// Which instruction-set forms of the vector kernels this build compiles (kernels.hpp), and the
// vector helpers they share. Nothing here does arithmetic.
#pragma once

// x86-64 (SSE2 is its baseline): kernels/sse.hpp, 4-float (or 2-double) vectors of GCC/clang.
#if defined(__SSE2__)
#define NMPCM_KERNELS_SSE 1
#else
#define NMPCM_KERNELS_SSE 0
#endif

// Cortex-M7 (ARMv7E-M with an FPU, float): kernels/m7.hpp, chunks of 4 or 8 floats loaded with
// one vldmia each (inline asm; GCC emits one vldr per float). Define it to 0 to build the
// portable forms there.
#if !defined(NMPCM_KERNELS_M7_VLDM)
#if defined(__ARM_ARCH_7EM__) && defined(__ARM_FP) && (__ARM_FP & 4) && defined(__GNUC__)
#define NMPCM_KERNELS_M7_VLDM 1
#else
#define NMPCM_KERNELS_M7_VLDM 0
#endif
#endif

// How the QP's kernels are inlined on the M7, where the choice is measured (docs/performance.md,
// "Full-state at 300 k"): dot4 and dot4x4p always inline, the Cholesky's dot4x4 a call.
// Elsewhere the compiler decides.
#if NMPCM_KERNELS_M7_VLDM
#define NMPCM_M7_INLINE __attribute__((always_inline)) inline
#define NMPCM_M7_CALL __attribute__((noinline)) inline
#else
#define NMPCM_M7_INLINE inline
#define NMPCM_M7_CALL inline
#endif

#if NMPCM_KERNELS_SSE
// Lane shuffle of two 4-float vectors with constant indices (0..3: a's lanes, 4..7: b's):
// GCC's __builtin_shuffle, clang's __builtin_shufflevector (clang builds the fuzz targets).
#if defined(__clang__)
#define NMPCM_KERNELS_SHUFFLE(a, b, i0, i1, i2, i3) __builtin_shufflevector(a, b, i0, i1, i2, i3)
#else
#define NMPCM_KERNELS_SHUFFLE(a, b, i0, i1, i2, i3) \
  __builtin_shuffle(a, b, ::nmpcm::core::kernels::sse::ShuffleMask{i0, i1, i2, i3})
#endif

namespace nmpcm::core::kernels::sse {
typedef float V4 __attribute__((vector_size(16)));   // four float lanes
typedef double V2 __attribute__((vector_size(16)));  // two double lanes
#if !defined(__clang__)
typedef int ShuffleMask __attribute__((vector_size(16)));
#endif
}  // namespace nmpcm::core::kernels::sse
#endif
