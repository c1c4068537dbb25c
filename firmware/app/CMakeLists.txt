# The portable MCU program (no heap, no exceptions, float): link handling,
# control tick, estimator and failsafe over the Board interface. Linked by every
# board: host (EmulatedMcu, nmpcm-mcu-host), qemu_m7 and teensy41.
# The build id (git describe + dirty flag) is taken at every build, not only at configure
# time, so a firmware image and the rig's manifests name the tree they were built from.
# The same script writes it once at configure time, so the file exists before the first build.
set(_nmpcm_build_id_cmd ${CMAKE_COMMAND} -DSRC_DIR=${PROJECT_SOURCE_DIR}
  -DIN=${CMAKE_CURRENT_SOURCE_DIR}/src/build_id.cpp.in -DOUT=${CMAKE_CURRENT_BINARY_DIR}/build_id.cpp
  -P ${PROJECT_SOURCE_DIR}/cmake/nmpcm_build_id.cmake)
execute_process(COMMAND ${_nmpcm_build_id_cmd})
add_custom_target(nmpcm_build_id COMMAND ${_nmpcm_build_id_cmd}
  BYPRODUCTS ${CMAKE_CURRENT_BINARY_DIR}/build_id.cpp
  COMMENT "" VERBATIM)
add_library(nmpcm_app STATIC src/app.cpp ${CMAKE_CURRENT_BINARY_DIR}/build_id.cpp)
add_dependencies(nmpcm_app nmpcm_build_id)
add_library(nmpcm::app ALIAS nmpcm_app)
# app.hpp includes the core's and the protocol's headers: both are public. The strict MCU
# flags are nmpcm_app's own (PRIVATE, below) and do not reach the code that links it.
target_include_directories(nmpcm_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nmpcm_app PUBLIC nmpcm::protocol nmpcm::core)
# Compile-time NMPC sizes: PUBLIC, so every translation unit that includes app.hpp sees the
# same App layout (a board must never be built with other values than nmpcm_app).
set(NMPCM_MAX_HORIZON 20 CACHE STRING "Largest NMPC horizon the App accepts (sizes the NMPC workspace)")
set(NMPCM_INTEGRATOR_STEPS 5 CACHE STRING "RK4 steps per shooting interval of the App's NMPC (1..9)")
# Segments of the uploaded trajectory's table (104 B each: 32 = 3.3 kB), the same on every
# board (docs/performance.md, "Footprint"; a longer reference is refused at arming, naming
# both sizes).
set(_nmpcm_traj_default 32)
set(NMPCM_TRAJ_MAX_SEGMENTS ${_nmpcm_traj_default} CACHE STRING
  "Segments of the App's trajectory table (1..254; 104 B of RAM each)")
target_compile_definitions(nmpcm_app PUBLIC NMPCM_MAX_HORIZON=${NMPCM_MAX_HORIZON}
  NMPCM_INTEGRATOR_STEPS=${NMPCM_INTEGRATOR_STEPS}
  NMPCM_TRAJ_MAX_SEGMENTS=${NMPCM_TRAJ_MAX_SEGMENTS})
nmpcm_strict(nmpcm_app)
nmpcm_no_heap(nmpcm_app)
