# The simulator: MuJoCo quadrotor, motor and sensor models, scenarios, rendering.
# Host only (heap, exceptions, double).
find_package(mujoco REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(NMPCM_EGL REQUIRED IMPORTED_TARGET egl)
find_package(OpenGL REQUIRED COMPONENTS OpenGL)

add_library(nmpcm_sim STATIC
  src/scenario.cpp
  src/trajectory.cpp
  src/quad_plant.cpp
  src/sensors.cpp
  src/render.cpp)
add_library(nmpcm::sim ALIAS nmpcm_sim)
target_include_directories(nmpcm_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# The plant's parameters are the core's model's (quad_model.hpp, header-only).
target_link_libraries(nmpcm_sim PUBLIC nmpcm::protocol nmpcm::core mujoco::mujoco PRIVATE nlohmann_json::nlohmann_json
  PkgConfig::NMPCM_EGL OpenGL::OpenGL)
target_compile_options(nmpcm_sim PRIVATE ${NMPCM_HOST_WARNINGS})
# Defaults found relative to the source tree; env vars override at run time.
target_compile_definitions(nmpcm_sim PRIVATE
  NMPCM_SIM_SCENARIO_DIR="${CMAKE_CURRENT_SOURCE_DIR}/scenarios"
  NMPCM_SIM_MODEL_PATH="${CMAKE_CURRENT_SOURCE_DIR}/models/quadrotor.xml"
  NMPCM_SIM_SCENE_MODEL_PATH="${CMAKE_CURRENT_SOURCE_DIR}/models/quadrotor_scene.xml")

# Benchmark of the plant + sensors (prints steps/s): build/bin/bench_sim [SCENARIO]; built on
# demand (`cmake --build build --target bench_sim`, or the `benchmarks` target).
add_executable(bench_sim EXCLUDE_FROM_ALL tools/bench_sim.cpp)
target_link_libraries(bench_sim PRIVATE nmpcm_sim)
target_compile_options(bench_sim PRIVATE ${NMPCM_HOST_WARNINGS})
