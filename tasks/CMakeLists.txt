# The task-file schema and the procedures live here. No task sources exist yet: the target is
# an interface over sclera::geometry so that the dependency direction engine → tasks → geometry
# is fixed by the build from the start.
add_library(sclera_tasks INTERFACE)
add_library(sclera::tasks ALIAS sclera_tasks)
target_link_libraries(sclera_tasks INTERFACE sclera::geometry)
