ptz_module_tests(MODULE daemon LIBS ptz_daemon)
# The end-to-end itests run these binaries.
foreach(exe ptztrackd ptztrack-sim ptztrack-sim-calibration ptztrack-ctl)
  if(TARGET daemon_itests AND TARGET ${exe})
    add_dependencies(daemon_itests ${exe})
  endif()
endforeach()
