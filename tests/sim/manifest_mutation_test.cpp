// Damaged recording manifests (tests/support/file_mutations.hpp): a ptztrack-sim and a ptztrackd
// recording's manifest.json, damaged 300 ways each, open for replay (ptztrack-sim --replay's
// steps: the recording, then the recorded scenario or the rig the daemon's configuration names)
// or are refused with a message naming the recording; none crashes.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "sim/recording/daemon_replay.hpp"
#include "sim/recording/format.hpp"
#include "sim/recording/replay.hpp"
#include "sim/scenario.hpp"
#include "tests/support/file_mutations.hpp"

namespace ptz::sim::recording {
namespace {

namespace fs = std::filesystem;

// What ptztrack-sim --replay does with a recording before serving it; each step's error names
// the recording's folder (`copy` + ".d"), as ptztrack-sim's messages do.
void open_for_replay(const std::string& copy) {
  const fs::path rec = copy + ".d";
  fs::create_directories(rec);
  fs::rename(copy, rec / "manifest.json");
  const ReplaySource src(rec.string());
  try {
    if (src.source() == "ptztrackd") {
      daemon_replay_rig(src.manifest(), (rec / "manifest.json").string());
    } else {
      parse_scenario(src.scenario_toml(), src.scenario_source());
    }
  } catch (const ScenarioError& e) {
    throw std::runtime_error(rec.string() + ": recorded scenario: " + e.what());
  }
}

nlohmann::json recording_manifest(nlohmann::json m) {
  m["format"] = "ptztrack-recording";
  m["version"] = kFormatVersion;
  return m;
}

TEST(DamagedFiles, RecordingManifests) {
  const fs::path dir = test::fresh_mutation_dir("manifest");
  const std::string scenario_file = std::string(PTZ_SIM_SCENARIO_DIR) + "/default.toml";
  const std::string toml = test::read_text_file(scenario_file);
  const nlohmann::json sim = recording_manifest(sim_manifest(load_scenario(scenario_file), toml, 1));
  nlohmann::json cameras = nlohmann::json::array();
  for (const char* name : {"master", "slave"}) {
    cameras.push_back({{"name", name},
                       {"device", name == std::string("master") ? "127.0.0.2" : "127.0.0.3"},
                       {"width", 1280},
                       {"height", 800},
                       {"pixel_format", "Mono8"},
                       {"fps", 30.0},
                       {"exposure_s", 0.004}});
  }
  const std::string config =
      test::read_text_file(std::string(PTZ_SOURCE_DIR) + "/config/sim.toml");
  const nlohmann::json daemon = recording_manifest(
      {{"source", "ptztrackd"},
       {"start_ns", 1},
       {"config_file", "rig.toml"},
       {"config_toml", config},
       {"cameras", cameras},
       {"axes", {"master_pan", "master_tilt", "slave_pan", "slave_tilt"}}});
  std::uint64_t seed = 101;
  for (const auto& [name, manifest] : {std::pair{"sim_manifest", sim}, {"daemon_manifest", daemon}}) {
    const std::string valid = (dir / (std::string(name) + ".json")).string();
    std::ofstream(valid) << manifest.dump(1);
    ASSERT_NO_THROW(open_for_replay(valid)) << name;
    const auto o = test::check_every_mutation(manifest.dump(1), 300, seed++, dir, name, ".json",
                                              open_for_replay);
    EXPECT_GE(o.refused, o.accepted) << name;
  }
  fs::remove_all(dir);
}

// A key of the wrong type (json's own type_error names neither file nor key) is refused naming
// the manifest.
TEST(DamagedFiles, ManifestKeysOfTheWrongTypeNameTheFile) {
  const fs::path dir = test::fresh_mutation_dir("manifest_types");
  const std::string scenario_file = std::string(PTZ_SIM_SCENARIO_DIR) + "/default.toml";
  const nlohmann::json valid = recording_manifest(
      sim_manifest(load_scenario(scenario_file), test::read_text_file(scenario_file), 1));
  int k = 0;
  for (const auto& [key, value] : {std::pair<std::string, nlohmann::json>{"format", 7},
                                   {"source", 5},
                                   {"scenario_file", nlohmann::json::array()},
                                   {"cameras", {{{"name", 3}}}}}) {
    nlohmann::json m = valid;
    m[key] = value;
    const std::string copy = (dir / ("m" + std::to_string(k++) + ".json")).string();
    std::ofstream(copy) << m.dump();
    try {
      open_for_replay(copy);
      ADD_FAILURE() << key << " of the wrong type accepted";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(copy + ".d/manifest.json: "), std::string::npos)
          << key << ": " << e.what();
    }
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace ptz::sim::recording
