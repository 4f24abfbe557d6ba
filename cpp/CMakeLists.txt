# The core: a static library with no Python in it. Sources are globbed per folder so that
# independent parts (rod/, koopman/, control/, linalg/) can grow without editing this file.
file(GLOB_RECURSE SOFTKOOP_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(softkoop_core STATIC ${SOFTKOOP_CORE_SOURCES})
target_include_directories(softkoop_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# Internal headers (common/isa_begin.hpp, ...) are included as "common/..." from any folder.
target_include_directories(softkoop_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(softkoop_core PUBLIC Eigen3::Eigen softkoop::spqr softkoop::cholmod
                      Threads::Threads softkoop_flags)
