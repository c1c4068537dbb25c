# The firmware never touches the heap: fails when FILE (a linked image, a static library or an
# object) defines or references an allocator: malloc/free/calloc/realloc (and newlib's
# reentrant _r forms), _sbrk, or any operator new. operator delete may appear: deleting
# destructors of classes with virtual destructors name it, and the boards define it as a
# fatal trap (firmware/boards/*/src/startup.cpp).
#   cmake -DNM=<nm> -DFILE=<file> -P no_heap_check.cmake
execute_process(COMMAND ${NM} -A ${FILE} OUTPUT_VARIABLE out ERROR_VARIABLE err RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "[no-heap] ${NM} failed on ${FILE}: ${err}")
endif()
string(REPLACE ";" "," out "${out}")
string(REPLACE "\n" ";" lines "${out}")
set(hits "")
foreach(line IN LISTS lines)
  if(line MATCHES "[ \t][A-Za-z][ \t]+(malloc|free|calloc|realloc|_(malloc|free|calloc|realloc)_r|_sbrk|_sbrk_r|_Zn[wa][jm][A-Za-z0-9_]*)$")
    string(APPEND hits "\n  ${line}")
  endif()
endforeach()
get_filename_component(name ${FILE} NAME)
if(hits)
  message(FATAL_ERROR "[no-heap] ${name} uses the heap:${hits}")
endif()
message(STATUS "[no-heap] ${name}: no allocator symbols")
