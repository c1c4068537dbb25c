# LCM types of the rig's recording. The C++ headers are generated with
# `lcm-gen -x` into the build directory at build time; nothing generated is
# committed. Target: nmpcm_lcmtypes (INTERFACE, include dir + liblcm).
find_package(PkgConfig REQUIRED)
pkg_check_modules(LCM REQUIRED IMPORTED_TARGET lcm)
find_program(LCM_GEN lcm-gen REQUIRED)

file(GLOB NMPCM_LCM_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.lcm)
set(_gen_dir ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(_headers "")
foreach(_lcm ${NMPCM_LCM_FILES})
  get_filename_component(_name ${_lcm} NAME_WE)
  list(APPEND _headers ${_gen_dir}/nmpcm_lcm/${_name}.hpp)
endforeach()
add_custom_command(
  OUTPUT ${_headers}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_gen_dir}
  COMMAND ${LCM_GEN} -x --cpp-hpath ${_gen_dir} ${NMPCM_LCM_FILES}
  DEPENDS ${NMPCM_LCM_FILES}
  COMMENT "lcm-gen -x: rig recording types"
  VERBATIM)
add_custom_target(nmpcm_lcmtypes_gen DEPENDS ${_headers})

add_library(nmpcm_lcmtypes INTERFACE)
add_dependencies(nmpcm_lcmtypes nmpcm_lcmtypes_gen)
target_include_directories(nmpcm_lcmtypes SYSTEM INTERFACE ${_gen_dir})
target_link_libraries(nmpcm_lcmtypes INTERFACE PkgConfig::LCM)
