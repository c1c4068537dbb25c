# The IPOPT baseline against the core's OCP (closed_loop_util.hpp from tests/core).
nmpcm_add_test(test_ipopt_nmpc LABEL unit
  SOURCES test_ipopt_nmpc.cpp
  LIBS nmpcm::ipopt
  INCLUDES ${PROJECT_SOURCE_DIR}/tests/core)

# The gust-rejection limit of the paper's model (host/ipopt gust_bound.hpp).
nmpcm_add_test(test_gust_bound LABEL unit
  SOURCES test_gust_bound.cpp
  LIBS nmpcm::ipopt)
