// What the daemon suites (daemon_pipeline, daemon_record) share: where the binaries are, and the
// simulated rig's configuration with the simulator's true calibration, written into a run folder.
#pragma once

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace ptz::bench {

// The folder of the running ptztrack-bench (the other binaries sit beside it).
inline std::string bin_dir() {
  char buf[4096] = {};
  const ssize_t n = readlink("/proc/self/exe", buf, sizeof buf - 1);
  return n > 0 ? std::filesystem::path(std::string(buf, static_cast<size_t>(n))).parent_path().string()
               : ".";
}

inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Writes DIR/cal (ptztrack-sim-calibration of the default scenario) and DIR/ptztrackd.toml
// (config/sim.toml pointing at it). Returns "" or what failed.
inline std::string write_sim_rig_config(const std::filesystem::path& dir) {
  const std::string src = PTZ_SOURCE_DIR, bin = bin_dir();
  std::filesystem::create_directories(dir / "cal");
  if (std::system((bin + "/ptztrack-sim-calibration --scenario " + src +
                   "/sim/scenarios/default.toml --out " + (dir / "cal").string() + " >/dev/null")
                      .c_str()) != 0) {
    return "ptztrack-sim-calibration failed";
  }
  std::string config = slurp(std::filesystem::path(src) / "config" / "sim.toml");
  auto replace = [&](const std::string& from, const std::string& to) {
    const size_t at = config.find(from);
    if (at != std::string::npos) config.replace(at, from.size(), to);
  };
  replace("\"../build/sim/calibration.json\"",
          "\"" + (dir / "cal" / "calibration.json").string() + "\"");
  replace("\"../build/sim/slave_intrinsics.yaml\"",
          "\"" + (dir / "cal" / "slave_intrinsics.yaml").string() + "\"");
  std::ofstream(dir / "ptztrackd.toml") << config;
  return "";
}

}  // namespace ptz::bench
