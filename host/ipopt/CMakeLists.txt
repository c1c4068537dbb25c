# IPOPT-converged NMPC (host only): the reference solver of the core's OCP.
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
add_library(nmpcm_ipopt STATIC src/ipopt_nmpc.cpp)
target_include_directories(nmpcm_ipopt PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
add_library(nmpcm::ipopt ALIAS nmpcm_ipopt)
target_link_libraries(nmpcm_ipopt PUBLIC nmpcm::core PkgConfig::IPOPT)
target_compile_options(nmpcm_ipopt PRIVATE ${NMPCM_HOST_WARNINGS})
