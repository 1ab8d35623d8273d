# Unit tests (*_test.cpp): estimators and the sessions' file and error paths; the intrinsics session
# on the real chessboard views (PTZ_SHARED_DATA_DIR). Integration tests (*_itest.cpp): full
# sessions against the simulator in process (ptz_calibration_rig links ptz_sim), the
# ptztrack-calib executable's exit codes, and pairs/fit through the real protocols against
# ptztrack-sim followed by ptztrackd on the fitted calibration (protocol_session_itest.cpp).
ptz_module_enabled(sim PTZ_CALIB_TESTS_HAVE_SIM)
if(PTZ_CALIB_TESTS_HAVE_SIM)
  ptz_module_tests(MODULE calibration LIBS ptz_calibration ITEST_LIBS ptz_calibration_rig)
  if(TARGET calibration_itests)
    add_dependencies(calibration_itests ptztrack-calib)
    # The protocol session itest runs the simulator, the daemon and the truth calibration writer
    # (targets of later modules: resolved at generate time).
    ptz_module_enabled(daemon PTZ_CALIB_TESTS_HAVE_DAEMON)
    if(PTZ_CALIB_TESTS_HAVE_DAEMON)
      add_dependencies(calibration_itests ptztrack-sim ptztrackd ptztrack-sim-calibration)
    endif()
  endif()
else()
  ptz_module_tests(MODULE calibration LIBS ptz_calibration UNIT_ONLY)
endif()
