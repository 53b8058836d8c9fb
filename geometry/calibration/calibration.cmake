# Sources of calibration and metrology (added to sclera_geometry): the measurement file, the
# CT / CT+FK / tool calibration (Eigen's Levenberg–Marquardt on the analytic parameter
# Jacobian) and the measurement simulator.
target_sources(sclera_geometry PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/calibrate.cc
  ${CMAKE_CURRENT_LIST_DIR}/measurements.cc
  ${CMAKE_CURRENT_LIST_DIR}/rcm.cc
)
