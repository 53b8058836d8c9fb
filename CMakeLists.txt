cmake_minimum_required(VERSION 3.25)
project(sclera VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(SCLERA_WERROR "Treat compiler warnings as errors (on in CI)" OFF)
option(SCLERA_BUILD_TESTS "Build the GoogleTest suites" ON)
option(SCLERA_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

# Debian's FCL is built with 16-byte Eigen alignment; never use -march=native (ABI mismatch).
add_library(sclera_warnings INTERFACE)
target_compile_options(sclera_warnings INTERFACE -Wall -Wextra -Wpedantic)
if(SCLERA_WERROR)
  target_compile_options(sclera_warnings INTERFACE -Werror)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(Threads REQUIRED)

# Where the data folder is, for the command's defaults and the tests.
set(SCLERA_DATA_DIR "${CMAKE_CURRENT_SOURCE_DIR}/data")

add_subdirectory(geometry)
add_subdirectory(hw)
add_subdirectory(tasks)
add_subdirectory(engine)

if(SCLERA_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(SCLERA_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
