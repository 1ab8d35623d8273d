# ptztrack-bench: one program; each suite is bench/<module>_<suite>.cpp and is compiled in only when
# its module is built. Links every module library built.
find_package(nlohmann_json REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core calib3d imgproc imgcodecs videoio)
set(PTZ_BENCH_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
set(PTZ_BENCH_LIBS "")
foreach(module IN LISTS PTZ_ENABLED_MODULES)
  file(GLOB module_suites CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${module}_*.cpp)
  list(APPEND PTZ_BENCH_SOURCES ${module_suites})
  list(APPEND PTZ_BENCH_LIBS ptz_${module})
endforeach()
add_executable(ptztrack-bench ${PTZ_BENCH_SOURCES})
target_compile_definitions(ptztrack-bench PRIVATE PTZ_SHARED_DATA_DIR="${PTZ_SHARED_DATA_DIR}"
  PTZ_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Suites that also need a lower-level module than their own (e.g. tracking_* on sim sequences)
# test PTZ_BENCH_HAVE_<MODULE>.
foreach(module IN LISTS PTZ_ENABLED_MODULES)
  string(TOUPPER ${module} module_upper)
  target_compile_definitions(ptztrack-bench PRIVATE PTZ_BENCH_HAVE_${module_upper}=1)
endforeach()
target_link_libraries(ptztrack-bench PRIVATE ${PTZ_BENCH_LIBS} nlohmann_json::nlohmann_json
  ${OpenCV_LIBS})
