# Tests of the anatomy occupancy model, its distances, and tool collision and clearance.
sclera_test(anatomy_tests
  SOURCES
    anatomy/anatomy_eye_test.cc
    anatomy/anatomy_model_test.cc
    support/synthetic_scan.cc
    anatomy/collision_test.cc
    anatomy/height_slab_test.cc
    anatomy/optical_correction_test.cc
    anatomy/surface_field_test.cc
  LIBS sclera::geometry)

# Its own program: it replaces the global allocation functions to count allocations.
sclera_test(anatomy_alloc_tests
  SOURCES anatomy/allocation_test.cc support/allocation_counter.cc
  LIBS sclera::geometry)
