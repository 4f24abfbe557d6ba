# Locate SuiteSparse CHOLMOD and SPQR on both Debian 12 and Debian 13.
#
#  * SuiteSparse >= 7 (Debian 13) ships CMake package configs: CHOLMODConfig.cmake,
#    SPQRConfig.cmake exporting SuiteSparse::CHOLMOD and SuiteSparse::SPQR.
#  * SuiteSparse 5.12 (Debian 12) ships no configs; headers live in include/suitesparse.
#
# Either way this file defines the imported targets softkoop::cholmod and softkoop::spqr.

find_package(SuiteSparse_config CONFIG QUIET)
find_package(CHOLMOD CONFIG QUIET)
find_package(SPQR CONFIG QUIET)

if(TARGET SuiteSparse::CHOLMOD AND TARGET SuiteSparse::SPQR)
  message(STATUS "SuiteSparse: CMake configs (CHOLMOD ${CHOLMOD_VERSION}, SPQR ${SPQR_VERSION})")
  add_library(softkoop::cholmod INTERFACE IMPORTED)
  target_link_libraries(softkoop::cholmod INTERFACE SuiteSparse::CHOLMOD)
  add_library(softkoop::spqr INTERFACE IMPORTED)
  target_link_libraries(softkoop::spqr INTERFACE SuiteSparse::SPQR SuiteSparse::CHOLMOD)
else()
  find_path(SUITESPARSE_INCLUDE_DIR NAMES cholmod.h SuiteSparseQR.hpp
            PATH_SUFFIXES suitesparse)
  find_library(CHOLMOD_LIBRARY NAMES cholmod)
  find_library(SPQR_LIBRARY NAMES spqr)
  find_library(SUITESPARSECONFIG_LIBRARY NAMES suitesparseconfig)
  foreach(_v SUITESPARSE_INCLUDE_DIR CHOLMOD_LIBRARY SPQR_LIBRARY SUITESPARSECONFIG_LIBRARY)
    if(NOT ${_v})
      message(FATAL_ERROR "SuiteSparse not found (${_v}). Install it: apt-get install libsuitesparse-dev")
    endif()
  endforeach()
  message(STATUS "SuiteSparse: headers ${SUITESPARSE_INCLUDE_DIR}, libs ${CHOLMOD_LIBRARY}")
  add_library(softkoop::cholmod INTERFACE IMPORTED)
  target_include_directories(softkoop::cholmod INTERFACE ${SUITESPARSE_INCLUDE_DIR})
  target_link_libraries(softkoop::cholmod INTERFACE ${CHOLMOD_LIBRARY} ${SUITESPARSECONFIG_LIBRARY})
  add_library(softkoop::spqr INTERFACE IMPORTED)
  target_include_directories(softkoop::spqr INTERFACE ${SUITESPARSE_INCLUDE_DIR})
  target_link_libraries(softkoop::spqr INTERFACE ${SPQR_LIBRARY} softkoop::cholmod)
endif()
