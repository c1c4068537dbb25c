# Tests of host/faults: spec parsing, seeded injection, decoder detection of every
# corrupted frame, link events (disconnect, MCU reset) on memory and pty links.
nmpcm_add_test(test_host_faults LABEL unit
  SOURCES test_fault_spec.cpp test_fault_layer.cpp
  LIBS nmpcm::faults nmpcm::protocol)
