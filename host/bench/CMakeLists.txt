# nmpcm-bench: solve-time figures of the core's NMPC on the host (and IPOPT's for the ratio).
# Its template sweep (81 configurations) is the heaviest translation unit of the tree and no
# test runs it, so it is built on demand: scripts/bench_callgrind.sh builds it, or
# `cmake --build build --target nmpcm-bench` (the `benchmarks` target builds every benchmark).
find_package(CLI11 CONFIG REQUIRED)
add_executable(nmpcm-bench EXCLUDE_FROM_ALL src/bench.cpp)
target_link_libraries(nmpcm-bench PRIVATE nmpcm::ipopt nmpcm::core CLI11::CLI11)
target_compile_options(nmpcm-bench PRIVATE ${NMPCM_HOST_WARNINGS})
