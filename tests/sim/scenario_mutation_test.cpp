// Damaged scenario files (tests/support/file_mutations.hpp): every shipped scenario, damaged
// 300 ways, loads or is refused with a message naming the file; none crashes. TOML reads nan and
// inf as numbers, so the number-replacement copies also show that the range checks refuse them.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "sim/scenario.hpp"
#include "tests/support/file_mutations.hpp"

namespace ptz::sim {
namespace {

TEST(DamagedFiles, Scenarios) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("ptz_mutation_scenario_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  int files = 0;
  for (const char* name : {"default", "distractors", "zoom"}) {
    const std::string valid = std::string(PTZ_SIM_SCENARIO_DIR) + "/" + name + ".toml";
    ASSERT_NO_THROW(load_scenario(valid)) << valid;
    std::ifstream in(valid);
    std::stringstream text;
    text << in.rdbuf();
    const auto o = test::check_every_mutation(text.str(), 300, 51 + files, dir, name, ".toml",
                                              [](const std::string& p) { load_scenario(p); });
    // A scenario has many optional keys and comments: a third of the damage may be harmless.
    EXPECT_GE(o.refused, o.accepted / 2) << name;
    ++files;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace ptz::sim
