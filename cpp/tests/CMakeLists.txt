# GoogleTest suite, one file per header group; each file becomes its own ctest executable
# so a crash in one group does not hide the results of the others.
find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB SOFTKOOP_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${SOFTKOOP_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE softkoop_core GTest::gtest GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endforeach()
