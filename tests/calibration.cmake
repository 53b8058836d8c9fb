# Tests of calibration and metrology: the measurement file, CT / CT+FK / tool calibration.
sclera_test(calibration_tests
  SOURCES calibration/calibrate_test.cc calibration/measurements_test.cc calibration/rcm_test.cc
  LIBS sclera::geometry)
