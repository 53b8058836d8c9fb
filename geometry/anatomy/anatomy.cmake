# Sources of the anatomy occupancy model (added to sclera_geometry): optical-to-geometric
# correction, height-field pieces and their signed distances, the labelled OctoMap tree, and
# collision and clearance of tools against it (FCL for yes/no collision).
find_package(octomap REQUIRED)
find_package(fcl 0.7 REQUIRED)
target_sources(sclera_geometry PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/anatomy_model.cc
  ${CMAKE_CURRENT_LIST_DIR}/collision.cc
  ${CMAKE_CURRENT_LIST_DIR}/height_slab.cc
  ${CMAKE_CURRENT_LIST_DIR}/optical_correction.cc
  ${CMAKE_CURRENT_LIST_DIR}/surface_field.cc
  ${CMAKE_CURRENT_LIST_DIR}/tissue.cc
)
target_link_libraries(sclera_geometry PUBLIC octomap octomath fcl)
