# IPOPT on the host: the reference solver of the core's OCP (IpoptNmpc) and the gust-rejection
# limit of the paper's model (gust_bound.hpp, nmpcm-gust-bound).
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
add_library(nmpcm_ipopt STATIC src/ipopt_nmpc.cpp src/gust_bound.cpp)
target_include_directories(nmpcm_ipopt PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
add_library(nmpcm::ipopt ALIAS nmpcm_ipopt)
target_link_libraries(nmpcm_ipopt PUBLIC nmpcm::core PkgConfig::IPOPT)
target_compile_options(nmpcm_ipopt PRIVATE ${NMPCM_HOST_WARNINGS})

# nmpcm-gust-bound: the gust-rejection limit of the paper's model (scripts/gust_bound.sh).
add_executable(nmpcm-gust-bound tools/gust_bound_main.cpp)
target_link_libraries(nmpcm-gust-bound PRIVATE nmpcm::ipopt)
target_compile_options(nmpcm-gust-bound PRIVATE ${NMPCM_HOST_WARNINGS})
