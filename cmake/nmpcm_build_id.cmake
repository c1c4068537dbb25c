# Script mode (cmake -P), run on every build by the nmpcm_build_id target of
# firmware/app/CMakeLists.txt: writes OUT from IN with NMPCM_GIT_DESCRIBE = `git describe
# --always --dirty --abbrev=12` of SRC_DIR ("unknown" outside a git checkout). configure_file
# rewrites OUT only when its text changes, so an unchanged tree rebuilds nothing.
execute_process(COMMAND git describe --always --dirty --abbrev=12
  WORKING_DIRECTORY ${SRC_DIR}
  OUTPUT_VARIABLE NMPCM_GIT_DESCRIBE OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT NMPCM_GIT_DESCRIBE)
  set(NMPCM_GIT_DESCRIBE "unknown")
endif()
configure_file(${IN} ${OUT} @ONLY)
