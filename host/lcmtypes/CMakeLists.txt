# LCM types of the rig's recording. The C++ headers are generated with
# `lcm-gen -x` into the build directory at build time; nothing generated is
# committed. The records of the wire messages (sensor_frame_t,
# motor_command_t, status_t, trajectory_*_t) are themselves generated from protocol
# messages.def by nmpcm-wire-lcm-gen (wire_lcm_gen.cpp), so a message is
# defined once; the other types are the *.lcm files here.
# Target: nmpcm_lcmtypes (INTERFACE, include dir + liblcm).
find_package(PkgConfig REQUIRED)
pkg_check_modules(LCM REQUIRED IMPORTED_TARGET lcm)
find_program(LCM_GEN lcm-gen REQUIRED)

add_executable(nmpcm-wire-lcm-gen wire_lcm_gen.cpp)
target_link_libraries(nmpcm-wire-lcm-gen PRIVATE nmpcm_protocol)
target_compile_options(nmpcm-wire-lcm-gen PRIVATE ${NMPCM_HOST_WARNINGS})

set(_wire_dir ${CMAKE_CURRENT_BINARY_DIR}/wire)
set(_wire_types sensor_frame_t motor_command_t status_t trajectory_begin_t trajectory_segment_t
  trajectory_ack_t)
set(_wire_lcm "")
foreach(_name ${_wire_types})
  list(APPEND _wire_lcm ${_wire_dir}/${_name}.lcm)
endforeach()
add_custom_command(
  OUTPUT ${_wire_lcm}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_wire_dir}
  COMMAND nmpcm-wire-lcm-gen ${_wire_dir}
  DEPENDS nmpcm-wire-lcm-gen ${PROJECT_SOURCE_DIR}/protocol/include/nmpcm/protocol/messages.def
  COMMENT "nmpcm-wire-lcm-gen: LCM records of the wire messages from messages.def"
  VERBATIM)

file(GLOB NMPCM_LCM_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.lcm)
set(_gen_dir ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(_headers "")
foreach(_lcm ${NMPCM_LCM_FILES} ${_wire_lcm})
  get_filename_component(_name ${_lcm} NAME_WE)
  list(APPEND _headers ${_gen_dir}/nmpcm_lcm/${_name}.hpp)
endforeach()
add_custom_command(
  OUTPUT ${_headers}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_gen_dir}
  COMMAND ${LCM_GEN} -x --cpp-hpath ${_gen_dir} ${NMPCM_LCM_FILES} ${_wire_lcm}
  DEPENDS ${NMPCM_LCM_FILES} ${_wire_lcm}
  COMMENT "lcm-gen -x: rig recording types"
  VERBATIM)
add_custom_target(nmpcm_lcmtypes_gen DEPENDS ${_headers})

add_library(nmpcm_lcmtypes INTERFACE)
add_dependencies(nmpcm_lcmtypes nmpcm_lcmtypes_gen)
target_include_directories(nmpcm_lcmtypes SYSTEM INTERFACE ${_gen_dir})
target_link_libraries(nmpcm_lcmtypes INTERFACE PkgConfig::LCM)
