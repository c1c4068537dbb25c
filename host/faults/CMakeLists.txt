# nmpcm_faults: seeded fault injection on any link (a Transport decorator).
if(NOT TARGET nmpcm_link)
  return()
endif()
add_library(nmpcm_faults STATIC src/fault_spec.cpp src/fault_layer.cpp)
target_include_directories(nmpcm_faults PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nmpcm_faults PUBLIC nmpcm_link)
target_compile_options(nmpcm_faults PRIVATE ${NMPCM_HOST_WARNINGS})
