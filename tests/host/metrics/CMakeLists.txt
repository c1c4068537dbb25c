nmpcm_add_test(test_metrics LABEL unit
  SOURCES test_metrics.cpp
  LIBS nmpcm::metrics)
