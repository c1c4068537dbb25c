# Metric definitions (host only): step response, integrals, percentiles.
add_library(nmpcm_metrics STATIC src/metrics.cpp)
add_library(nmpcm::metrics ALIAS nmpcm_metrics)
target_include_directories(nmpcm_metrics PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_options(nmpcm_metrics PRIVATE ${NMPCM_HOST_WARNINGS})
