# The portable controller core: header-only templates on the scalar type.
# nmpcm::core carries the include path and the core's floating-point code generation flags;
# the strict MCU warnings are not part of its interface (they stay on the firmware's own
# compiled targets, nmpcm_strict(), and on tests/core's strict compile check).
add_library(nmpcm_core INTERFACE)
add_library(nmpcm::core ALIAS nmpcm_core)
target_include_directories(nmpcm_core INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(nmpcm_core INTERFACE cxx_std_17)
# Floating-point code generation of the core (and of everything that links it): no errno from
# sqrt & co. (the core never reads errno; NaN/Inf checks are unaffected) and fused multiply-add
# where the target has it (Cortex-M7 FPv5 vfma; none on baseline x86-64). Not -ffast-math:
# the NaN checks must survive.
set(NMPCM_CORE_FP_FLAGS -fno-math-errno -ffp-contract=fast CACHE INTERNAL "FP flags of the core")
target_compile_options(nmpcm_core INTERFACE $<$<COMPILE_LANGUAGE:CXX>:${NMPCM_CORE_FP_FLAGS}>)
