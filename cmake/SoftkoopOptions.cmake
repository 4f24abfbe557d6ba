# Compiler flags shared by the core, the bindings and the tests.
# Why an interface target: every consumer gets the same warnings/sanitizer/arch flags
# without repeating them, and nothing leaks into the users of an installed wheel.
add_library(softkoop_flags INTERFACE)
target_compile_options(softkoop_flags INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wno-unused-parameter>)
if(SOFTKOOP_NATIVE)
  target_compile_options(softkoop_flags INTERFACE -march=native)
endif()
if(SOFTKOOP_SANITIZE)
  target_compile_options(softkoop_flags INTERFACE
    -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(softkoop_flags INTERFACE -fsanitize=address,undefined)
endif()
if(SOFTKOOP_NO_MALLOC_CHECKS)
  target_compile_definitions(softkoop_flags INTERFACE SOFTKOOP_NO_MALLOC_CHECKS=1)
endif()
