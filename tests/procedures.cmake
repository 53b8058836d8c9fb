# Tests of the procedures' dry runs: task files planned on seeded synthetic eyes.
sclera_test(procedures_tests
  SOURCES procedures/procedure_execution_test.cc procedures/procedure_plan_test.cc
  LIBS sclera::engine fmt::fmt)
