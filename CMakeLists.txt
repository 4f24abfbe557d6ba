# softkoop: C++ core (static library, no Python), pybind11 extension, GoogleTest suite.
cmake_minimum_required(VERSION 3.18)
project(softkoop VERSION 0.1.0 LANGUAGES CXX)

option(SOFTKOOP_BUILD_PYTHON "Build the softkoop._core extension module" ON)
option(SOFTKOOP_BUILD_TESTS "Build the GoogleTest suite (ctest)" OFF)
option(SOFTKOOP_NATIVE "Compile with -march=native (opt-in; binaries are not portable)" OFF)
option(SOFTKOOP_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(SOFTKOOP_NO_MALLOC_CHECKS "Enable EIGEN_RUNTIME_NO_MALLOC checks (debug builds)" OFF)
option(SOFTKOOP_INPLACE "Copy the built _core next to python/softkoop (developer builds)" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(SoftkoopOptions)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
include(FindSuiteSparseCompat)   # defines softkoop::cholmod and softkoop::spqr

add_subdirectory(cpp)
if(SOFTKOOP_BUILD_PYTHON)
  add_subdirectory(bindings)
endif()
if(SOFTKOOP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(cpp/tests)
endif()
