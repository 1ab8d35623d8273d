# libFuzzer targets: every tests/fuzz/<name>_fuzz.cpp defines LLVMFuzzerTestOneInput and links the
# module library it exercises (named in the file's first line: `// fuzz-links: ptz_drivers`); a
# source of a module this build leaves out is compiled in (`// fuzz-sources: daemon/protocol.cpp`).
# Configure a separate build with CC=clang CXX=clang++ -DPTZ_FUZZ=ON -DPTZ_MODULES="core;drivers".
# ctest runs each fuzzer for PTZ_FUZZ_SECONDS (short in CI; run the binary by hand for long runs).
set(PTZ_FUZZ_SECONDS 30 CACHE STRING "Seconds per fuzzer in ctest")
find_package(nlohmann_json REQUIRED)
file(GLOB fuzz_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzz.cpp)
foreach(src IN LISTS fuzz_sources)
  get_filename_component(name ${src} NAME_WE)
  file(STRINGS ${src} links_line LIMIT_COUNT 1 REGEX "fuzz-links:")
  string(REGEX REPLACE ".*fuzz-links:[ ]*" "" links "${links_line}")
  separate_arguments(links)
  file(STRINGS ${src} sources_line LIMIT_COUNT 1 REGEX "fuzz-sources:")
  set(sources "")
  if(sources_line)
    string(REGEX REPLACE ".*fuzz-sources:[ ]*" "" sources "${sources_line}")
    separate_arguments(sources)
    list(TRANSFORM sources PREPEND ${CMAKE_SOURCE_DIR}/)
  endif()
  add_executable(${name} ${src} ${sources})
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${name} PRIVATE ${links})
  set(corpus ${CMAKE_CURRENT_BINARY_DIR}/${name}_corpus)
  file(MAKE_DIRECTORY ${corpus})
  # Seeds kept in the tree (tests/fuzz/<name>_seeds/), read besides the corpus the run grows.
  set(seeds ${CMAKE_CURRENT_SOURCE_DIR}/${name}_seeds)
  if(NOT EXISTS ${seeds})
    set(seeds "")
  endif()
  add_test(NAME ${name}
           COMMAND ${name} -max_total_time=${PTZ_FUZZ_SECONDS} -timeout=5 ${corpus} ${seeds})
  set_tests_properties(${name} PROPERTIES LABELS fuzz)
endforeach()
