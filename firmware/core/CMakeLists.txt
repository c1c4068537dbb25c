# The portable controller core: header-only templates on the scalar type.
add_library(nmpcm_core INTERFACE)
target_include_directories(nmpcm_core INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
nmpcm_strict(nmpcm_core)
# Floating-point code generation of the core (and of everything that links it): no errno from
# sqrt & co. (the core never reads errno; NaN/Inf checks are unaffected) and fused multiply-add
# where the target has it (Cortex-M7 FPv5 vfma; none on baseline x86-64). Not -ffast-math:
# the NaN checks must survive. nmpcm-bench compiles the core headers with the same flags.
set(NMPCM_CORE_FP_FLAGS -fno-math-errno -ffp-contract=fast CACHE INTERNAL "FP flags of the core")
target_compile_options(nmpcm_core INTERFACE $<$<COMPILE_LANGUAGE:CXX>:${NMPCM_CORE_FP_FLAGS}>)
