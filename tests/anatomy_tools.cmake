# Tool files (data/tools/) and their loader.
sclera_test(anatomy_tools_tests SOURCES anatomy/tool_description_test.cc LIBS sclera::geometry)
