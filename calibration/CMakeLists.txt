# ptz_calibration: estimators (normalised DLT, pointing-map fits, Ceres rig refinement), model
# selection, calibration sessions, reports and calibration files. May use core, Ceres,
# nlohmann_json and OpenCV; never sim or daemon (the sessions talk to drivers:: interfaces only).
#
# ptztrack-calib (ptztrack_calib_main.cpp) and ptz_calibration_rig (app_*.cpp: the session's device
# back-ends: the simulator in process, the daemon's hardware) link the later modules sim, drivers
# and daemon; their targets are defined further down the top-level module list, which CMake
# resolves at generate time.
find_package(Ceres REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d features2d aruco)
file(GLOB PTZ_CALIBRATION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER PTZ_CALIBRATION_SOURCES EXCLUDE REGEX ".*/(ptztrack_calib_main|app_[a-z_]*)\\.cpp$")
add_library(ptz_calibration STATIC ${PTZ_CALIBRATION_SOURCES})
target_link_libraries(ptz_calibration PUBLIC ptz_core Ceres::ceres nlohmann_json::nlohmann_json
  ${OpenCV_LIBS})
target_include_directories(ptz_calibration PUBLIC ${OpenCV_INCLUDE_DIRS})

ptz_module_enabled(sim PTZ_CALIB_HAVE_SIM)
ptz_module_enabled(daemon PTZ_CALIB_HAVE_DAEMON)
set(PTZ_CALIB_RIG_SOURCES "")
set(PTZ_CALIB_RIG_LIBS ptz_calibration)
if(PTZ_CALIB_HAVE_SIM)
  list(APPEND PTZ_CALIB_RIG_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/app_sim_devices.cpp)
  list(APPEND PTZ_CALIB_RIG_LIBS ptz_sim)
endif()
if(PTZ_CALIB_HAVE_DAEMON AND EXISTS ${CMAKE_SOURCE_DIR}/daemon/hardware.hpp)
  list(APPEND PTZ_CALIB_RIG_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/app_hardware_devices.cpp)
  list(APPEND PTZ_CALIB_RIG_LIBS ptz_daemon)
  set(PTZ_CALIB_HAVE_HARDWARE TRUE)
endif()
if(PTZ_CALIB_RIG_SOURCES)
  add_library(ptz_calibration_rig STATIC ${PTZ_CALIB_RIG_SOURCES})
  target_link_libraries(ptz_calibration_rig PUBLIC ${PTZ_CALIB_RIG_LIBS})
  if(PTZ_CALIB_HAVE_SIM)
    target_compile_definitions(ptz_calibration_rig PUBLIC PTZ_CALIB_HAVE_SIM=1)
  endif()
  if(PTZ_CALIB_HAVE_HARDWARE)
    target_compile_definitions(ptz_calibration_rig PUBLIC PTZ_CALIB_HAVE_HARDWARE=1)
  endif()
  set(PTZ_CALIB_EXE_LIBS ptz_calibration_rig)
else()
  set(PTZ_CALIB_EXE_LIBS ptz_calibration)
endif()
add_executable(ptztrack-calib ${CMAKE_CURRENT_SOURCE_DIR}/ptztrack_calib_main.cpp)
target_link_libraries(ptztrack-calib PRIVATE ${PTZ_CALIB_EXE_LIBS})
