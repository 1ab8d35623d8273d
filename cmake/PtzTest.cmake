# ptz_add_test(NAME name SOURCES a.cpp b.cpp LIBS lib1 lib2 [LABELS l] [SERIAL])
# One GoogleTest executable per call, registered with ctest test by test. SERIAL: each test runs
# alone (real-time itests: a second simulator on 2 cores starves the first one's cameras).
function(ptz_add_test)
  cmake_parse_arguments(ARG "SERIAL" "NAME" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${ARG_NAME} PRIVATE
    PTZ_SHARED_DATA_DIR="${PTZ_SHARED_DATA_DIR}" PTZ_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    PTZ_BINARY_DIR="${CMAKE_BINARY_DIR}")
  set_target_properties(${ARG_NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  if(ARG_SERIAL)
    gtest_discover_tests(${ARG_NAME} DISCOVERY_TIMEOUT 60
                         PROPERTIES LABELS "${ARG_LABELS}" RUN_SERIAL TRUE)
  else()
    gtest_discover_tests(${ARG_NAME} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${ARG_LABELS}")
  endif()
endfunction()

# ptz_module_tests(MODULE m LIBS libs... [ITEST_LIBS libs...] [UNIT_ONLY])
# In tests/<m>/: every *_test.cpp goes into <m>_tests (label unit: pure, fast, sanitizer-clean);
# every *_itest.cpp into <m>_itests (label integration: processes, sockets, the simulator; each
# runs alone, see SERIAL).
function(ptz_module_tests)
  cmake_parse_arguments(ARG "UNIT_ONLY" "MODULE" "LIBS;ITEST_LIBS" ${ARGN})
  file(GLOB unit_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
  file(GLOB itest_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_itest.cpp)
  if(unit_sources)
    ptz_add_test(NAME ${ARG_MODULE}_tests SOURCES ${unit_sources} LIBS ${ARG_LIBS} LABELS unit)
  endif()
  if(itest_sources AND NOT ARG_UNIT_ONLY)
    ptz_add_test(NAME ${ARG_MODULE}_itests SOURCES ${itest_sources}
                 LIBS ${ARG_LIBS} ${ARG_ITEST_LIBS} LABELS integration SERIAL)
  endif()
endfunction()

# True when module `m` is part of this build (used before its add_subdirectory has run).
function(ptz_module_enabled m out)
  if(EXISTS ${CMAKE_SOURCE_DIR}/${m}/CMakeLists.txt AND (PTZ_MODULES STREQUAL "" OR m IN_LIST PTZ_MODULES))
    set(${out} TRUE PARENT_SCOPE)
  else()
    set(${out} FALSE PARENT_SCOPE)
  endif()
endfunction()
