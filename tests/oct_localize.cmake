# Tests of OCT localize: the tool in an OCT volume (paper, Sec. "Tooltip Localization").
# randomized_localization_test.cc runs a seeded subset of the domain-randomized sweep here.
sclera_test(oct_localize_tests
  SOURCES oct/tool_localization_test.cc oct/randomized_localization_test.cc
    support/randomized_scan.cc
  LIBS sclera::geometry)

# The full domain-randomized sweep (the acceptance set): the same file built with
# SCLERA_FULL_SWEEP in a program of its own, labelled `sweep`, so that the ordinary run
# (ctest -LE sweep) leaves it out. Run it with: ctest -L sweep --output-on-failure
sclera_test(oct_localize_sweep_tests
  SOURCES oct/randomized_localization_test.cc support/randomized_scan.cc
  LIBS sclera::geometry
  DEFINITIONS SCLERA_FULL_SWEEP=1
  LABEL sweep)
