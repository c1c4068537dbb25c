# nmpcm_faults: seeded fault injection on any link (a Transport decorator).
add_library(nmpcm_faults STATIC src/fault_spec.cpp src/fault_layer.cpp)
add_library(nmpcm::faults ALIAS nmpcm_faults)
target_include_directories(nmpcm_faults PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nmpcm_faults PUBLIC nmpcm_link)
# fault_report.hpp (JSON for report.json) is header-only over nlohmann json.
find_package(nlohmann_json 3 CONFIG REQUIRED)
target_link_libraries(nmpcm_faults PUBLIC nlohmann_json::nlohmann_json)
target_compile_options(nmpcm_faults PRIVATE ${NMPCM_HOST_WARNINGS})

# nmpcm-link-check: handshake + Ping/Pong RTT, clock offset, drops, injected faults.
find_package(CLI11 CONFIG REQUIRED)
add_executable(nmpcm-link-check tools/link_check.cpp)
target_link_libraries(nmpcm-link-check PRIVATE nmpcm::faults nmpcm::protocol CLI11::CLI11)
target_compile_options(nmpcm-link-check PRIVATE ${NMPCM_HOST_WARNINGS})
