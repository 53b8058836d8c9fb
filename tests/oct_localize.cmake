# Tests of OCT localize: the tool in an OCT volume (paper, Sec. "Tooltip Localization") and in
# single B-scans or clusters of close B-scans (BScanPerceiver).
# randomized_localization_test.cc and bscan_perception_test.cc run seeded subsets of the
# domain-randomized sweeps here. allocation_counter.cc replaces the program's allocation
# functions with counting ones (malloc and free underneath), so that a test can prove that
# BScanPerceiver::Perceive allocates nothing.
sclera_test(oct_localize_tests
  SOURCES oct/tool_localization_test.cc oct/randomized_localization_test.cc
    oct/bscan_perception_test.cc support/randomized_scan.cc support/randomized_bscan.cc
    support/allocation_counter.cc
  LIBS sclera::geometry)

# The full domain-randomized sweeps (the acceptance sets): the same files built with
# SCLERA_FULL_SWEEP in programs of their own, labelled `sweep`, so that the ordinary run
# (ctest -LE sweep) leaves them out. Run them with: ctest -L sweep --output-on-failure
sclera_test(oct_localize_sweep_tests
  SOURCES oct/randomized_localization_test.cc support/randomized_scan.cc
  LIBS sclera::geometry
  DEFINITIONS SCLERA_FULL_SWEEP=1
  LABEL sweep)
sclera_test(oct_bscan_sweep_tests
  SOURCES oct/bscan_perception_test.cc support/randomized_bscan.cc support/randomized_scan.cc
  LIBS sclera::geometry
  DEFINITIONS SCLERA_FULL_SWEEP=1
  LABEL sweep)
