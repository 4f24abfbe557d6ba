# softkoop._core: thin pybind11 bindings over softkoop_core. Each bind_*.cpp registers itself
# (see registry.hpp), so adding a file here needs no edit to module.cpp.
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 2.12 CONFIG REQUIRED)
file(GLOB SOFTKOOP_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
pybind11_add_module(_core MODULE ${SOFTKOOP_BINDING_SOURCES})
target_link_libraries(_core PRIVATE softkoop_core)
target_compile_definitions(_core PRIVATE SOFTKOOP_VERSION="${SOFTKOOP_VERSION_STRING}")
if(SKBUILD)
  install(TARGETS _core LIBRARY DESTINATION softkoop)
endif()
# For in-tree development (scripts/dev_build.sh) copy the module next to the Python sources.
if(SOFTKOOP_INPLACE)
  add_custom_command(TARGET _core POST_BUILD
    COMMAND ${CMAKE_COMMAND} -E copy $<TARGET_FILE:_core> ${PROJECT_SOURCE_DIR}/python/softkoop/)
endif()
