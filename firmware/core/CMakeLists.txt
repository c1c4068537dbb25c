# The portable controller core: header-only templates on the scalar type.
add_library(nmpcm_core INTERFACE)
target_include_directories(nmpcm_core INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
nmpcm_strict(nmpcm_core)
