# Unit tests (*_test.cpp): estimators and the sessions' file and error paths; the intrinsics session
# on the real chessboard views (PTZ_SHARED_DATA_DIR). Integration tests (*_itest.cpp): full
# sessions against the simulator in process (ptz_calibration_rig links ptz_sim), and the
# ptztrack-calib executable's exit codes.
ptz_module_enabled(sim PTZ_CALIB_TESTS_HAVE_SIM)
if(PTZ_CALIB_TESTS_HAVE_SIM)
  ptz_module_tests(MODULE calibration LIBS ptz_calibration ITEST_LIBS ptz_calibration_rig)
  if(TARGET calibration_itests)
    add_dependencies(calibration_itests ptztrack-calib)
  endif()
else()
  ptz_module_tests(MODULE calibration LIBS ptz_calibration UNIT_ONLY)
endif()
