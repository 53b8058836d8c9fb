# Tests of the anatomy occupancy model, its distances, and tool collision and clearance.
sclera_test(anatomy_tests
  SOURCES
    anatomy/anatomy_eye_test.cc
    anatomy/anatomy_model_test.cc
    anatomy/collision_test.cc
    anatomy/optical_correction_test.cc
    anatomy/surface_field_test.cc
  LIBS sclera::geometry)
