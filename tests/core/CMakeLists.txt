# Tests of firmware/core: the QP, the model and integrators, the NMPC, the PID and mixer.
# They link nmpcm::core (its include path and FP flags, not the firmware's strict warnings:
# gtest macros are not -Wconversion clean); test_core_strict compiles every core header with
# the firmware's flags.
find_package(Eigen3 REQUIRED NO_MODULE)
nmpcm_add_test(test_core_qp LABEL unit
  SOURCES test_qp.cpp
  LIBS nmpcm::core Eigen3::Eigen)
# The vector kernels' compiled forms against their portable reference forms, bit for bit.
nmpcm_add_test(test_core_kernels LABEL unit
  SOURCES test_kernels.cpp
  LIBS nmpcm::core)
nmpcm_add_test(test_core_model LABEL unit
  SOURCES test_model.cpp test_disturbance.cpp test_riccati.cpp test_full_state_reference.cpp
  LIBS nmpcm::core Eigen3::Eigen)
# The NMPC's tests in one file per group (the typed fixture NmpcTest is shared through
# nmpc_test_util.hpp); nmpcm_add_test() compiles them as one unity unit (each file alone
# would instantiate Nmpc<T, 10, 5> again: twice the CPU of one unit).
nmpcm_add_test(test_core_nmpc LABEL unit
  SOURCES test_nmpc_rti.cpp test_nmpc_closed_loop.cpp test_nmpc_cost.cpp test_nmpc_reduced.cpp
    test_nmpc_sqp.cpp test_reduced_rows.cpp test_nmpc_recovery.cpp
  LIBS nmpcm::core)

# Golden closed-loop trajectories (every tick's u bit for bit, tests/core/golden/);
# NMPCM_REGENERATE_GOLDEN=1 rewrites them (see the test's header).
nmpcm_add_test(test_core_golden LABEL unit
  SOURCES test_golden.cpp
  LIBS nmpcm::core
  DEFINITIONS NMPCM_GOLDEN_DIR="${CMAKE_CURRENT_SOURCE_DIR}/golden")
nmpcm_add_test(test_core_pid LABEL unit
  SOURCES test_pid.cpp
  LIBS nmpcm::core)

# Every core template instantiated for float and double under nmpcm_strict (the flags of
# the firmware), plus a run where malloc/new abort: the core never touches the heap.
add_executable(test_core_strict test_core_strict.cpp)
target_link_libraries(test_core_strict PRIVATE nmpcm::core)
nmpcm_strict(test_core_strict)
nmpcm_add_command_test(core.strict_no_heap LABEL unit COMMAND test_core_strict DEPENDS test_core_strict)
# Closed-loop tracking of smooth references (RefPoint previews) and yaw steps across +-pi.
nmpcm_add_test(test_core_tracking LABEL unit
  SOURCES test_tracking.cpp
  LIBS nmpcm::core)
# The paper's PID gain set beside the tuned one on the paper step (docs/results.md).
nmpcm_add_test(test_core_paper_pid LABEL unit
  SOURCES test_paper_pid.cpp
  LIBS nmpcm::core)
