# Tests of OCT localize: the tool in an OCT volume (paper, Sec. "Tooltip Localization").
sclera_test(oct_localize_tests
  SOURCES oct/tool_localization_test.cc
  LIBS sclera::geometry)
