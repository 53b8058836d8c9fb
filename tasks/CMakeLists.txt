# The task-file schema and its parser; the procedures (goal geometry, phases, success criteria)
# will join them. Over sclera::geometry only: engine → tasks → geometry.
add_library(sclera_tasks
  docking.cc
  faults.cc
  globe.cc
  incision.cc
  lens_extraction.cc
  subretinal_injection.cc
  task_file.cc
)
add_library(sclera::tasks ALIAS sclera_tasks)
target_include_directories(sclera_tasks PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sclera_tasks
  PUBLIC sclera::geometry
  PRIVATE fmt::fmt sclera_warnings)
