# Reads nmpcm_calibration_loop back from the linked image with objdump and
# checks it is exactly `subs r0, r0, #1` / `bne <loop>` / `bx lr`: the
# instruction count 2 n + 1 that the target test assumes.
#   cmake -DOBJDUMP=... -DIMAGE=... -P check_calibration_loop.cmake
execute_process(COMMAND ${OBJDUMP} -d --disassemble=nmpcm_calibration_loop ${IMAGE}
  OUTPUT_VARIABLE out RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "objdump failed on ${IMAGE}")
endif()
# Instruction lines look like "   1234:\t3801      \tsubs\tr0, #1".
string(REGEX MATCHALL "\n[ ]+[0-9a-f]+:\t[0-9a-f ]+\t[a-z.]+" lines "${out}")
set(mnemonics "")
foreach(l IN LISTS lines)
  string(REGEX MATCH "[a-z.]+$" m "${l}")
  list(APPEND mnemonics ${m})
endforeach()
message(STATUS "nmpcm_calibration_loop: ${mnemonics}")
if(NOT mnemonics STREQUAL "subs;bne.n;bx" AND NOT mnemonics STREQUAL "subs;bne;bx")
  message(FATAL_ERROR "unexpected calibration loop (${mnemonics}):\n${out}")
endif()
