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
  const std::filesystem::path dir = test::fresh_mutation_dir("scenario");
  std::uint64_t seed = 51;
  for (const char* name : {"default", "distractors", "zoom"}) {
    const std::string valid = std::string(PTZ_SIM_SCENARIO_DIR) + "/" + name + ".toml";
    ASSERT_NO_THROW(load_scenario(valid)) << valid;
    const auto o =
        test::check_every_mutation(test::read_text_file(valid), 300, seed++, dir, name, ".toml",
                                   [](const std::string& p) { load_scenario(p); });
    // A scenario has many optional keys and comments: a third of the damage may be harmless.
    EXPECT_GE(o.refused, o.accepted / 2) << name;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace ptz::sim
