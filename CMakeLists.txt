# softkoop: C++ core (static library, no Python), pybind11 extension, GoogleTest suite.
cmake_minimum_required(VERSION 3.18)

# One version for the whole project: pyproject.toml's [project] version. scikit-build-core
# passes it as SKBUILD_PROJECT_VERSION; plain CMake builds (scripts/dev_build.sh,
# scripts/sanitize.sh) read it from pyproject.toml and re-configure when that file changes.
if(DEFINED SKBUILD_PROJECT_VERSION)
  set(SOFTKOOP_VERSION_STRING "${SKBUILD_PROJECT_VERSION}")
else()
  file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml" _softkoop_version_line
       REGEX "^version[ \t]*=[ \t]*\"[^\"]+\"" LIMIT_COUNT 1)
  string(REGEX REPLACE "^version[ \t]*=[ \t]*\"([^\"]+)\".*" "\\1" SOFTKOOP_VERSION_STRING
         "${_softkoop_version_line}")
  if(NOT SOFTKOOP_VERSION_STRING)
    message(FATAL_ERROR "no `version = \"...\"` line found in pyproject.toml")
  endif()
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
               "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml")
endif()
# project() takes numbers only: the leading X.Y.Z of e.g. 0.2.0.dev1 or 0.2.0rc1.
string(REGEX MATCH "^[0-9]+(\\.[0-9]+)*" _softkoop_numeric_version "${SOFTKOOP_VERSION_STRING}")
project(softkoop VERSION ${_softkoop_numeric_version} LANGUAGES CXX)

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
