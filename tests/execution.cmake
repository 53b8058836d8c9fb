# Tests of execution: the run record.
sclera_test(execution_tests
  SOURCES execution/run_record_test.cc
  LIBS sclera::execution)
